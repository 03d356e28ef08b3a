"""Exhaustive references: the best node of a fine grid (dwell point) or brute force (tiny paths)."""

from __future__ import annotations

import itertools
import math

import numpy as np

from ...cores import honours_threads
from ...errors import ModelError
from ..ladder import angle_grid, build_ladder, transition_bounds
from ..tolerance import within_step
from .common import PhaseClock, finish, raise_if_unreachable

MAX_COMBINATIONS = 2_000_000


@honours_threads
def solve_grid(problem, *, gamma_step_deg: float | None = None, angle_min_deg: float = -180.0,
               angle_max_deg: float = 180.0, spin_step_deg: float | None = None,
               threads: int | None = None):
    """Dwell point: every grid angle (0.1° default). Path: every node combination (small only)."""
    clock = PhaseClock()
    is_path = problem.n_points > 1
    if gamma_step_deg is None:
        gamma_step_deg = 10.0 if is_path else 0.1
    options = {"threads": threads, "gamma_step_deg": gamma_step_deg, "angle_min_deg": angle_min_deg,
               "angle_max_deg": angle_max_deg}
    angles = angle_grid(math.radians(gamma_step_deg), math.radians(angle_min_deg), math.radians(angle_max_deg))
    if not is_path:
        spins = [0.0]
        if problem.spin == "free":
            spin_step = spin_step_deg or 5.0
            options["spin_step_deg"] = spin_step
            spins = angle_grid(math.radians(spin_step))
        best = None
        evaluations = 0
        for spin in spins:
            ladder = build_ladder(problem, angles, spin=float(spin))
            evaluations += ladder.n_evaluations
            layer = ladder.layers[0]
            if layer.size and (best is None or layer.cost.min() < best[0]):
                i = int(np.argmin(layer.cost))
                best = (float(layer.cost[i]), layer.q[i])
        clock.lap("build")
        clock.timings["solve"] = 0.0
        if best is None:
            raise_if_unreachable(problem, ladder)
        return finish(problem, "grid", best[1][None, :], status="feasible",
                      message=f"best of a {gamma_step_deg:g}° grid", nfev=evaluations,
                      timings=clock.timings, options=options)
    ladder = build_ladder(problem, angles)
    raise_if_unreachable(problem, ladder)
    sizes = [layer.size for layer in ladder.layers]
    combos = math.prod(sizes)
    if combos > MAX_COMBINATIONS:
        raise ModelError(f"grid (brute force) would enumerate {combos:.3g} node combinations "
                         f"(limit {MAX_COMBINATIONS:.0e}); use a coarser gamma_step_deg, fewer points, or dp")
    Q, total = brute_force(problem, ladder)
    clock.lap("build")
    clock.timings["solve"] = 0.0
    if Q is None:
        from ...errors import InfeasibleError

        raise InfeasibleError("no combination of grid postures satisfies the smoothness bound")
    return finish(problem, "grid", Q, status="feasible",
                  message=f"brute force over {combos} combinations of a {gamma_step_deg:g}° grid",
                  nfev=ladder.n_evaluations, timings=clock.timings, options=options,
                  extra={"combinations": combos})


def brute_force(problem, ladder):
    """Enumerate every node sequence; the feasible one with the smallest summed cost (plus
    ``time_weight · Σ Δt`` when the segment times are variables, as in the DP).

    Feasible: within :func:`~nlpplan.planning.ladder.transition_bounds` (smoothness, and the held
    configuration). Ties (within the DP's ``TIE_RTOL``): the least joint motion Σ|Δq| wins.
    """
    from .dp import TIE_RTOL

    layers = ladder.layers
    steps = transition_bounds(problem)
    timed = problem.variable_times
    best_val, best, best_motion = math.inf, None, math.inf
    for combo in itertools.product(*[range(layer.size) for layer in layers]):
        S = np.array([np.r_[layers[k].q[i], float(layers[k].branch[i])] for k, i in enumerate(combo)])
        if len(S) > 1 and not np.all(within_step(np.diff(S, axis=0), steps)):
            continue
        val = sum(layers[k].cost[i] for k, i in enumerate(combo))
        Q = S[:, :6]
        if timed:
            val += problem.objective.time_weight * float(np.sum(problem.planned_segment_times(Q)))
        motion = float(np.sum(np.abs(np.diff(Q, axis=0))))
        tol = TIE_RTOL * abs(best_val) if np.isfinite(best_val) else 0.0
        if val < best_val - tol or (val <= best_val + tol and motion < best_motion):
            best_val, best, best_motion = val, Q, motion
    return best, best_val
