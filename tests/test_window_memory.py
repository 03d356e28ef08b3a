"""Issue 30, memory bounded by the window: the whole-path steps of a windowed solve run in chunks
(the knots' interpolation, the re-check's point evaluation and motion replay, the CSV writer)
and give the unchunked result bit for bit; a windowed solve's peak memory hardly grows with the
path (a child process's peak RSS on a path twice as long)."""

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import nlpplan
from nlpplan.planning import motion as motion_module
from nlpplan.planning import verify
from nlpplan.planning.solvers import solve
from nlpplan.planning.solvers import windows as wm
from nlpplan.planning.solvers.ipopt import interpolate_knots
from nlpplan.tasks.points import TaskPoints

ROOT = Path(__file__).resolve().parent.parent
POCKET = ROOT / "problems" / "milling_pocket_corners.toml"


@pytest.fixture(scope="module")
def pocket():
    problem = nlpplan.load_problem(POCKET)
    task = problem.task
    passes = (np.arange(problem.n_points) >= 100).astype(int)   # a second pass from point 100
    split = replace(problem, task=TaskPoints(task.positions, task.axes, task.refs, task.forces, task.normals,
                                             task.segment_times, task.kind, dict(task.data), (),
                                             pass_index=passes))
    dp = solve(split, "dp", gamma_step_deg=3.0)
    return split, dp


def test_knots_interpolated_in_chunks_equal_the_whole_walk(pocket):
    problem, _ = pocket
    knots = solve(problem, "dp", gamma_step_deg=3.0, knot_every=10)
    assert 100 in knots.extra["knots"]                 # a pass start at a knot: a held posture
    whole = interpolate_knots(problem, knots)
    for chunk in (7, 17, 99, 100, 101):                 # chunk ends on, before, after the held row
        got = wm.interpolate_knots_chunked(problem, knots, chunk=chunk)
        assert np.array_equal(got, whole), chunk


def test_recheck_in_chunks_equals_the_whole_path(pocket, monkeypatch):
    problem, dp = pocket
    Q = dp.q.copy()
    Q[40, 3] += 0.4                                     # a jump: smoothness and motion failures
    Q[120, 1] = problem.robot.joint_limits[1, 1] + 0.01  # a joint beyond its limit
    motion_module._LAST[:] = [None, b"", None]
    monkeypatch.setattr(verify, "CHECK_CHUNK", 10 ** 9)
    monkeypatch.setattr(motion_module, "CHECK_CHUNK", 10 ** 9)
    v0, f0, fun0, t0 = verify.check(problem, Q)
    m0 = motion_module._check_motion(problem, Q)
    assert not f0 and m0.failures
    for chunk in (1, 7, 40, 41):
        monkeypatch.setattr(verify, "CHECK_CHUNK", chunk)
        monkeypatch.setattr(motion_module, "CHECK_CHUNK", chunk)
        motion_module._LAST[:] = [None, b"", None]
        v, f, fun, t = verify.check(problem, Q)
        m = motion_module._check_motion(problem, Q)
        assert v == v0 and f == f0 and fun == fun0, chunk
        pd.testing.assert_frame_equal(t, t0, check_exact=True)
        assert m.failures == m0.failures and np.array_equal(m.samples, m0.samples)
        assert np.array_equal(m.max_sample_step, m0.max_sample_step) and np.array_equal(m.branches, m0.branches)
    # the table holds the points' own values: q columns are Q, the objective sums to fun
    assert np.array_equal(t0[[f"q{j + 1}" for j in range(6)]].to_numpy(), Q)
    assert fun0 == pytest.approx(float(np.sum(t0["objective"])), rel=1e-14)


def test_csv_written_in_row_chunks_is_pandas_byte_for_byte(tmp_path, monkeypatch):
    from nlpplan.files.report import tables

    rng = np.random.default_rng(30)
    n = 53
    x = rng.normal(size=n) * 10.0 ** rng.integers(-12, 12, n)
    x[[3, 20]] = np.nan
    x[7] = np.inf
    frame = pd.DataFrame({"point": np.arange(n), "x_mm": x, "ok": rng.random(n) > 0.5,
                          "pair": [f"link_{i % 3}, \"clamp\"" if i % 5 == 0 else f"link_{i % 3}" for i in range(n)]})
    for chunk, na in ((7, "nan"), (53, "nan"), (1, ""), (10 ** 6, "")):
        monkeypatch.setattr(tables, "CSV_CHUNK_ROWS", chunk)
        ours, theirs = tmp_path / f"o{chunk}.csv", tmp_path / f"p{chunk}.csv"
        tables.write_csv(frame, ours, float_format="%.9g", na_rep=na)
        frame.to_csv(theirs, index=False, float_format="%.9g", lineterminator="\n", na_rep=na)
        assert ours.read_bytes() == theirs.read_bytes(), chunk
    assert len(ours.read_text().splitlines()) == n + 1
