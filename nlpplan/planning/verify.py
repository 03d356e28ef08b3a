"""The numeric re-check every solution passes before it may be called a success.

Per point: task equalities, joint limits, L_a, L_b, custom bounds and the smoothness rows. Per
segment inside a pass: the motion between the points as the controller runs it
(:mod:`nlpplan.planning.motion`): a plan whose straight-line moves flip the wrist, unwind a joint
or leave a bound between the points is not feasible.

A problem with a ``[cell]``: every CL point (:func:`cell_check`) and every motion sample between
points (the motion check's ``collision`` check) must keep the cell's ``clearance_mm`` on every
checked pair (:mod:`nlpplan.cell.screen`: a conservative numpy pre-screen, coal's exact distance
where it cannot decide).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .motion import check_motion
from .problem import REPORT_COLUMNS
from .tolerance import INDEX_RTOL, SMOOTHNESS_TOL, bound_violation, step_excess, within_bounds, within_step

#: Tolerances of the re-check (SI): TCP position m, cutter axis rad, joint angles rad; the
#: index/custom bounds and the smoothness bound follow the shared rule of planning/tolerance.py.
TOLERANCES = {"position": 1e-6, "axis": 1e-6, "joint_limits": 1e-9, "smoothness": SMOOTHNESS_TOL,
              "index": INDEX_RTOL}
#: Points evaluated at once by :func:`check` (each point on its own: the chunks give the whole
#: path's values; the constraint values of only one chunk exist at a time).
CHECK_CHUNK = 20000


def check(problem, Q: np.ndarray, motion=None) -> tuple[dict, bool, float, pd.DataFrame]:
    """Violations by constraint name (SI), feasibility, objective (SI) and per-point table.

    ``motion``: the :class:`~nlpplan.planning.motion.MotionCheck` of ``Q`` if already computed;
    its failed segments are counted as ``motion_segments_failed`` (feasible only at 0).
    """
    comp = problem.compiled()
    Q = np.asarray(Q, dtype=float).reshape(-1, 6)
    M = Q.shape[0]
    values = np.empty((M, 6 + len(REPORT_COLUMNS)))   # the table: q1..q6, then the report columns
    values[:, :6] = Q
    obj = 6 + REPORT_COLUMNS.index("objective")
    n_g = len(comp.g_names)
    g_excess, g_ok, g_finite = np.zeros(n_g), np.ones(n_g, dtype=bool), True
    spin_j = (comp.g_names.index("spin_reference") if problem.spin == "fixed" and problem.task.kind == "polishing"
              else None)
    spin_err = 0.0
    for a in range(0, M, CHECK_CHUNK):  # chunks of points: the constraint values never exist for the whole path
        b = min(M, a + CHECK_CHUNK)
        report, g = comp.evaluate("point_check", Q[a:b], comp.parameter_rows(a, b))
        values[a:b, 6:] = report
        g_finite &= bool(np.all(np.isfinite(g)))
        for j in range(comp.n_eq, n_g):  # equalities are reported below in SI (position, axis)
            lo, hi = comp.g_lower[j], comp.g_upper[j]
            col = g[:, j]
            g_excess[j] = max(g_excess[j], float(np.max(bound_violation(col, lo, hi))))
            # The rule the ladder and PSO screens use (planning/tolerance.py): relative to the
            # bound's and the value's magnitude, so a bound in m or m/N is held as strictly as a
            # dimensionless one, and an equality bound can be met.
            g_ok[j] &= bool(np.all(within_bounds(col, lo, hi)))
        if spin_j is not None:
            spin_err = max(spin_err, float(np.max(np.abs(g[:, spin_j]))))
    f = np.ascontiguousarray(values[:, obj])   # contiguous: the sum below adds in the same order as before
    violations: dict[str, float] = {}
    feasible = bool(np.all(np.isfinite(f)) and g_finite)
    position_err = float(np.max(values[:, 6 + REPORT_COLUMNS.index("position_error")]))
    axis_err = float(np.max(values[:, 6 + REPORT_COLUMNS.index("axis_error")]))
    violations["tcp_position_m"] = position_err
    violations["tool_axis_rad"] = axis_err
    feasible &= position_err <= TOLERANCES["position"] and axis_err <= TOLERANCES["axis"]
    for j, name in enumerate(comp.g_names):
        if j >= comp.n_eq:
            violations[name] = float(g_excess[j])
            feasible &= bool(g_ok[j])
    if spin_j is not None:
        violations["spin_reference"] = spin_err
        feasible &= violations["spin_reference"] <= TOLERANCES["axis"]
    limits = problem.robot.joint_limits
    lim = float(np.max(np.maximum(0.0, np.maximum(limits[:, 0] - Q, Q - limits[:, 1]))))
    violations["joint_limits_rad"] = lim
    feasible &= lim <= TOLERANCES["joint_limits"]
    if Q.shape[0] > 1:
        step = problem.max_joint_step
        delta = np.diff(Q, axis=0)
        violations["smoothness_rad"] = float(np.max(step_excess(delta, step)))
        feasible &= bool(np.all(within_step(delta, step)))
        if motion is None:
            motion = check_motion(problem, Q)
        violations["motion_segments_failed"] = float(len(motion.failed_segments))
        feasible &= motion.ok
    cell = cell_check(problem, Q)
    if cell is not None:
        violations["clearance_m"] = cell.shortfall_m
        feasible &= cell.ok
    table = pd.DataFrame(values, columns=[f"q{j + 1}" for j in range(6)] + list(REPORT_COLUMNS), copy=False)
    fun = float(np.sum(f))
    return violations, bool(feasible), fun, table


@dataclass(frozen=True)
class CellCheck:
    """The cell's clearance at the CL points of a plan: ``points`` where some pair comes closer
    than ``clearance_m``, ``shortfall_m`` the largest ``clearance − distance`` (0: none), and
    ``findings`` one sentence per such point (point, the two bodies, the distance in mm)."""

    clearance_m: float
    points: tuple
    shortfall_m: float
    findings: tuple

    @property
    def ok(self) -> bool:
        return not self.points

    def text(self, most: int = 3) -> str:
        shown = "; ".join(self.findings[:most])
        more = len(self.findings) - most
        return shown + (f" (and {more} more point{'s' if more != 1 else ''})" if more > 0 else "")


_LAST_CELL: list = [None, b"", None]  # the last cell check: (problem weakref, Q bytes, result)


def cell_check(problem, Q: np.ndarray) -> CellCheck | None:
    """The clearance of every CL point of ``Q`` (M, 6) rad, or None for a problem without a cell
    (the last result is remembered, as the motion check's, so finish() words it without a
    second check)."""
    from ..cell.scene import cell_of

    if cell_of(problem) is None:
        return None
    Q = np.asarray(Q, dtype=float).reshape(-1, 6)
    ref, key, result = _LAST_CELL
    if ref is not None and ref() is problem and key == Q.tobytes():
        return result
    from ..cell.screen import clearance_screen

    screen = clearance_screen(problem)
    found = screen.violations(Q)
    bad = np.flatnonzero(found.bad)
    names = point_names(problem) if problem.task.n_points == len(Q) else list(range(len(Q)))
    findings = tuple(f"point {names[k]}: {found.text(k)}, closer than the clearance "
                     f"{screen.clearance * 1e3:g} mm" for k in bad)
    shortfall = float(np.max(screen.clearance - found.distance_m[bad])) if bad.size else 0.0
    result = CellCheck(screen.clearance, tuple(int(k) for k in bad), shortfall, findings)
    _LAST_CELL[:] = [weakref.ref(problem), Q.tobytes(), result]
    return result


def point_names(problem) -> list[int]:
    """The problem's own point numbers (a DP on knots keeps the real indices)."""
    data = problem.task.data
    if "point_index" in data:
        return [int(v) for v in data["point_index"]]
    return list(range(problem.n_points))
