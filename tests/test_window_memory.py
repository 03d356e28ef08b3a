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

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # `bench` is a package of the checkout
from bench.windows_memory import CHILD  # noqa: E402  (the child that traces each phase's working memory)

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


@pytest.mark.parametrize("name", ["milling_pocket_corners.toml", "bonnet_raster.toml"])
def test_parameter_rows_built_alone_equal_the_whole_matrix_and_the_recheck_needs_no_whole_matrix(name, monkeypatch):
    """Rows [a, b) of the compiled parameters built from the task alone (cutting-force columns,
    a polishing task's precession, the point index) equal those rows of the whole matrix; the
    re-check with the matrix released builds only its chunks' rows and gives the same result."""
    problem = nlpplan.load_problem(ROOT / "problems" / name)
    task = problem.task
    if task.dwell_points:   # a precession that changes from point to point: the rows must follow it
        dwell = tuple(replace(d, precession=d.precession * (0.5 + k / len(task.dwell_points)))
                      for k, d in enumerate(task.dwell_points))
        problem = replace(problem, task=replace(task, dwell_points=dwell))
        assert len(set(problem.precession)) == problem.n_points
    comp = problem.compiled()
    whole = problem.parameter_matrix()
    M = problem.n_points
    assert np.array_equal(problem.parameter_matrix(-3), whole[-3:]) and np.array_equal(problem.parameter_matrix(2, -2), whole[2:-2])
    assert whole.shape[0] == M and np.array_equal(comp.parameters, whole)
    for a, b in ((0, M), (0, 1), (M - 1, M), (M // 3, M // 3 + 7), (5, 5)):
        comp.release_parameters()
        got = comp.parameter_rows(a, b)
        assert comp._parameters is None and np.array_equal(got, whole[a:b]), (a, b)
        assert np.array_equal(problem.parameter_matrix(a, b), whole[a:b])
    Q = solve(problem, "dp", gamma_step_deg=5.0).q
    comp.parameters   # built
    v0, f0, fun0, t0 = verify.check(problem, Q)
    comp.release_parameters()
    monkeypatch.setattr(verify, "CHECK_CHUNK", max(2, M // 3))
    monkeypatch.setattr(motion_module, "CHECK_CHUNK", max(2, M // 3))
    v, f, fun, t = verify.check(problem, Q, motion=motion_module._check_motion(problem, Q))
    assert comp._parameters is None   # neither the re-check nor the motion replay built the whole matrix
    assert v == v0 and f == f0 and fun == fun0
    pd.testing.assert_frame_equal(t, t0, check_exact=True)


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


def test_angles_in_chunks_equal_the_whole_path(pocket, monkeypatch):
    problem, dp = pocket
    from nlpplan.planning import problem as problem_module

    whole = problem.angle_of(dp.q)
    for chunk in (1, 7, 100, 101):
        monkeypatch.setattr(problem_module, "ANGLE_CHUNK", chunk)
        assert np.array_equal(problem.angle_of(dp.q), whole), chunk
    # the angles the plan was built on: the DP's 3° grid, to rounding
    steps = whole / np.radians(3.0)
    assert np.max(np.abs(steps - np.round(steps))) < 1e-6


def test_a_task_words_no_label_and_builds_no_point_objects_until_asked(monkeypatch):
    """A long path's task built from arrays makes no per-point Python objects (issue 30: a list
    of labels and of CLPoint objects took ~1.3 kB a point while the task was built); the labels
    an error reads are the same words as before, and a force model still gets every CL point."""
    from nlpplan.tasks import arrays, milling_paths
    from nlpplan.tasks.milling_paths import milling_task

    made = {"labels": 0, "points": 0}
    word = arrays.PointLabels.__getitem__
    monkeypatch.setattr(arrays.PointLabels, "__getitem__",
                        lambda self, k: made.__setitem__("labels", made["labels"] + 1) or word(self, k))
    real_point = milling_paths.CLPoint

    def counted(*args, **kwargs):
        made["points"] += 1
        return real_point(*args, **kwargs)

    monkeypatch.setattr(milling_paths, "CLPoint", counted)
    x = np.linspace(0.0, 0.4, 500)
    positions = np.column_stack([0.2 + 0 * x, 2.0 + x, 1.1 + 0 * x])
    task = milling_task(positions, [0, 0, 1.0], feed_speed=0.01, force_components=[69.1, 35.4, 18.4])
    assert task.n_points == 500 and made == {"labels": 0, "points": 0}
    seen = []
    milling_task(positions, [0, 0, 1.0], feed_speed=0.01,
                 force_components=lambda p: seen.append((p.index, p.position.copy())) or (1.0, 2.0, 3.0))
    assert made["points"] == 500 and [k for k, _ in seen] == list(range(500))
    assert np.array_equal(np.array([p for _, p in seen]), positions)
    labels = arrays.PointLabels(np.array([[0.0105, -2.0, 1.1], [0.2, 0.3, 0.4]]), lines=[12, 40])
    assert len(labels) == 2 and labels[-1] == labels[1] == "line 40 (CL point 1 at (200.000, 300.000, 400.000) mm)"
    assert labels[0] == "line 12 (CL point 0 at (10.500, -2000.000, 1100.000) mm)" and labels[:1] == [labels[0]]
    assert arrays.PointLabels(np.zeros((1, 3)))[0] == "CL point 0 at (0.000, 0.000, 0.000) mm"
    with pytest.raises(IndexError):
        labels[2]
    bad = positions.copy()
    bad[7] = bad[6]   # a repeated point: the error still names it by its label
    with pytest.raises(nlpplan.ModelError, match=r"between CL point 6 at \(200\.000, 2004\.810, 1100\.000\) mm and CL point 7 at "):
        milling_task(bad, [0, 0, 1.0], feed_speed=0.01)




def _windowed_solve_memory(tmp_path, M: int, chunk: int) -> dict:
    text = (ROOT / "problems" / "milling_path_10000.toml").read_text()
    text = text.replace("points = 10000 ", f"points = {M} ").replace(
        "knot_every = 100\n", f"knot_every = {M // 100}\nwindow_points = 300\nwindow_overlap = 20\n")
    path = tmp_path / f"path_{M}.toml"
    path.write_text(text)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", CHILD, str(path), str(chunk)], capture_output=True, text=True,
                         env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_working_memory_of_a_windowed_solve_does_not_grow_with_the_path(tmp_path):
    """A child process per path (fresh caches), the Python heap traced: each phase of the
    windowed solve (the global warm start, the windows, the joined plan's re-check) has a working
    memory, its peak above what it starts and ends with. With 1000-point chunks and 300-point
    windows it stays put when the path grows 4x; with chunks as long as the path (the whole-path
    steps at once) the warm start's and the re-check's grow with it."""
    small = _windowed_solve_memory(tmp_path, 2000, 1000)
    large = _windowed_solve_memory(tmp_path, 8000, 1000)
    assert small["success"] and large["success"] and large["windows"] > small["windows"] >= 7
    for name, w in small["work_bytes"].items():
        assert large["work_bytes"][name] < 1.1 * w + 2 ** 19, (name, small["work_bytes"], large["work_bytes"])
    whole = _windowed_solve_memory(tmp_path, 8000, 10 ** 9)
    for name in ("interpolate_knots_chunked", "finish"):
        assert whole["work_bytes"][name] > large["work_bytes"][name] + 3 * 2 ** 20, (name, large["work_bytes"], whole["work_bytes"])
