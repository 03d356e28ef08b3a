"""The knot interpolation's branch tracking: vectorised sweeps against the point-by-point walk."""

from pathlib import Path

import numpy as np
import pytest

import nlpplan
from nlpplan.model.ik import closed_form_branches, flange_targets, nearest_solutions
from nlpplan.planning.solvers import ipopt, solve



def _walk(robot, T, q0, held, lo, hi):
    """The rule written the plain way: each point's IK solution nearest the previous posture."""
    Q = np.zeros((T.shape[0], 6))
    Q[0] = q0
    for k in range(1, T.shape[0]):
        if k in held:
            Q[k] = held[k]
            continue
        q, _, ok = nearest_solutions(robot, T[k:k + 1], Q[k - 1:k])
        Q[k] = np.clip(q[0], lo, hi) if ok[0] else Q[k - 1]
    return Q


@pytest.fixture(scope="module")
def milling():
    return nlpplan.load_problem(Path(__file__).parents[1] / "problems" / "milling_path_1000.toml")


@pytest.mark.parametrize("sweeps", [8, 1, 0])
def test_sweeps_equal_the_point_by_point_walk_bit_for_bit(milling, monkeypatch, sweeps):
    """Angles that wander by up to a turn (so twins and branches change), a poor guess, points
    with no solution, held rows; with 0 or 1 sweeps the walk finishes point by point."""
    monkeypatch.setattr(ipopt, "TRACKING_SWEEPS", sweeps)
    robot, M = milling.robot, milling.n_points
    rng = np.random.default_rng(3)
    angles = np.cumsum(rng.normal(0, 0.2, M))
    T = milling.target_frames(np.arange(M), angles[:, None])[:, 0]
    T[200:210, 2, 3] += 50.0  # out of reach: no branch exists there
    lo, hi = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    branches, exists = closed_form_branches(robot, flange_targets(robot, T))
    assert not exists[200:210].any() and exists[:200].any()
    q0 = branches[0][np.flatnonzero(exists[0])[0]]
    held = {500: branches[500][np.flatnonzero(exists[500])[-1]]}
    guess = np.tile(q0, (M, 1)) + rng.normal(0, 0.5, (M, 6))
    guess[0] = q0
    want = _walk(robot, T, q0, held, lo, hi)
    got = ipopt._track_branches(branches, exists, guess, held, lo, hi)
    assert np.array_equal(got, want)
    assert np.ptp(want[:, 5]) > np.pi  # the walk really crossed twins


def test_interpolated_warm_start_is_the_walk_on_the_seed_path(milling):
    dp = solve(milling, "dp", knot_every=50)
    Q = ipopt.interpolate_knots(milling, dp)
    knots, Qk = dp.extra["knots"], dp.extra["knot_q"]
    angles = np.interp(np.arange(milling.n_points), knots, np.unwrap(dp.extra["knot_angles"]))
    T = milling.target_frames(np.arange(milling.n_points), angles[:, None])[:, 0]
    lo, hi = milling.robot.joint_limits.T
    assert np.array_equal(Q, _walk(milling.robot, T, Qk[0], {}, lo, hi))
