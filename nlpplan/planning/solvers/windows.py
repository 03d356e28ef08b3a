"""The whole-path IPOPT solve in overlapping windows (``[methods.ipopt] window_points``; issue 30).

Entry: ``solve(problem, "ipopt", window_points=n, window_overlap=o)`` (or the problem file's
``[methods.ipopt]``) on a path of more than n points calls :func:`solve_windowed`.

What is solved. The path is cut into windows of at most ``window_points`` points. A segment
with no smoothness row (a pass boundary with ``between_passes = "free"``, or no smoothness
bound at all: ``Problem.max_joint_step`` is inf on every joint there) decouples the NLP, so it
is a natural cut: the runs of points between such segments ("chains") are packed whole into
windows while they fit. A chain longer than a window is cut into ``n = ceil(L / (W − O))``
windows whose joins ``j_i`` are evenly spaced; window i holds the points
``[j_i − O//2, j_{i+1} + O − O//2)`` (clipped to the chain), so two neighbours share
``window_overlap`` = O points and each side of a join has about O/2 points past it. Window i
*owns* ``[j_i, j_{i+1})``: the joined plan takes each point from the window that owns it,
i.e. the windows are joined at the middle of each overlap.

How a window is solved. A window is the same Problem restricted to its points
(:func:`window_problem`): every per-point array sliced, ``point_index`` set to the real point
numbers (a per-point parameter: custom terms and messages see the real k), and the *parent's*
compiled functions shared — the per-point blocks do not depend on the number of points and are
cached by content, so no window compiles anything (``timings["compile"]`` of a windowed solve
on a warm cache is 0; tests/test_windows.py counts it). Each window runs the ordinary
:func:`~nlpplan.planning.solvers.ipopt.solve_ipopt` (retry, interior tightening, re-check)
from the *global* warm start restricted to the window: the DP (or greedy, or the given start)
of the whole path, computed once. So a window's answer depends only on its slice and that
start, never on which window was solved first: serial and Dask give the same plan, bit for bit.

Joins. The joined plan goes through :func:`~nlpplan.planning.solvers.common.finish` like any
plan (the re-check, the motion check of every segment, joints across the joins included). A join
whose step breaks the smoothness bound, or whose neighbourhood the re-check rejects, is the
planner's fault, not the problem's: its neighbourhood (O//2 points each side, at least
:data:`REPAIR_MIN_HALF`) is re-solved with both end postures fixed at the joined plan's
(:func:`repair_join`), which keeps every other segment as it was.

Where windows run. By default in this process, one after the other. Inside
``with running_windows(runner):`` they go to ``runner(problem, windows, Q0, options, on_done)``
instead (``nlpplan.files.windows_dask``: a Dask cluster, each window a pure task of plain data).

Memory. What touches the whole path runs in chunks of :data:`INTERPOLATE_CHUNK` points and gives
the unchunked result bit for bit: the warm start's interpolation on every point
(:func:`interpolate_knots_chunked`, a branch walk continued from the previous chunk's last
posture), and the joined plan's re-check (``verify.CHECK_CHUNK``, ``motion.CHECK_CHUNK``). What
stays O(M) is the plan, its table and the task (docs/windows.md § Memory).

Progress: ``ipopt windows d/n, N points/s, ~T s left`` through :mod:`nlpplan.progress`.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, replace

import numpy as np

from ...errors import ModelError
from ... import progress
from .common import PhaseClock, finish

#: Points each side of a join that :func:`repair_join` re-solves at least.
REPAIR_MIN_HALF = 5
#: Window size used when a cluster is asked for (``--workers``/``--scheduler``) and the problem
#: file leaves ``window_points`` at 0.
CLUSTER_WINDOW_POINTS = 2000
#: Relative slack of the smoothness test at a join (the NLP's rows hold to IPOPT's constr_viol_tol).
JOIN_STEP_RTOL = 1e-9
#: Points whose IK branches :func:`interpolate_knots_chunked` holds at once.
INTERPOLATE_CHUNK = 20000

#: The options that are the windowed solve's own, never passed to a window's solve.
_OWN = ("window_points", "window_overlap", "initial_q", "warm_solution", "log_file", "problem", "ladder")


@dataclass(frozen=True)
class Window:
    """Points ``[start, stop)`` are solved together; ``[own_start, own_stop)`` go into the plan."""

    start: int
    stop: int
    own_start: int
    own_stop: int

    @property
    def size(self) -> int:
        return self.stop - self.start


def natural_cuts(problem) -> np.ndarray:
    """(M−1,) bool: segments without any smoothness row (the NLP decouples there)."""
    if problem.n_points < 2:
        return np.zeros(0, dtype=bool)
    return ~np.isfinite(problem.max_joint_step).any(axis=1)


def cut_windows(problem, window_points: int, overlap: int) -> list[Window]:
    """The windows of ``problem`` (see the module docstring), in path order."""
    W, O = int(window_points), int(overlap)
    if W < 2:
        raise ModelError(f"method 'ipopt' option window_points: must be 0 (one NLP) or >= 2, got {W}")
    if not 0 <= O < W:
        raise ModelError(f"method 'ipopt' option window_overlap: must be below window_points ({W}), got {O}")
    M = problem.n_points
    cuts = np.flatnonzero(natural_cuts(problem)) + 1          # first point of each new chain
    bounds = np.concatenate([[0], cuts, [M]]).astype(int)
    chains = list(zip(bounds[:-1], bounds[1:]))
    windows: list[Window] = []
    pack = None  # [start, stop) of whole chains packed together
    for a, b in chains:
        if b - a > W:
            if pack is not None:
                windows.append(Window(pack[0], pack[1], pack[0], pack[1]))
                pack = None
            windows.extend(_split_chain(int(a), int(b), W, O))
        elif pack is not None and b - pack[0] <= W:
            pack = (pack[0], int(b))
        else:
            if pack is not None:
                windows.append(Window(pack[0], pack[1], pack[0], pack[1]))
            pack = (int(a), int(b))
    if pack is not None:
        windows.append(Window(pack[0], pack[1], pack[0], pack[1]))
    return windows


def _split_chain(a: int, b: int, W: int, O: int) -> list[Window]:
    L = b - a
    n = max(1, math.ceil((L - O) / (W - O)))
    while True:  # rounding of the joins may add a point: take one window more until all fit
        joins = [a + round(i * L / n) for i in range(n + 1)]
        out = [Window(max(a, joins[i] - O // 2) if i else a,
                      min(b, joins[i + 1] + O - O // 2) if i < n - 1 else b, joins[i], joins[i + 1])
               for i in range(n)]
        if all(w.size <= W for w in out):
            return out
        n += 1


def window_problem(problem, start: int, stop: int):
    """``problem`` on points ``[start, stop)``, sharing the parent's compiled functions."""
    from ...tasks.points import TaskPoints

    task = problem.task
    s = slice(start, stop)
    data = {k: np.asarray(v)[s] for k, v in task.data.items()}
    data["point_index"] = (np.asarray(task.data["point_index"], dtype=float)[s] if "point_index" in task.data
                           else np.arange(start, stop, dtype=float))
    sub_task = TaskPoints(task.positions[s], task.axes[s], task.refs[s], task.forces[s], task.normals[s],
                          np.asarray(task.segment_times)[start:stop - 1], task.kind, data,
                          tuple(task.dwell_points[s]) if task.dwell_points else (),
                          pass_index=np.unique(task.pass_index[s], return_inverse=True)[1])
    sub = replace(problem, task=sub_task, name=f"{problem.name}[{start}:{stop}]")
    problem.compiled().view_for(sub)   # the same functions, blocks and runners
    return sub


def release_window(sub) -> None:
    """Free a window problem now: it and its compiled view refer to each other, a cycle that
    only Python's cyclic collector would free — late, so windows (their parameters and task
    slices, ~0.7 MB each at 2000 points) piled up by the dozen while the windows ran."""
    object.__setattr__(sub, "_compiled", None)


def window_options(params: dict) -> dict:
    """The options of one window's :func:`solve_ipopt` call (plain data: picklable)."""
    out = {k: v for k, v in params.items() if k not in _OWN}
    out["warm_start"] = "given"
    return out


def solve_window(problem, start: int, stop: int, q0, options: dict) -> dict:
    """One window solved from ``q0`` ((stop−start, 6) rad): plain data out (q, status, counts)."""
    from .ipopt import solve_ipopt

    t0 = time.perf_counter()
    sub = window_problem(problem, start, stop)
    try:
        sol = solve_ipopt(sub, initial_q=np.asarray(q0, dtype=float), window_points=0, **options)
    finally:
        release_window(sub)
    status = sol.status if sol.status != "check_failed" else "feasible"  # IPOPT converged; the
    return {"start": start, "stop": stop, "q": np.asarray(sol.q), "status": status,  # joined plan is re-checked
            "window_check": bool(sol.success), "message": sol.message, "nit": int(sol.nit),
            "nfev": int(sol.nfev), "compile_s": float(sol.timings.get("compile", 0.0)),
            "seconds": time.perf_counter() - t0}


def serial_runner(problem, windows, Q0, options, on_done) -> list[dict]:
    """Every window in this process, in path order.

    A runner hands each window's result to ``on_done(index, result)`` as it arrives and returns
    the results in path order; ``on_done`` takes the joint angles out (``result.pop("q")``),
    so that the windows' angles do not pile up beside the joined plan."""
    results = []
    for i, w in enumerate(windows):
        results.append(solve_window(problem, w.start, w.stop, Q0[w.start:w.stop], options))
        on_done(i, results[-1])
    return results


_runner = None


@contextlib.contextmanager
def running_windows(runner):
    """Windowed solves inside the block run their windows through ``runner`` (None: serially)."""
    global _runner
    previous, _runner = _runner, runner
    try:
        yield
    finally:
        _runner = previous


class WindowProgress:
    """``ipopt windows d/n, N points/s, ~T s left`` (points of the windows solved so far)."""

    def __init__(self, windows):
        self.total = len(windows)
        self.points = sum(w.size for w in windows)
        self.done = self.points_done = 0
        self.t0 = time.perf_counter()

    def text(self) -> str:
        elapsed = time.perf_counter() - self.t0
        if not self.done or elapsed <= 0:
            return f"ipopt windows {self.done}/{self.total}"
        rate = self.points_done / elapsed
        left = (self.points - self.points_done) / rate if rate > 0 else math.inf
        return f"ipopt windows {self.done}/{self.total}, {rate:,.0f} points/s, ~{left:.0f} s left"

    def __call__(self, index: int, result: dict) -> None:
        self.done += 1
        self.points_done += result["stop"] - result["start"]
        progress.update(self.text(), self.done, self.total)


def global_start(problem, params: dict):
    """``(Q0, fun or None, notes, borrowed seconds or None)``: the warm start of the whole path,
    as :func:`solve_ipopt` computes it (DP, greedy, or the given start)."""
    M = problem.n_points
    ws, q = params.get("warm_solution"), params.get("initial_q")
    warm = params.get("warm_start", "dp")
    if warm == "given" and q is None and ws is None:
        raise ModelError("ipopt warm_start='given' needs initial_q (M x 6 joint angles, rad) or warm_solution")
    if warm not in ("dp", "greedy", "given"):
        raise ModelError(f"ipopt warm_start: expected 'dp', 'greedy' or 'given', got {warm!r}")
    if ws is not None:
        if ws.q.shape != (M, 6) or not np.all(np.isfinite(ws.q)):
            raise ModelError("ipopt warm_solution must be a solution of this problem (M x 6 finite q)")
        return ws.q, ws.fun, [], ws.timings.get("total", 0.0), f"{ws.method} solution given"
    if q is not None:
        Q0 = np.asarray(q, dtype=float)
        if Q0.shape != (M, 6) or not np.all(np.isfinite(Q0)):
            raise ModelError(f"ipopt initial_q must be a finite ({M}, 6) array of joint angles (rad), "
                             f"got shape {Q0.shape}")
        return Q0, None, [], None, "given"
    if warm in ("dp", "given"):
        from .dp import solve_dp

        sol = solve_dp(problem, gamma_step_deg=params.get("gamma_step_deg", 1.0),
                       knot_every=params.get("knot_every", 1))
        every = params.get("knot_every", 1)
        Q0 = sol.q if every == 1 else interpolate_knots_chunked(problem, sol)
        return Q0, (sol.fun if every == 1 else None), list(sol.warnings), None, warm
    from .greedy import solve_greedy

    sol = solve_greedy(problem, gamma_step_deg=params.get("gamma_step_deg", 1.0))
    return sol.q, sol.fun, list(sol.warnings), None, warm


def interpolate_knots_chunked(problem, knot_solution, chunk: int | None = None) -> np.ndarray:
    """:func:`~nlpplan.planning.solvers.ipopt.interpolate_knots`, bit for bit, ``chunk`` points at a time.

    That function tracks the IK branch point by point (``Q[k]`` = the solution nearest ``Q[k−1]``
    at the interpolated angle): a walk, so a chunk continues exactly where the previous one ended
    when it starts from that chunk's last posture. Only the chunk's frames and IK branches exist
    at a time (~3 kB a point for the whole path at once; issue 30)."""
    from ...model.ik import closed_form_branches, flange_targets, has_closed_form
    from .ipopt import _track_branches, interpolate_knots

    chunk = int(chunk or INTERPOLATE_CHUNK)
    M = problem.n_points
    if M <= chunk or not has_closed_form(problem.robot):   # the numeric IK walks point by point anyway
        return interpolate_knots(problem, knot_solution)
    knots = knot_solution.extra["knots"]
    angles = np.unwrap(knot_solution.extra["knot_angles"])
    Qk = knot_solution.extra["knot_q"]
    lo, hi = problem.robot.joint_limits[:, 0], problem.robot.joint_limits[:, 1]
    pass_start = problem.task.pass_starts()
    held = {int(k): Qk[i] for i, k in enumerate(knots) if k > 0 and pass_start[k]}
    Q = np.zeros((M, 6))
    Q[0] = Qk[0]
    for a in range(0, M, chunk):
        r0, b = max(a - 1, 0), min(M, a + chunk)       # rows [r0, b): row r0 is the walk's already
        k = np.arange(r0, b)
        T = problem.target_frames(k, np.interp(k, knots, angles)[:, None])[:, 0]
        branches, exists = closed_form_branches(problem.robot, flange_targets(problem.robot, T))
        guess = np.column_stack([np.interp(k, knots, Qk[:, j]) for j in range(6)])
        guess[0] = Q[r0]
        local = {int(i) - r0: q for i, q in held.items() if r0 < i < b}
        Q[r0 + 1:b] = _track_branches(branches, exists, guess, local, lo, hi)[1:]
    return Q


def broken_joins(problem, Q: np.ndarray, joins) -> list[int]:
    """The joins ``j`` whose step ``Q[j] − Q[j−1]`` exceeds the smoothness bound."""
    step = problem.max_joint_step
    out = []
    for j in joins:
        bound = step[j - 1]
        finite = np.isfinite(bound)
        d = np.abs(Q[j] - Q[j - 1])
        if np.any(d[finite] > bound[finite] * (1 + JOIN_STEP_RTOL) + 1e-12):
            out.append(int(j))
    return out


def repair_join(problem, Q: np.ndarray, a: int, b: int, options: dict):
    """``Q`` with points ``(a, b−1)`` re-solved by IPOPT, ``Q[a]`` and ``Q[b−1]`` held fixed;
    ``(Q, ok)`` (``Q`` unchanged when IPOPT finds no solution)."""
    from .ipopt import _run, _status, build_nlp, clearance_from_start, hold_wrist_bounds, initial_segment_times

    sub = window_problem(problem, a, b)
    try:
        M = b - a
        names = ("max_iter", "tol", "objective_scale", "mu_init", "hessian", "linear_solver", "codegen", "threads")
        solver, lbx, ubx, lbg, ubg, p = build_nlp(sub, M, log_file=None, **{n: options[n] for n in names if n in options})
        Qs = Q[a:b].copy()
        lbx, ubx = hold_wrist_bounds(sub, Qs, lbx, ubx)
        lbg = clearance_from_start(sub, Qs, lbg)
        lbx, ubx = lbx.copy(), ubx.copy()
        for k in (0, M - 1):
            lbx[6 * k:6 * k + 6] = ubx[6 * k:6 * k + 6] = Qs[k]
        x0 = Qs.ravel() if lbx.size == 6 * M else np.concatenate([Qs.ravel(), initial_segment_times(sub, Qs)])
        x, stats = _run(solver, np.clip(x0, lbx, ubx), lbx, ubx, lbg, ubg, p)
        if _status(stats) not in ("optimal", "feasible"):
            return Q, False
        out = Q.copy()
        out[a + 1:b - 1] = np.clip(x[:6 * M].reshape(M, 6), lbx[:6 * M].reshape(M, 6), ubx[:6 * M].reshape(M, 6))[1:-1]
        return out, True
    finally:
        release_window(sub)


def solve_windowed(problem, params: dict):
    """IPOPT on a path longer than ``window_points``, in windows (module docstring).

    ``params``: every option of :func:`solve_ipopt`, checked (``solve()`` calls this with the
    signature's defaults overlaid by the file's and the caller's options)."""
    from ...cores import threads_used

    with threads_used(params.get("threads")):   # as @honours_threads does for solve_ipopt
        return _solve_windowed(problem, params)


def _solve_windowed(problem, params: dict):
    clock = PhaseClock()
    W, O = int(params["window_points"]), int(params["window_overlap"])
    windows = cut_windows(problem, W, O)
    options = window_options(params)
    Q0, warm_fun, notes, borrowed, warm_text = global_start(problem, params)
    if borrowed is not None:
        clock.borrow("warm_start", borrowed)
    clock.lap("warm_start" if warm_text in ("dp", "greedy") else "build")
    meter = WindowProgress(windows)
    progress.update(meter.text(), 0, len(windows))
    # every window shares the whole path's compiled functions and builds its own parameter rows:
    # the whole path's matrix (if the warm start built it) is not kept through the windows and
    # the re-check (which builds its rows chunk by chunk)
    problem.compiled().release_parameters()
    Q = np.full_like(Q0, np.nan)
    taken = np.zeros(len(windows), dtype=bool)

    def take(i: int, result: dict) -> None:   # a window's own points join the plan as it arrives:
        w = windows[i]                         # its q is not kept (~50 bytes a point otherwise)
        Q[w.own_start:w.own_stop] = result.pop("q")[w.own_start - w.start:w.own_stop - w.start]
        taken[i] = True
        meter(i, result)

    runner = _runner or serial_runner
    results = runner(problem, windows, Q0, options, take)
    for i, r in enumerate(results):   # a runner that did not hand a window to on_done
        if not taken[i] and "q" in r:
            take(i, r)
    if not taken.all():
        raise RuntimeError(f"window runner {runner!r} returned no joint angles for window "
                           f"{int(np.argmin(taken))} of {len(windows)}")
    clock.lap("solve")
    cuts = natural_cuts(problem)
    joins = [w.own_start for w in windows[1:] if not cuts[w.own_start - 1]]  # not at a natural cut
    half = max(O // 2, REPAIR_MIN_HALF)
    repaired, failed_repairs = [], []

    def repair(js):
        nonlocal Q
        for j in js:
            a, b = max(0, j - half), min(problem.n_points, j + half)
            Q, ok = repair_join(problem, Q, a, b, options)
            (repaired if ok else failed_repairs).append(j)

    repair(broken_joins(problem, Q, joins))
    clock.lap("solve")
    timings = dict(clock.timings)
    if _runner is not None:   # windows compiled (if at all) in other processes: their seconds count too
        timings["compile"] += sum(r["compile_s"] for r in results)
    statuses = [r["status"] for r in results]
    bad = [s for s in statuses if s not in ("optimal", "feasible")]
    status = bad[0] if bad else ("optimal" if all(s == "optimal" for s in statuses) else "feasible")
    message = (f"IPOPT in {len(windows)} windows of up to {W} points (overlap {O}, "
               f"{len(joins)} joins): {sum(s == 'optimal' for s in statuses)} optimal")
    if bad:
        first = next(r for r in results if r["status"] not in ("optimal", "feasible"))
        message += f"; window [{first['start']}, {first['stop']}): {first['message']}"
    if repaired:
        message += f"; {len(repaired)} join(s) re-solved with both ends fixed (at points {repaired[:5]})"
    public = {k: v for k, v in params.items() if k not in ("initial_q", "warm_solution", "problem", "ladder")}
    public["warm_start"] = warm_text
    del Q0   # the warm start of every point is not kept (a windowed path is long: 48 bytes a point)
    extra = {"warm_start_fun": warm_fun, "joins": joins, "repaired_joins": repaired,
             "windows": [{"start": w.start, "stop": w.stop, "own_start": w.own_start, "own_stop": w.own_stop,
                          "status": r["status"], "nit": r["nit"], "seconds": r["seconds"]}
                         for w, r in zip(windows, results)]}
    nit, nfev = sum(r["nit"] for r in results), sum(r["nfev"] for r in results)
    del results   # the windows' joint angles (in Q now): not kept through the re-check's peak
    sol = finish(problem, "ipopt", Q, status=status, message=message, nit=nit, nfev=nfev,
                 timings=timings, options=public, warnings=notes, extra=extra)
    if sol.success or status not in ("optimal", "feasible"):
        return sol
    # the re-check rejects the joined plan: re-solve the joins whose neighbourhood it names
    motion = sol.extra.get("motion")
    segments = set() if motion is None else {int(s) for s in motion.failed_segments}
    near = [j for j in joins if j not in repaired and any(abs(s + 1 - j) <= half for s in segments)]
    if not near:
        return sol
    clock = PhaseClock()
    repair(near)
    clock.lap("solve")
    timings = {k: v for k, v in sol.timings.items() if k not in ("check", "total")}
    timings["solve"] += clock.timings["solve"]
    timings["compile"] += clock.timings["compile"]
    message += f"; {len(near)} join(s) re-solved after the re-check (at points {near[:5]})"
    extra["repaired_joins"] = repaired
    return finish(problem, "ipopt", Q, status=status, message=message, nit=sol.nit, nfev=sol.nfev,
                  timings=timings, options=public, warnings=notes, extra=extra)
