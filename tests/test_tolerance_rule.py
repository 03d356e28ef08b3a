"""The shared bound rule: the fast elementwise form against its definition."""

import warnings

import numpy as np

from nlpplan.planning.tolerance import INDEX_RTOL, bound_tolerance, bound_violation, within_bounds


def test_within_bounds_is_violation_at_most_tolerance_exactly():
    rng = np.random.default_rng(0)
    lower = np.array([-np.inf, 0.05, 0.0, 2.0, -1.0, 1e-6])
    upper = np.array([10.0, np.inf, 0.0, 2.0, np.inf, 3e-6])
    base = np.broadcast_to(np.where(np.isfinite(lower), lower, upper), (4000, 6))
    v = base * (1 + rng.choice([-2, -1, -0.5, 0, 0.5, 1, 2], base.shape) * INDEX_RTOL) \
        + rng.normal(0, 1e-9, base.shape) * rng.integers(0, 2, base.shape)
    v[::97] = np.nan
    v[1::89] = np.inf
    v[2::83] = -np.inf
    v[3::7, 2] = rng.normal(0, 1e-300, v[3::7, 2].shape)  # around a bound of exactly 0
    # the edge: exactly at the tolerance beyond the upper bound (and one ulp further)
    tol = bound_tolerance(np.array([10.0]), -np.inf, 10.0)[0]
    v[4, 0], v[5, 0] = 10.0 + tol, np.nextafter(10.0 + tol, np.inf)
    with np.errstate(invalid="ignore"):
        want = np.isfinite(v) & (bound_violation(v, lower, upper) <= bound_tolerance(v, lower, upper))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the fast form stays quiet on infinite values
        got = within_bounds(v, lower, upper)
    assert np.array_equal(got, want)
    assert got.any() and (~got).any() and got[4, 0] == want[4, 0]
