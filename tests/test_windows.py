"""IPOPT in overlapping windows (issue 30): windowed = one NLP on the pocket with corners (a join
inside a corner that slows down), a free pass boundary as a cut, no recompile per window, a
broken join re-solved with both ends fixed, progress, windows on a LocalCluster and with a
killed worker = serial, bit for bit."""

import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import nlpplan
from nlpplan import progress
from nlpplan.errors import ModelError
from nlpplan.planning.solvers import solve
from nlpplan.planning.solvers import windows as wm
from nlpplan.tasks.points import TaskPoints

ROOT = Path(__file__).resolve().parent.parent
POCKET = ROOT / "problems" / "milling_pocket_corners.toml"
#: The pocket's corner into point 80: the whole-path plan slows down on segments 78..81.
CORNER_JOIN = 80


@pytest.fixture(scope="module")
def pocket():
    problem = nlpplan.load_problem(POCKET)
    dp = solve(problem, "dp", gamma_step_deg=3.0)   # a coarse warm start: IPOPT polishes it
    whole = solve(problem, "ipopt", warm_solution=dp)
    assert whole.success
    return problem, dp, whole


def _slowed(problem, Q):
    """(M−1,) bool: segments whose largest joint step needs more than the programmed time."""
    need = np.abs(np.diff(Q, axis=0)) / (problem.joint_rate_bound * problem.task.segment_times[:, None])
    return need.max(axis=1) > 1.0 + 1e-9


def _away(M, joins, distance=10):
    k = np.arange(M)
    return np.min(np.abs(k[:, None] - np.asarray(joins)[None, :]), axis=1) > distance


def _within_smoothness(problem, Q):
    step = problem.max_joint_step
    d = np.abs(np.diff(Q, axis=0))
    finite = np.isfinite(step)
    return bool(np.all(d[finite] <= step[finite] * (1 + 1e-9) + 1e-12))


def test_cut_windows_by_hand():
    """161 points, windows of 90 overlapping by 10: n = ceil((161 − 10)/80) = 2, join at
    round(161/2) = 80, windows [80 − 5, …) and […, 80 + 5)."""
    problem = nlpplan.load_problem(POCKET)
    got = wm.cut_windows(problem, 90, 10)
    assert got == [wm.Window(0, 85, 0, 80), wm.Window(75, 161, 80, 161)]
    for W, O in ((30, 6), (17, 4), (40, 0), (160, 159)):
        ws = wm.cut_windows(problem, W, O)
        owned = np.concatenate([np.arange(w.own_start, w.own_stop) for w in ws])
        assert np.array_equal(owned, np.arange(problem.n_points))     # every point owned once
        assert all(w.size <= W and w.start <= w.own_start < w.own_stop <= w.stop for w in ws)
        assert all(a.stop - b.start == O for a, b in zip(ws, ws[1:]))  # neighbours share O points
    with pytest.raises(ModelError, match="window_overlap"):
        wm.cut_windows(problem, 10, 10)
    with pytest.raises(ModelError, match="window_points"):
        solve(problem, "ipopt", window_points=-1)


def test_windowed_equals_whole_with_a_join_inside_a_slowing_corner(pocket, monkeypatch):
    problem, dp, whole = pocket
    assert _slowed(problem, whole.q)[CORNER_JOIN - 1]   # the join's segment really slows down
    # no compile and no new compiled problem per window: count the codegen entry points
    from nlpplan.model import codegen
    from nlpplan.planning import problem as problem_module

    calls = []
    for name in ("compiled", "start_library", "compiled_library"):
        real = getattr(codegen, name)
        monkeypatch.setattr(codegen, name, lambda *a, _real=real, _n=name, **k: calls.append(_n) or _real(*a, **k))
    real_init = problem_module.CompiledProblem.__init__
    monkeypatch.setattr(problem_module.CompiledProblem, "__init__",
                        lambda self, p: calls.append("CompiledProblem") or real_init(self, p))
    win = solve(problem, "ipopt", warm_solution=dp, window_points=90, window_overlap=10)
    assert calls == [] and win.timings["compile"] == 0.0
    assert win.extra["joins"] == [CORNER_JOIN] and len(win.extra["windows"]) == 2
    assert win.success and win.status == "optimal"
    assert abs(win.fun - whole.fun) <= 1e-6 * abs(whole.fun)
    away = _away(problem.n_points, win.extra["joins"])
    assert np.max(np.abs(win.q - whole.q)[away]) < 1e-6
    # the flat optimum: even at the join the plans agree (measured 2e-12 rad, docs/windows.md)
    assert np.max(np.abs(win.q - whole.q)) < 1e-6
    assert _within_smoothness(problem, win.q) and win.extra["repaired_joins"] == []
    # no overlap: the join's segment has a smoothness row in neither window, so the joined plan
    # breaks the bound there (unrepaired, the re-check rejected it: docs/windows.md); the join is
    # re-solved with both ends fixed, and the plan is the one-NLP plan again
    cut = solve(problem, "ipopt", warm_solution=dp, window_points=81, window_overlap=0)
    assert cut.extra["joins"] == [CORNER_JOIN] and cut.extra["repaired_joins"] == [CORNER_JOIN]
    assert cut.success and _within_smoothness(problem, cut.q)
    assert abs(cut.fun - whole.fun) <= 1e-6 * abs(whole.fun)
    assert np.max(np.abs(cut.q - whole.q)) < 1e-6


def test_a_free_pass_boundary_is_a_cut(pocket):
    problem, _, _ = pocket
    task = problem.task
    passes = (np.arange(problem.n_points) >= 100).astype(int)   # a rapid before point 100
    split = replace(problem, task=TaskPoints(task.positions, task.axes, task.refs, task.forces, task.normals,
                                             task.segment_times, task.kind, dict(task.data), (),
                                             pass_index=passes))
    assert split.constraints.between_passes == "free"
    assert wm.cut_windows(split, 110, 10) == [wm.Window(0, 100, 0, 100), wm.Window(100, 161, 100, 161)]
    # small chains are packed whole into one window
    assert wm.cut_windows(split, 161, 10) == [wm.Window(0, 161, 0, 161)]
    dp = solve(split, "dp", gamma_step_deg=2.0)
    whole = solve(split, "ipopt", warm_solution=dp)
    win = solve(split, "ipopt", warm_solution=dp, window_points=110, window_overlap=10)
    assert win.success and win.extra["joins"] == []
    assert abs(win.fun - whole.fun) <= 1e-6 * abs(whole.fun)
    assert np.max(np.abs(win.q - whole.q)) < 1e-6


def test_a_broken_join_is_re_solved_with_both_ends_fixed(pocket):
    problem, dp, whole = pocket
    j = 60
    bad = whole.q.copy()
    bad[j:j + 3, 3] += 0.5                           # a 29° jump into point j: far beyond δ ω Δt
    assert wm.broken_joins(problem, bad, [j]) == [j]
    options = wm.window_options({"max_iter": 300, "tol": 1e-9, "objective_scale": 1e6, "mu_init": 1e-6,
                                 "hessian": "exact", "linear_solver": "mumps", "codegen": True})
    fixed, ok = wm.repair_join(problem, bad, j - 10, j + 10, options)
    assert ok and wm.broken_joins(problem, fixed, [j]) == []
    assert np.array_equal(fixed[j - 10], bad[j - 10]) and np.array_equal(fixed[j + 9], bad[j + 9])
    # the whole-path optimum restricted to the neighbourhood is optimal for its own ends
    assert np.max(np.abs(fixed - whole.q)) < 1e-6

    # an end far from the optimum (the redundant angle 0.6 rad off at point 50): the interior must
    # ramp to it within the smoothness bound, not return to the one-NLP plan at once
    from nlpplan.model.ik import nearest_solutions

    a, b = 50, 70
    angle = problem.angle_of(whole.q)[a] + 0.6
    q, _, found = nearest_solutions(problem.robot, problem.target_frames([a], [angle])[0], whole.q[a:a + 1])
    assert found[0]
    off = whole.q.copy()
    off[a] = q[0]
    ramp, ok = wm.repair_join(problem, off, a, b, options)
    assert ok and np.array_equal(ramp[a], off[a])
    assert _within_smoothness(wm.window_problem(problem, a, b), ramp[a:b])
    assert np.max(np.abs(ramp[a + 1] - whole.q[a + 1])) > 0.1       # it really had to ramp

    # in the pipeline: a window that comes back jumping at its join gets repaired
    def spoiling_runner(problem, windows, Q0, opts, on_done):
        def spoil(i, result):
            if i == 1:
                result["q"] = result["q"].copy()
                result["q"][windows[1].own_start - windows[1].start, 3] += 0.5
            on_done(i, result)
        return wm.serial_runner(problem, windows, Q0, opts, spoil)

    with wm.running_windows(spoiling_runner):
        win = solve(problem, "ipopt", warm_solution=dp, window_points=90, window_overlap=10)
    assert win.extra["repaired_joins"] == [CORNER_JOIN] and win.success
    assert _within_smoothness(problem, win.q)
    assert np.max(np.abs(win.q - whole.q)) < 1e-6


def test_each_window_is_freed_when_solved_and_keeps_no_joint_angles(pocket, monkeypatch):
    """A window problem and its compiled view refer to each other: without the explicit release
    only the cyclic collector would free them (late: windows piled up by the dozen on long
    paths). With the collector off, every window problem is gone once its window is solved, and
    the runner's results no longer hold the windows' joint angles (the joined plan took them)."""
    import gc
    import weakref

    problem, dp, whole = pocket
    made, kept = [], []
    real_window = wm.window_problem
    monkeypatch.setattr(wm, "window_problem", lambda *a: made.append(weakref.ref(real_window(*a))) or made[-1]())

    def keeping_runner(problem, windows, Q0, opts, on_done):
        out = wm.serial_runner(problem, windows, Q0, opts, on_done)
        kept.extend(out)
        return out

    gc.collect()
    gc.disable()
    try:
        with wm.running_windows(keeping_runner):
            win = solve(problem, "ipopt", warm_solution=dp, window_points=60, window_overlap=10)
        alive = [r for r in made if r() is not None]
    finally:
        gc.enable()
    assert win.success and len(made) >= 3 and alive == []
    assert len(kept) == len(win.extra["windows"]) and all("q" not in r for r in kept)
    assert "warm_start_q" not in win.extra
    assert np.max(np.abs(win.q - whole.q)) < 1e-6

    # a runner that never calls on_done still gives the plan; one that also drops q is an error
    with wm.running_windows(lambda p, ws, Q0, o, on_done: wm.serial_runner(p, ws, Q0, o, lambda i, r: None)):
        quiet = solve(problem, "ipopt", warm_solution=dp, window_points=60, window_overlap=10)
    assert np.array_equal(quiet.q, win.q)
    with wm.running_windows(lambda p, ws, Q0, o, on_done: wm.serial_runner(p, ws, Q0, o, lambda i, r: r.pop("q"))):
        with pytest.raises(RuntimeError, match="returned no joint angles for window 0"):
            solve(problem, "ipopt", warm_solution=dp, window_points=60, window_overlap=10)


def test_progress_counts_windows_points_per_second_and_time_left(pocket, monkeypatch):
    ws = [wm.Window(0, 100, 0, 100), wm.Window(100, 300, 100, 300)]
    clock = iter([10.0, 12.0])
    monkeypatch.setattr(wm.time, "perf_counter", lambda: next(clock))
    meter = wm.WindowProgress(ws)
    seen = []
    with progress.reporting(lambda stage, done, total: seen.append((stage, done, total))):
        meter(0, {"start": 0, "stop": 100})   # 100 points in 2 s: 50 points/s, 200 left: 4 s
    assert seen == [("ipopt windows 1/2, 50 points/s, ~4 s left", 1, 2)]
    monkeypatch.undo()
    problem, dp, _ = pocket
    seen.clear()
    with progress.reporting(lambda stage, done, total: seen.append((stage, done, total))):
        solve(problem, "ipopt", warm_solution=dp, window_points=60, window_overlap=10)
    n = len(wm.cut_windows(problem, 60, 10))
    assert n == math.ceil((161 - 10) / (60 - 10))
    assert seen[0][1:] == (0, n) and seen[-1][1:] == (n, n) and "points/s" in seen[-1][0]
    assert [s[1] for s in seen] == list(range(n + 1))


def test_windows_on_a_local_cluster_equal_serial(pocket):
    from nlpplan.files.windows_dask import dask_runner

    problem, dp, _ = pocket
    serial = solve(problem, "ipopt", warm_solution=dp, window_points=60, window_overlap=10)
    info = {}
    with wm.running_windows(dask_runner(workers=2, info=info)):
        dask = solve(problem, "ipopt", warm_solution=dp, window_points=60, window_overlap=10)
    assert info == {"scheduler": "local", "workers": 2}
    assert np.array_equal(dask.q, serial.q) and dask.fun == serial.fun and dask.success


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_killed_worker_loses_nothing(pocket):
    from distributed import Client

    from nlpplan.files.windows_dask import dask_runner

    problem, dp, _ = pocket
    serial = solve(problem, "ipopt", warm_solution=dp, window_points=30, window_overlap=6)
    port = _free_port()
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                              "--port", str(port), "--no-dashboard"], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    address = f"tcp://127.0.0.1:{port}"
    workers = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                                 "--no-nanny", "--no-dashboard"], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for _ in range(2)]
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with Client(address, timeout="5s") as c:
                    c.wait_for_workers(2, timeout=60)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        killed = []
        watch = Client(address, timeout="30s")
        pids = watch.run(os.getpid)                     # worker address -> its process (no nanny)

        def kill_one(stage, done, total):
            if killed or done < 1:
                return
            busy = {w: keys for w, keys in watch.processing().items() if keys and w in pids}
            if busy:                                    # kill a worker while it holds a window
                victim = sorted(busy)[0]
                os.kill(pids[victim], signal.SIGKILL)
                killed.append((done, total, list(busy[victim]), pids[victim]))

        try:
            with progress.reporting(kill_one), wm.running_windows(dask_runner(scheduler=address)):
                dask = solve(problem, "ipopt", warm_solution=dp, window_points=30, window_overlap=6)
        finally:
            watch.close()
        assert killed and killed[0][0] < killed[0][1], "no worker was killed mid-run"
        assert any("ipopt-window" in str(k) for k in killed[0][2]), killed   # it held a window
        victim = [p for p in workers if p.pid == killed[0][3]]
        assert len(victim) == 1 and victim[0].wait(timeout=10) == -signal.SIGKILL
        assert np.array_equal(dask.q, serial.q) and dask.fun == serial.fun and dask.success
    finally:
        for p in workers + [sched]:
            p.kill()
            p.wait()


def test_window_keys_are_read_from_the_problem_file(tmp_path):
    text = POCKET.read_text().replace("[methods.ipopt]\ngamma_step_deg = 1.0",
                                      "[methods.ipopt]\ngamma_step_deg = 1.0\nwindow_points = 50\nwindow_overlap = 8")
    path = tmp_path / "p.toml"
    path.write_text(text)
    (tmp_path / "milling_pocket_corners.csv").write_text((ROOT / "problems" / "milling_pocket_corners.csv").read_text())
    problem = nlpplan.load_problem(path)
    assert problem.settings["ipopt"]["window_points"] == 50 and problem.settings["ipopt"]["window_overlap"] == 8
    path.write_text(text.replace("window_overlap = 8", "window_overlap = -1"))
    with pytest.raises(nlpplan.errors.ConfigError, match="window_overlap"):
        nlpplan.load_problem(path)
    assert math.isfinite(wm.CLUSTER_WINDOW_POINTS)


def test_solve_cli_options_route_ipopt_windows_to_dask(monkeypatch):
    from nlpplan import cli
    from nlpplan.files import windows_dask

    problem = nlpplan.load_problem(POCKET)
    said = []
    assert wm._runner is None
    with cli._windows_on_cluster(problem, None, None, said.append):
        assert wm._runner is None                      # no flag: serial, nothing changed
    assert "window_points" not in problem.settings["ipopt"] and said == []
    made = []
    monkeypatch.setattr(windows_dask, "dask_runner", lambda **kw: made.append(kw) or "runner")
    with cli._windows_on_cluster(problem, 2, None, said.append):
        assert wm._runner == "runner"
    assert wm._runner is None and made == [{"scheduler": None, "workers": 2}]
    assert problem.settings["ipopt"]["window_points"] == wm.CLUSTER_WINDOW_POINTS
    assert "one NLP" in said[-1]                       # 161 points fit one window of 2000
    problem.settings["ipopt"]["window_points"] = 50
    with cli._windows_on_cluster(problem, None, "tcp://127.0.0.1:1", said.append):
        pass
    assert made[-1] == {"scheduler": "tcp://127.0.0.1:1", "workers": None} and "tcp://" in said[-1]
