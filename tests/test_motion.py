"""Issue 12: plans the robot can follow between the points.

Configuration held within a pass, ties broken by motion, and the motion check between the CL
points, against an independent replay written here (lerp + quaternion slerp + the nearest of all
IK solutions per sample).
"""

import itertools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import nlpplan
from nlpplan.errors import ConfigError
from nlpplan.model.ik import in_range_twins, nearest_solutions
from nlpplan.planning.ladder import HOLD_MAX_STEP, Ladder, Layer, transition_bounds
from nlpplan.planning.motion import check_motion
from nlpplan.planning.problem import Constraints
from nlpplan.planning.solvers.common import finish
from nlpplan.planning.solvers.dp import TIE_RTOL, run_dp

ROOT = Path(__file__).resolve().parents[1]
TWO_PI = 2 * math.pi


# --------------------------------------------------------------------------- independent replay
def quat_from_matrix(R):
    w = math.sqrt(max(0.0, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    return np.array([w, x, y, z])


def matrix_from_quat(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def slerp(q0, q1, t):
    d = float(q0 @ q1)
    if d < 0:
        q1, d = -q1, -d
    if d > 1 - 1e-12:
        return q0 + t * (q1 - q0)
    th = math.acos(d)
    return (math.sin((1 - t) * th) * q0 + math.sin(t * th) * q1) / math.sin(th)


def replay(robot, qa, qb, step_mm=2.0, step_deg=1.0):
    """Follow the straight-line move from qa to FK(qb) by the nearest in-limit IK solution."""
    Ta, Tb = robot.fk(qa), robot.fk(qb)
    qa_quat, qb_quat = quat_from_matrix(Ta[:3, :3]), quat_from_matrix(Tb[:3, :3])
    turn = 2 * math.degrees(math.acos(min(1.0, abs(float(qa_quat @ qb_quat)))))
    n = max(4, math.ceil(1e3 * np.linalg.norm(Tb[:3, 3] - Ta[:3, 3]) / step_mm), math.ceil(turn / step_deg))
    q = np.array(qa, dtype=float)
    trace = [q]
    for s in range(1, n + 1):
        t = s / n
        T = np.eye(4)
        T[:3, :3] = matrix_from_quat(slerp(qa_quat, qb_quat, t))
        T[:3, 3] = (1 - t) * Ta[:3, 3] + t * Tb[:3, 3]
        sols = robot.ik(T)
        assert sols, f"no IK at t = {t}"
        q = min(sols, key=lambda c: np.max(np.abs(c - q)))
        trace.append(q)
    return np.array(trace)


# --------------------------------------------------------------------------- shipped problems
@pytest.fixture(scope="module")
def shipped():
    out = {}
    for name in ("milling_path", "bonnet_raster"):
        problem = nlpplan.load_problem(ROOT / "problems" / f"{name}.toml")
        dp = nlpplan.solve(problem, "dp")
        out[name] = (problem, {"dp": dp, "greedy": nlpplan.solve(problem, "greedy"),
                               "ipopt": nlpplan.solve(problem, "ipopt", warm_solution=dp)})
    return out


@pytest.mark.parametrize("name", ["milling_path", "bonnet_raster"])
def test_every_method_holds_the_configuration_and_the_robot_can_follow(shipped, name):
    problem, runs = shipped[name]
    assert problem.constraints.configuration == "hold"  # the default
    for method, sol in runs.items():
        assert sol.success, (method, sol.message)
        Q = sol.q
        assert len(set(np.sign(Q[:, 4]))) == 1, (method, np.degrees(Q[:, 4]))  # no wrist flip
        assert np.max(np.abs(np.diff(Q, axis=0))) < math.pi, method  # no ±2π jump, no unwinding
        for k in range(len(Q) - 1):
            trace = replay(problem.robot, Q[k], Q[k + 1])
            assert np.max(np.abs(np.diff(trace, axis=0))) < math.radians(5), (method, k)
            assert len(set(np.sign(trace[:, 4]))) == 1, (method, k)
            np.testing.assert_allclose(trace[-1], Q[k + 1], atol=1e-6, err_msg=f"{method} {k}")
        assert sol.violations["motion_segments_failed"] == 0
        assert not [w for w in sol.warnings if "configuration" in w]


# Objectives of the release before issue 12 (results/<name>/summary.json, µm and µm/N).
BEFORE = {"milling_path": {"ipopt": 149.378018, "dp": 149.381756, "greedy": 149.381756},
          "bonnet_raster": {"ipopt": 8.124614, "dp": 8.124632, "greedy": 8.124632}}


@pytest.mark.parametrize("name", ["milling_path", "bonnet_raster"])
def test_objectives_of_the_shipped_problems_are_unchanged_within_the_tie_tolerance(shipped, name):
    problem, runs = shipped[name]
    M = problem.n_points
    for method, sol in runs.items():
        # DP/greedy: ties within (M − 1)·TIE_RTOL; IPOPT: the same local optimum (6 printed digits)
        tol = max((M - 1) * TIE_RTOL, 5e-7 / BEFORE[name][method])
        assert abs(sol.fun * 1e6 - BEFORE[name][method]) <= tol * BEFORE[name][method], method


def test_old_plan_with_a_wrist_flip_and_a_twin_is_caught(shipped):
    # The IPOPT plan shipped before issue 12 (results/milling_path/ipopt.csv, deg).
    problem, _ = shipped["milling_path"]
    Q = np.radians([[95.1107753, -67.0279818, 109.279273, -113.59485, 66.2198255, -222.712583],
                    [94.7687814, -63.7850709, 103.655047, -113.235646, 64.7169568, -224.849681],
                    [94.4268932, -60.5615784, 97.880674, -112.899963, 62.9582153, 132.89581],
                    [94.081981, -57.327839, 91.9273305, -112.554122, 60.9256527, -229.480563],
                    [93.7295223, -54.0551005, 85.758729, -292.160011, -58.5899488, -51.9928888]])
    motion = check_motion(problem, Q)
    assert motion.failed_segments == [1, 2, 3]
    text = [f.text() for f in motion.failures]
    assert "twin" in text[0] and "q6" in text[0] and "segment 1→2" in text[0]
    assert "wrist flip" in text[2] and "segment 3→4" in text[2]
    # the independent replay agrees: the robot arrives 360° away on q6 at point 2
    trace = replay(problem.robot, Q[1], Q[2])
    np.testing.assert_allclose(trace[-1][5] - Q[2][5], -TWO_PI, atol=1e-6)
    sol = finish(problem, "old", Q, status="optimal", message="old plan")
    assert not sol.success and sol.status == "check_failed"
    assert "segment 1→2" in sol.message and "motion check" in sol.message
    assert any("inside a pass" in w and "q6" in w for w in sol.warnings)


# --------------------------------------------------------------------------- constructed cases
def _two_point_problem(robot, Q, *, configuration="hold", Lb_min=0.0, times=1.0, pass_index=None):
    """A milling task whose targets are FK(Q) (the check only needs the robot and Q)."""
    from nlpplan.tasks.points import TaskPoints

    T = np.array([robot.fk(q) for q in Q])
    axis_index = robot.tool.axis_index
    axes = T[:, :3, axis_index]
    refs = T[:, :3, (axis_index + 1) % 3]
    task = TaskPoints(T[:, :3, 3], axes, refs, np.zeros((len(Q), 3)), axes,
                      np.full(len(Q) - 1, times), "milling", pass_index=pass_index)
    return nlpplan.Problem(robot, task, constraints=Constraints(Lb_min=Lb_min, configuration=configuration))


@pytest.fixture(scope="module")
def kuka():
    return nlpplan.load_robot("kuka_kr600_r2830").with_tool(
        nlpplan.Tool.from_matrix(np.eye(4), axis="z", name="flange"))


@pytest.mark.filterwarnings("ignore::nlpplan.planning.problem.RedundancyWarning")
def test_straight_line_through_the_wrist_singularity_is_reported(kuka):
    qa = np.radians([10, -60, 80, 0, 15, 0])
    qb = np.radians([10, -60, 80, 0, -15, 0])  # both ends feasible, the move crosses q5 = 0
    prob = _two_point_problem(kuka, [qa, qb], Lb_min=0.05)
    motion = check_motion(prob, np.array([qa, qb]))
    checks = {f.check: f for f in motion.failures}
    assert set(checks) >= {"branch_switch", "Lb"}
    assert "wrist flip (q5 changes sign)" in checks["branch_switch"].detail
    assert 0.3 < checks["branch_switch"].fraction < 0.7
    assert all(f.segment == 0 for f in motion.failures)
    # the independent replay sees q5 change sign too
    assert len(set(np.sign(np.round(replay(kuka, qa, qb)[:, 4], 12)))) > 1
    sol = finish(prob, "t", np.array([qa, qb]), status="feasible", message="m")
    assert sol.status == "check_failed" and "segment 0→1" in sol.message
    # free configuration: the branch switch is allowed, the singular pose still is not
    free = _two_point_problem(kuka, [qa, qb], Lb_min=0.05, configuration="free")
    assert {f.check for f in check_motion(free, np.array([qa, qb])).failures} == {"Lb"}
    assert check_motion(_two_point_problem(kuka, [qa, qb], configuration="free"), np.array([qa, qb])).ok


def test_straight_line_across_a_joint_limit_is_reported(kuka):
    robot = kuka.with_joint_limits(np.radians([[np.nan] * 2] * 5 + [[-180, 180]]))
    qa = np.radians([0, -60, 80, 20, 40, 170])
    qb = np.radians([0, -60, 80, 20, 40, -170])  # the short rotation goes through q6 = 180°
    motion = check_motion(_two_point_problem(robot, [qa, qb]), np.array([qa, qb]))
    checks = {f.check: f for f in motion.failures}
    assert "joint_limits" in checks and "q6" in checks["joint_limits"].detail
    assert 0.4 < checks["joint_limits"].fraction < 0.6
    assert "arrival" in checks and "twin" in checks["arrival"].detail
    trace = replay(kuka, qa, qb)  # unlimited: it arrives at +190°, the twin of -170°
    np.testing.assert_allclose(trace[-1][5], math.radians(190), atol=1e-6)


@pytest.mark.filterwarnings("ignore::nlpplan.planning.problem.RedundancyWarning")
def test_near_singular_swing_and_discontinuity_are_reported(kuka):
    # The move passes 0.05° beside the wrist singularity: q4 swings ~180° in a sliver of the move.
    qa = np.radians([10, -60, 80, 0, 15, 0])
    qb = np.radians([10, -60, 80, 0, -15, 0.05])
    timed = check_motion(_two_point_problem(kuka, [qa, qb], configuration="free", times=3.0), np.array([qa, qb]))
    checks = {f.check: f for f in timed.failures}
    assert {"joint_speed", "jump"} <= set(checks) and "q4" in checks["jump"].detail
    assert 0.45 < checks["jump"].fraction < 0.55
    untimed = check_motion(_two_point_problem(kuka, [qa, qb], configuration="free", times=np.inf),
                           np.array([qa, qb]))
    assert {f.check for f in untimed.failures} == {"jump"}  # no time, no speed test
    # the independent replay, sampled finely, sees the swing too: one step of its samples is huge
    fine = replay(kuka, qa, qb, step_mm=0.1, step_deg=0.05)
    assert np.max(np.abs(np.diff(fine, axis=0))) > math.radians(20)


@pytest.mark.filterwarnings("ignore::nlpplan.planning.problem.RedundancyWarning")
def test_a_flip_at_a_pass_start_is_allowed_and_reported(kuka):
    qa = np.radians([10, -60, 80, 20, 40, 30])
    qb = np.radians([12, -58, 78, 25, 38, 40])
    qc = qb + np.radians([0, 0, 0, 180, 0, 180])
    qc[4] = -qb[4]  # the wrist flip of qb, (q4 + π, −q5, q6 + π): the same pose
    np.testing.assert_allclose(kuka.fk(qc), kuka.fk(qb), atol=1e-12)
    Q = np.array([qa, qb, qc])
    one_pass = check_motion(_two_point_problem(kuka, Q), Q)
    assert one_pass.failed_segments == [1]
    prob = _two_point_problem(kuka, Q, pass_index=[0, 0, 1], times=10.0)  # smoothness: loose
    motion = check_motion(prob, Q)
    assert motion.ok and list(motion.samples[1:]) == [0]  # the rapid between passes is not checked
    sol = finish(prob, "t", Q, status="feasible", message="m")
    assert sol.success
    assert any("start of pass 1 (point 2)" in w and "wrist flip" in w for w in sol.warnings)


def test_a_smooth_move_passes(kuka):
    qa = np.radians([10, -60, 80, 20, 40, 30])
    qb = np.radians([12, -58, 78, 25, 38, 40])
    motion = check_motion(_two_point_problem(kuka, [qa, qb]), np.array([qa, qb]))
    assert motion.ok and motion.samples[0] >= 2


def test_the_motion_cache_answers_the_same_plan_only(kuka):
    """check_motion remembers its last result keyed on a digest of Q: the same values (another
    array, or a non-contiguous view) get the remembered result; a changed value, a changed
    shape or another problem object replays."""
    from nlpplan.planning import motion as motion_module

    qa = np.radians([10, -60, 80, 20, 40, 30])
    qb = np.radians([12, -58, 78, 25, 38, 40])
    prob = _two_point_problem(kuka, [qa, qb])
    Q = np.array([qa, qb])
    first = check_motion(prob, Q)
    assert check_motion(prob, Q.copy()) is first
    assert check_motion(prob, np.asfortranarray(Q)) is first       # same values, other memory layout
    moved = Q.copy()
    moved[1, 5] += 1e-3
    assert check_motion(prob, moved) is not first
    assert check_motion(prob, Q) is not first                       # the cache holds one plan: replayed
    assert motion_module._digest(Q) != motion_module._digest(Q.reshape(6, 2))
    assert motion_module._digest(np.zeros((0, 6))) != motion_module._digest(np.zeros((0, 3)))
    again = check_motion(prob, Q)
    assert check_motion(_two_point_problem(kuka, [qa, qb]), Q) is not again   # another problem object


def _twin_ladder(order_flips: bool):
    """Two nodes per point that are exact ±2π twins on q6 with exactly the same cost."""
    q = np.radians([10, -60, 80, 20, 40, 30])
    twin = q + np.array([0, 0, 0, 0, 0, TWO_PI])
    layers = []
    for k in range(6):
        pair = [q, twin] if (k % 2 == 0 or not order_flips) else [twin, q]
        layers.append(Layer(np.array(pair), np.zeros(2, int), np.array([1.0, 1.0]), np.zeros(2, int)))
    return Ladder(np.zeros(1), layers, [{}] * 6, 0)


class _Stub:
    """Just what run_dp reads: smoothness, configuration, passes, limits."""

    def __init__(self, configuration, step=4 * math.pi):
        from types import SimpleNamespace

        self.max_joint_step = np.full((5, 6), step)
        self.constraints = SimpleNamespace(configuration=configuration)
        self.task = SimpleNamespace(pass_starts=lambda: np.r_[True, np.zeros(5, bool)])
        self.robot = SimpleNamespace(joint_limits=np.radians([[-185, 185], [-130, 20], [-100, 144],
                                                              [-350, 350], [-120, 120], [-350, 350]]))


@pytest.mark.parametrize("configuration", ["hold", "free"])
def test_exact_twin_ties_never_alternate(configuration):
    ladder = _twin_ladder(order_flips=True)
    path, _, value = run_dp(_Stub(configuration), ladder)
    Q = np.array([ladder.layers[k].q[i] for k, i in enumerate(path)])
    assert value == 6.0
    assert np.all(np.abs(np.diff(Q, axis=0)) < 1e-12), np.degrees(Q[:, 5])


def test_hold_never_switches_branch_for_a_cheaper_node():
    # Point 1 has a cheaper node on another branch (within π on every joint of the others).
    q = np.radians([10, -60, 80, 20, 40, 30])
    other = q + np.radians([0, 0, 0, 30, -10, 30])
    one = lambda qs, cost, br: Layer(np.array(qs), np.zeros(len(qs), int), np.array(cost), np.array(br))
    ladder = Ladder(np.zeros(1), [one([q], [1.0], [0]), one([q, other], [1.0, 0.0], [0, 1]),
                                  one([q], [1.0], [0])], [{}] * 3, 0)
    stub = _Stub("hold")
    stub.max_joint_step = np.full((2, 6), 4 * math.pi)
    stub.task = type("T", (), {"pass_starts": lambda self: np.array([1, 0, 0], bool)})()
    path, _, value = run_dp(stub, ladder)
    assert list(path) == [0, 0, 0] and value == 3.0
    stub.constraints.configuration = "free"
    path, _, value = run_dp(stub, ladder)
    assert list(path) == [0, 1, 0] and value == 2.0


def test_hold_bounds_inside_a_pass_only():
    stub = _Stub("hold", step=10.0)
    stub.task = type("T", (), {"pass_starts": lambda self: np.array([1, 0, 0, 1, 0, 0], bool)})()
    b = transition_bounds(stub)
    np.testing.assert_allclose(b[[0, 1, 3, 4], :6], HOLD_MAX_STEP)
    np.testing.assert_allclose(b[[0, 1, 3, 4], 6], 0.5)
    assert np.all(b[2, :6] == 10.0) and np.isinf(b[2, 6])  # pass boundary: the robot may reconfigure
    stub.constraints.configuration = "free"
    b = transition_bounds(stub)
    assert np.all(b[:, :6] == 10.0) and np.all(np.isinf(b[:, 6]))


def test_ipopt_from_a_twin_start_comes_back_to_one_turn(shipped):
    problem, runs = shipped["milling_path"]
    start = runs["dp"].q.copy()
    start[2, 5] += TWO_PI  # a ±2π twin inside the pass: the old plans' q6 jump
    sol = nlpplan.solve(problem, "ipopt", initial_q=start)
    # hold: the rows |Δq| < π pull the iterates back to one turn (from this start IPOPT cannot
    # unwind q6 while keeping the cutter axis, so it may end elsewhere, but never on a twin)
    assert np.max(np.abs(np.diff(sol.q, axis=0))) < math.pi
    free = nlpplan.solve(replace(problem, constraints=replace(problem.constraints, configuration="free")),
                         "ipopt", initial_q=start)
    assert not free.success and "motion check" in free.message  # the twin is kept, and caught


# --------------------------------------------------------------------------- helpers
def test_nearest_solution_is_the_nearest_of_all_ik_solutions(kuka):
    rng = np.random.default_rng(3)
    lo, hi = kuka.joint_limits[:, 0], kuka.joint_limits[:, 1]
    for _ in range(20):
        q = lo + (hi - lo) * rng.uniform(0.1, 0.9, 6)
        ref = q + rng.normal(0, 0.05, 6)
        T = kuka.fk(q)
        got, branch, ok = nearest_solutions(kuka, T[None], ref[None])
        brute = min(kuka.ik(T), key=lambda c: np.max(np.abs(c - ref)))
        assert ok[0] and 0 <= branch[0] < 8
        np.testing.assert_allclose(got[0], brute, atol=1e-9)
        np.testing.assert_allclose(got[0], q, atol=1e-9)


def test_in_range_twins_is_the_brute_force_enumeration():
    rng = np.random.default_rng(5)
    limits = np.radians([[-185, 185], [-130, 20], [-100, 144], [-350, 350], [-120, 120], [-400, 400]])
    rows = rng.uniform(-math.pi, math.pi, (7, 6))
    got, source = in_range_twins(rows, limits)
    expected = []
    for i, r in enumerate(rows):
        options = [[v + TWO_PI * k for k in range(-3, 4) if limits[j, 0] <= v + TWO_PI * k <= limits[j, 1]]
                   for j, v in enumerate(r)]
        expected += [(i, tuple(np.round(c, 12))) for c in itertools.product(*options)]
    assert sorted(expected) == sorted((int(s), tuple(np.round(g, 12))) for s, g in zip(source, got))


def test_problem_file_configuration_key(tmp_path):
    text = (ROOT / "problems" / "milling_path.toml").read_text()
    path = tmp_path / "p.toml"
    path.write_text(text.replace("smoothness = 0.5", 'smoothness = 0.5\nconfiguration = "free"'))
    assert nlpplan.load_problem(path).constraints.configuration == "free"
    path.write_text(text.replace("smoothness = 0.5", 'smoothness = 0.5\nconfiguration = "hodl"'))
    with pytest.raises(ConfigError, match=r"constraints.configuration.*'hold'"):
        nlpplan.load_problem(path)


def test_newton_tracking_without_a_closed_form():
    kuka = nlpplan.load_robot("kuka_kr600_r2830")
    mdh = np.array(kuka.mdh)
    mdh[4, 2] = 0.05  # an offset wrist: no closed form, the Newton steps on the CasADi FK/J
    odd = nlpplan.Robot("odd", mdh, kuka.joint_limits, kuka.joint_stiffness, kuka.max_joint_speed)
    q = np.radians([10, -60, 70, 20, 40, 30])
    ref = q + np.radians([1, -1, 1, 2, -2, 2])
    got, branch, ok = nearest_solutions(odd, odd.fk(q)[None], ref[None])
    assert ok[0] and branch[0] == -1
    np.testing.assert_allclose(got[0], q, atol=1e-8)  # the solution this side of ref, not another
    qb = q + np.radians([2, 1, -1, 5, 3, -4])
    motion = check_motion(_two_point_problem(odd.with_tool(nlpplan.Tool.from_matrix(np.eye(4), axis="z")),
                                             [q, qb]), np.array([q, qb]))
    assert motion.ok and motion.branches.tolist() == [-1, -1]


def test_the_last_sample_reuses_the_end_postures_ik_with_the_same_numbers(shipped):
    """The re-check computes each planned posture's pose and closed-form IK once and the last
    sample of a move (at the end pose itself) reuses that IK: the replay is the one that
    interpolates and solves every sample itself, bit for bit, failures included."""
    from nlpplan.model.ik import posture_branches
    from nlpplan.planning.motion import interpolate_poses, replay_moves

    problem, runs = shipped["milling_path"]
    rng = np.random.default_rng(11)
    QA = np.repeat(runs["dp"].q[:-1], 6, axis=0)
    QB = np.repeat(runs["dp"].q[1:], 6, axis=0) + rng.normal(0.0, 0.05, (QA.shape[0], 6))
    QB[::5, 5] += 2 * math.pi                           # some arrive at a twin: arrival failures
    seg = np.repeat(np.arange(problem.n_points - 1), 6)
    times = np.asarray(problem.task.segment_times)[seg]
    T0, _, b0 = posture_branches(problem.robot, QA)
    T1, end_ik, b1 = posture_branches(problem.robot, QB)
    cached = replay_moves(problem, QA, QB, seg, times, b0, b1, poses=(T0, T1), end_ik=end_ik)
    plain = replay_moves(problem, QA, QB, seg, times, b0, b1)
    assert cached.failed.any() and not cached.failed.all()
    assert np.array_equal(cached.failed, plain.failed) and np.array_equal(cached.samples, plain.samples)
    assert np.array_equal(cached.max_step, plain.max_step) and cached.first == plain.first
    # the end sample is the end pose itself, not its slerp-rounded copy
    assert np.array_equal(interpolate_poses(T0, T1, np.ones(len(T0))), T1)


def test_configuration_warnings_name_each_change_where_it_happens(shipped):
    from types import SimpleNamespace

    from nlpplan.planning.solvers.common import configuration_warnings

    problem, runs = shipped["milling_path"]
    Q = runs["dp"].q.copy()
    Q[3:, 5] += 2 * math.pi                              # q6 unwinds by a turn into point 3
    branches = np.array([0, 0, 4, 4, -1])                 # shoulder flips into point 2; 4 unknown
    got = configuration_warnings(problem, Q, SimpleNamespace(branches=branches))
    turn = math.degrees(Q[3, 5] - Q[2, 5])
    assert got == ["the plan changes configuration inside a pass, between points 1 and 2: shoulder",
                   f"the plan turns a joint by half a revolution or more inside a pass, between points 2 and 3: "
                   f"q6 by {turn:+.1f}°"]
    assert configuration_warnings(problem, runs["dp"].q, SimpleNamespace(branches=np.zeros(5, int))) == []
