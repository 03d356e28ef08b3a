"""The motion between two points, as a controller runs it, checked sample by sample (issue 12).

A robot told to move linearly from CL point k to k+1 moves the TCP position on the straight line
and turns its orientation by the shortest rotation (slerp), and it follows its inverse kinematics
*continuously from where it is*: at every instant it takes the solution nearest its current
joints. :func:`check_motion` replays that: each segment is sampled at most every
:data:`STEP_MM` mm of TCP travel and :data:`STEP_DEG` degrees of TCP rotation (at least
:data:`MIN_SAMPLES` samples), and at every sample the IK solution nearest the previous sample is
taken among all closed-form branches and their ±2π twins (:func:`nlpplan.model.ik.nearest_solutions`,
the same kinematics every method uses). A segment passes when

* ``unreachable``: every sample has an IK solution;
* ``joint_limits``: the followed joints stay within the limits;
* ``branch_switch`` (``configuration = "hold"`` only): the IK branch (shoulder, elbow, wrist flip)
  never changes along the segment;
* ``jump``: the followed joints are continuous. A step between two samples larger than
  :data:`JUMP_TRIGGER_DEG` is replayed in :data:`REFINE` sub-steps; if one sub-step still holds
  more than half of it, the followed solution is discontinuous there (a flip or a switch the robot
  cannot follow). The refined continuation is kept, so fast but continuous motion near a
  singularity is followed more finely;
* ``joint_speed`` (timed segments): no joint moves more between two samples than
  :data:`SPEED_FACTOR` times what it can at full speed in the time of one sample (segment time /
  samples): a continuous but violent swing near a singularity is not followable either;
* ``La``, ``Lb`` and every custom posture constraint hold at every sample (with the data of
  point k; the shared rule of :mod:`nlpplan.planning.tolerance`);
* ``collision`` (a problem with a ``[cell]``): every sample inside the move keeps the cell's
  ``clearance_mm`` on every checked pair (:mod:`nlpplan.cell.screen`; the end sample is the next
  point's posture, which the ladder screens and the re-check checks as a point);
* ``arrival``: the followed joints arrive at the planned posture of point k+1 within
  :data:`ARRIVAL_TOL` rad — not at one of its ±2π twins, not on another branch.

Segments that end at the start of a pass (:meth:`TaskPoints.pass_starts`) are not checked: between
passes the robot may reconfigure with a joint move.
"""

from __future__ import annotations

import hashlib
import math
import weakref
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..model.ik import branch_of, nearest_of_branches, nearest_solutions, posture_branches
from ..model.pose_error import tcp_poses
from .tolerance import within_bounds

STEP_MM = 1.0  #: largest TCP travel between two samples (mm)
STEP_DEG = 1.0  #: largest TCP rotation between two samples (deg)
MIN_SAMPLES = 2  #: samples per segment at least (the end point is the last sample)
MAX_SAMPLES = 5000  #: samples per segment at most
ARRIVAL_TOL = 1e-6  #: rad: the followed joints must arrive this close to the planned posture
#: A screen (:func:`screen_transitions`) checks the posture bounds every this many samples and
#: stops replaying the moves that crossed one (most screened moves of a 180° turn cross L_a or a
#: custom bound in their first third); the re-check checks them once, after the replay.
SCREEN_FLUSH = 4
JUMP_TRIGGER_DEG = 2.0  #: a joint step between samples above this is replayed finely (deg)
REFINE = 16  #: sub-steps of a replayed sample
SPEED_FACTOR = 2.0  #: a joint step above this many times the full-speed step of a sample fails
#: The re-check replays at most this many moves at once (each move is replayed on its own, so
#: the chunks give the whole replay's result; the peak memory is the chunk's, not the path's).
CHECK_CHUNK = 20000

BRANCH_PARTS = (("shoulder", 4), ("elbow", 2), ("wrist flip", 1))


@dataclass(frozen=True)
class MotionFailure:
    """One failed check on the segment from point ``segment`` to ``segment + 1``."""

    segment: int
    check: str
    fraction: float  # where along the segment it first fails, 0..1
    detail: str
    excess: float = 0.0  # index checks, joint limits: the largest amount beyond the bound along the move (SI)
    side: str = ""  # index checks, joint limits: "lower" or "upper" bound
    joint: int = -1  # joint limits: the joint (0-based) that leaves its range most

    def text(self, point_names=None) -> str:
        a, b = self.segment, self.segment + 1
        if point_names is not None:
            a, b = point_names[a], point_names[b]
        if self.check == "collision":
            worst = (f" (at most {1e3 * self.excess:.3g} mm inside the clearance along the move)"
                     if self.excess > 0 else "")
        elif self.check == "joint_limits":
            worst = f" (at most {math.degrees(self.excess):.3g}° beyond it along the move)" if self.excess > 0 else ""
        else:
            worst = f" (at most {self.excess:.3g} beyond it along the move)" if self.excess > 0 else ""
        return (f"segment {a}→{b}: {self.check} at {100 * self.fraction:.0f}% of the straight-line "
                f"move: {self.detail}{worst}")


@dataclass(frozen=True)
class MotionCheck:
    """The result of :func:`check_motion` on a plan of M points."""

    failures: tuple  # MotionFailure, ordered by segment, then fraction
    samples: np.ndarray  # (M−1,) samples per segment (0: not checked, a pass boundary)
    max_sample_step: np.ndarray  # (M−1,) rad: largest joint step between two samples
    branches: np.ndarray  # (M,) closed-form branch of each planned posture (−1: unknown)

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def failed_segments(self) -> list[int]:
        return sorted({f.segment for f in self.failures})


def describe_branch_change(b0: int, b1: int) -> str:
    """``"wrist flip (q5 changes sign)"``, ``"elbow"``, ... for branch numbers ``b0`` → ``b1``."""
    if b0 < 0 or b1 < 0:
        return "configuration"
    parts = [name + (" (q5 changes sign)" if name == "wrist flip" else "")
             for name, bit in BRANCH_PARTS if (b0 // bit) % 2 != (b1 // bit) % 2]
    return " and ".join(parts) or "configuration"


def interpolate_poses(T0: np.ndarray, T1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Poses (S, 4, 4) at fractions ``t`` (S,): position linear, orientation slerp, from T0 to T1;
    at ``t = 1`` the end pose itself (the next point's posture, not its slerp-rounded copy)."""
    R0 = T0[:, :3, :3]
    rel = Rotation.from_matrix(np.swapaxes(R0, 1, 2) @ T1[:, :3, :3]).as_rotvec()
    out = np.zeros(T0.shape)
    out[:, :3, :3] = R0 @ Rotation.from_rotvec(rel * t[:, None]).as_matrix()
    out[:, :3, 3] = (1.0 - t)[:, None] * T0[:, :3, 3] + t[:, None] * T1[:, :3, 3]
    out[:, 3, 3] = 1.0
    end = t == 1.0
    if end.any():
        out[end] = T1[end]
    return out


def sample_counts(T0: np.ndarray, T1: np.ndarray) -> np.ndarray:
    """Samples per segment from its TCP travel (:data:`STEP_MM`) and rotation (:data:`STEP_DEG`)."""
    travel_mm = 1e3 * np.linalg.norm(T1[:, :3, 3] - T0[:, :3, 3], axis=1)
    rel = Rotation.from_matrix(np.swapaxes(T0[:, :3, :3], 1, 2) @ T1[:, :3, :3])
    turn_deg = np.degrees(np.linalg.norm(rel.as_rotvec(), axis=1))
    n = np.maximum(np.ceil(travel_mm / STEP_MM), np.ceil(turn_deg / STEP_DEG))
    return np.clip(n, MIN_SAMPLES, MAX_SAMPLES).astype(int)


_LAST: list = [None, b"", None]  # the last check: (problem weakref, digest of Q, result)


def _digest(Q: np.ndarray) -> bytes:
    """A 128-bit digest of Q's shape and values: the cache's key without a copy of the plan
    (``Q.tobytes()`` kept ~48 bytes a point alive beside it)."""
    h = hashlib.blake2b(repr(Q.shape).encode(), digest_size=16)
    if Q.size:
        h.update(memoryview(np.ascontiguousarray(Q)).cast("B"))
    return h.digest()


def check_motion(problem, Q: np.ndarray) -> MotionCheck:
    """Replay every segment inside a pass as a linear move followed continuously (module doc).

    The last result is remembered (same problem object, same joint angles), so the re-check and
    the Solution it feeds replay a plan once.
    """
    Q = np.asarray(Q, dtype=float).reshape(-1, 6)
    ref, key, result = _LAST
    digest = _digest(Q)
    if ref is not None and ref() is problem and key == digest:
        return result
    result = _check_motion(problem, Q)
    _LAST[:] = [weakref.ref(problem), digest, result]
    return result


def _check_motion(problem, Q: np.ndarray) -> MotionCheck:
    robot = problem.robot
    M = Q.shape[0]
    all_finite = bool(np.all(np.isfinite(Q)))
    if M < 2:
        return MotionCheck((), np.zeros(0, int), np.zeros(0),
                           branch_of(robot, Q) if all_finite else np.full(M, -1, dtype=int))
    checked = ~problem.task.pass_starts()[1:M] if problem.task.n_points == M else np.ones(M - 1, bool)
    failures: list[MotionFailure] = []
    finite = np.all(np.isfinite(Q[:-1]), axis=1) & np.all(np.isfinite(Q[1:]), axis=1)
    for k in np.nonzero(checked & ~finite)[0]:
        failures.append(MotionFailure(int(k), "unreachable", 0.0, "the plan has no finite posture here"))
    todo = checked & finite
    if problem.task.n_points == M:  # the planned times (variables: the shared rule at Q)
        planned = (problem.planned_segment_times(Q) if getattr(problem, "variable_times", False)
                   else problem.task.segment_times)
        times = np.asarray(planned, dtype=float)
    else:
        times = np.full(M - 1, np.inf)
    samples = np.zeros(M - 1, dtype=int)
    max_step = np.zeros(M - 1)
    branches = np.full(M, -1, dtype=int)   # −1 everywhere when some posture is not finite
    # Chunks of points: memory bounded by the chunk, not the path. One forward and one inverse
    # kinematics of each planned posture give its branch, the moves' end poses and the IK of
    # their last sample (at the end pose itself).
    for a in range(0, M - 1, CHECK_CHUNK):
        b = min(M - 1, a + CHECK_CHUNK)                 # segments [a, b), points [a, b]
        if all_finite:
            T, ik, branch = posture_branches(robot, Q[a:b + 1])
            branches[a:b + 1] = branch
        else:
            T, ik, branch = None, None, branches[a:b + 1]
        s = a + np.nonzero(todo[a:b])[0]
        if not s.size:
            continue
        i = s - a
        replay = replay_moves(problem, Q[s], Q[s + 1], s, times[s], branch[i], branch[i + 1],
                              poses=None if T is None else (T[i], T[i + 1]),
                              end_ik=None if ik is None else (ik[0][i + 1], ik[1][i + 1]))
        samples[s] = replay.samples
        max_step[s] = replay.max_step
        for (move, check), (fraction, detail, excess, side, joint) in replay.first.items():
            failures.append(MotionFailure(int(s[move]), check, fraction, detail, excess, side, joint))
    failures.sort(key=lambda f: (f.segment, f.fraction, f.check))
    return MotionCheck(tuple(failures), samples, max_step, branches)


@dataclass(frozen=True)
class Replay:
    """What :func:`replay_moves` found, move by move (index i of its inputs)."""

    failed: np.ndarray  # (n,) bool: some check failed on move i
    samples: np.ndarray  # (n,) samples of move i
    max_step: np.ndarray  # (n,) rad: largest joint step between two samples
    first: dict  # (i, check) -> [fraction, detail, excess, side] (with ``details`` only)


def screen_transitions(problem, k, QA: np.ndarray, QB: np.ndarray) -> np.ndarray:
    """(n,) bool: the move from ``QA[i]`` to ``QB[i]`` on segment ``k`` (scalar or (n,)) passes the
    motion check — the same replay, samples and rules as :func:`check_motion` (module doc).

    The transition screen of every ladder method (DP, greedy, the conventional plan): a pair of
    nodes whose straight-line move leaves a joint limit, unwinds to a ±360° twin, flips, swings
    or crosses a posture bound between the points is no feasible transition. Segments that end
    at the start of a pass are not checked (True), as in :func:`check_motion`.
    """
    QA = np.asarray(QA, dtype=float).reshape(-1, 6)
    QB = np.asarray(QB, dtype=float).reshape(-1, 6)
    n = QA.shape[0]
    seg = np.broadcast_to(np.asarray(k, dtype=np.intp), (n,)).copy()
    ok = np.ones(n, dtype=bool)
    if n == 0:
        return ok
    starts = problem.task.pass_starts()
    todo = ~starts[seg + 1]
    finite = np.all(np.isfinite(QA), axis=1) & np.all(np.isfinite(QB), axis=1)
    ok[todo & ~finite] = False
    idx = np.nonzero(todo & finite)[0]
    if idx.size == 0:
        return ok
    s = seg[idx]
    if getattr(problem, "variable_times", False):
        times = problem.segment_times_for(QA[idx], QB[idx], s)
    else:
        times = np.asarray(problem.task.segment_times, dtype=float)[s]
    robot = problem.robot
    T0, _, b_start = posture_branches(robot, QA[idx])
    T1, end_ik, b_end = posture_branches(robot, QB[idx])
    replay = replay_moves(problem, QA[idx], QB[idx], s, times, b_start, b_end, details=False,
                          poses=(T0, T1), end_ik=end_ik)
    ok[idx] = ~replay.failed
    return ok


def replay_moves(problem, QA: np.ndarray, QB: np.ndarray, seg: np.ndarray, times: np.ndarray,
                 b_start: np.ndarray, b_end: np.ndarray, *, details: bool = True, poses=None,
                 end_ik=None) -> Replay:
    """Replay the straight-line moves ``QA[i]`` → ``QB[i]`` (segment ``seg[i]``: its data and
    bounds; ``times[i]`` s, inf: untimed) as a controller runs them, every check of the module
    doc. ``b_start``/``b_end``: the closed-form branches of QA and QB (−1: unknown). With
    ``details`` the first failure of each (move, check) is described in words.

    ``poses``: ``(T0, T1)``, the TCP poses of QA and QB if the caller has them; ``end_ik``:
    :func:`~nlpplan.model.ik.closed_form_branches` of the end poses T1 (``(branches, ok)``),
    which the last sample of every move (at T1 itself) then reuses — the same numbers."""
    robot = problem.robot
    n_moves = QA.shape[0]
    T0, T1 = poses if poses is not None else (tcp_poses(robot, QA), tcp_poses(robot, QB))
    n = sample_counts(T0, T1)
    max_step = np.zeros(n_moves)
    per_sample = robot.max_joint_speed[None, :] * (np.asarray(times, dtype=float) / n)[:, None]
    lo, hi = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    hold = problem.constraints.configuration == "hold"
    current = np.array(QA, dtype=float)
    first: dict[tuple[int, str], list] = {}
    failed = np.zeros(n_moves, dtype=bool)

    def note(local: np.ndarray, check: str, fraction: np.ndarray, describe, excess=None, side="",
             joints=None) -> None:
        local = np.asarray(local, dtype=np.intp)
        failed[local] = True
        if not details:
            return
        excess = np.zeros(len(local)) if excess is None else excess
        sides = [side] * len(local) if isinstance(side, str) else side
        joints = [-1] * len(local) if joints is None else joints
        for i, f, d, e, sd, jt in zip(local, fraction, describe(), excess, sides, joints):
            key = (int(i), check)
            if key not in first:
                first[key] = [float(f), d, float(e), sd, int(jt)]
            elif float(e) > first[key][2]:
                first[key][2:5] = [float(e), sd, int(jt)]

    all_q, all_seg, all_frac = [], [], []

    def flush() -> None:
        """The posture bounds (and the cell) at the samples taken since the last flush."""
        if all_q:
            Qs, local, fraction = np.concatenate(all_q), np.concatenate(all_seg), np.concatenate(all_frac)
            all_q.clear(), all_seg.clear(), all_frac.clear()
            _check_indices(problem, Qs, seg, local, fraction, note)
            _check_cell(problem, Qs, local, fraction, note, details)

    for s in range(1, int(n.max()) + 1):
        # a screen (no details) stops replaying a move at its first failure
        active = np.nonzero((s <= n) & ~failed)[0] if not details else np.nonzero(s <= n)[0]
        if active.size == 0:
            break
        t = s / n[active]
        q_new, b_new, ok = _sample_ik(robot, T0, T1, active, t, current[active], end_ik)
        if not ok.all():
            bad = active[~ok]
            note(bad, "unreachable", t[~ok], lambda: ["the TCP pose has no IK solution"] * bad.size)
            q_new[~ok] = current[active][~ok]
        step = np.abs(q_new - current[active])
        big = np.nonzero(np.max(step, axis=1) > math.radians(JUMP_TRIGGER_DEG))[0]
        if big.size:
            rows = active[big]
            t_prev = (s - 1) / n[rows]
            sub = current[rows].copy()
            largest = np.zeros((big.size, 6))
            for m in range(1, REFINE + 1):
                tm = t_prev + (t[big] - t_prev) * m / REFINE
                qm, _, okm = nearest_solutions(robot, interpolate_poses(T0[rows], T1[rows], tm), sub)
                qm[~okm] = sub[~okm]
                largest = np.maximum(largest, np.abs(qm - sub))
                sub = qm
            moving = step[big] > math.radians(JUMP_TRIGGER_DEG)
            jumped = np.max(np.where(moving, largest / np.maximum(step[big], 1e-300), 0.0), axis=1) > 0.5
            q_new[big] = sub
            if jumped.any():
                def jumps():
                    out = []
                    for i in np.nonzero(jumped)[0]:
                        j = int(np.argmax(largest[i]))
                        out.append(f"q{j + 1} jumps {math.degrees(largest[i, j]):.4g}° within "
                                   f"1/{REFINE * n[rows[i]]} of the move (the followed IK solution "
                                   "is discontinuous: a flip or a switch the robot cannot follow)")
                    return out
                note(rows[jumped], "jump", t[big][jumped], jumps)
            step = np.abs(q_new - current[active])
        max_step[active] = np.maximum(max_step[active], step.max(axis=1))
        ratio = step / per_sample[active]
        fast = np.nonzero(np.max(ratio, axis=1) > SPEED_FACTOR)[0]
        if fast.size:
            def swings():
                out = []
                for i in fast:
                    j = int(np.argmax(ratio[i]))
                    out.append(f"q{j + 1} moves {math.degrees(step[i, j]):.3g}° between two samples, "
                               f"{ratio[i, j]:.3g}× what it can at full speed at the programmed feed "
                               "(a wrist swing near a singularity the robot cannot follow)")
                return out
            note(active[fast], "joint_speed", t[fast], swings)
        outside = np.maximum(lo - q_new, q_new - hi)
        beyond = np.nonzero(np.max(outside, axis=1) > 1e-9)[0]
        if beyond.size:
            def leaves():
                out = []
                for i in beyond:
                    j = int(np.argmax(outside[i]))
                    out.append(f"q{j + 1} = {math.degrees(q_new[i, j]):.4g}° leaves "
                               f"[{math.degrees(lo[j]):.4g}, {math.degrees(hi[j]):.4g}]°")
                return out
            worst = np.argmax(outside[beyond], axis=1)
            note(active[beyond], "joint_limits", t[beyond], leaves, np.max(outside[beyond], axis=1),
                 ["upper" if q_new[i, j] > hi[j] else "lower" for i, j in zip(beyond, worst)], worst)
        if hold:
            switched = np.nonzero(ok & (b_new != b_start[active]) & (b_start[active] >= 0))[0]
            if switched.size:
                note(active[switched], "branch_switch", t[switched],
                     lambda: [f"the IK branch changes ({describe_branch_change(int(b_start[active[i]]), int(b_new[i]))})"
                              for i in switched])
        current[active] = q_new
        all_q.append(q_new)
        all_seg.append(active)
        all_frac.append(t)
        if not details and s % SCREEN_FLUSH == 0:  # a screen drops the moves that cross a bound
            flush()
    flush()
    alive = np.flatnonzero(~failed) if not details else np.arange(n_moves)
    _check_arrival(current[alive], QB[alive], b_start[alive], b_end[alive],
                   lambda local, *rest, **kw: note(alive[np.asarray(local)], *rest, **kw))
    return Replay(failed, n, max_step, first)


def _sample_ik(robot, T0, T1, active, t, q_ref, end_ik):
    """The followed IK solutions of the moves ``active`` at fractions ``t`` from ``q_ref``: the
    solution nearest ``q_ref`` at the interpolated pose; at ``t = 1`` (the end pose T1) from the
    end poses' closed-form branches ``end_ik`` when the caller computed them."""
    last = t == 1.0
    if end_ik is None or not last.any():
        return nearest_solutions(robot, interpolate_poses(T0[active], T1[active], t), q_ref)
    q, branch, ok = (np.zeros((active.size, 6)), np.zeros(active.size, dtype=int),
                     np.zeros(active.size, dtype=bool))
    ends = active[last]
    q[last], branch[last], ok[last] = nearest_of_branches(end_ik[0][ends], end_ik[1][ends], q_ref[last])
    inner = ~last
    if inner.any():
        rows = active[inner]
        q[inner], branch[inner], ok[inner] = nearest_solutions(
            robot, interpolate_poses(T0[rows], T1[rows], t[inner]), q_ref[inner])
    return q, branch, ok


def _check_indices(problem, Qs, seg, local, fraction, note) -> None:
    """L_a, L_b and the custom posture constraints at every sample (data of the segment's start)."""
    comp = problem.compiled()
    at = seg[local]
    if problem.task.n_points > int(seg.max()):   # the rows of the segments' span only (chunks of a long path)
        lo, hi = int(at.min()), int(at.max()) + 1
        _, h = comp.evaluate("point_screen", Qs, comp.parameter_rows(lo, hi), rows=at - lo)
    else:
        _, h = comp.evaluate("point_screen", Qs, comp.parameter_rows(0, 1), rows=np.zeros(len(local), dtype=np.intp))
    for j, name in enumerate(comp.h_names):
        lo_b, hi_b = comp.h_lower[j], comp.h_upper[j]
        col = h[:, j]
        bad = ~within_bounds(col, lo_b, hi_b)
        if not bad.any():
            continue
        idx = np.nonzero(bad)[0]
        order = idx[np.lexsort((fraction[idx], local[idx]))]
        below = col[order] < lo_b
        excess = np.where(below, lo_b - col[order], col[order] - hi_b)
        lower = bool(below[0])
        bound = f">= {lo_b:.6g}" if lower else f"<= {hi_b:.6g}"
        note(local[order], name, fraction[order],
             lambda: [f"{name} = {col[i]:.6g} along the move, beyond the bound {name} {bound} by "
                      f"{abs(e):.3g}" for i, e in zip(order, excess)], excess, "lower" if lower else "upper")


def _check_arrival(q_end, q_plan, b_start, b_plan, note) -> None:
    diff = q_end - q_plan
    off = np.max(np.abs(diff), axis=1) > ARRIVAL_TOL
    for i in np.nonzero(off)[0]:
        turns = np.round(diff[i] / (2 * np.pi))
        rest = diff[i] - 2 * np.pi * turns
        if np.max(np.abs(rest)) <= ARRIVAL_TOL:
            names = ", ".join(f"q{j + 1} at {math.degrees(q_end[i, j]):.4g}° instead of "
                              f"{math.degrees(q_plan[i, j]):.4g}° ({360 * turns[j]:+.0f}°)"
                              for j in np.nonzero(turns)[0])
            note(np.array([i]), "arrival", np.array([1.0]),
                 lambda: [f"the robot arrives at a ±360° twin of the planned posture: {names}"])
        else:
            j = int(np.argmax(np.abs(rest)))
            what = describe_branch_change(int(b_start[i]), int(b_plan[i]))
            note(np.array([i]), "arrival", np.array([1.0]),
                 lambda: [f"the robot arrives on another IK solution than planned ({what}; q{j + 1} at "
                          f"{math.degrees(q_end[i, j]):.4g}° instead of {math.degrees(q_plan[i, j]):.4g}°)"])


def _check_cell(problem, Qs, local, fraction, note, details: bool = True) -> None:
    """The cell's clearance at every sample inside the moves (``fraction`` < 1), a problem with
    a ``[cell]`` only: the closest pair and its distance where a sample comes too close (a screen,
    ``details`` False, takes the verdict only: no exact distance where a collision is certain)."""
    from ..cell.scene import cell_of

    if cell_of(problem) is None:
        return
    from ..cell.screen import clearance_screen

    inside = np.flatnonzero(fraction < 1.0)
    if inside.size == 0:
        return
    screen = clearance_screen(problem)
    found = screen.violations(Qs[inside], exact=details)
    bad = np.flatnonzero(found.bad)
    if bad.size == 0:
        return
    order = bad[np.lexsort((fraction[inside][bad], local[inside][bad]))]
    limit = screen.clearance * 1e3
    note(local[inside][order], "collision", fraction[inside][order],
         lambda: [f"{found.text(i)}, closer than the clearance {limit:g} mm" for i in order],
         screen.clearance - found.distance_m[order])
