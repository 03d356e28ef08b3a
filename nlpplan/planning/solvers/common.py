"""What every method shares: turning joint angles into a checked :class:`Solution`."""

from __future__ import annotations

import time

import numpy as np

from ...errors import InfeasibleError
from ...model.codegen import seconds_compiling
from ..result import Solution
from ..motion import check_motion, describe_branch_change
from ..verify import cell_check, check


class PhaseClock:
    """Wall time per phase of one method call, with the C compile inside each phase kept apart.

    ``lap(phase)`` closes the interval since the previous lap (or since the clock started): the
    compiler's seconds in it (:func:`~nlpplan.model.codegen.seconds_compiling`, a clock that runs
    only while a compiler does) go to ``timings["compile"]``, the rest to ``timings[phase]``. A
    function compiles on its first use, wherever that is (a screen inside a ladder build, IPOPT's
    blocks inside the NLP build), so each phase reports its own work and "compile" the compile.
    ``borrow(phase, seconds)`` records work done by an earlier call (a shared ladder, a given
    warm start) as that call reported it: its compile, if any, is in that call's own timings.
    """

    def __init__(self):
        self.timings = {"compile": 0.0}
        self._wall, self._compiling = time.perf_counter(), seconds_compiling()

    def lap(self, phase: str) -> None:
        wall, compiling = time.perf_counter(), seconds_compiling()
        spent = compiling - self._compiling
        self.timings[phase] = self.timings.get(phase, 0.0) + max(wall - self._wall - spent, 0.0)
        self.timings["compile"] += spent
        self._wall, self._compiling = wall, compiling

    def borrow(self, phase: str, seconds: float) -> None:
        self.timings[phase] = self.timings.get(phase, 0.0) + seconds


def finish(problem, method: str, Q, *, status: str, message: str, nit: int = 0, nfev: int = 0,
           timings: dict | None = None, options: dict | None = None, warnings=(),
           extra: dict | None = None) -> Solution:
    """Re-check ``Q`` numerically and build the Solution; success needs the check to pass."""
    clock = PhaseClock()  # the first use of point_check & co. compiles them: kept apart
    timings = dict(timings or {})
    if Q is None:
        M = problem.n_points
        Qa = np.full((M, 6), np.nan)
        timings.setdefault("total", sum(timings.values()))
        return Solution(method, Qa, np.full(M, np.nan), float("nan"), False, status, message, nit,
                        nfev, timings, None, {}, dict(options or {}), tuple(warnings), dict(extra or {}))
    Q = np.asarray(Q, dtype=float).reshape(-1, 6)
    warnings = tuple(warnings)
    degenerate = problem.warn_if_degenerate()
    if degenerate and degenerate not in warnings:
        warnings = warnings + (degenerate,)
    violations, feasible, fun, table = check(problem, Q)  # includes the motion check
    motion = check_motion(problem, Q)  # remembered from the re-check: not replayed twice
    warnings = warnings + tuple(w for w in configuration_warnings(problem, Q, motion) if w not in warnings)
    extra = dict(extra or {})
    extra["motion"] = motion
    if len(Q) > 1 and len(Q) == problem.n_points:  # planned segment times: the shared rule at Q
        extra.setdefault("dt", problem.planned_segment_times(Q))
        cutting = ~problem.task.pass_starts()[1:]  # rapids between passes are not timed
        extra.setdefault("planned_cycle_time", float(np.sum(np.asarray(extra["dt"])[cutting])))
    angles = problem.angle_of(Q)
    table.insert(0, "angle", angles)
    table.insert(0, "point", np.arange(len(angles)))
    clock.lap("check")
    timings["check"] = clock.timings["check"]
    timings["compile"] = timings.get("compile", 0.0) + clock.timings["compile"]
    timings.setdefault("total", sum(v for k, v in timings.items() if k != "total"))
    success = status in ("optimal", "feasible") and feasible
    if status in ("optimal", "feasible") and not feasible:
        status = "check_failed"
        cell = cell_check(problem, Q)  # remembered from the re-check
        if cell is not None and not cell.ok:
            message = f"{message}; but the re-check found the cell too close: {cell.text()}"
        elif not motion.ok:
            failed = motion.failed_segments
            more = f" (and {len(failed) - 1} more segments)" if len(failed) > 1 else ""
            message = (f"{message}; but the motion check between the points failed: "
                       f"{motion.failures[0].text(point_names(problem))}{more}")
        else:
            others = {k: v for k, v in violations.items() if k != "motion_segments_failed"}
            worst = max(others, key=others.get)
            message = (f"{message}; but the numeric re-check failed: {worst} violated by "
                       f"{others[worst]:.3g}")
    return Solution(method, Q, angles, fun, success, status, message, nit, nfev, timings, table,
                    violations, dict(options or {}), tuple(warnings), extra)


def point_names(problem) -> list[int]:
    """The problem's own point numbers (a DP on knots keeps the real indices)."""
    data = problem.task.data
    if "point_index" in data:
        return [int(v) for v in data["point_index"]]
    return list(range(problem.n_points))


def configuration_warnings(problem, Q: np.ndarray, motion) -> list[str]:
    """One sentence per place where the plan changes configuration (branch or a joint's turn)."""
    if Q.shape[0] < 2:
        return []
    data = problem.task.data
    index = data["point_index"] if "point_index" in data else None

    def name(k: int) -> int:   # point_names(problem)[k], without a list of every point
        return int(index[k]) if index is not None else k

    starts = problem.task.pass_starts() if problem.task.n_points == Q.shape[0] else np.zeros(len(Q), bool)
    out = []
    b = np.asarray(motion.branches)
    switched = (b[:-1] >= 0) & (b[1:] >= 0) & (b[:-1] != b[1:])
    turned = np.abs(np.diff(Q, axis=0)) >= np.pi
    for k in np.flatnonzero(switched | turned.any(axis=1)):   # only where something changes
        where = (f"at the start of pass {int(problem.task.pass_index[k + 1])} (point {name(k + 1)})"
                 if starts[k + 1] else f"inside a pass, between points {name(k)} and {name(k + 1)}")
        if switched[k]:
            out.append(f"the plan changes configuration {where}: {describe_branch_change(int(b[k]), int(b[k + 1]))}")
        big = np.flatnonzero(turned[k])
        if big.size:
            joints = ", ".join(f"q{j + 1} by {np.degrees(Q[k + 1, j] - Q[k, j]):+.1f}°" for j in big)
            out.append(f"the plan turns a joint by half a revolution or more {where}: {joints}")
    if len(out) > MAX_CONFIGURATION_WARNINGS:
        out = out[:MAX_CONFIGURATION_WARNINGS] + [
            f"(and {len(out) - MAX_CONFIGURATION_WARNINGS} more configuration changes)"]
    return out


#: Configuration-change warnings listed one by one at most; the rest are counted.
MAX_CONFIGURATION_WARNINGS = 5
def needed_feed_override(problem, QA, QB, k: int, block: int = 256) -> float:
    """The largest feed override (≤ 1) at which some posture of ``QA`` can reach some posture of
    ``QB`` on segment k: ``(L_k/v_k) / min_{i,j} max_joint |Δq| / (δ ω)``."""
    QA, QB = np.atleast_2d(QA), np.atleast_2d(QB)
    if QA.size == 0 or QB.size == 0:
        return float("nan")
    shortest = np.inf
    for start in range(0, len(QA), block):
        dt = problem.segment_times_for(QA[start:start + block][:, None, :], QB[None, :, :], k)
        shortest = min(shortest, float(np.min(dt)))
    return float(problem.task.segment_times[k] / shortest)


def feed_override_advice(problem, QA, QB, k: int) -> str:
    """A clause for an infeasible segment: the feed override it would need."""
    need = needed_feed_override(problem, QA, QB, k)
    have = problem.constraints.feed_override_min
    if not np.isfinite(need):
        return "no posture to compare"
    return (f"the segment into point {k + 1} would need a feed override of {need:.3g} or less "
            f"(now [constraints] feed_override_min = {have:g})")


def describe_point(problem, k: int) -> str:
    p = problem.points[k] * 1e3
    data = problem.task.data
    index = int(data["point_index"][k]) if "point_index" in data else k
    return f"point {index} at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) mm"


def unreachable_message(problem, ladder, k: int) -> str:
    """Why point ``k`` has no node: counted in angles of the grid, then in postures (IK branches).

    ``... has no feasible posture at any of the 360 angles tried: 200 out of reach; 160 reachable
    only outside the joint limits (joint 5 [-120, 120]° blocks 90% of the IK branches)``.
    """
    r = ladder.rejected[k]
    G = r["targets"]
    parts = []
    if r["no_ik"]:
        parts.append(f"{r['no_ik']} out of reach (no IK solution)")
    if r["outside_joint_limits"]:
        parts.append(f"{r['outside_joint_limits']} reachable only outside the joint limits"
                     + _blocking_joints(problem, ladder, k))
    rest = G - r["no_ik"] - r["outside_joint_limits"]
    if rest > 0:
        bounds = _bound_texts(problem)
        names = list(problem.compiled().h_names) + [n for n in r if n.startswith("collision: ")]
        broken = [f"{bounds.get(name, name)} ({r[name]})" for name in names if r.get(name)]
        text = (f"{rest} with {r['nodes']} in-limit {'posture' if r['nodes'] == 1 else 'postures'} "
                "(IK branches), none feasible")
        if broken:
            text += ": postures violating " + ", ".join(broken)
        parts.append(text)
    angles = "angle" if G == 1 else f"any of the {G} angles"
    return f"{describe_point(problem, k)} has no feasible posture at {angles} tried: " + "; ".join(parts)


def _bound_texts(problem) -> dict:
    cons = problem.constraints
    out = {"La": f"La <= {cons.La_max:g}", "Lb": f"Lb >= {cons.Lb_min:g}"}
    for c in problem.custom_constraints:
        out[c.name] = c.name
    return out


def _blocking_joints(problem, ladder, k: int) -> str:
    """`` (joint 5 [-120, 120]° blocks 90% of the IK branches)``: the joints whose limits exclude
    the existing IK branches of point ``k`` most often ("" without a closed-form IK)."""
    from ...model.ik import closed_form_branches, flange_targets, has_closed_form

    robot = problem.robot
    if not has_closed_form(robot):
        return ""
    T = problem.target_frames([k], ladder.angles).reshape(-1, 4, 4)
    branches, ok = closed_form_branches(robot, flange_targets(robot, T))
    q = branches[ok]
    if q.shape[0] == 0:
        return ""
    lo, hi = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    two_pi = 2.0 * np.pi
    # some 2π twin of q_j lies in [lo_j, hi_j]
    inside = np.floor((hi - q) / two_pi + 1e-12) >= np.ceil((lo - q) / two_pi - 1e-12)
    blocked = (~inside).mean(axis=0)
    order = [j for j in np.argsort(-blocked, kind="stable") if blocked[j] > 0][:2]
    if not order:
        return ""
    texts = [f"joint {j + 1} [{np.degrees(lo[j]):.0f}, {np.degrees(hi[j]):.0f}]° blocks "
             f"{100 * blocked[j]:.0f}% of the IK branches" for j in order]
    return " (" + "; ".join(texts) + ")"


def raise_if_unreachable(problem, ladder) -> None:
    empty = ladder.empty_points()
    if empty:
        n = len(empty) - 1
        more = f" (and {n} more point{'' if n == 1 else 's'})" if n else ""
        raise InfeasibleError(unreachable_message(problem, ladder, empty[0]) + more)


def grid_ladder(problem, ladder, gamma_step_deg: float, angle_min_deg: float, angle_max_deg: float,
                clock: PhaseClock, reused_phase: str = "shared_ladder"):
    """``(ladder, reused)``: the given ladder (built by another method on the same grid, its build
    time borrowed as ``reused_phase``) or a new one on the ``gamma_step_deg`` grid over
    [angle_min_deg, angle_max_deg) (``clock`` lapped as "build")."""
    import math

    from ..ladder import angle_grid, build_ladder

    if ladder is not None:
        clock.borrow(reused_phase, ladder.build_seconds)
        return ladder, True
    ladder = build_ladder(problem, angle_grid(math.radians(gamma_step_deg), math.radians(angle_min_deg),
                                              math.radians(angle_max_deg)))
    clock.lap("build")
    return ladder, False
