"""The ladder graph of seed 001 §4.3: IK nodes over a grid of the redundant angle, per point.

For every point k and every grid angle θ (γ for milling, α for polishing) the target TCP pose
is solved in closed form; every IK branch and every ±2π twin within the joint limits is its own
node ("rung"). Each node is evaluated with the problem's compiled screen function (objective,
L_a, L_b, custom constraints) and infeasible nodes are dropped (cost ∞ in the paper's words).
The DP, greedy, grid and PSO methods all work on these nodes.

A problem with a ``[cell]``: every node the posture bounds accept is also screened for collision
(:mod:`nlpplan.cell.screen`, the re-check's own rule: closer than ``clearance_mm`` on a checked
pair is infeasible); a rejected node counts under ``"collision: <body> × <body>"`` (its closest
pair), which is also the optimisation map's reason of a cell whose best node collides.
"""

from __future__ import annotations

import itertools
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .. import progress
from ..cores import resolve_threads
from ..errors import ModelError
from ..model.ik import closed_form_branches, flange_targets, has_closed_form, in_range_twins
from .tolerance import within_bounds

TWO_PI = 2.0 * np.pi
#: Largest joint step between two points of one pass with ``configuration = "hold"`` (rad): a
#: ±2π twin differs by more, so holding the configuration never unwinds a joint.
HOLD_MAX_STEP = np.pi


@dataclass(frozen=True)
class Layer:
    """Feasible nodes of one point: ``q`` (N, 6), ``angle_index`` (N,), ``cost`` (N,) SI.

    ``branch`` (N,): the closed-form IK branch of each node (−1: unknown, no closed form).
    :func:`build_ladder` stores ``angle_index`` as int32 and ``branch`` as int8 (72 bytes a node).
    """

    q: np.ndarray
    angle_index: np.ndarray
    cost: np.ndarray
    branch: np.ndarray | None = None

    def __post_init__(self):
        if self.branch is None:
            object.__setattr__(self, "branch", np.full(self.q.shape[0], -1, dtype=int))

    @property
    def states(self) -> np.ndarray:
        """(N, 7): ``q`` with the branch as a seventh coordinate, what the transitions of
        :func:`transition_bounds` compare. Built on each access (not stored: at 10,000 points
        x 360 angles the copy would be 0.7 GB); take it once per use."""
        return np.column_stack([self.q, self.branch.astype(float)])

    @property
    def size(self) -> int:
        return int(self.cost.shape[0])


@dataclass(frozen=True)
class Ladder:
    """Nodes of every point plus why the others were rejected (for infeasibility reports)."""

    angles: np.ndarray  # (G,) rad
    layers: list
    rejected: list  # per point: dict reason -> count
    n_evaluations: int
    build_seconds: float = 0.0  # wall time of build_ladder (reused ladders report it honestly)
    cells: "CellMap | None" = None  # per (point, angle) cell: best cost or why infeasible
    cell_screened: bool = False  # the nodes were screened against the problem's [cell]

    def empty_points(self) -> list[int]:
        return [k for k, layer in enumerate(self.layers) if layer.size == 0]


#: Reason codes of :class:`CellMap` (constraint j of ``h_names`` is ``FIRST_CONSTRAINT + j``).
FEASIBLE, UNREACHABLE, JOINT_LIMITS, NON_FINITE, FIRST_CONSTRAINT = 0, 1, 2, 3, 4
#: Largest map the ladder records (points x angles): bigger ladders are subsampled evenly.
MAP_MAX_POINTS, MAP_MAX_ANGLES = 120, 360


@dataclass(frozen=True)
class CellMap:
    """The optimisation map recorded while the ladder is built (no second evaluation).

    ``points`` (P,) point indices and ``angle_index`` (A,) grid indices of the recorded cells
    (every point and angle when the ladder is small, an even subsample otherwise); ``cost``
    (P, A) the best feasible node's objective (SI; NaN when infeasible); ``reason`` (P, A) int:
    :data:`FEASIBLE`, :data:`UNREACHABLE` (no IK), :data:`JOINT_LIMITS` (IK only outside the
    limits), :data:`NON_FINITE` (objective not finite), or ``FIRST_CONSTRAINT + j`` for the
    posture constraint j (``h_names``: L_a, L_b, custom..., then with a ``[cell]`` one
    ``"collision: link_4 × fixture"`` per checked pair). An infeasible cell with several IK
    nodes takes the first violated constraint of the node that violates the fewest (the collision
    screen runs on the nodes every other bound accepts, so a node that also breaks a bound is
    counted under that bound).
    """

    points: np.ndarray
    angle_index: np.ndarray
    cost: np.ndarray
    reason: np.ndarray
    names: tuple

    def reason_name(self, code: int) -> str:
        fixed = {FEASIBLE: "feasible", UNREACHABLE: "unreachable", JOINT_LIMITS: "joint limits",
                 NON_FINITE: "non-finite objective"}
        return fixed.get(int(code)) or self.names[int(code) - FIRST_CONSTRAINT]


def _subsample(n: int, most: int) -> np.ndarray:
    if n <= most:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, most)).astype(int))


def ik_nodes(robot, T_tcp: np.ndarray, *, with_branch: bool = False):
    """All in-limit IK configurations for many targets ``T_tcp`` (N, 4, 4).

    Returns ``q`` (n, 6), ``target`` (n,) index of the target each node reaches, and counts of
    targets (N,) that had an analytic solution before the joint limits (for diagnostics); with
    ``with_branch`` also ``branch`` (n,): the closed-form branch number of each node (−1 for
    robots without a closed form).
    """
    T_tcp = np.asarray(T_tcp, dtype=float).reshape(-1, 4, 4)
    if not has_closed_form(robot):
        qs, targets = [], []
        for i, T in enumerate(T_tcp):
            for q in robot.ik(T):
                qs.append(q)
                targets.append(i)
        reach = np.bincount(np.asarray(targets, dtype=int), minlength=len(T_tcp)) if targets else \
            np.zeros(len(T_tcp), int)
        out = (np.array(qs).reshape(-1, 6), np.asarray(targets, dtype=int), reach)
        return out + (np.full(len(qs), -1, dtype=int),) if with_branch else out
    branches, ok = closed_form_branches(robot, flange_targets(robot, T_tcp))
    reach = ok.sum(axis=1)
    owner, branch = np.nonzero(ok)  # row-major order: target, then branch
    rows, source = in_range_twins(branches[ok], robot.joint_limits)
    out = (rows, owner[source], reach)
    return out + (branch[source],) if with_branch else out


#: Least chunks per thread of a threaded ladder build (:func:`build_ladder`): the IK of the next
#: chunks runs while the current one is screened, so the first chunk's IK is the only wait.
CHUNKS_PER_THREAD = 4


def build_ladder(problem, angles: np.ndarray, *, points=None, spin: float = 0.0,
                 chunk_targets: int = 20000, threads: int | None = None, cell: bool = True) -> Ladder:
    """Nodes of ``points`` (default all) over the angle grid ``angles`` (G,) rad.

    The points are taken in chunks of about ``chunk_targets`` targets (bounded memory), and with
    several threads in at least :data:`CHUNKS_PER_THREAD` chunks per thread (a short ladder, e.g.
    the 101 knots of a 10,000-point path at 1°, is otherwise two chunks whose first IK nobody
    overlaps: 0.33 s against 0.25 s in eight chunks, 2 cores). With
    ``threads`` > 1 (default: the calling method's ``threads`` option, :mod:`nlpplan.cores`, else
    every core) the closed-form IK of the next chunks runs in worker threads while the screen of
    the current one is evaluated (itself mapped over the threads); the chunks are independent
    and taken in order, so the ladder is the same, bit for bit, as a serial build.
    ``cell``: screen the nodes against the problem's ``[cell]`` (if it has one; module doc).
    """
    t0 = time.perf_counter()
    comp = problem.compiled()
    robot = problem.robot
    angles = np.asarray(angles, dtype=float)
    points = np.arange(problem.n_points) if points is None else np.asarray(points)
    G = angles.size
    per_chunk = max(1, chunk_targets // max(G, 1))
    count = resolve_threads(threads)
    if count > 1 and has_closed_form(robot):
        per_chunk = min(per_chunk, max(1, -(-len(points) // (CHUNKS_PER_THREAD * count))))
    layers, rejected = [None] * len(points), [None] * len(points)
    n_eval = 0
    map_rows = _subsample(len(points), MAP_MAX_POINTS)
    map_cols = _subsample(G, MAP_MAX_ANGLES)
    row_of = np.full(len(points), -1)
    row_of[map_rows] = np.arange(map_rows.size)
    col_of = np.full(G, -1)
    col_of[map_cols] = np.arange(map_cols.size)
    cell_cost = np.full((map_rows.size, map_cols.size), np.inf)
    cell_key = np.full((map_rows.size, map_cols.size), np.iinfo(np.int64).max)
    cell_reach = np.zeros((map_rows.size, map_cols.size), dtype=bool)
    screen = cell_screen(problem) if cell else None
    names = tuple(comp.h_names) + screen_names(screen, len(comp.h_names))
    # The numeric IK (robots without a closed form) calls CasADi functions: not from threads.
    chunks = _chunk_nodes(problem, points, angles, spin, per_chunk, count if has_closed_form(robot) else 1)
    for start, (q, target, reach, branch) in chunks:
        progress.update("IK and indices of the ladder nodes", start, len(points))
        block = points[start:start + per_chunk]
        point_of = target // G
        angle_idx = (target % G).astype(np.int32)  # compact: 13 M nodes at 10,000 points x 1°
        branch = branch.astype(np.int8)
        if q.shape[0]:
            f, h = comp.evaluate("point_screen", q, comp.parameters, rows=block[point_of])
            n_eval += q.shape[0]
            f = f[:, 0]
            inside = within_bounds(h, comp.h_lower, comp.h_upper)  # (nodes, constraints), once
            ok = inside.all(axis=1) & np.isfinite(f)  # rows_within_bounds
            hit = None
            if screen is not None:
                hit, ok = _screen_cell(screen, q, ok, target, branch, len(comp.h_names))
        else:
            f = np.zeros(0)
            inside = np.zeros((0, len(comp.h_names)), dtype=bool)
            ok = np.zeros(0, dtype=bool)
            hit = None
        _record_cells(start, block.size, point_of, angle_idx, f, inside, ok, reach, G, row_of, col_of,
                      cell_cost, cell_key, cell_reach, hit)
        _block_layers(start, block.size, G, q, point_of, angle_idx, f, inside, ok, reach, branch, names,
                      layers, rejected, hit)
    progress.update("IK and indices of the ladder nodes", len(points), len(points))
    reason = np.where(np.isfinite(cell_cost), FEASIBLE,
                      np.where(cell_key < np.iinfo(np.int64).max, cell_key % 256,
                               np.where(cell_reach, JOINT_LIMITS, UNREACHABLE))).astype(np.int16)
    cells = CellMap(np.asarray(points)[map_rows], map_cols, np.where(np.isfinite(cell_cost), cell_cost, np.nan),
                    reason, names)
    return Ladder(angles, layers, rejected, n_eval, time.perf_counter() - t0, cells, screen is not None)


#: Reason codes the map can hold (``cell_key % 256``): pairs beyond them share one last column.
MAX_REASONS = 256


def cell_screen(problem):
    """The problem's clearance screen, or None without a ``[cell]``."""
    from ..cell.scene import cell_of

    if cell_of(problem) is None:
        return None
    from ..cell.screen import clearance_screen

    return clearance_screen(problem)


def _columns(screen, n_h: int) -> tuple[np.ndarray, tuple]:
    """The column of each checked pair after the ``n_h`` posture constraints, and their names."""
    room = MAX_REASONS - FIRST_CONSTRAINT - n_h
    P = len(screen.names)
    if P <= room:
        return np.arange(P), tuple(screen.names)
    column = np.minimum(np.arange(P), room - 1)
    return column, tuple(screen.names[:room - 1]) + (f"collision: one of {P - room + 1} more pairs",)


def screen_names(screen, n_h: int) -> tuple:
    """The reason names the cell adds after ``n_h`` posture constraints (one per checked pair)."""
    return _columns(screen, n_h)[1] if screen is not None else ()


def _screen_cell(screen, q, ok, target, branch, n_h: int):
    """``(hit, ok)``: per node the reason column (after the ``n_h`` posture constraints, −1: none)
    of the pair it collides on, and ``ok`` without the colliding nodes; only the nodes every other
    bound accepts are screened, and of the ±2π twins of one IK branch of one target (the same
    posture: the same frames) only one."""
    column, _ = _columns(screen, n_h)
    hit_column = np.full(q.shape[0], -1, dtype=np.int16)
    todo = np.flatnonzero(ok)
    if todo.size:
        if target is not None and branch is not None and np.all(branch[todo] >= 0):
            key = target[todo].astype(np.int64) * 256 + branch[todo].astype(np.int64)
            _, first, back = np.unique(key, return_index=True, return_inverse=True)
            found = screen.violations(q[todo[first]], exact=False)
            bad, pair = found.bad[back], found.pair[back]
        else:
            found = screen.violations(q[todo], exact=False)
            bad, pair = found.bad, found.pair
        hit = todo[bad]
        hit_column[hit] = column[pair[bad]]
        ok = ok.copy()
        ok[hit] = False
    return hit_column, ok


def _chunk_nodes(problem, points, angles, spin, per_chunk: int, threads: int):
    """``(start, ik_nodes(...))`` of every chunk of ``points``, in order; with ``threads`` > 1
    computed ahead in worker threads (at most ``threads`` chunks in flight: bounded memory)."""
    def nodes(start):
        T = problem.target_frames(points[start:start + per_chunk], angles, spin=spin).reshape(-1, 4, 4)
        return ik_nodes(problem.robot, T, with_branch=True)

    starts = iter(range(0, len(points), per_chunk))
    if threads <= 1:
        for start in starts:
            yield start, nodes(start)
        return
    with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="nlpplan-ik") as pool:
        pending = deque((s, pool.submit(nodes, s)) for s in itertools.islice(starts, threads))
        try:
            while pending:
                start, future = pending.popleft()
                following = next(starts, None)
                if following is not None:
                    pending.append((following, pool.submit(nodes, following)))
                yield start, future.result()
        finally:
            for _, future in pending:
                future.cancel()


def _block_layers(start, n_block, G, q, point_of, angle_idx, f, inside, ok, reach, branch, names,
                  layers, rejected, hit=None) -> None:
    """The layers and rejection counts of one chunk of points (``point_of`` is non-decreasing:
    the nodes of one point are one slice, so no per-point mask over the chunk is needed)."""
    bounds = np.searchsorted(point_of, np.arange(n_block + 1))
    reach = reach.reshape(n_block, G)
    no_ik = np.sum(reach == 0, axis=1)
    # targets with an IK solution but no in-limit node
    has_node = np.zeros((n_block, G), dtype=bool)
    has_node[point_of, angle_idx] = True
    outside = np.sum((reach > 0) & ~has_node, axis=1)
    nodes = np.diff(bounds)
    feasible = np.diff(np.concatenate(([0], np.cumsum(ok, dtype=np.int64)))[bounds])
    violated = ~inside
    running = np.concatenate((np.zeros((1, violated.shape[1]), np.int64), np.cumsum(violated, axis=0)))
    per_constraint = np.diff(running[bounds], axis=0)
    if len(names) > per_constraint.shape[1]:   # the cell's pairs: counted from the hit columns
        counts = np.zeros((n_block, len(names) - per_constraint.shape[1]), dtype=np.int64)
        if hit is not None:
            at = np.flatnonzero(hit >= 0)
            np.add.at(counts, (point_of[at], hit[at].astype(np.intp)), 1)
        per_constraint = np.hstack([per_constraint, counts])
    for local in range(n_block):
        a, b = bounds[local], bounds[local + 1]
        keep = ok[a:b]
        layers[start + local] = Layer(q[a:b][keep], angle_idx[a:b][keep], f[a:b][keep], branch[a:b][keep])
        reasons = {"targets": G, "no_ik": int(no_ik[local]), "outside_joint_limits": int(outside[local]),
                   "nodes": int(nodes[local]), "feasible_nodes": int(feasible[local])}
        for j, name in enumerate(names):
            reasons[name] = int(per_constraint[local, j])
        rejected[start + local] = reasons


def _record_cells(start, n_block, point_of, angle_idx, f, inside, ok, reach, G, row_of, col_of,
                  cell_cost, cell_key, cell_reach, hit=None) -> None:
    """Fold one chunk's nodes into the recorded map cells (vectorised)."""
    rows = row_of[start:start + n_block]
    # reachability of every target of the block (a target is one (point, angle) pair)
    t_point = np.repeat(np.arange(n_block), G)
    t_angle = np.tile(np.arange(G), n_block)
    r, c = rows[t_point], col_of[t_angle]
    keep = (r >= 0) & (c >= 0)
    cell_reach[r[keep], c[keep]] |= reach[keep] > 0
    if point_of.size == 0:
        return
    r, c = rows[point_of], col_of[angle_idx]
    keep = (r >= 0) & (c >= 0)
    if not keep.any():
        return
    r, c, fk, okk = r[keep], c[keep], f[keep], ok[keep]
    np.minimum.at(cell_cost, (r[okk], c[okk]), fk[okk])
    bad = ~inside[keep]  # the node screen's own rule
    first = np.where(bad.any(axis=1), FIRST_CONSTRAINT + np.argmax(bad, axis=1), NON_FINITE)
    count = bad.sum(axis=1).astype(np.int64)
    if hit is not None:   # a colliding node broke no other bound (only those are screened): one violation
        hk = hit[keep]
        collided = hk >= 0
        first = np.where(collided, FIRST_CONSTRAINT + bad.shape[1] + hk, first)
        count = np.where(collided, 1, count)
    key = count * 256 + first
    np.minimum.at(cell_key, (r[~okk], c[~okk]), key[~okk])


#: Rounds of motion screening a ladder method runs at most: each round screens, with the motion
#: check, the transitions of the segments where the last plan's moves failed, and plans again.
MOTION_ROUNDS = 8


def screening_note(segments: int, rounds: int) -> str:
    """The clause a ladder method's message adds when it screened transitions."""
    return (f", the transitions of {segments} segment{'s' if segments != 1 else ''} screened with the "
            f"motion check between the points ({rounds} re-run{'s' if rounds != 1 else ''})")


def transition_bounds(problem) -> np.ndarray:
    """(M−1, 7) bounds on ``|state_{k+1} − state_k|`` per segment: joints (rad), then branch.

    The smoothness bound ``δ ω_max Δt`` on the six joints. With ``configuration = "hold"``, inside
    a pass (not where the next point starts a pass) every joint also moves less than
    :data:`HOLD_MAX_STEP` (π: no ±2π twin, no unwinding) and the branch may not change (bound 0.5
    on the branch number, which changes by ≥ 1). ``inf`` = unbounded.
    """
    steps = problem.max_joint_step
    M1 = steps.shape[0]
    out = np.full((M1, 7), np.inf)
    out[:, :6] = steps
    if problem.constraints.configuration == "hold" and M1:
        inside = ~problem.task.pass_starts()[1:]
        out[inside, :6] = np.minimum(out[inside, :6], HOLD_MAX_STEP)
        out[inside, 6] = 0.5
    return out


def angle_grid(step: float, lower: float = -np.pi, upper: float = np.pi) -> np.ndarray:
    """Grid over [lower, upper) with spacing ``step`` (rad), aligned on multiples of the step."""
    if not step > 0:
        raise ModelError(f"angle step must be > 0 rad, got {step}")
    if not upper > lower:
        raise ModelError(f"angle range needs lower < upper, got [{lower}, {upper}] rad")
    n = max(1, int(round((upper - lower) / step)))
    return lower + step * np.arange(n)
