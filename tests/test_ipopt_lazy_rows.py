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
