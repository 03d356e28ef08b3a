"""The executed time law (TOPP-RA) against hand-derived laws and finite differences.

Truths used here, independent of nlpplan's code: the bang-coast-bang law of a path that is
linear in one joint (derived by hand below), finite differences of the sampled motion against
the joint limits and the programmed feed, and the planned times for the fallback.
"""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import nlpplan
from nlpplan import Tool
from nlpplan.planning import time_law as tl
from nlpplan.planning.time_law import TimeLawWarning, executed_time_law, time_optimal_law
from nlpplan.tasks import linear_path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_planning import T_CROSS, kuka, milling_problem  # noqa: E402

pytest.importorskip("toppra")

W = np.radians([72.0] * 6)
A = np.radians([144.0] * 6)


def one_joint_path(c=2.0, segments=10, length=0.05):
    """q1 = c·s (rad per m of TCP path), other joints fixed: |q̇1| = c ṡ, |q̈1| = c |s̈|."""
    L = np.full(segments, length)
    s = np.concatenate([[0.0], np.cumsum(L)])
    Q = np.zeros((segments + 1, 6))
    Q[:, 0] = c * s
    Q[:, 1] = -1.0
    return L, Q


def trapezoid_time(total, v, a):
    """Rest-to-rest minimum time with speed ≤ v and |acceleration| ≤ a (by hand)."""
    if total >= v * v / a:
        return total / v + v / a
    return 2.0 * math.sqrt(total / a)


@pytest.mark.parametrize("feed, binding", [(0.01, "feed"), (1.0, "joint speed"), (0.2, "feed")])
def test_one_joint_path_is_the_hand_derived_trapezoid(feed, binding):
    c = 2.0
    L, Q = one_joint_path(c)
    law = time_optimal_law(L, Q, np.full(len(L), feed), W, A)
    assert law.source == "toppra"
    v = min(feed, W[0] / c)  # ṡ ≤ feed and c·ṡ ≤ ω1
    assert (v == feed) == (binding == "feed")
    expected = trapezoid_time(L.sum(), v, A[0] / c)
    assert law.cycle_time == pytest.approx(expected, rel=2e-4)
    # The middle points are passed at the cruise speed (toppra keeps a ~5e-5 numerical margin).
    s = np.concatenate([[0.0], np.cumsum(L)])
    ramp = v * v / (2 * A[0] / c)
    cruise = np.flatnonzero((s >= ramp) & (s <= s[-1] - ramp))
    assert cruise.size >= 3
    np.testing.assert_allclose(np.diff(law.t[cruise]), np.diff(s[cruise]) / v, rtol=1e-4)


@pytest.mark.parametrize("first, second", [(0.05, 0.02), (0.02, 0.05)])
def test_each_segment_keeps_its_own_feed(first, second):
    L, Q = one_joint_path(c=0.5)
    feed = np.array([first] * 5 + [second] * 5)
    law = time_optimal_law(L, Q, feed, W, A)
    assert np.all(law.segment_speed <= feed * (1 + 1e-9))
    # Far from the ends and from the feed change, each segment runs at its own feed.
    np.testing.assert_allclose(law.segment_speed[[1, 2, 7, 8]], feed[[1, 2, 7, 8]], rtol=1e-4)
    smp = law.sample(1e-3)
    sd = np.diff(smp["s"]) / np.diff(smp["t"])
    s_mid = 0.5 * (smp["s"][1:] + smp["s"][:-1])
    cap = np.where(s_mid < 0.25, first, second)
    assert np.all(sd <= cap * (1 + 1e-6) + 1e-12)


@pytest.fixture(scope="module")
def fast_path():
    """The KUKA at 2 m/s over 1.4 m: the joint limits, not the feed, bind on most segments."""
    robot = kuka().with_tool(Tool.from_matrix(T_CROSS, axis="x"))
    pos = linear_path(np.array([-0.6, 2.0, 1.1]), np.array([0.8, 2.0, 1.1]), n_points=8)
    prob = milling_problem(robot, pos, feed_speed=2.0, smoothness=1.0)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="the angle step", category=UserWarning)
        sol = nlpplan.solve(prob, "dp", gamma_step_deg=10.0)
    assert sol.success
    return prob, sol


def finite_differences(law, dt):
    smp = law.sample(dt)
    t, q, s = smp["t"], smp["q"], smp["s"]
    qd = np.diff(q, axis=0) / np.diff(t)[:, None]
    qdd = np.diff(qd, axis=0) / (0.5 * (t[2:] - t[:-2]))[:, None]
    sd = np.diff(s) / np.diff(t)
    return qd, qdd, sd


def test_sampled_law_respects_joint_speed_acceleration_and_feed(fast_path):
    prob, sol = fast_path
    law = executed_time_law(prob, sol)
    robot = prob.robot
    qd, qdd, sd = finite_differences(law, 1e-3)
    speed_ratio = np.max(np.abs(qd), axis=0) / robot.max_joint_speed
    acc_ratio = np.max(np.abs(qdd), axis=0) / robot.max_joint_acceleration
    feed = 2.0
    assert np.max(speed_ratio) <= 1.0 + 1e-3
    assert np.max(acc_ratio) <= 1.0 + 3e-3  # the spline between grid points (module docstring)
    assert np.max(sd) <= feed * (1 + 1e-6)
    # Time-optimal: some limit is (nearly) reached, and the law is slower than the feed alone allows.
    assert max(np.max(acc_ratio), np.max(speed_ratio), np.max(sd) / feed) > 0.99
    assert law.cycle_time > 1.4 / feed
    # The waypoints: the sampled trajectory passes the postures at the reported times.
    for k, (a, b, t0, traj) in [(0, law.pieces[0])]:
        np.testing.assert_allclose(traj(law.t - t0)[:, :6], sol.q, atol=1e-9)
    assert np.all(law.feed_override <= 1 + 1e-9)


def test_tighter_acceleration_gives_a_slower_law(fast_path):
    prob, sol = fast_path
    slow = prob.robot.with_joint_acceleration(prob.robot.max_joint_acceleration / 4)
    from dataclasses import replace

    fast_law = executed_time_law(prob, sol)
    slow_law = executed_time_law(replace(prob, robot=slow), sol)
    assert slow_law.cycle_time > 1.2 * fast_law.cycle_time
    _, qdd, _ = finite_differences(slow_law, 1e-3)
    assert np.max(np.abs(qdd) / slow.max_joint_acceleration) <= 1.0 + 3e-3


def test_passes_start_and_end_at_rest_and_rapids_take_no_time():
    L, Q = one_joint_path(c=0.5, segments=8)
    starts = np.zeros(9, bool)
    starts[4] = True  # points 0-3 and 4-8: the segment 3 -> 4 is a rapid
    law = time_optimal_law(L, Q, np.full(8, 0.05), W, A, pass_starts=starts)
    assert law.t[4] == law.t[3]
    assert math.isnan(law.segment_speed[3]) and math.isnan(law.programmed_feed[3])
    assert len(law.pieces) == 2
    one = time_optimal_law(L[:3], Q[:4], np.full(3, 0.05), W, A)
    two = time_optimal_law(L[4:], Q[4:], np.full(4, 0.05), W, A)
    assert law.cycle_time == pytest.approx(one.cycle_time + two.cycle_time, rel=1e-9)


def test_fallback_without_toppra_is_said_and_uses_planned_times(monkeypatch, fast_path):
    prob, sol = fast_path
    monkeypatch.setitem(sys.modules, "toppra", None)  # import toppra -> ImportError
    monkeypatch.setattr(tl, "_SAID", set())
    with pytest.warns(TimeLawWarning, match="toppra is not installed"):
        law = executed_time_law(prob, sol)
    assert law.source == "planned" and "falls back" in law.message
    np.testing.assert_allclose(law.t, np.concatenate([[0.0], np.cumsum(prob.task.segment_times)]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # said once, not on every call
        executed_time_law(prob, sol)
    with pytest.raises(nlpplan.ModelError, match="no continuous trajectory"):
        law.sample(0.01)


def test_toppra_failure_falls_back_and_says_so(monkeypatch, fast_path):
    prob, sol = fast_path

    def broken(*args, **kwargs):
        raise tl._ToppraFailed("return code 1")

    monkeypatch.setattr(tl, "_toppra_pass", broken)
    monkeypatch.setattr(tl, "_SAID", set())
    with pytest.warns(TimeLawWarning, match="toppra failed on the pass starting at point 0"):
        law = executed_time_law(prob, sol)
    assert law.source == "planned"


@pytest.mark.parametrize("feed", [0.01, 1.0])
def test_without_accelerations_the_one_joint_path_runs_at_its_speed_limit(feed):
    """No acceleration limit: rest to rest in no time, so the whole path runs at min(feed, ω1/c)."""
    c = 2.0
    L, Q = one_joint_path(c)
    law = time_optimal_law(L, Q, np.full(len(L), feed), W, None)
    assert law.source == "toppra_speed_only" and "speed limits alone" in law.message
    v = min(feed, W[0] / c)
    assert law.cycle_time == pytest.approx(L.sum() / v, rel=1e-4)


def speed_limited_time(prob, sol, samples=200001):
    """∫ ds / ṡ_max(s), ṡ_max = min(feed, min_j ω_j / |dq_j/ds|) on the cubic spline (scipy's,
    not-a-knot: the time law's path) through the postures over the arc length: the exact
    time-optimal law without acceleration limits (one pass)."""
    from scipy.interpolate import CubicSpline

    lengths = np.linalg.norm(np.diff(prob.task.positions, axis=0), axis=1)
    s_way = np.concatenate([[0.0], np.cumsum(lengths)])
    dq = CubicSpline(s_way, sol.q).derivative()
    s = np.linspace(0.0, s_way[-1], samples)
    feed = (lengths / prob.task.segment_times)[np.minimum(np.searchsorted(s_way, s, "right") - 1,
                                                          len(lengths) - 1)]
    with np.errstate(divide="ignore"):
        joint = np.min(prob.robot.max_joint_speed / np.abs(dq(s)), axis=1)
    inv = 1.0 / np.minimum(feed, joint)
    return float(np.sum(0.5 * (inv[1:] + inv[:-1]) * np.diff(s)))


def test_without_accelerations_the_law_runs_on_the_speed_limits_alone(fast_path):
    from dataclasses import replace

    prob, sol = fast_path
    bare = replace(prob, robot=prob.robot.with_joint_acceleration(None))
    law = executed_time_law(bare, sol)   # never refused: the speed limits are known
    assert law.source == "toppra_speed_only"
    assert prob.robot.name in law.message and "no joint accelerations" in law.message
    assert law.cycle_time == pytest.approx(speed_limited_time(bare, sol), rel=2e-3)
    assert law.cycle_time < 0.95 * executed_time_law(prob, sol).cycle_time   # accelerations cost time
    qd, _, sd = finite_differences(law, 1e-3)
    # held at the grid points; between them ṡ ramps with no acceleration limit (< 1 % here)
    assert np.max(np.abs(qd) / prob.robot.max_joint_speed) <= 1.0 + 1e-2
    assert np.max(sd) <= 2.0 * (1 + 1e-6)
    with pytest.raises(nlpplan.ModelError, match="max_joint_acceleration must be 6 finite values > 0"):
        prob.robot.with_joint_acceleration([1, 1, 1, 1, 1, 0])


def test_builtin_robots_state_accelerations():
    kuka_robot = nlpplan.load_robot("kuka_kr600_r2830")
    np.testing.assert_allclose(np.degrees(kuka_robot.max_joint_acceleration), [144, 144, 144, 233, 233, 373])
    abb = nlpplan.load_robot("abb_irb2600")
    assert np.all(abb.max_joint_acceleration > kuka_robot.max_joint_acceleration)  # a 20 kg robot


PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
GOOD = (PROBLEMS / "milling_path.toml").read_text()


def test_problem_file_overrides_accelerations(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(GOOD.replace('builtin = "kuka_kr600_r2830"',
                                 'builtin = "kuka_kr600_r2830"\nmax_acceleration_deg_per_s2 = [10, 20, 30, 40, 50, 60]'))
    p = nlpplan.load_problem(path)
    np.testing.assert_allclose(np.degrees(p.robot.max_joint_acceleration), [10, 20, 30, 40, 50, 60])


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('builtin = "kuka_kr600_r2830"',
                         'builtin = "kuka_kr600_r2830"\nmax_acceleration_deg_per_s2 = [10, 20, 0, 40, 50, 60]'),
     r"p.toml: robot.max_acceleration_deg_per_s2: item 3: must be > 0 deg/s²"),
    (lambda t: t.replace('builtin = "kuka_kr600_r2830"',
                         'builtin = "kuka_kr600_r2830"\nmax_acceleration_deg_per_s2 = [10, 20]'),
     r"robot.max_acceleration_deg_per_s2: expected 6 numbers, got 2"),
    (lambda t: t + "\n[time_law]\ngrid_per_segment = 0\n", r"time_law.grid_per_segment: must be >= 1"),
])
def test_bad_accelerations_are_located(tmp_path, edit, message):
    path = tmp_path / "p.toml"
    path.write_text(edit(GOOD))
    with pytest.raises(nlpplan.ConfigError, match=message):
        nlpplan.load_problem(path)


def test_time_law_asked_for_without_accelerations_is_located(tmp_path):
    robot_text = (Path(nlpplan.__file__).parent / "model/robots/kuka_kr600_r2830.toml").read_text()
    robot_text = "\n".join(line for line in robot_text.splitlines()
                           if not line.startswith("max_acceleration_deg_per_s2"))
    (tmp_path / "robot.toml").write_text(robot_text)
    base = GOOD.replace('builtin = "kuka_kr600_r2830"', 'file = "robot.toml"')
    path = tmp_path / "p.toml"
    path.write_text(base)
    assert nlpplan.load_problem(path).robot.max_joint_acceleration is None  # optional key
    path.write_text(base + "\n[time_law]\nenabled = true\n")
    with pytest.raises(nlpplan.ConfigError, match=r"time_law.enabled: the executed time law needs joint "
                                                   r"accelerations"):
        nlpplan.load_problem(path)


def test_problem_level_law_follows_the_task_passes(fast_path):
    """TaskPoints.pass_index: the law restarts from rest at a pass start; the rapid is untimed."""
    from dataclasses import replace

    prob, sol = fast_path
    task = prob.task
    two = replace(prob, task=replace(task, pass_index=np.array([0, 0, 0, 0, 1, 1, 1, 1])))
    law = executed_time_law(two, sol)
    assert len(law.pieces) == 2 and law.t[4] == law.t[3]
    assert math.isnan(law.segment_speed[3])
    assert law.planned_cycle_time == pytest.approx(np.sum(task.segment_times) - task.segment_times[3])
    # Each pass starts and ends at rest: its first and last segments are slower than the middle.
    assert law.segment_speed[0] < law.segment_speed[1] and law.segment_speed[4] < law.segment_speed[5]


def test_a_reorientation_in_place_keeps_its_planned_time():
    """A zero-length segment (repeated position, new cutter axis) is timed at rest, not skipped."""
    L, Q = one_joint_path(c=0.5, segments=6)
    L = L.copy()
    L[3] = 0.0
    Q = Q.copy()
    Q[4:, 0] = Q[3, 0] + 0.5 * np.cumsum(L[3:])  # q1 follows s, which stands still on segment 3
    Q[4:, 4] += 0.3  # the wrist turns in place on segment 3
    planned = np.where(L > 0, L / 0.05, 2.0)
    law = time_optimal_law(L, Q, np.where(L > 0, 0.05, 0.0), W, A, planned_dt=planned)
    assert law.t[4] - law.t[3] == pytest.approx(2.0)
    assert law.segment_speed[3] == 0.0 and len(law.pieces) == 2
    assert np.all(np.isfinite(law.segment_speed))


# --- the adaptive grid (issue 26 item 16): as fine as the constraints need, not as the point count


def kinked_dense_path(n=6000, length=5e-4):
    """6000 segments of 0.5 mm: joint 1 swings, the wrist (joint 4) turns back sharply every 5 cm
    (its spline overshoots at each kink, so q'' changes fast inside a segment there)."""
    L = np.full(n, length)
    s = np.concatenate([[0.0], np.cumsum(L)])
    Q = np.zeros((n + 1, 6))
    Q[:, 0] = 0.8 * np.sin(2 * np.pi * s / 0.2)
    Q[:, 3] = 0.05 * np.abs(((s / 0.05) % 2) - 1)
    return L, Q


def test_dense_kinked_path_meets_the_limits_between_grid_points():
    """A long path used to get 4 grid intervals per segment whatever it bends (the sampled law
    then exceeded joint 4's acceleration by 5.6 % at the kinks); the adaptive grid refines the
    segments where the sampled law exceeds a limit, so finite differences of the sampled law
    stay within tolerance everywhere."""
    L, Q = kinked_dense_path()
    law = time_optimal_law(L, Q, np.full(L.size, 0.5), W, A)
    qd, qdd, sd = finite_differences(law, 2e-4)
    assert np.max(np.abs(qd) / W) <= 1.0 + 1e-3
    assert np.max(np.abs(qdd) / A) <= 1.0 + 1e-3
    assert np.max(sd) <= 0.5 * (1 + 1e-6)
    assert np.max(np.abs(qdd) / A) > 0.99  # the acceleration binds (time-optimal)


def _problem_and_postures(name, method):
    from nlpplan.files.problem_file import load_problem

    prob = load_problem(Path(__file__).resolve().parents[1] / "problems" / f"{name}.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = nlpplan.solve(prob, method)
    return prob, sol


@pytest.mark.parametrize("name, method", [("milling_pocket_corners", "greedy"),
                                                      ("milling_path_1000", "conventional")])
def test_adaptive_grid_gives_the_fine_grids_cycle_time(name, method):
    """The adaptive default against a uniform fine grid (32 intervals per segment, the old
    default on short paths; 20 on milling_path_1000): same cycle time within 0.5 % (documented
    in docs/time-law.md), limits met on a dense re-sample of the trajectory, on fewer grid points."""
    prob, sol = _problem_and_postures(name, method)
    fine = executed_time_law(prob, sol, grid_per_segment=32)
    law = executed_time_law(prob, sol)
    assert law.cycle_time == pytest.approx(fine.cycle_time, rel=5e-3)
    robot = prob.robot
    qd, qdd, _ = finite_differences(law, 1e-3)
    assert np.max(np.abs(qd) / robot.max_joint_speed) <= 1.0 + 2e-3
    assert np.max(np.abs(qdd) / robot.max_joint_acceleration) <= 1.0 + 3e-3
    assert np.all(law.feed_override <= 1 + 1e-6)


def test_grid_velocity_limits_are_built_once_not_called_per_grid_point(monkeypatch, fast_path):
    """The velocity limits are one array on the grid: toppra's per-grid-point callback is never
    called beyond its constructor's probe."""
    import toppra.constraint as constraint

    calls = []
    original = constraint.JointVelocityConstraintVarying.__init__

    def counting(self, vlim_func):
        def counted(s):
            calls.append(s)
            return vlim_func(s)
        original(self, counted)

    monkeypatch.setattr(constraint.JointVelocityConstraintVarying, "__init__", counting)
    prob, sol = fast_path
    executed_time_law(prob, sol)
    assert len(calls) <= 4  # one probe per TOPP-RA run, never one per grid point


def test_toppra_is_imported_without_pyplot_and_pyplot_stays_the_real_module():
    """import_toppra (planning/time_law.py) keeps toppra's debugging-plot import of pyplot out of
    the process; a fresh interpreter is the independent truth of what gets imported."""
    import subprocess
    import sys

    script = """
import sys, types
from nlpplan.planning.time_law import import_toppra
toppra = import_toppra()
import toppra.algorithm.algorithm as algorithm
assert "matplotlib.pyplot" not in sys.modules, "pyplot was imported"
assert isinstance(algorithm.plt, types.ModuleType)
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
assert type(plt) is types.ModuleType and plt.__name__ == "matplotlib.pyplot" and hasattr(plt, "subplots")
assert algorithm.plt.figure is plt.figure   # the stand-in answers from the real module
assert sys.modules["matplotlib.pyplot"] is plt
print("ok")
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"
    # with pyplot imported first nothing is replaced
    script2 = ("import sys, matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt; "
               "from nlpplan.planning.time_law import import_toppra; import_toppra(); "
               "import toppra.algorithm.algorithm as a; assert a.plt is plt; print('ok')")
    done = subprocess.run([sys.executable, "-c", script2], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr


def test_the_pass_trajectory_evaluates_as_toppra_does(fast_path):
    """PassTrajectory (plain arrays) against toppra's own ParametrizeConstAccel evaluation of
    the same law, positions, velocities and accelerations, inside and at the grid and knots."""
    prob, sol = fast_path
    lengths = np.linalg.norm(np.diff(prob.points, axis=0), axis=1)
    feed = np.full(len(lengths), 2.0)
    robot = prob.robot
    _, traj = tl._toppra_pass(lengths, sol.q, feed, np.asarray(robot.max_joint_speed, float),
                              np.asarray(robot.max_joint_acceleration, float), None)
    mine = tl.PassTrajectory.of(traj)
    assert mine.duration == traj.duration
    rng = np.random.default_rng(3)
    t = np.concatenate([np.sort(rng.uniform(0.0, traj.duration, 400)), mine.ts, [0.0, traj.duration]])
    for order in (0, 1, 2):
        theirs, ours = np.asarray(traj(t, order)), mine(t, order)
        assert ours.shape == theirs.shape == (t.size, 7)
        assert np.any(theirs != 0) and np.array_equal(ours, theirs), order   # bit for bit
    assert np.array_equal(mine(0.5 * traj.duration), traj(0.5 * traj.duration))   # a scalar time
    with pytest.raises(nlpplan.ModelError, match="derivative order 3"):
        mine(t, 3)
    # what a forked child sends back: loading it imports neither toppra nor SciPy's splines
    import pickle
    import subprocess
    import sys

    data = pickle.dumps(executed_time_law(prob, sol))
    script = ("import pickle, sys; law = pickle.loads(sys.stdin.buffer.read()); law.sample(0.01); "
              "print(sorted(m for m in ('toppra', 'scipy.interpolate', 'matplotlib.pyplot') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", script], input=data, capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr.decode()
    assert done.stdout.decode().strip() == "[]"
