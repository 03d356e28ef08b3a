"""Issue 20 item 3: the windowed DP recursion gives exactly today's answer.

Today's recursion (k-d tree pair search, sweep for loose bounds, motion tie-break) is kept
verbatim in ``tests/dp_reference.py``. On seeded random ladders (several branches, ±2π twins,
planted exact and near ties, pairs planted on the smoothness bound to the last bit, infinite
bounds across pass boundaries, held and free configuration) and on the shipped seed path, the
new recursion must return the same values V, the same least motions W, the same successors of
every node with a finite value (so the same tie decisions) and the same chosen nodes.
"""

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import nlpplan
from conftest import problem_variant
from dp_reference import reference_break_ties, reference_best_successor, reference_run_dp
from nlpplan.planning.ladder import Ladder, Layer, transition_bounds
from nlpplan.planning.solvers import dp
from nlpplan.planning.tolerance import SMOOTHNESS_TOL

TWO_PI = 2 * math.pi
LIMITS = np.radians([[-185, 185], [-130, 20], [-100, 144], [-350, 350], [-120, 120], [-350, 350]])


class _Stub:
    """What run_dp reads: the smoothness bound per segment, the configuration, the passes."""

    def __init__(self, steps, pass_starts, configuration):
        self.max_joint_step = steps
        self.constraints = SimpleNamespace(configuration=configuration)
        self.task = SimpleNamespace(pass_starts=lambda: pass_starts)
        self.robot = SimpleNamespace(joint_limits=LIMITS)
        self.variable_times = False


def random_ladder(seed, M=40, rungs=60, branches=3, configuration="hold"):
    """A ladder like a dense pass: rungs (angle, branch) drifting slowly from point to point.

    Planted on purpose: ±2π twins of joint 6 (the same cost: exact ties in V and in motion);
    costs on a coarse grid (exact ties) and copies scaled by 1 + 1e-10 (ties within TIE_RTOL);
    nodes moved by exactly the bound (to the last bit: the window must not lose them); nodes
    dropped at random (layers of different sizes); a pass boundary with an infinite bound.
    """
    rng = np.random.default_rng(seed)
    step = rng.uniform(0.01, 0.03, size=6)
    # rungs in clusters of three within the bound of each other: several feasible successors
    centre = rng.uniform(LIMITS[:, 0] * 0.5, LIMITS[:, 1] * 0.5, size=(rungs // 3, 6))
    centre[:, 5] = rng.uniform(-2.5, 2.5, rungs // 3)
    base = np.repeat(centre, 3, axis=0) + rng.uniform(-0.3, 0.3, size=(rungs, 6)) * step
    branch = np.repeat(rng.integers(0, branches, rungs // 3), 3)
    branch[rng.random(rungs) < 0.1] = branches  # a few nodes of a cluster on another branch
    drift = np.repeat(rng.normal(0.0, 0.3, size=(rungs // 3, 6)), 3, axis=0) * step
    steps = np.tile(step, (M - 1, 1)) * rng.uniform(0.8, 1.2, size=(M - 1, 1))
    pass_starts = np.zeros(M, bool)
    pass_starts[[0, M // 2]] = True
    steps[M // 3] = np.inf  # a segment without any bound
    layers = []
    q = base.copy()
    for k in range(M):
        if k:
            bound = np.where(np.isfinite(steps[k - 1]), steps[k - 1], step)
            q = q + drift + rng.normal(0.0, 0.1, size=q.shape) * bound
            on_bound = rng.random(rungs) < 0.15  # move exactly by the bound on one joint
            j = rng.integers(0, 6, rungs)
            sign = rng.choice([-1.0, 1.0], rungs)
            q[on_bound, j[on_bound]] = prev[on_bound, j[on_bound]] + sign[on_bound] * (
                bound[j[on_bound]] + SMOOTHNESS_TOL)
        prev = q.copy()
        twins = q.copy()
        twins[:, 5] += np.where(twins[:, 5] < 0, TWO_PI, -TWO_PI)
        Q = np.vstack([q, twins])
        B = np.concatenate([branch, branch])
        cost = rng.choice([1.0, 1.5, 2.0], rungs)  # sums of these are exact: many tied values
        near = rng.random(rungs) < 0.2
        cost[near] *= 1 + 1e-10
        cost = np.concatenate([cost, cost])
        keep = rng.random(2 * rungs) > 0.05
        if k == M // 4:
            keep &= B != 0  # a branch missing at one point
        angle = np.concatenate([np.arange(rungs), np.arange(rungs)])
        layers.append(Layer(Q[keep], angle[keep], cost[keep], B[keep]))
    stub = _Stub(steps, pass_starts, configuration)
    return stub, Ladder(np.zeros(rungs), layers, [{}] * M, 0)


def assert_same_recursion(stub, ladder, **options):
    V, W, succ = dp.backward_recursion(stub, ladder, keep_motion=True, **options)
    path0, V0, best0, succ0, W0 = reference_run_dp(stub, ladder, full=True)
    for k in range(len(V)):
        np.testing.assert_array_equal(V[k], V0[k], err_msg=f"V of point {k}")
        np.testing.assert_array_equal(W[k], W0[k], err_msg=f"W of point {k}")
        if k < len(V) - 1:
            finite = np.isfinite(V0[k])
            np.testing.assert_array_equal(succ[k][finite], succ0[k][finite], err_msg=f"successors of point {k}")
            assert np.all(succ[k][~finite] == -1)
    path, _, best = dp.run_dp(stub, ladder)
    if path0 is None:
        assert path is None
    else:
        assert best == best0
        np.testing.assert_array_equal(path, path0)
    return V0


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("configuration", ["hold", "free"])
def test_random_ladders_give_todays_recursion(seed, configuration):
    stub, ladder = random_ladder(seed, configuration=configuration)
    V0 = assert_same_recursion(stub, ladder)
    # the ladders are not trivial: most nodes reach the end, and some cannot
    finite = np.concatenate([np.isfinite(v) for v in V0])
    assert 0.15 < finite.mean() < 1.0


def test_the_loose_bound_fallback_gives_the_same_answer():
    stub, ladder = random_ladder(11, M=12)
    assert_same_recursion(stub, ladder, pair_budget=0)  # every segment: k-d tree / sweep search
    stub.max_joint_step = stub.max_joint_step * 200  # loose: most pairs feasible
    assert_same_recursion(stub, ladder)
    assert_same_recursion(stub, ladder, pair_budget=0)


def test_one_segment_against_todays_pair_search_and_tie_break():
    """With V and W drawn at random (exact ties, near ties, unreachable successors)."""
    rng = np.random.default_rng(5)
    stub, ladder = random_ladder(3, M=6)
    steps = transition_bounds(stub)
    for k in range(5):
        A, B = ladder.layers[k], ladder.layers[k + 1]
        V_next = rng.choice([1.0, 2.0, 2.0 * (1 + 5e-10), 3.0, np.inf], size=B.size)
        W_next = np.where(np.isfinite(V_next), rng.choice([0.0, 0.5, 0.5 + 1e-12], size=B.size), np.inf)
        for step in (steps[k], np.r_[steps[k][:6], np.inf]):
            found = dp.window_successors(A.states, B.states, V_next, W_next, step)
            if found is None:  # no joint bounded (the pass boundary): left to today's search
                assert not np.isfinite(step[:6]).any()
                continue
            best, arg, W = found
            best0, arg0 = reference_best_successor(A.states, B.states, V_next, step)
            arg0, W0 = reference_break_ties(A.states, B.states, V_next, W_next, step, best0, arg0)
            np.testing.assert_array_equal(best, best0)
            np.testing.assert_array_equal(W, W0)
            finite = np.isfinite(best0)
            assert finite.any() and not finite.all()
            np.testing.assert_array_equal(arg[finite], arg0[finite])


def test_held_and_free_timed_and_multipass_problems_give_todays_recursion(tmp_path):
    cases = [("milling_path.toml", []),
             ("milling_path.toml", [("smoothness = 0.5", 'smoothness = 0.5\nconfiguration = "free"')]),
             ("milling_path.toml", [("smoothness = 0.5", "smoothness = 0.5\nfeed_override_min = 0.6")]),
             ("milling_path.toml", [("points = 5 ", "points = 40 ")]),
             ("milling_pocket_corners.toml", [])]
    for n, (name, edits) in enumerate(cases):
        path = problem_variant(tmp_path, name, edits, out=f"case{n}.toml")
        if name == "milling_pocket_corners.toml":  # its CL file sits next to the shipped problem
            text = path.read_text().replace('"milling_pocket_corners.csv"', repr(str(
                Path(__file__).resolve().parents[1] / "problems" / "milling_pocket_corners.csv")).replace("'", '"'))
            path.write_text(text)
        problem = nlpplan.load_problem(path)
        ladder = dp.build_ladder(problem, dp.angle_grid(math.radians(5.0)))
        assert_same_recursion(problem, ladder)


#: Today's DP (the reference implementation, before issue 20) on the seed path, file defaults.
SEED_PATH = {
    5: (0.00014938175628154314, [382, 406, 412, 421, 414]),
    100: (0.002989746610454903,
          [382, 384, 386, 387, 386, 386, 388, 388, 389, 391, 391, 391, 392, 393, 393, 393, 394, 395, 397,
           397, 397, 399, 405, 405, 405, 406, 407, 408, 408, 408, 409, 409, 410, 410, 410, 410, 411, 411,
           411, 411, 412, 410, 409, 409, 409, 411, 411, 411, 411, 412, 412, 412, 411, 412, 412, 411, 417,
           417, 418, 418, 418, 418, 418, 420, 420, 420, 420, 420, 421, 421, 421, 421, 421, 421, 421, 419,
           419, 419, 419, 419, 424, 422, 420, 421, 421, 421, 420, 418, 418, 418, 417, 417, 415, 413, 413,
           411, 411, 409, 408, 414]),
}


@pytest.mark.parametrize("M", sorted(SEED_PATH))
def test_seed_path_keeps_todays_values(tmp_path, M):
    path = problem_variant(tmp_path, "milling_path.toml", [("points = 5 ", f"points = {M} ")])
    problem = nlpplan.load_problem(path)
    sol = nlpplan.solve(problem, "dp")
    value, nodes = SEED_PATH[M]
    assert sol.fun == pytest.approx(value, rel=1e-12)
    path_nodes, _, best = dp.run_dp(problem, sol.extra["ladder"])
    assert best == pytest.approx(value, rel=1e-12)
    assert path_nodes.tolist() == nodes
    assert_same_recursion(problem, sol.extra["ladder"])


def test_one_node_reach_is_todays_pair_search():
    from dp_reference import reference_feasible_pairs

    stub, ladder = random_ladder(7, M=8)
    steps = transition_bounds(stub)
    rng = np.random.default_rng(8)
    for k in range(7):
        A, B = ladder.layers[k].states, ladder.layers[k + 1].states
        for step in (steps[k], steps[k] * 50, np.full(7, np.inf), np.r_[steps[k][:6], np.inf]):
            for node in rng.choice(len(A), 10, replace=False):
                _, j0 = reference_feasible_pairs(A[node][None, :], B, step)
                np.testing.assert_array_equal(dp.reachable_from(A[node], B, step), j0)
