"""Today's DP recursion (nlpplan 2026-12-15, before issue 20), kept verbatim as the reference.

``tests/test_dp_recursion.py`` checks that the windowed recursion of
:mod:`nlpplan.planning.solvers.dp` returns exactly these arrays (values, successors, motions,
tie decisions). Only the names changed (``reference_*``), ``reference_run_dp(full=True)`` also returns the
successors and W, and its k-d tree cache is off (it was keyed by ``id`` of ``Layer.states``, which
is now built on each access; the cache never changed an answer). Do not "fix" anything here.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from nlpplan import progress
from nlpplan.errors import InfeasibleError
from nlpplan.planning.ladder import transition_bounds
from nlpplan.planning.solvers.dp import TIE_RTOL, pick_start
from nlpplan.planning.tolerance import SMOOTHNESS_TOL, within_step


def reference_feasible_pairs(QA: np.ndarray, QB: np.ndarray, step: np.ndarray,
                   trees: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """All (i, j) with ``|QB[j] − QA[i]| <= step`` elementwise (inf entries: unbounded joints).

    ``trees`` (optional) caches the k-d trees by (layer, binding joints, scale): along a path with
    equal segments the tree of one layer serves two consecutive segments.
    """
    finite = reference_binding_joints(QA, QB, step)
    if not finite.any():
        i, j = np.meshgrid(np.arange(len(QA)), np.arange(len(QB)), indexing="ij")
        return i.ravel(), j.ravel()
    scale = step[finite]
    if np.any(scale <= 0):
        raise InfeasibleError("a smoothness bound of 0 rad leaves no feasible transition")
    tree_a = reference_tree(QA, finite, scale, trees)
    tree_b = reference_tree(QB, finite, scale, trees)
    # Search radius in scaled units covers the shared tolerance; every pair is then re-checked.
    radius = 1.0 + 2.0 * SMOOTHNESS_TOL / float(np.min(scale))
    pairs = tree_a.sparse_distance_matrix(tree_b, radius, p=np.inf, output_type="ndarray")
    i, j = pairs["i"].astype(np.int64), pairs["j"].astype(np.int64)
    exact = np.all(within_step(QB[j][:, finite] - QA[i][:, finite], scale), axis=1)
    i, j = i[exact], j[exact]
    order = np.lexsort((j, i))  # deterministic order, independent of the tree's traversal
    return i[order], j[order]


def reference_tree(Q: np.ndarray, finite: np.ndarray, scale: np.ndarray, trees: dict | None) -> cKDTree:
    if trees is None:
        return cKDTree(Q[:, finite] / scale)
    key = (id(Q), finite.tobytes(), scale.tobytes())
    if key not in trees:
        trees[key] = cKDTree(Q[:, finite] / scale)
    return trees[key]


def reference_binding_joints(QA, QB, step) -> np.ndarray:
    """Joints whose bound can exclude a pair (finite and below the joint's spread)."""
    if len(QA) == 0 or len(QB) == 0:
        return np.isfinite(step)
    spread = np.maximum(QA.max(axis=0), QB.max(axis=0)) - np.minimum(QA.min(axis=0), QB.min(axis=0))
    return np.isfinite(step) & (step < spread)


def reference_best_successor(QA, QB, V_next, step, trees: dict | None = None):
    """For each node of A: the smallest ``V_next`` over feasible successors and its index."""
    n = len(QA)
    best = np.full(n, np.inf)
    arg = np.full(n, -1, dtype=np.int64)
    if n == 0 or len(QB) == 0:
        return best, arg
    if not reference_binding_joints(QA, QB, step).any():
        j = int(np.argmin(V_next))  # every pair is feasible
        best[:] = V_next[j]
        arg[:] = j
        return best, arg
    if reference_mostly_feasible(QA, QB, step):
        return reference_sweep_successor(QA, QB, V_next, step)
    i, j = reference_feasible_pairs(QA, QB, step, trees)
    if i.size == 0:
        return best, arg
    return reference_best_per_row(i, j, V_next[j], best, arg)


def reference_break_ties(QA, QB, V_next, W_next, step, best, arg, *, tie_rtol: float = TIE_RTOL,
               pair_budget: int = 2_000_000):
    """Among the successors tied with the best (``V_next <= best + tie_rtol·|best|``), the one with
    the least ``W_next + Σ_j |q_j − q_i|`` (joint columns only). Returns (arg, W of each node of A).
    """
    n = len(QA)
    W = np.full(n, np.inf)
    rows = np.nonzero(arg >= 0)[0]
    if rows.size == 0:
        return arg, W
    order = np.lexsort((np.arange(len(QB)), V_next))
    Vs = V_next[order]
    lo = np.searchsorted(Vs, best[rows], side="left")
    hi = np.searchsorted(Vs, best[rows] + tie_rtol * np.abs(best[rows]), side="right")
    hi = np.maximum(hi, lo + 1)
    finite = np.isfinite(step)
    arg = arg.copy()
    width = int(np.max(hi - lo))
    chunk = max(1, pair_budget // max(width, 1))
    for start in range(0, rows.size, chunk):
        r = rows[start:start + chunk]
        l, h = lo[start:start + chunk], hi[start:start + chunk]
        L = int(np.max(h - l))
        idx = l[:, None] + np.arange(L)[None, :]
        valid = idx < h[:, None]
        cand = order[np.minimum(idx, len(order) - 1)]
        diff = QB[cand] - QA[r][:, None, :]
        feas = valid & np.all(within_step(diff[:, :, finite], step[finite]), axis=2)
        score = np.where(feas, W_next[cand] + np.sum(np.abs(diff[:, :, :6]), axis=2), np.inf)
        pick = np.argmin(score, axis=1)
        arg[r] = cand[np.arange(r.size), pick]
        W[r] = score[np.arange(r.size), pick]
    return arg, W


def reference_mostly_feasible(QA, QB, step, sample: int = 16, threshold: float = 0.05) -> bool:
    """Whether a loose bound admits a large share of all pairs (estimated on a fixed sample)."""
    if len(QA) * len(QB) < 4096:
        return False
    idx = np.linspace(0, len(QA) - 1, min(sample, len(QA))).astype(int)
    finite = np.isfinite(step)
    ok = np.all(within_step(QB[None, :, finite] - QA[idx][:, None, finite], step[finite]), axis=2)
    return float(ok.mean()) > threshold


def reference_sweep_successor(QA, QB, V_next, step, block: int = 64):
    """Exact best successors when most pairs are feasible: scan B in (V, index) order.

    Each node of A takes the first feasible node of B in ascending ``V_next`` (ties: smaller
    index), the same answer as the pair search, in O(|A| · blocks) time and O(|A| · block) memory.
    """
    n = len(QA)
    best = np.full(n, np.inf)
    arg = np.full(n, -1, dtype=np.int64)
    finite = np.isfinite(step)
    order = np.lexsort((np.arange(len(QB)), V_next))
    order = order[np.isfinite(V_next[order])]
    pending = np.arange(n)
    A = QA[:, finite]
    bound = step[finite]
    for start in range(0, order.size, block):
        if pending.size == 0:
            break
        cand = order[start:start + block]
        ok = np.all(within_step(QB[cand][None, :, finite] - A[pending][:, None, :], bound), axis=2)
        hit = ok.any(axis=1)
        if hit.any():
            first = np.argmax(ok[hit], axis=1)
            rows = pending[hit]
            arg[rows] = cand[first]
            best[rows] = V_next[cand[first]]
            pending = pending[~hit]
    return best, arg


def reference_best_successor_timed(problem, k: int, QA, QB, V_next, trees: dict | None = None, block: int = 128,
                         step=None):
    """Best successors when the segment time is a variable (``problem.variable_times``).

    The transition i → j costs ``time_weight · Δt(i, j)`` with the shared rule
    ``Δt = max(L_k/v_k, max_j |Δq_j| / (δ ω_j))`` (:meth:`Problem.segment_times_for`) and is
    infeasible beyond the override limit; each node of A takes the smallest
    ``V_next[j] + time_weight · Δt(i, j)`` (ties: smaller j).
    """
    n = len(QA)
    best = np.full(n, np.inf)
    arg = np.full(n, -1, dtype=np.int64)
    if n == 0 or len(QB) == 0:
        return best, arg
    step = problem.max_joint_step[k] if step is None else np.asarray(step, dtype=float)
    weight = problem.objective.time_weight
    if reference_mostly_feasible(QA, QB, step) or not reference_binding_joints(QA, QB, step).any():
        return reference_sweep_successor_timed(problem, k, QA, QB, V_next, step, weight)
    i, j = reference_feasible_pairs(QA, QB, step, trees)
    if i.size == 0:
        return best, arg
    return reference_best_per_row(i, j, V_next[j] + weight * problem.segment_times_for(QA[i], QB[j], k), best, arg)


def reference_best_per_row(i, j, vals, best, arg):
    """For each row i of the pairs (i, j): the smallest value, ties to the smaller j (in place)."""
    order = np.lexsort((j, vals, i))
    i_sorted = i[order]
    first = np.ones(i_sorted.size, dtype=bool)
    first[1:] = i_sorted[1:] != i_sorted[:-1]
    sel = order[first]
    best[i[sel]] = vals[sel]
    arg[i[sel]] = j[sel]
    return best, arg


def reference_sweep_successor_timed(problem, k, QA, QB, V_next, step, weight, block: int = 64):
    """Exact timed best successors when most pairs are feasible: scan B in ascending ``V_next``
    and stop for a node of A once ``V_next + weight · L_k/v_k`` (a lower bound of every later
    candidate's value) cannot beat its best; ties go to the smaller index as in the pair search.
    A pair is feasible under the shared rule (:func:`~nlpplan.planning.tolerance.within_step`
    with the widest ``step``), as in :func:`feasible_pairs`."""
    n = len(QA)
    best = np.full(n, np.inf)
    arg = np.full(n, -1, dtype=np.int64)
    lo = float(problem.task.segment_times[k])
    order = np.lexsort((np.arange(len(QB)), V_next))
    order = order[np.isfinite(V_next[order])]
    # Rows with no successor within the widest step at all would scan every block: drop them
    # first (a nearest-neighbour query in the Chebyshev metric, looser than the exact test).
    scale = step
    reach, _ = cKDTree(QB[order] / scale).query(QA / scale, k=1, p=np.inf, distance_upper_bound=1.0 + 1e-9)
    pending = np.flatnonzero(np.isfinite(reach))
    for start in range(0, order.size, block):
        cand = order[start:start + block]
        bound = V_next[cand[0]] + weight * lo  # no later candidate is below this
        pending = pending[best[pending] >= bound]  # ">=": an equal value with a smaller j may follow
        if pending.size == 0:
            break
        qa, qb = QA[pending][:, None, :], QB[cand][None, :, :]
        ok = np.all(within_step(qb - qa, step), axis=2)
        dt = problem.segment_times_for(qa, qb, k)
        vals = np.where(ok, V_next[cand][None, :] + weight * dt, np.inf)
        v = vals.min(axis=1)  # merge the block into each row's best (value, then smaller index)
        j = np.min(np.where(vals == v[:, None], cand[None, :], np.iinfo(np.int64).max), axis=1)
        better = np.isfinite(v) & ((v < best[pending]) | ((v == best[pending]) & (j < arg[pending])))
        best[pending[better]] = v[better]
        arg[pending[better]] = j[better]
    return best, arg


def reference_run_dp(problem, ladder, full: bool = False):
    """Backward recursion + forward retrieval. Returns (node indices per point, V, best value);
    with ``full`` (the one addition to the original) also the successors and W of every layer."""
    layers = ladder.layers
    M = len(layers)
    steps = transition_bounds(problem)
    V = [None] * M
    W = [None] * M
    successor = [None] * M
    V[M - 1] = layers[M - 1].cost.copy()
    W[M - 1] = np.zeros(layers[M - 1].size)
    trees = None  # (was a k-d tree cache keyed by id(states); Layer.states is now built per access)
    groups: dict = {}  # (layer, branch) -> (node indices, their states): one array per group
    for k in range(M - 2, -1, -1):
        if k % 64 == 0:
            progress.update("DP backward recursion", M - 2 - k, M - 1)
        for key in [key for key in groups if key[0] > k + 1]:
            del groups[key]
        A, B = layers[k], layers[k + 1]
        # Variable segment times (feed_override_min < 1): the transition also costs its time; ties
        # between equal timed values are then broken by index (the motion tie-break needs pure V).
        timed = getattr(problem, "variable_times", False) and np.all(np.isfinite(steps[k][:6]))
        if np.isfinite(steps[k][6]):
            # Held configuration: nodes of different branches never connect; solve per branch.
            best = np.full(A.size, np.inf)
            arg = np.full(A.size, -1, dtype=np.int64)
            W[k] = np.full(A.size, np.inf)
            for b in np.unique(A.branch):
                ia, QA = reference_group(groups, k, A, b)
                ib, QB = reference_group(groups, k + 1, B, b)
                if ia.size == 0 or ib.size == 0:
                    continue
                if timed:
                    bb, ab = reference_best_successor_timed(problem, k, QA[:, :6], QB[:, :6], V[k + 1][ib], None,
                                                  step=steps[k][:6])
                    wb = np.where(ab >= 0, 0.0, np.inf)
                else:
                    bb, ab = reference_best_successor(QA, QB, V[k + 1][ib], steps[k], trees)
                    ab, wb = reference_break_ties(QA, QB, V[k + 1][ib], W[k + 1][ib], steps[k], bb, ab)
                best[ia] = bb
                W[k][ia] = wb
                arg[ia] = np.where(ab >= 0, ib[np.maximum(ab, 0)], -1)
        elif timed:
            best, arg = reference_best_successor_timed(problem, k, A.q, B.q, V[k + 1], trees, step=steps[k][:6])
            W[k] = np.where(arg >= 0, 0.0, np.inf)
        else:
            QA, QB = A.states, B.states
            best, arg = reference_best_successor(QA, QB, V[k + 1], steps[k], trees)
            arg, W[k] = reference_break_ties(QA, QB, V[k + 1], W[k + 1], steps[k], best, arg)
        V[k] = A.cost + best
        successor[k] = arg
    if layers[0].size == 0 or not np.isfinite(V[0]).any():
        return (None, V, math.inf, successor, W) if full else (None, V, math.inf)
    node = pick_start(V[0], W[0], layers[0].q, problem.robot.joint_limits)
    path = [node]
    for k in range(M - 1):
        node = int(successor[k][node])
        path.append(node)
    out = np.array(path), V, float(V[0][path[0]])
    return out + (successor, W) if full else out


def reference_group(groups: dict, k: int, layer, branch) -> tuple[np.ndarray, np.ndarray]:
    """Indices and states of the nodes of ``layer`` (point ``k``) on ``branch`` (cached)."""
    key = (k, int(branch))
    if key not in groups:
        idx = np.nonzero(layer.branch == branch)[0]
        groups[key] = (idx, layer.states[idx])
    return groups[key]
