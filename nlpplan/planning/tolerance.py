"""One feasibility rule for bounds and smoothness, shared by every screen and by the re-check.

The ladder's node screen, the PSO's particle screen, the DP/greedy/grid transition tests and the
final numeric re-check (:mod:`nlpplan.planning.verify`) all decide "inside the bound" here, so a
posture a baseline accepts is a posture the re-check accepts, and an equality bound
(``lower == upper``) is met by a value within the relative tolerance of it.

* Index and custom bounds ``lower <= v <= upper`` (any SI unit): the violation
  ``max(0, lower − v, v − upper)`` may be at most :data:`INDEX_RTOL` times
  ``max(|lower|, |upper|, |v|)`` (finite bounds only). Relative, so a bound in m/N is held as
  strictly as a dimensionless one; a bound of exactly 0 is held relative to ``|v|``.
* Smoothness ``|q_{k+1,j} − q_{k,j}| <= step_j`` (rad): the excess may be at most
  :data:`SMOOTHNESS_TOL` rad.
"""

from __future__ import annotations

import numpy as np

#: Relative tolerance of every index/custom bound (screens and re-check).
INDEX_RTOL = 1e-7
#: Absolute tolerance (rad) of the smoothness bound ``|Δq_j| <= δ ω_max,j Δt``.
SMOOTHNESS_TOL = 1e-9


def bound_violation(values, lower, upper) -> np.ndarray:
    """``max(0, lower − v, v − upper)`` elementwise (bounds broadcast along the last axis)."""
    v = np.asarray(values, dtype=float)
    return np.maximum(0.0, np.maximum(np.asarray(lower, float) - v, v - np.asarray(upper, float)))


def bound_tolerance(values, lower, upper) -> np.ndarray:
    """``INDEX_RTOL · max(|lower|, |upper|, |v|)`` elementwise, infinite bounds ignored."""
    v = np.abs(np.asarray(values, dtype=float))
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    scale = np.maximum(np.where(np.isfinite(lo), np.abs(lo), 0.0), np.where(np.isfinite(hi), np.abs(hi), 0.0))
    return INDEX_RTOL * np.maximum(scale, np.where(np.isfinite(v), v, 0.0))


def within_bounds(values, lower, upper) -> np.ndarray:
    """Elementwise: ``values`` satisfy their bounds under the shared rule (NaN never does).

    ``bound_violation <= bound_tolerance``, written as ``lower − v <= tol`` and ``v − upper <= tol``:
    the same decision exactly (a maximum is exact and the tolerance is never negative), without
    the violation's temporaries (the ladder screens 17 million nodes at 10,000 points x 1°).
    """
    v = np.asarray(values, dtype=float)
    tol = bound_tolerance(v, lower, upper)
    with np.errstate(invalid="ignore"):  # inf − inf at an infinite value: masked by isfinite
        return np.isfinite(v) & (np.asarray(lower, float) - v <= tol) & (v - np.asarray(upper, float) <= tol)


def rows_within_bounds(values, lower, upper) -> np.ndarray:
    """Per row of ``values`` (N, n): every entry satisfies its bound."""
    return np.all(within_bounds(values, lower, upper), axis=-1)


def within_step(delta, step) -> np.ndarray:
    """Elementwise: ``|delta| <= step + SMOOTHNESS_TOL`` (an infinite step always holds)."""
    return np.abs(delta) <= np.asarray(step, dtype=float) + SMOOTHNESS_TOL


def step_excess(delta, step) -> np.ndarray:
    """``max(0, |delta| − step)`` elementwise (0 where the step is infinite)."""
    step = np.asarray(step, dtype=float)
    excess = np.abs(delta) - step
    return np.maximum(0.0, np.where(np.isfinite(step), excess, 0.0))
