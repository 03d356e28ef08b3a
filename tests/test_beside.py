"""Work beside the main process (:mod:`nlpplan.beside`, issue 26 item 16): calls on a forked
child give what the parent computes, fail over to the parent, and the solve command's report is
byte for byte the serial one (``NLPPLAN_SERIAL=1``)."""

from __future__ import annotations

import json
import os
import re
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import nlpplan
from nlpplan import beside
from nlpplan.cli import main
from nlpplan.planning import outcome as outcome_module
from nlpplan.planning.result import Solution
from nlpplan.planning.time_law import TimeLawWarning, say_once

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"

needs_fork = pytest.mark.skipif(not beside.can_fork(), reason="no fork or a single core here")


def _where_and_square(x):
    return os.getpid(), x * x


@needs_fork
def test_map_pair_runs_every_second_item_on_a_child_and_keeps_the_order():
    got = beside.map_pair(_where_and_square, list(range(7)))
    assert [v for _, v in got] == [x * x for x in range(7)]
    pids = [p for p, _ in got]
    assert all(p == os.getpid() for p in pids[0::2])
    assert len(set(pids[1::2])) == 1 and pids[1] != os.getpid()


def test_serial_switch_runs_everything_in_line(monkeypatch):
    monkeypatch.setenv("NLPPLAN_SERIAL", "1")
    assert not beside.can_fork()
    got = beside.map_pair(_where_and_square, [1, 2, 3])
    assert got == [(os.getpid(), 1), (os.getpid(), 4), (os.getpid(), 9)]


def _fails(x):
    raise ValueError(f"bad {x}")


@needs_fork
def test_an_exception_on_the_child_reaches_the_caller_as_in_line():
    job = beside.start(_fails, 3)
    with pytest.raises(ValueError, match="bad 3"):
        job.result()


def _unpicklable(x):
    return lambda: x + 1


@needs_fork
def test_a_value_that_does_not_pickle_is_computed_in_the_parent():
    job = beside.start(_unpicklable, 4)
    assert job.result()() == 5


def _warns_once(x):
    say_once(f"fallback for test {x}")
    warnings.warn("plain warning from the child", UserWarning)
    return x


@needs_fork
def test_the_childs_warnings_are_said_by_the_parent_once():
    job = beside.start(_warns_once, 11)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert job.result() == 11 and job.delivered
        texts = [(str(w.message), w.category) for w in caught]
        assert texts.count(("fallback for test 11", TimeLawWarning)) == 1   # the child's, said here
        assert texts.count(("plain warning from the child", UserWarning)) == 1
        assert caught[-1].filename == __file__   # at the place it was raised
        say_once("fallback for test 11")  # said already: not again
        assert len(caught) == 2


def _warns_at_one_place(x):
    warnings.warn("one place, many calls", UserWarning)
    return x


@needs_fork
def test_a_warning_raised_at_one_place_prints_as_often_as_in_line(monkeypatch):
    def count(env):
        monkeypatch.setenv("NLPPLAN_SERIAL", env)
        globals().pop("__warningregistry__", None)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("default")  # once per place, as Python's default
            beside.map_pair(_warns_at_one_place, [1, 2, 3, 4])
        return len(caught)

    assert count("0") == count("1") == 1


def _big_then_fails(x):
    if x == 0:
        raise ValueError("parent half fails")
    return b"x" * 2_000_000  # larger than a pipe's buffer: the child blocks until read


@needs_fork
def test_when_the_parents_half_fails_the_child_is_stopped_and_reaped():
    before = set(os.listdir("/proc/self/fd"))
    with pytest.raises(ValueError, match="parent half fails") as failure:
        beside.map_pair(_big_then_fails, [0, 1])
    with pytest.raises(ChildProcessError):  # no child left, while the traceback still holds the handle
        os.waitpid(-1, os.WNOHANG)
    del failure
    assert set(os.listdir("/proc/self/fd")) <= before


def _sleeps(x):
    import time
    time.sleep(60)
    return x


@needs_fork
def test_cancel_ends_the_child():
    job = beside.start(_sleeps, 1)
    pid = job._child["pid"]
    job.cancel()
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)


@needs_fork
def test_a_dropped_handle_kills_and_reaps_its_child():
    import gc

    job = beside.start(_sleeps, 1)
    pid = job._child["pid"]
    del job
    gc.collect()
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)


def test_no_fork_while_another_librarys_thread_is_alive():
    import threading

    stop = threading.Event()
    other = threading.Thread(target=stop.wait, name="distributed-like", daemon=True)
    other.start()
    try:
        assert not beside.can_fork()
        job = beside.start(_where_and_square, 3)
        assert job.result() == (os.getpid(), 9) and not job.delivered
    finally:
        stop.set()
        other.join()
    if not sys.platform.startswith("linux") or os.cpu_count() < 2:
        return
    stop.clear()
    own = threading.Thread(target=stop.wait, name="nlpplan-points_0", daemon=True)  # an idle pool of ours
    own.start()
    try:
        assert beside.can_fork() == (beside.available_cores() >= 2 and not os.environ.get("NLPPLAN_SERIAL"))
    finally:
        stop.set()
        own.join()


# --------------------------------------------------------------------------- the outcome
def _same_solution(a, b):
    assert isinstance(a, Solution) and isinstance(b, Solution)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.fun == b.fun and a.status == b.status


def test_the_independent_child_runs_beside_long_paths_only_where_its_memory_fits():
    fits = outcome_module.independent_fits
    per = outcome_module.INDEPENDENT_BYTES_PER_POINT
    share = outcome_module.INDEPENDENT_MEMORY_SHARE
    assert fits(outcome_module.BESIDE_MAX_POINTS, available=0)      # short paths: always beside
    M = 1_000_000
    assert fits(M, available=int(M * per / share))                   # 5 GB of 10 GB available
    assert not fits(M, available=int(M * per / share) - 1)
    assert not fits(M, available=8 * 2 ** 30)                        # an 8 GB machine: after the methods


def test_independent_applies_asks_the_memory_and_keeps_long_paths_with_a_cluster_after(monkeypatch):
    from types import SimpleNamespace

    from nlpplan.planning.solvers import window_size

    long_path = SimpleNamespace(kind="path", n_points=1_000_000)
    monkeypatch.setattr(window_size, "available_memory", lambda: 2 ** 40)
    assert outcome_module.independent_applies(long_path, ["ipopt"])
    assert not outcome_module.independent_applies(long_path, ["ipopt"], cluster=True)   # local workers load it too
    assert outcome_module.independent_applies(SimpleNamespace(kind="path", n_points=1000), ["ipopt"], cluster=True)
    monkeypatch.setattr(window_size, "available_memory", lambda: 2 ** 30)
    assert not outcome_module.independent_applies(long_path, ["ipopt"])


def test_the_independent_parts_are_the_serial_outcomes_parts():
    problem = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    assert outcome_module.independent_applies(problem, ["ipopt"])
    assert not outcome_module.independent_applies(problem, ["ipopt", "dp"])
    runs = {"ipopt": nlpplan.solve(problem, "ipopt")}
    serial = outcome_module.plan_outcome(problem, runs, conventional=True)
    handle = outcome_module.start_independent(problem, ["ipopt"])
    split = outcome_module.plan_outcome(problem, runs, conventional=True, independent=handle)
    assert handle.delivered == beside.can_fork()   # the child's value, not a second computation
    _same_solution(split.reference, serial.reference)
    np.testing.assert_array_equal(split.reference_time_law.t, serial.reference_time_law.t)
    np.testing.assert_array_equal(split.time_laws["ipopt"].t, serial.time_laws["ipopt"].t)
    a, b = split.optimisation_map, serial.optimisation_map
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.angles, b.angles)
    for field in ("points", "angle_index", "cost", "reason"):
        np.testing.assert_array_equal(getattr(a.cells, field), getattr(b.cells, field))
    assert split.deflection == serial.deflection
    assert {"waiting_beside", "beside_conventional", "beside_time_laws"} <= set(split.timings)


def test_the_time_laws_of_several_plans_are_each_plans_own():
    problem = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    runs = {"dp": nlpplan.solve(problem, "dp"), "greedy": nlpplan.solve(problem, "greedy"),
            "ipopt": nlpplan.solve(problem, "ipopt")}
    laws = outcome_module._time_laws(problem, runs, {"greedy": outcome_module.start_time_law(problem, runs["greedy"])})
    assert list(laws) == list(runs)
    for name, run in runs.items():
        np.testing.assert_array_equal(laws[name].t, outcome_module.time_law_of(problem, run).t)


@needs_fork
@pytest.mark.parametrize("methods", [["--method", "ipopt"], []], ids=["ipopt_alone", "file_methods"])
def test_the_solve_command_writes_what_the_serial_command_writes(tmp_path, methods):
    """IPOPT alone: the reference and the map beside the solve; the file's methods (DP first):
    each method's time law beside the next methods."""
    runner = CliRunner()
    for name, env in (("two", {}), ("serial", {"NLPPLAN_SERIAL": "1"})):
        got = runner.invoke(main, ["solve", str(PROBLEMS / "milling_path.toml"), *methods,
                                   "--quiet", "--out", str(tmp_path / name)], env=env)
        assert got.exit_code == 0, got.output
    written = sorted(p.name for p in (tmp_path / "serial").iterdir())
    assert written == sorted(p.name for p in (tmp_path / "two").iterdir())
    assert "conventional.csv" in written and "optimisation_map.png" in written
    for name in written:
        if name in ("summary.json", "report.md", "ipopt.log"):  # dates and timings
            continue
        assert (tmp_path / "two" / name).read_bytes() == (tmp_path / "serial" / name).read_bytes(), name
    def untimed(value):  # summary.json without dates and timings (the cycle times stay)
        if isinstance(value, dict):
            return {k: untimed(v) for k, v in value.items()
                    if k not in ("date", "timings_s", "report_timings_s", "time_s", "seconds")}
        if isinstance(value, list):
            return [untimed(v) for v in value]
        return value

    two, serial = (json.loads((tmp_path / n / "summary.json").read_text()) for n in ("two", "serial"))
    assert untimed(two) == untimed(serial)

    def kept(name):  # without dates, timings (a results row's last cell) and the folder's name
        return [re.sub(r"\| [0-9.]+( \(.*\))? \|$", "|", line)
                for line in (tmp_path / name / "report.md").read_text().splitlines()
                if "Written" not in line and "time" not in line.lower() and "warm start" not in line
                and str(tmp_path) not in line]

    assert kept("two") == kept("serial")


def test_each_methods_time_law_starts_with_that_methods_plan(tmp_path, monkeypatch):
    seen = []
    real = outcome_module.start_time_law

    def recording(problem, solution):
        seen.append(solution.method)
        return real(problem, solution)

    monkeypatch.setattr(outcome_module, "start_time_law", recording)
    got = CliRunner().invoke(main, ["solve", str(PROBLEMS / "milling_path.toml"), "--quiet",
                                    "--out", str(tmp_path / "r")])
    assert got.exit_code == 0, got.output
    assert sorted(seen) == ["dp", "greedy", "ipopt"] and len(set(seen)) == 3
