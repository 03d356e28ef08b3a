"""IPOPT's smoothness rows left out of a dense path's NLP where the warm start keeps them well
inside their bounds (planning/solvers/ipopt.py: smoothness_rows_at_start, smoothness_rows_to_add).

Independent truth: the same solve with every row (the NLP as it was), hand-made joint steps at
chosen shares of the bounds, and the re-check's own smoothness test on the plan."""

import numpy as np
import pytest

import nlpplan
from nlpplan.planning.ladder import transition_bounds
from nlpplan.planning.solvers import ipopt as ip
from nlpplan.planning.tolerance import within_step

from conftest import PROBLEMS, problem_variant


@pytest.fixture(scope="module")
def path1000():
    return nlpplan.load_problem(PROBLEMS / "milling_path_1000.toml")


def _steps_at(problem, shares):
    """Joint angles whose step on every row is ``shares`` (M−1, 6) of that row's bound."""
    steps = transition_bounds(problem)[:, :6]
    Q = np.zeros((problem.n_points, 6))
    Q[1:] = np.cumsum(shares * steps, axis=0)
    return Q


def test_rows_left_out_only_when_the_warm_start_keeps_every_row_within_half(path1000, monkeypatch):
    M = path1000.n_points
    shares = np.full((M - 1, 6), 0.499)  # just below half of every bound: left out
    assert ip.smoothness_rows_at_start(path1000, _steps_at(path1000, shares)) is None  # 1000 < 2000 points
    monkeypatch.setattr(ip, "LAZY_ROWS_MIN_POINTS", 1000)
    rows = ip.smoothness_rows_at_start(path1000, _steps_at(path1000, shares))
    assert rows.shape == (M - 1, 6) and not rows.any()
    shares[417, 3] = 0.51  # one row above half its bound: every row stays in
    assert ip.smoothness_rows_at_start(path1000, _steps_at(path1000, shares)) is None
    monkeypatch.setattr(ip, "LAZY_ROWS_MIN_POINTS", 1001)
    assert ip.smoothness_rows_at_start(path1000, _steps_at(path1000, np.zeros((M - 1, 6)))) is None


def test_the_rows_a_solution_comes_near_are_added(path1000):
    M = path1000.n_points
    rows = np.zeros((M - 1, 6), dtype=bool)
    shares = np.full((M - 1, 6), 0.3)
    assert ip.smoothness_rows_to_add(path1000, _steps_at(path1000, shares), rows) is None
    shares[10, 2], shares[11, 2], shares[500, 5], shares[900, 0] = 0.995, 0.6, -0.7, 0.9
    more = ip.smoothness_rows_to_add(path1000, _steps_at(path1000, shares), rows)
    # one row left out is used beyond 0.99 of its bound: every row used beyond half is added
    assert more is not None and set(zip(*np.nonzero(more))) == {(10, 2), (11, 2), (500, 5), (900, 0)}
    shares[500, 5] = -0.995
    rows[10, 2] = True  # a row in the NLP is not added again
    more = ip.smoothness_rows_to_add(path1000, _steps_at(path1000, shares), rows)
    assert set(zip(*np.nonzero(more))) == {(11, 2), (500, 5), (900, 0)}
    rows[500, 5] = True  # the rest left out keep 1 % of their bounds: the plan answers the whole NLP
    shares[10, 2] = 1.5  # beyond its bound, but that row is in the NLP: IPOPT's business
    assert ip.smoothness_rows_to_add(path1000, _steps_at(path1000, shares), rows) is None


def _solve(problem, monkeypatch, lazy: bool):
    monkeypatch.setattr(ip, "LAZY_ROWS_MIN_POINTS", 2 if lazy else 10 ** 9)
    return nlpplan.solve(problem, "ipopt")


def _check_rows(problem, sol):
    steps = transition_bounds(problem)[:, :6]
    assert np.all(within_step(np.diff(sol.q, axis=0), steps))


def test_a_dense_path_without_its_rows_gives_the_plan_with_them(path1000, monkeypatch):
    whole = _solve(path1000, monkeypatch, lazy=False)
    lazy = _solve(path1000, monkeypatch, lazy=True)
    assert whole.success and lazy.success
    assert whole.extra["smoothness_rows_left_out"] == 0
    assert lazy.extra["smoothness_rows_left_out"] == np.isfinite(transition_bounds(path1000)[:, :6]).sum() > 0
    assert abs(lazy.fun - whole.fun) <= 1e-9 * abs(whole.fun)
    assert np.max(np.abs(lazy.q - whole.q)) < 1e-8
    _check_rows(path1000, lazy)


def test_rows_added_in_rounds_end_at_the_plan_with_every_row(path1000, monkeypatch):
    # force the rounds: every row out at the start, and a margin the plan (~2 % of each bound)
    # does not keep, so rows are added round after round and at last every row is in
    whole = _solve(path1000, monkeypatch, lazy=False)
    monkeypatch.setattr(ip, "smoothness_rows_at_start", lambda problem, Q0: np.zeros((Q0.shape[0] - 1, 6), bool))
    monkeypatch.setattr(ip, "LAZY_ROWS_MARGIN", 0.005)
    monkeypatch.setattr(ip, "LAZY_ROWS_START", 0.01)
    added = []
    real = ip.smoothness_rows_to_add
    monkeypatch.setattr(ip, "smoothness_rows_to_add",
                        lambda problem, Q, rows: added.append(real(problem, Q, rows)) or added[-1])
    lazy = nlpplan.solve(path1000, "ipopt")
    assert len(added) >= 2 and added[0] is not None and added[0].sum() > 0
    assert lazy.success and abs(lazy.fun - whole.fun) <= 1e-9 * abs(whole.fun)
    assert np.max(np.abs(lazy.q - whole.q)) < 1e-8
    _check_rows(path1000, lazy)


@pytest.mark.filterwarnings("ignore:the angle step")
def test_where_the_bound_binds_every_row_stays(tmp_path, monkeypatch):
    path = problem_variant(tmp_path, "milling_path_1000.toml", [("smoothness = 0.5", "smoothness = 0.0088")])
    problem = nlpplan.load_problem(path)
    lazy = _solve(problem, monkeypatch, lazy=True)
    assert lazy.success and lazy.extra["smoothness_rows_left_out"] == 0
    steps = transition_bounds(problem)[:, :6]
    assert np.max(np.abs(np.diff(lazy.q, axis=0)) / steps) > 0.999  # the bound binds: rows needed
    _check_rows(problem, lazy)


def test_the_nlp_holds_exactly_the_rows_asked_for(path1000):
    M = path1000.n_points
    options = dict(max_iter=5, tol=1e-9, objective_scale=1e6, log_file=None, mu_init=1e-6, hessian="exact",
                   linear_solver="mumps")
    *_, lbg_all, ubg_all, _ = ip.build_nlp(path1000, M, **options)
    rows = np.zeros((M - 1, 6), dtype=bool)
    rows[[3, 3, 700], [0, 5, 2]] = True
    solver, lbx, ubx, lbg, ubg, p = ip.build_nlp(path1000, M, rows=rows, **options)
    n_point = lbg_all.size - np.isfinite(transition_bounds(path1000)[:, :6]).sum()
    assert lbg.size == n_point + 3 and solver.size_out("g")[0] == lbg.size
    steps = transition_bounds(path1000)[:, :6]
    assert np.array_equal(ubg[n_point:], steps[rows]) and np.array_equal(lbg[n_point:], -steps[rows])
    assert np.array_equal(lbg[:n_point], lbg_all[:n_point])


# ------------------------------------------------------------------ per-point inequality rows
def test_point_row_slack_is_the_distance_to_the_nearer_bound_in_its_scale(path1000):
    comp = path1000.compiled()
    dp = nlpplan.solve(path1000, "dp")
    slack = ip.point_row_slack(path1000, dp.q)
    names = comp.g_names[comp.n_eq:]
    La, Lb = dp.table["La"].to_numpy(), dp.table["Lb"].to_numpy()
    assert np.allclose(slack[:, names.index("La")], (path1000.constraints.La_max - La) / path1000.constraints.La_max)
    assert np.allclose(slack[:, names.index("Lb")], (Lb - path1000.constraints.Lb_min) / path1000.constraints.Lb_min)
    # the cutter axis' sense (a bound at 0: scale 1) is the axis' cosine to the target, 1 on the path
    assert np.allclose(slack[:, names.index("axis_direction")], 1.0)
    Q = dp.q.copy()
    Q[3] = np.nan
    assert np.all(slack[3] > 0) and np.all(ip.point_row_slack(path1000, Q)[3] < 0)   # no posture: never left out


def test_point_rows_left_out_where_the_start_keeps_them_well_inside(path1000, monkeypatch):
    dp = nlpplan.solve(path1000, "dp")
    assert ip.point_rows_at_start(path1000, dp.q) is None                 # 1000 < 2000 points
    monkeypatch.setattr(ip, "LAZY_ROWS_MIN_POINTS", 1000)
    slack = ip.point_row_slack(path1000, dp.q)
    middle = float(np.median(slack[:, 1]))   # L_a: half the points nearer their bound than this
    monkeypatch.setattr(ip, "LAZY_POINT_START", middle)
    rows = ip.point_rows_at_start(path1000, dp.q)
    assert rows.shape == slack.shape and np.array_equal(rows, ~(slack >= middle))
    assert 0 < rows[:, 1].sum() < path1000.n_points and not rows[:, [0, 2]].any()
    monkeypatch.setattr(ip, "LAZY_POINT_START", 1e9)                      # none well inside: all rows
    assert ip.point_rows_at_start(path1000, dp.q) is None


def test_the_point_rows_a_solution_comes_near_are_added(path1000, monkeypatch):
    dp = nlpplan.solve(path1000, "dp")
    slack = ip.point_row_slack(path1000, dp.q)
    out = np.zeros(slack.shape, dtype=bool)
    assert ip.point_rows_to_add(path1000, dp.q, out) is None              # every row keeps 1 %
    monkeypatch.setattr(ip, "LAZY_POINT_MARGIN", float(slack[:, 1].min()) + 1e-12)   # one row too near
    monkeypatch.setattr(ip, "LAZY_POINT_START", float(np.quantile(slack[:, 1], 0.1)))
    more = ip.point_rows_to_add(path1000, dp.q, out)
    assert np.array_equal(more, slack < ip.LAZY_POINT_START) and more[:, 1].sum() >= 1
    out[np.argmin(slack[:, 1]), 1] = True   # that row is in the NLP: IPOPT's business
    assert ip.point_rows_to_add(path1000, dp.q, out) is None


def test_the_nlp_without_some_point_rows_is_the_whole_one_restricted(path1000):
    """g, its Jacobian and the Hessian of the Lagrangian of the NLP that holds a subset of the
    per-point rows equal the whole NLP's held rows (Hessian: with zero multipliers for the rows
    left out), at a random point and random multipliers."""
    M = path1000.n_points
    comp = path1000.compiled()
    options = dict(max_iter=5, tol=1e-9, objective_scale=1e6, log_file=None, mu_init=1e-6, hessian="exact",
                   linear_solver="mumps")
    whole, lbx, _, lbg_all, ubg_all, p = ip.build_nlp(path1000, M, **options)
    rng = np.random.default_rng(4)
    point_rows = rng.random((M, len(comp.g_names) - comp.n_eq)) < 0.3
    part, _, _, lbg, ubg, _ = ip.build_nlp(path1000, M, point_rows=point_rows, **options)
    keep = np.ones((M, len(comp.g_names)), dtype=bool)
    keep[:, comp.n_eq:] = point_rows
    keep = np.concatenate([keep.ravel(), np.ones(lbg_all.size - keep.size, dtype=bool)])
    assert np.array_equal(lbg, lbg_all[keep]) and np.array_equal(ubg, ubg_all[keep]) and part.size_out("g")[0] == keep.sum()
    x = nlpplan.solve(path1000, "dp").q.ravel() + rng.normal(0, 1e-3, 6 * M)
    g_all = np.array(whole.get_function("nlp_g")(x, p)).ravel()
    assert np.array_equal(np.array(part.get_function("nlp_g")(x, p)).ravel(), g_all[keep])
    _, J_all = whole.get_function("nlp_jac_g")(x, p)
    _, J = part.get_function("nlp_jac_g")(x, p)
    assert np.array_equal(np.array(J.full()), np.array(J_all.full())[keep])
    lam = rng.normal(0, 1, int(keep.sum()))
    lam_all = np.zeros(keep.size)
    lam_all[keep] = lam
    H = part.get_function("nlp_hess_l")(x, p, 0.7, lam)
    H_all = whole.get_function("nlp_hess_l")(x, p, 0.7, lam_all)
    assert np.allclose(np.array(H.full()), np.array(H_all.full()), rtol=1e-12, atol=1e-12 * np.abs(H_all.full()).max())


def test_where_l_a_binds_its_rows_are_held_and_the_plan_is_the_whole_nlps(tmp_path, monkeypatch):
    path = problem_variant(tmp_path, "milling_path_1000.toml", [("La_max = 10", "La_max = 2.4")])
    problem = nlpplan.load_problem(path)
    whole = _solve(problem, monkeypatch, lazy=False)
    started = []
    real = ip.point_rows_at_start
    monkeypatch.setattr(ip, "point_rows_at_start", lambda pr, Q0: started.append(real(pr, Q0)) or started[-1])
    lazy = _solve(problem, monkeypatch, lazy=True)
    assert whole.success and lazy.success, (whole.message, lazy.message)
    La = whole.table["La"].to_numpy()
    assert La.max() > 2.4 * (1 - 1e-6)               # the bound binds at the path's start
    assert started[0] is not None and started[0].any() and not started[0].all()   # some rows held
    assert abs(lazy.fun - whole.fun) <= 1e-9 * abs(whole.fun)
    assert np.max(np.abs(lazy.q - whole.q)) < 1e-7
