"""Where to put the part: a sweep of workpiece placements, and one joint NLP over placement + postures.

A placement is an offset added to the problem's workpiece frame: a translation ``(dx, dy, dz)``
(m, base axes) and a yaw ``ψ`` about the base z axis through the workpiece origin ``o``. It moves
every base-frame task quantity rigidly::

    p' = Rz(ψ) (p − o) + o + d        v' = Rz(ψ) v   (axes, references, normals, forces)

Segment times and force components are unchanged (the motion is rigid), so the per-point CasADi
functions of the problem are *the same* for every placement: only their parameter matrix
changes. :func:`moved_problem` therefore shares the compiled functions of the unmoved problem,
and a sweep worker compiles once.

The sweep evaluates candidates with any path method (plain data in, plain rows out, so a Dask
worker can run :func:`evaluate_candidates` from the problem file's text); :func:`joint_nlp`
refines the best one with the placement coordinates *and* every joint angle as IPOPT variables.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from ..cores import serial_casadi_blas
from ..errors import InfeasibleError, ModelError
from ..model.frames import rotation_about
from .problem import _PARAM_LAYOUT

#: Swept coordinates, in the order of every offset vector (SI: m, m, m, rad).
COORDINATES = ("x", "y", "z", "yaw")
#: Most candidates one sweep may hold.
MAX_CANDIDATES = 100_000
#: Candidate table columns (SI inside; the CSV writer converts).
ROW_FIELDS = ("dx", "dy", "dz", "yaw", "reachable_fraction", "feasible", "objective", "time_s", "message")


@dataclass(frozen=True)
class PlacementSpec:
    """Ranges (lo, hi) per swept coordinate (m or rad; ``None`` = fixed at 0) and grid steps."""

    ranges: dict = field(default_factory=dict)  # name -> (lo, hi)
    steps: dict = field(default_factory=dict)  # name -> count >= 1
    method: str = "dp"
    options: dict = field(default_factory=dict)
    refine: int = 3
    joint_nlp: bool = True

    def __post_init__(self):
        for name, (lo, hi) in self.ranges.items():
            if name not in COORDINATES:
                raise ModelError(f"placement: unknown coordinate {name!r}; use {', '.join(COORDINATES)}")
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
                raise ModelError(f"placement {name}: need finite lo <= hi, got [{lo}, {hi}]")
            if int(self.steps.get(name, 1)) < 1:
                raise ModelError(f"placement {name}: steps must be >= 1, got {self.steps.get(name)}")
        if self.refine < 0:
            raise ModelError(f"placement refine must be >= 0, got {self.refine}")
        if self.n_candidates > MAX_CANDIDATES:
            raise ModelError(f"placement: {self.n_candidates} candidates exceed the limit of "
                             f"{MAX_CANDIDATES}; use fewer steps")

    @property
    def swept(self) -> tuple:
        """The coordinates that actually vary (a range with lo < hi and more than one step)."""
        return tuple(c for c in COORDINATES if c in self.ranges and self.ranges[c][0] < self.ranges[c][1]
                     and int(self.steps.get(c, 1)) > 1)

    @property
    def n_candidates(self) -> int:
        return int(np.prod([self._values(c).size for c in COORDINATES]))

    def _values(self, name: str) -> np.ndarray:
        if name not in self.ranges:
            return np.zeros(1)
        lo, hi = self.ranges[name]
        n = int(self.steps.get(name, 1))
        return np.array([0.5 * (lo + hi)]) if n == 1 else np.linspace(lo, hi, n)

    def candidates(self) -> np.ndarray:
        """(N, 4) offsets (dx, dy, dz, yaw), x varying slowest: a deterministic order."""
        grids = np.meshgrid(*[self._values(c) for c in COORDINATES], indexing="ij")
        return np.column_stack([g.ravel() for g in grids])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(4,) lower and upper bounds of the offsets (fixed coordinates: their one value)."""
        lo = np.array([self.ranges[c][0] if c in self.ranges else 0.0 for c in COORDINATES])
        hi = np.array([self.ranges[c][1] if c in self.ranges else 0.0 for c in COORDINATES])
        return lo, hi


def workpiece_origin(problem) -> np.ndarray:
    """The origin ``o`` of the workpiece frame in the base frame (m): the yaw pivot."""
    return np.asarray(problem.settings.get("_workpiece_origin", np.zeros(3)), dtype=float)


def moved_task(task, offset, origin):
    """The task moved rigidly by ``offset`` (dx, dy, dz, yaw) about ``origin`` (see module doc)."""
    from ..tasks.points import TaskPoints

    dx, dy, dz, yaw = (float(v) for v in offset)
    R = rotation_about(np.array([0.0, 0.0, 1.0]), yaw)
    o = np.asarray(origin, dtype=float)
    positions = (task.positions - o) @ R.T + o + np.array([dx, dy, dz])
    if task.dwell_points:
        raise ModelError("placement search is for milling paths; dwell points carry their own frames")
    return TaskPoints(positions, task.axes @ R.T, task.refs @ R.T, task.forces @ R.T, task.normals @ R.T,
                      task.segment_times, task.kind, dict(task.data), (), pass_index=task.pass_index)


def _moved_workpiece(workpiece, offset, origin):
    """The workpiece frame carried by the same rigid move as the task (exports write poses in it)."""
    from ..tasks.workpiece import WorkpieceFrame

    dx, dy, dz, yaw = (float(v) for v in offset)
    R = rotation_about(np.array([0.0, 0.0, 1.0]), yaw)
    o = np.asarray(origin, dtype=float)
    W = np.eye(4) if workpiece is None else workpiece.matrix
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = o + np.array([dx, dy, dz]) - R @ o
    return WorkpieceFrame.from_matrix(M @ W)


def moved_problem(problem, offset):
    """``problem`` with its workpiece moved by ``offset``, sharing the compiled CasADi functions."""
    origin = workpiece_origin(problem)
    settings = dict(problem.settings)
    moved = replace(problem, task=moved_task(problem.task, offset, origin), settings=settings,
                    workpiece=_moved_workpiece(problem.workpiece, offset, origin))
    problem.compiled().view_for(moved)   # same functions, runners and caches
    return moved


def reachable_fraction(problem, step_deg: float) -> float:
    """Fraction of points with at least one IK solution within the joint limits on the angle grid."""
    from .ladder import angle_grid, build_ladder

    ladder = build_ladder(problem, angle_grid(math.radians(step_deg)))
    reach = [r["nodes"] > 0 for r in ladder.rejected]
    return float(np.mean(reach))


def evaluate_offsets(problem, offsets, method: str, options: dict) -> list[dict]:
    """One row per offset (see :data:`ROW_FIELDS`): reachability, then the method's checked answer."""
    from .solvers import solve

    step = float(options.get("gamma_step_deg", 1.0))
    rows = []
    for offset in np.atleast_2d(np.asarray(offsets, dtype=float)):
        t0 = time.perf_counter()
        moved = moved_problem(problem, offset)
        row = dict(zip(("dx", "dy", "dz", "yaw"), (float(v) for v in offset)))
        row["reachable_fraction"] = reachable_fraction(moved, step)
        row.update(feasible=False, objective=math.nan, message="")
        if row["reachable_fraction"] < 1.0:
            row["message"] = "unreachable points"
        else:
            try:
                sol = solve(moved, method, **options)
                row["feasible"] = bool(sol.success)
                row["objective"] = float(sol.fun) if sol.success else math.nan
                row["message"] = "" if sol.success else sol.message
            except InfeasibleError as exc:
                row["message"] = str(exc).split(";")[0][:200]
        row["time_s"] = time.perf_counter() - t0
        rows.append(row)
    return rows


# ----------------------------------------------------------------------------------- joint NLP


@dataclass(frozen=True)
class JointResult:
    """The joint NLP's answer: offset (4,), the re-checked Solution on the moved problem, IPOPT stats."""

    offset: np.ndarray
    solution: object
    status: str
    message: str
    start_fun: float


def _moved_parameters(P0: np.ndarray, origin: np.ndarray, z: ca.MX) -> ca.MX:
    """The (PARAM_SIZE, M) parameter matrix of the moved task as a CasADi expression of z."""
    P0T = ca.DM(P0.T)
    c, s = ca.cos(z[3]), ca.sin(z[3])
    R = ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
    o = ca.DM(origin)
    M = P0.shape[0]
    blocks, i = [], 0
    for name, n in _PARAM_LAYOUT:
        part = P0T[i:i + n, :]
        if name == "target":
            shift = ca.repmat(o + z[0:3], 1, M)
            blocks.append(ca.mtimes(R, part - ca.repmat(o, 1, M)) + shift)
        elif n == 3 and name != "force_components":
            blocks.append(ca.mtimes(R, part))
        else:
            blocks.append(ca.MX(part))
        i += n
    return ca.vertcat(*blocks)


def joint_nlp(problem, spec: PlacementSpec, start_offset, start_solution, *, max_iter: int = 300,
              tol: float = 1e-9, objective_scale: float = 1e6) -> JointResult:
    """One IPOPT problem over the swept placement coordinates and every joint angle of the path.

    Same per-point objective and constraints as the path NLP (the problem's compiled function
    mapped over the points, its parameters now an expression of the placement), the same
    smoothness rows, joint limits and the placement ranges as bounds. Starts from the best
    refined candidate (``start_offset``, ``start_solution``); the answer is re-checked on the
    moved problem like any solution.
    """
    from .solvers.common import finish

    comp = problem.compiled()
    M = problem.n_points
    origin = workpiece_origin(problem)
    X = ca.MX.sym("Q", 6, M)
    z = ca.MX.sym("z", 4)
    P = _moved_parameters(comp.parameters, origin, z)
    mapped = comp.point_nlp.map(M, "serial") if M > 1 else comp.point_nlp
    f_row, G = mapped(X, P)
    g_parts, lbg, ubg = [ca.vec(G)], [np.tile(comp.g_lower, M)], [np.tile(comp.g_upper, M)]
    if M > 1:
        from .ladder import transition_bounds

        step = transition_bounds(problem)[:, :6]  # smoothness, and the held configuration
        finite = np.isfinite(step)
        if finite.any():
            D = X[:, 1:] - X[:, :-1]
            g_parts.append(ca.vertcat(*[D[j, k] for k in range(M - 1) for j in range(6) if finite[k, j]]))
            lbg.append(-step[finite])
            ubg.append(step[finite])
    nlp = {"x": ca.vertcat(ca.vec(X), z), "f": objective_scale * ca.sum2(f_row), "g": ca.vertcat(*g_parts)}
    opts = {"print_time": False, "ipopt.sb": "yes", "ipopt.print_level": 0, "ipopt.max_iter": int(max_iter),
            "ipopt.tol": tol, "ipopt.constr_viol_tol": 1e-10, "ipopt.bound_relax_factor": 0.0,
            "ipopt.mu_init": 1e-6}
    serial_casadi_blas()
    solver = ca.nlpsol("placement_nlp", "ipopt", nlp, opts)
    limits = problem.robot.joint_limits
    lo, hi = spec.bounds()
    swept = set(spec.swept)
    start = np.asarray(start_offset, dtype=float)
    zlo = np.array([lo[i] if c in swept else start[i] for i, c in enumerate(COORDINATES)])
    zhi = np.array([hi[i] if c in swept else start[i] for i, c in enumerate(COORDINATES)])
    x0 = np.concatenate([np.asarray(start_solution.q, dtype=float).ravel(), start])
    t0 = time.perf_counter()
    from .solvers.ipopt import hold_wrist_bounds

    qlo, qhi = hold_wrist_bounds(problem, np.asarray(start_solution.q, dtype=float),
                                 np.tile(limits[:, 0], M), np.tile(limits[:, 1], M))
    res = solver(x0=x0, lbx=np.concatenate([qlo, zlo]), ubx=np.concatenate([qhi, zhi]),
                 lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
    elapsed = time.perf_counter() - t0
    stats = solver.stats()
    x = np.array(res["x"]).ravel()
    Q = np.clip(x[:6 * M].reshape(M, 6), limits[:, 0], limits[:, 1])
    offset = np.clip(x[6 * M:], zlo, zhi)
    return_status = stats.get("return_status", "unknown")
    status = {"Solve_Succeeded": "optimal", "Solved_To_Acceptable_Level": "feasible"}.get(return_status,
                                                                                      "solver_failed")
    nit = int(stats["iter_count"]) if "iter_count" in stats else 0
    message = f"joint placement NLP: IPOPT {return_status}" + (f" after {nit} iterations" if nit else "")
    moved = moved_problem(problem, offset)
    sol = finish(moved, "ipopt_placement", Q, status=status, message=message, nit=nit,
                 nfev=int(stats.get("n_call_nlp_f", 0)), timings={"solve": elapsed},
                 options={"max_iter": max_iter, "tol": tol, "objective_scale": objective_scale})
    return JointResult(offset, sol, status, message, float(start_solution.fun))


def check_offset_in_ranges(spec: PlacementSpec, offset, tol: float = 1e-12) -> bool:
    """Whether ``offset`` lies inside the placement ranges (fixed coordinates: at their value)."""
    lo, hi = spec.bounds()
    for i, c in enumerate(COORDINATES):
        if c in spec.swept and not (lo[i] - tol <= offset[i] <= hi[i] + tol):
            return False
    return True


def safe_rows(rows):
    """Rows as plain Python values (JSON/CSV/pickle friendly)."""
    out = []
    for r in rows:
        out.append({k: (bool(v) if isinstance(v, (bool, np.bool_)) else
                        float(v) if isinstance(v, (float, np.floating, int, np.integer)) and k != "feasible"
                        else v) for k, v in r.items()})
    return out


__all__ = ["COORDINATES", "MAX_CANDIDATES", "PlacementSpec", "moved_problem", "moved_task",
           "evaluate_offsets", "joint_nlp", "JointResult", "reachable_fraction", "check_offset_in_ranges"]
