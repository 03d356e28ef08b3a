"""The plan a CAM/robot tool makes without stiffness: the reference against which gains are told.

The tool's reference axis along the feed (γ = 0; α = 0 for polishing) wherever a feasible
posture exists there, otherwise the feasible grid angle nearest 0 (the least orientation change
from the reference), and one IK branch held through each pass: at every point the posture at
that angle nearest in joint space (Chebyshev) to the previous one, within the smoothness bound.
The first point of the first pass takes the branch nearest mid-range of the joints (no stiffness
enters the choice); each later pass starts from the branch nearest the last posture.

Passes come from the task's per-point ``pass_index`` when it has one (all one pass otherwise).
"""

from __future__ import annotations


import numpy as np

from ...errors import InfeasibleError
from .common import PhaseClock, describe_point, finish, grid_ladder, raise_if_unreachable
from .dp import reachable_from


def pass_starts(problem) -> np.ndarray:
    """Indices of the points where a pass begins (0 always)."""
    index = getattr(problem.task, "pass_index", None)
    if index is None:
        return np.array([0])
    index = np.asarray(index)
    return np.concatenate([[0], np.flatnonzero(index[1:] != index[:-1]) + 1])


def _nearest_angle(layer, angles: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """The candidates (node indices) at the feasible angle nearest 0 among them."""
    a = angles[layer.angle_index[candidates]]
    distance = np.abs(np.angle(np.exp(1j * a)))
    return candidates[distance <= distance.min() + 1e-12]


def solve_conventional(problem, *, gamma_step_deg: float = 1.0, angle_min_deg: float = -180.0,
                       angle_max_deg: float = 180.0, ladder=None):
    options = {"gamma_step_deg": gamma_step_deg, "angle_min_deg": angle_min_deg,
               "angle_max_deg": angle_max_deg}
    clock = PhaseClock()
    ladder, reused = grid_ladder(problem, ladder, gamma_step_deg, angle_min_deg, angle_max_deg, clock,
                                 reused_phase="build")
    raise_if_unreachable(problem, ladder)
    layers, angles = ladder.layers, ladder.angles
    limits = problem.robot.joint_limits
    mid, half = limits.mean(axis=1), 0.5 * (limits[:, 1] - limits[:, 0])
    steps = problem.max_joint_step
    starts = set(int(s) for s in pass_starts(problem))
    path, q_prev = [], None
    for k, layer in enumerate(layers):
        if q_prev is None:
            cand = np.arange(layer.size)
        else:
            j = reachable_from(q_prev, layer.q, steps[k - 1])
            cand = np.unique(j)
            if cand.size == 0:
                raise InfeasibleError(f"the conventional plan is stuck: from its posture at "
                                      f"{describe_point(problem, k - 1)} no feasible posture of point "
                                      f"{k} is within the smoothness bound")
        cand = _nearest_angle(layer, angles, cand)
        q = layer.q[cand]
        if q_prev is None:
            score = np.sum(((q - mid) / half) ** 2, axis=1)  # nearest mid-range: no stiffness
        else:
            score = np.max(np.abs(q - q_prev), axis=1)  # the held branch: nearest posture
        node = int(cand[np.argmin(score)])
        path.append(node)
        q_prev = layer.q[node]
    clock.lap("solve")
    Q = np.array([layers[k].q[i] for k, i in enumerate(path)])
    at_zero = int(sum(abs(np.angle(np.exp(1j * angles[layers[k].angle_index[i]]))) < 1e-12
                      for k, i in enumerate(path)))
    message = (f"conventional plan (no stiffness): angle 0 at {at_zero} of {len(path)} points, "
               f"elsewhere the nearest feasible angle on a {gamma_step_deg:g}° grid; one IK branch "
               f"held per pass ({len(starts)} pass{'es' if len(starts) != 1 else ''})")
    return finish(problem, "conventional", Q, status="feasible", message=message,
                  nfev=ladder.n_evaluations,
                  timings=clock.timings,
                  options=options, extra={"ladder_reused": reused, "at_zero": at_zero,
                                          "passes": len(starts)})
