"""The NLP on IPOPT: joint angles of every point are the variables (docs/maths.md §6).

Whole path: ``min Σ_k f_k(q_k)`` s.t. TCP position and cutter axis equalities per point (two
independent axis equations against vectors ⟂ the target axis, plus the inactive inequality that
excludes the flipped axis), joint limits as variable bounds, ``L_a <= ε1``, ``L_b >= ε2``,
custom bounds, and linear smoothness rows ``|q_{k+1} − q_k| <= δ ω_max Δt`` (none across a
pass boundary where the robot may reconfigure: ``Problem.max_joint_step`` is inf there; on a dense
path whose warm start keeps them well inside, they are left out until a solution needs them,
:func:`smoothness_rows_at_start`, docs/maths.md §6). The per-point
function is the problem's compiled one, mapped over the points. Warm start: the DP (whose ties
are broken by least motion).

``configuration = "hold"``: inside a pass the rows also bound every joint step below π (no ±2π
twin, :func:`~nlpplan.planning.ladder.transition_bounds`) and q5 keeps the sign of the warm
start's first point of the pass (no wrist flip), so the iterates stay on the warm start's branch
and turn. Interior samples of the motion are not NLP variables: where the re-check's motion
test finds a joint bulging past its limit, or L_a/L_b/a custom bound crossed, between two points,
the bound is held at a margin at both ends and IPOPT re-solves (:func:`tighten_between_points`);
a first attempt that ends without a solution is repeated with :data:`RETRY_OPTIONS`.

Dwell point: the same NLP with one point, from the best few nodes of a coarse grid.
IPOPT never prints to the terminal; its own output goes to ``log_file`` when one is given.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ...cores import honours_threads, serial_casadi_blas
from ...errors import InfeasibleError, ModelError
from ...model.ik import closed_form_branches, flange_targets, has_closed_form, nearest_solutions, nearest_twin
from ..ladder import angle_grid, ik_nodes, transition_bounds
from ..tolerance import INDEX_RTOL, bound_tolerance, bound_violation, within_bounds
from ..verify import check
from .common import PhaseClock, describe_point, finish
from .options import WINDOW_OVERLAP, check_option

_STATUS = {"Solve_Succeeded": "optimal", "Solved_To_Acceptable_Level": "feasible",
           "Maximum_Iterations_Exceeded": "max_iterations", "Maximum_CpuTime_Exceeded": "max_iterations",
           "Infeasible_Problem_Detected": "infeasible"}


#: CasADi's own set-up options of every IPOPT solver nlpplan builds. Without ``no_nlp_grad``
#: CasADi builds a derivative of f and g at set-up (its "nlp_grad", for the multipliers of the
#: parameters, which nlpplan does not ask for: ``calc_lam_p``): 0.25 s at 10,000 points, and the
#: compiled f and g would have to claim a derivative they do not have.
NLPSOL_SETUP = {"calc_lam_p": False, "no_nlp_grad": True}
#: The IPOPT options of the second attempt when the first ends without a solution
#: (max_iterations, solver_failed): the warm start is not pushed off its bounds (a DP posture
#: at a joint limit, L_a unbounded, otherwise starts ~10 mm off the path and IPOPT ends in its
#: restoration phase) and the barrier parameter adapts. On a plain file's real APT path
#: (tests/data/apt/tilt_support.apt) the first attempt spends 300 iterations, the second 11.
#: The second attempt also goes back to MUMPS' own scaling (:data:`FAST_MUMPS_OPTIONS` turns it off).
RETRY_OPTIONS = {"ipopt.bound_push": 1e-10, "ipopt.bound_frac": 1e-10, "ipopt.mu_strategy": "adaptive"}
RETRY_MUMPS_OPTIONS = {"ipopt.mumps_scaling": 77, "ipopt.mumps_permuting_scaling": 7}
#: MUMPS options of the first attempt: no scaling of the KKT matrix (``mumps_scaling = 0``) and
#: no permutation to a zero-free diagonal (``mumps_permuting_scaling = 0``), both computed anew
#: for every factorisation. The posture NLP's entries are in rad, m and unit vectors and its
#: objective is scaled (``objective_scale``). The 10,000-point seed path: IPOPT 1.43 → 1.16 s
#: (median of 5 solves in one process), the same 5 iterations and objective (298978.534979040
#: µm); every shipped problem the same objective to the printed 1e-9 µm (the same iterations but
#: cam_drilled_block 36 → 34 and milling_custom_constraint 295 → 331, re-solves included).
#: (Starting the multipliers at zero, ``constr_mult_init_max = 0``, would save one more
#: factorisation, 0.1 s, but from a ±2π-twin start on the 5-point path IPOPT then ends
#: "infeasible" instead of converging: tests/test_motion.py.)
#: A first attempt that ends without a solution is repeated with MUMPS' defaults
#: (:data:`RETRY_MUMPS_OPTIONS`).
FAST_MUMPS_OPTIONS = {"ipopt.mumps_scaling": 0, "ipopt.mumps_permuting_scaling": 0}


def build_nlp(problem, M: int, *, max_iter: int, tol: float, objective_scale: float,
              log_file: str | None, mu_init: float | None, hessian: str, linear_solver: str,
              codegen: bool = True, threads: int | None = None, retry: bool = False, rows=None,
              point_rows=None):
    """The IPOPT solver of the whole-path NLP, its bounds and the parameter vector.

    ``retry``: with :data:`RETRY_OPTIONS` (the second attempt after a failed first one).
    ``rows`` ((M−1, 6) bool, fixed segment times only): the smoothness rows the NLP holds (the
    others are left out, :func:`smoothness_rows_at_start`); None: every finite one.
    ``point_rows`` ((M, n_ineq) bool, no cell): the per-point inequality rows (L_a, L_b, the
    cutter axis' sense, custom bounds) the NLP holds (:func:`point_rows_at_start`); None: all.

    The NLP is assembled from per-point blocks (:mod:`.path_nlp`): f, g, ∇f, ∂g/∂q and the
    Hessian of the Lagrangian of one point, mapped over the M points (``threads`` at once), plus
    the constant matrix of the linear rows. With ``codegen`` (default) the per-point blocks are
    generated C, compiled once per problem structure and cached on disk — for every number of
    points; without a compiler or with ``codegen = false`` they run in CasADi's virtual machine.
    """
    from .path_nlp import assemble, linear_rows, point_blocks

    comp = problem.compiled()
    steps, timed, lbg, ubg = _row_bounds(problem, M, rows)
    finite = np.isfinite(steps)
    keep = None
    if point_rows is not None:
        if comp.clearance_rows() is not None:
            raise ModelError("build_nlp: a subset of the per-point rows needs a problem without a cell")
        keep = np.ones((M, len(comp.g_names)), dtype=bool)
        keep[:, comp.n_eq:] = point_rows
        keep = np.concatenate([keep.ravel(), np.ones(lbg.size - keep.size, dtype=bool)])
        lbg, ubg = lbg[keep], ubg[keep]
        keep = keep[:M * len(comp.g_names)]
    opts = {"print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": int(max_iter), "ipopt.tol": tol,
            "ipopt.constr_viol_tol": 1e-10, "ipopt.bound_relax_factor": 0.0,
            "ipopt.print_level": 0, "ipopt.linear_solver": linear_solver,
            "ipopt.hessian_approximation": hessian, **NLPSOL_SETUP}
    if linear_solver == "mumps":
        # AMD ordering: MUMPS' automatic choice spent 2.9 s of 7.4 s (CPU) in the symbolic
        # factorisation of the 10,000-point KKT system, AMD 0.13 s, same iterates (bench/).
        opts["ipopt.mumps_pivot_order"] = 0
        opts.update(FAST_MUMPS_OPTIONS)
    if mu_init is not None:
        opts["ipopt.mu_init"] = mu_init
    if retry:
        opts.update(RETRY_OPTIONS)
        if linear_solver == "mumps":
            opts.update(RETRY_MUMPS_OPTIONS)
    if log_file:
        opts["ipopt.output_file"] = log_file
        opts["ipopt.file_print_level"] = 5
    blocks = point_blocks(comp, codegen=codegen, hessian=hessian)
    rates = None if timed is None else timed[0]
    A = linear_rows(M, finite if finite.size else np.zeros((0, 6), dtype=bool), rates)
    nlp, derivatives = assemble(blocks, M, A, objective_scale=objective_scale,
                                time_weight=0.0 if timed is None else timed[1],
                                n_times=0 if timed is None else M - 1, hessian=hessian, threads=threads,
                                keep=keep)
    serial_casadi_blas()
    solver = ca.nlpsol("posture_nlp", "ipopt", nlp, {**opts, **derivatives})
    # CasADi holds no reference to the Python callbacks that evaluate the compiled blocks
    # (path_nlp.PointBlocks.loops): the solver keeps them alive for as long as it lives
    solver.nlpplan_point_blocks = blocks
    limits = problem.robot.joint_limits
    lbx = np.tile(limits[:, 0], M)
    ubx = np.tile(limits[:, 1], M)
    if timed is not None:  # segment times Δt_k ∈ [L_k/v_k, L_k/(v_k · override_min)]
        lo, hi = problem.segment_time_bounds()
        rows = np.isfinite(problem.max_joint_step).any(axis=1)
        lbx = np.concatenate([lbx, lo])
        ubx = np.concatenate([ubx, np.where(rows, hi, lo)])
    p = comp.parameters.ravel()  # column-major vec of the (P, M) matrix = rows of (M, P)
    return solver, lbx, ubx, lbg, ubg, p


def _time_terms(problem, M: int):
    """``(δ ω (6,) rad/s, time weight m/s)`` when the segment times are variables, else None."""
    if M < 2 or not problem.variable_times:
        return None
    return np.asarray(problem.joint_rate_bound, dtype=float), float(problem.objective.time_weight)


def _point_bounds(comp) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of one point's rows: the problem's g, then (with a cell) the clearance rows at
    their target (``clearance_mm`` plus the field's error allowance, mm)."""
    rows = comp.clearance_rows()
    if rows is None:
        return comp.g_lower, comp.g_upper
    return (np.concatenate([comp.g_lower, np.full(rows.count, rows.target_mm)]),
            np.concatenate([comp.g_upper, np.full(rows.count, np.inf)]))


#: A start's clearance row below its target becomes the row's bound less this (mm).
START_SLACK_MM = 1e-3


def clearance_from_start(problem, Q0: np.ndarray, lbg: np.ndarray) -> np.ndarray:
    """``lbg`` with each clearance row's bound lowered to the start's value (less
    :data:`START_SLACK_MM`) where the start (collision-free by the exact check, screened by the
    ladder) is closer than the target by the conservative ball/field model: IPOPT may not come
    closer there, and keeps the target everywhere else. No cell: ``lbg`` unchanged."""
    comp = problem.compiled()
    rows = comp.clearance_rows()
    if rows is None:
        return lbg
    M = Q0.shape[0]
    width = len(comp.g_names) + rows.count
    lbg = lbg.copy()
    start = rows.values(Q0)                     # (M, n) mm
    block = lbg[:width * M].reshape(M, width)
    block[:, len(comp.g_names):] = np.minimum(block[:, len(comp.g_names):], start - START_SLACK_MM)
    lbg[:width * M] = block.ravel()
    return lbg


def _row_bounds(problem, M: int, rows=None):
    """``(steps, timed, lbg, ubg)`` of the whole-path NLP holding the smoothness ``rows``
    (None: every finite one): the per-segment step bounds ((M−1, 6), inf where no row), the
    time terms (:func:`_time_terms`) and the bounds of every per-point and linear row."""
    steps = transition_bounds(problem)[:, :6] if M > 1 else np.zeros((0, 6))
    timed = _time_terms(problem, M)
    if rows is not None:
        if timed is not None:
            raise ModelError("build_nlp: a subset of the smoothness rows needs fixed segment times")
        steps = np.where(rows, steps, np.inf)
    lbg, ubg = _constraint_bounds(problem.compiled(), M, steps, timed)
    return steps, timed, lbg, ubg


def every_row_bounds(problem, Q0: np.ndarray):
    """``(lbg, ubg)`` of the whole-path NLP with every row, as :func:`build_nlp` and
    :func:`clearance_from_start` give them for the start ``Q0``."""
    _, _, lbg, ubg = _row_bounds(problem, Q0.shape[0])
    return clearance_from_start(problem, Q0, lbg), ubg


def _constraint_bounds(comp, M: int, step: np.ndarray, timed=None):
    """Bounds of the per-point rows, then of the smoothness rows in the same order as the NLP."""
    lower, upper = _point_bounds(comp)
    lbg = [np.tile(lower, M)]
    ubg = [np.tile(upper, M)]
    finite = np.isfinite(step)
    if M > 1 and finite.any():
        n = int(finite.sum())
        if timed is not None:  # Δq − δωΔt <= 0 <= Δq + δωΔt, then the static (held) step bound
            lbg += [np.full(n, -np.inf), np.zeros(n)]
            ubg += [np.zeros(n), np.full(n, np.inf)]
        lbg.append(-step[finite])  # row-major (segment, joint): the order of vec(D) / the rows
        ubg.append(step[finite])
    return np.concatenate(lbg), np.concatenate(ubg)


#: Paths of at least this many points leave out of their first NLP the smoothness rows that the
#: warm start keeps well inside their bound (:func:`smoothness_rows_at_start`): on a dense path
#: nearly every row is inactive, yet each is an inequality with a slack in every KKT system. The
#: 10,000-point seed path: IPOPT 1.5 s without its 59,994 rows against 3.0 s with them, the same
#: objective (2e-16 relative), joint angles within 2e-11 rad, every row then 2.4 mrad inside.
LAZY_ROWS_MIN_POINTS = 2000
#: Rows are left out only where the warm start keeps every row within this share of its bound
#: (the seed paths: 0.07 at 1,000 and 10,000 points; where the bound binds, 0.96–1.0, and an NLP
#: without the rows wanders off: 300 iterations); a solution is taken when every row left out
#: holds with :data:`LAZY_ROWS_MARGIN` of its bound to spare (then it answers the NLP with every
#: row: those rows are inactive at it).
LAZY_ROWS_START, LAZY_ROWS_MARGIN = 0.5, 0.99
#: Rounds that add the rows a solution used more than :data:`LAZY_ROWS_START` of, before every row;
#: a run with rows left out stops after :data:`LAZY_ROWS_MAX_ITER` iterations (then: every row).
LAZY_ROWS_ROUNDS, LAZY_ROWS_MAX_ITER = 3, 50


def smoothness_rows_at_start(problem, Q0: np.ndarray):
    """The smoothness rows of the first NLP ((M−1, 6) bool), or None: every row.

    None below :data:`LAZY_ROWS_MIN_POINTS` points, with variable segment times, without finite
    rows, or when the warm start moves more than :data:`LAZY_ROWS_START` of some row's bound;
    otherwise no row (all False)."""
    M = Q0.shape[0]
    if M < LAZY_ROWS_MIN_POINTS or _time_terms(problem, M) is not None:
        return None
    steps = transition_bounds(problem)[:, :6]
    finite = np.isfinite(steps)
    if not finite.any() or not np.all(np.abs(np.diff(Q0, axis=0))[finite] <= LAZY_ROWS_START * steps[finite]):
        return None
    return np.zeros(steps.shape, dtype=bool)


def smoothness_rows_to_add(problem, Q: np.ndarray, rows: np.ndarray):
    """Rows left out of the NLP that ``Q`` (its solution) needs: None when every row left out
    holds with :data:`LAZY_ROWS_MARGIN` of its bound to spare (``Q`` answers the whole NLP), else
    the rows left out where ``Q`` moves more than :data:`LAZY_ROWS_START` of the bound."""
    steps = transition_bounds(problem)[:, :6]
    out = np.isfinite(steps) & ~rows
    used = np.abs(np.diff(Q, axis=0))
    if not np.any(out & ~(used <= LAZY_ROWS_MARGIN * steps)):
        return None
    return out & ~(used <= LAZY_ROWS_START * steps)


#: Per-point inequality rows (L_a, L_b, the cutter axis' sense, custom bounds) a dense path's
#: first NLP leaves out where the warm start keeps them at least this share of the bound's scale
#: inside (:func:`point_row_slack`), and takes a solution at which every row left out keeps
#: :data:`LAZY_POINT_MARGIN` (then the solution answers the NLP with every row: those rows are
#: inactive at it). Each row is an inequality with a slack in every KKT system: the 10,000-point
#: seed path's 30,000 (L_a 1.8–2.4 against ≤ 10, L_b 0.41–0.48 against ≥ 0.05, the axis' sense
#: 1.0 against ≥ 0) cost IPOPT 1.05 s against 0.78 s without them, the same 5 iterations and
#: objective (median of 4 solves in one process).
LAZY_POINT_START, LAZY_POINT_MARGIN = 0.5, 0.01


def point_row_slack(problem, Q: np.ndarray) -> np.ndarray:
    """(M, n_ineq): how far inside its bounds each per-point inequality row is at ``Q``, in units
    of the bound's scale (|bound|, or 1 for a bound at 0); the nearer bound counts; negative:
    outside; −inf: not finite."""
    comp = problem.compiled()
    _, g = comp.evaluate("point_check", Q, comp.parameters)
    v = g[:, comp.n_eq:len(comp.g_names)]
    lo, hi = comp.g_lower[comp.n_eq:], comp.g_upper[comp.n_eq:]
    scale_lo = np.where(lo != 0.0, np.abs(lo), 1.0)
    scale_hi = np.where(hi != 0.0, np.abs(hi), 1.0)
    with np.errstate(invalid="ignore"):
        below = np.where(np.isfinite(lo), (v - lo) / scale_lo, np.inf)
        above = np.where(np.isfinite(hi), (hi - v) / scale_hi, np.inf)
    return np.where(np.isfinite(v), np.minimum(below, above), -np.inf)


def point_rows_at_start(problem, Q0: np.ndarray):
    """The per-point inequality rows of the first NLP ((M, n_ineq) bool), or None: every row.

    None below :data:`LAZY_ROWS_MIN_POINTS` points, with variable segment times, with a cell
    (its clearance rows' bounds follow the start), or when the warm start keeps no row
    :data:`LAZY_POINT_START` inside; otherwise the rows it keeps nearer their bounds."""
    M = Q0.shape[0]
    comp = problem.compiled()
    if (M < LAZY_ROWS_MIN_POINTS or _time_terms(problem, M) is not None or comp.clearance_rows() is not None
            or len(comp.g_names) == comp.n_eq):
        return None
    kept = ~(point_row_slack(problem, Q0) >= LAZY_POINT_START)
    return None if kept.all() else kept


def point_rows_to_add(problem, Q: np.ndarray, point_rows: np.ndarray):
    """Per-point rows left out of the NLP that ``Q`` (its solution) needs: None when every row
    left out keeps :data:`LAZY_POINT_MARGIN` inside (``Q`` answers the whole NLP), else the rows
    left out that ``Q`` keeps less than :data:`LAZY_POINT_START` inside."""
    slack = point_row_slack(problem, Q)
    out = ~point_rows
    if not np.any(out & ~(slack >= LAZY_POINT_MARGIN)):
        return None
    return out & ~(slack >= LAZY_POINT_START)


def initial_segment_times(problem, Q0) -> np.ndarray:
    """The warm start of the segment-time variables: the shared rule at Q0, inside the bounds."""
    lo, hi = problem.segment_time_bounds()
    return np.clip(problem.planned_segment_times(Q0), lo, hi)


def _run(solver, x0, lbx, ubx, lbg, ubg, p):
    res = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    return np.array(res["x"]).ravel(), stats


def _status(stats) -> str:
    return _STATUS.get(stats.get("return_status", ""), "solver_failed")


#: IPOPT return statuses reached before (or instead of) iterating: no iteration count exists.
_NO_ITERATIONS = {"Invalid_Option", "Invalid_Problem_Definition", "Not_Enough_Degrees_Of_Freedom",
                  "Insufficient_Memory", "Internal_Error", "Unrecoverable_Exception",
                  "NonIpopt_Exception_Thrown"}


def _iterations(stats, max_iter: int) -> int | None:
    """IPOPT's iteration count, or None where IPOPT produced none (never an uninitialised value)."""
    if stats.get("return_status") in _NO_ITERATIONS:
        return None
    count = stats.get("iter_count")
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or not 0 <= count <= max_iter:
        return None
    return int(count)


def _run_message(stats, max_iter: int) -> str:
    count = _iterations(stats, max_iter)
    status = stats.get("return_status", "unknown")
    if count is None:
        return f"IPOPT: {status} (IPOPT reported no iteration count)"
    return f"IPOPT: {status} after {count} iterations"


@honours_threads
def solve_ipopt(problem, *, warm_start: str = "dp", gamma_step_deg: float = 1.0, knot_every: int = 1,
                max_iter: int = 300, tol: float = 1e-9, objective_scale: float = 1e6,
                mu_init: float | None = 1e-6, hessian: str = "exact", linear_solver: str = "mumps",
                starts: int = 3, coarse_step_deg: float = 10.0, log_file: str | None = None,
                initial_q=None, warm_solution=None, codegen: bool = True, threads: int | None = None,
                window_points: int | str = "auto", window_overlap: int = WINDOW_OVERLAP):
    """Solve the posture NLP with IPOPT (path: DP warm start; dwell point: multi-start).

    ``warm_solution``: an already computed DP (or greedy) :class:`Solution` of the same problem
    to start from; its time is then reported as this run's ``warm_start`` time.
    ``codegen``: the per-point blocks as compiled C (``True``), in CasADi's virtual machine
    (``False``), or compiled with the Hessian and Jacobian at -O1 (``"optimised"``: a longer
    one-time compile, a Hessian ~3x faster per call; :data:`.path_nlp.OPTIMISED_HESSIAN`).
    ``window_points`` > 0: ``solve(problem, "ipopt", ...)`` solves a longer path in windows of
    that many points overlapping by ``window_overlap``; ``"auto"`` (default): one NLP while it
    fits the memory at hand, else windows (:mod:`.window_size`) (:mod:`.windows`, which calls this
    function once per window); this function itself always solves one NLP.
    """
    if warm_start == "given" and initial_q is None and warm_solution is None:
        raise ModelError("ipopt warm_start='given' needs initial_q (M x 6 joint angles, rad) or warm_solution")
    if warm_start not in ("dp", "greedy", "given"):
        raise ModelError(f"ipopt warm_start: expected 'dp', 'greedy' or 'given', got {warm_start!r}")
    if hessian not in ("exact", "limited-memory"):
        raise ModelError(f"ipopt hessian: expected 'exact' or 'limited-memory', got {hessian!r}")
    try:
        check_option("linear_solver", linear_solver, "mumps")
    except ModelError as exc:
        raise ModelError(f"ipopt linear_solver: {exc}") from None
    from .path_nlp import check_codegen

    try:
        check_codegen(codegen)
    except ModelError as exc:
        raise ModelError(f"ipopt {exc}") from None
    options = {"warm_start": warm_start, "gamma_step_deg": gamma_step_deg, "knot_every": knot_every,
               "max_iter": max_iter, "tol": tol, "objective_scale": objective_scale, "mu_init": mu_init,
               "hessian": hessian, "linear_solver": linear_solver, "codegen": codegen, "threads": threads}
    options["log_file"] = log_file  # None: no log file (the CLI keeps one with the results)
    M = problem.n_points
    if M == 1:
        options.update({"starts": starts, "coarse_step_deg": coarse_step_deg})
        return _solve_dwell(problem, options, initial_q=initial_q, warm_solution=warm_solution)
    notes = []
    warm_fun = None
    clock = PhaseClock()
    clock.timings["warm_start"] = 0.0
    # The NLP's per-point C code (a cache miss only) compiles while the warm start runs.
    from .path_nlp import cancel_point_blocks, start_point_blocks

    start_point_blocks(problem.compiled(), codegen=codegen, hessian=hessian)
    try:
        if warm_solution is not None:
            if warm_solution.q.shape != (M, 6) or not np.all(np.isfinite(warm_solution.q)):
                raise ModelError("ipopt warm_solution must be a solution of this problem (M x 6 finite q)")
            Q0, warm_fun = warm_solution.q, warm_solution.fun
            clock.borrow("warm_start", warm_solution.timings.get("total", 0.0))  # its total, as that method reported it
            options["warm_start"] = f"{warm_solution.method} solution given"
        elif initial_q is not None:
            Q0 = np.asarray(initial_q, dtype=float)
            if Q0.shape != (M, 6) or not np.all(np.isfinite(Q0)):
                raise ModelError(f"ipopt initial_q must be a finite ({M}, 6) array of joint angles (rad), "
                                 f"got shape {Q0.shape}")
        elif warm_start in ("dp", "given"):
            from .dp import solve_dp

            warm = solve_dp(problem, gamma_step_deg=gamma_step_deg, knot_every=knot_every)
            notes.extend(warm.warnings)
            Q0 = warm.q if knot_every == 1 else interpolate_knots(problem, warm)
            warm_fun = warm.fun if knot_every == 1 else None
        else:
            from .greedy import solve_greedy

            warm = solve_greedy(problem, gamma_step_deg=gamma_step_deg)
            Q0, warm_fun = warm.q, warm.fun
        # the DP (or greedy) run here and, on knots, the interpolation to every point; a given start
        # is checked only, which is set-up ("build")
        clock.lap("build" if warm_solution is not None or initial_q is not None else "warm_start")
        rows = smoothness_rows_at_start(problem, Q0)
        point_rows = point_rows_at_start(problem, Q0)

        def build(rows, point_rows, retry=False):
            lazy = rows is not None or point_rows is not None
            solver, lbx, ubx, lbg, ubg, p = build_nlp(
                problem, M, max_iter=min(max_iter, LAZY_ROWS_MAX_ITER) if lazy else max_iter, tol=tol,
                objective_scale=objective_scale, log_file=log_file,
                mu_init=mu_init, hessian=hessian, linear_solver=linear_solver, codegen=codegen, threads=threads,
                retry=retry, rows=rows, point_rows=point_rows)
            lbx, ubx = hold_wrist_bounds(problem, Q0, lbx, ubx)
            return solver, lbx, ubx, clearance_from_start(problem, Q0, lbg), ubg, p

        solver, lbx, ubx, lbg, ubg, p = build(rows, point_rows)
    except BaseException:
        cancel_point_blocks(problem.compiled())  # nobody will collect that compile
        raise
    clock.lap("build")
    def start_vector(Q):
        return Q.ravel() if lbx.size == 6 * M else np.concatenate([Q.ravel(), initial_segment_times(problem, Q)])

    x, stats = _run(solver, start_vector(Q0), lbx, ubx, lbg, ubg, p)
    extra_iterations = 0
    # Smoothness or per-point rows left out (dense paths): rows the solution needs are added and
    # the NLP is solved again from the same start; a failed run, or rows still missing after the
    # rounds: every row. The first run counted below is the one with the rows it keeps.
    for round_ in range(LAZY_ROWS_ROUNDS + 1):
        if rows is None and point_rows is None:
            break
        ok = _status(stats) in ("optimal", "feasible")
        Qx = x[:6 * M].reshape(M, 6)
        more = None if rows is None or not ok else smoothness_rows_to_add(problem, Qx, rows)
        more_points = None if point_rows is None or not ok else point_rows_to_add(problem, Qx, point_rows)
        if ok and more is None and more_points is None:
            break
        extra_iterations += _iterations(stats, max_iter) or 0
        last = not ok or round_ == LAZY_ROWS_ROUNDS
        if more is not None or not ok:
            rows = None if last or rows is None or not np.any(more & ~rows) else rows | more
        if more_points is not None or not ok:
            point_rows = (None if last or point_rows is None or not np.any(more_points & ~point_rows)
                          else point_rows | more_points)
        solver, lbx, ubx, lbg, ubg, p = build(rows, point_rows)
        x, stats = _run(solver, start_vector(Q0), lbx, ubx, lbg, ubg, p)
    first_count = _iterations(stats, max_iter)
    first_status = stats.get("return_status", "unknown")
    retried = False
    if _status(stats) not in ("optimal", "feasible", "infeasible"):  # a second attempt (RETRY_OPTIONS)
        solver, *_ = build(rows, point_rows, retry=True)
        x_retry, st = _run(solver, start_vector(Q0), lbx, ubx, lbg, ubg, p)
        extra_iterations += _iterations(st, max_iter) or 0
        retried = True
        if _status(st) in ("optimal", "feasible"):
            x, stats = x_retry, st
    Q = np.clip(x[:6 * M].reshape(M, 6), problem.robot.joint_limits[:, 0], problem.robot.joint_limits[:, 1])
    rounds = 0
    for _ in range(INTERIOR_ROUNDS):
        if _status(stats) not in ("optimal", "feasible"):
            break
        lazy = rows is not None or point_rows is not None
        # the bounds of every row (tighten_between_points indexes the per-point rows point by point)
        every = every_row_bounds(problem, Q0) if lazy else (lbg, ubg)
        tightened = tighten_between_points(problem, Q, every[0], every[1], lbx, ubx)
        if tightened is None:
            break
        if lazy:  # the re-solves hold every row, as without rows left out
            rows = point_rows = None
            solver, _, _, _, _, p = build(None, None)
        lbg, ubg, lbx, ubx = tightened
        tries = []
        for start in (Q, Q0):  # from the last answer and from the warm start: the better one
            x, st = _run(solver, start_vector(start), lbx, ubx, lbg, ubg, p)
            extra_iterations += _iterations(st, max_iter) or 0
            q_try = np.clip(x[:6 * M].reshape(M, 6), lbx[:6 * M].reshape(M, 6), ubx[:6 * M].reshape(M, 6))
            ok = _status(st) in ("optimal", "feasible")
            tries.append((not ok, float(np.sum(comp_f(problem, q_try))), len(tries), q_try, st))
        _, _, _, Q, stats = min(tries, key=lambda item: item[:3])
        rounds += 1
    clock.lap("solve")
    status = _status(stats)
    message = _run_message(stats, max_iter)
    if retried:
        message += (f" (a second attempt after the first ended with {first_status}: warm start kept on "
                    "its bounds, adaptive barrier)")
    if rounds:
        message += (f" ({rounds} re-solve{'s' if rounds > 1 else ''} with bounds tightened at the ends "
                    "of segments whose motion crossed them between the points)")
    count = None if first_count is None else first_count + extra_iterations
    timings = clock.timings
    extra = {"warm_start_fun": warm_fun, "warm_start_q": Q0,
             # smoothness rows the final NLP left out (they hold with LAZY_ROWS_MARGIN to spare)
             "smoothness_rows_left_out": 0 if rows is None else
             int(np.sum(np.isfinite(transition_bounds(problem)[:, :6]) & ~rows)),
             # the Hessian and Jacobian ran from the -O1 files (same numbers; path_nlp._tier)
             "optimised_blocks": solver.nlpplan_point_blocks.optimised}
    return finish(problem, "ipopt", Q, status=status, message=message, nit=count or 0,
                  nfev=int(stats.get("n_call_nlp_f", 0)) if count is not None else 0,
                  timings=timings, options=options,
                  warnings=notes, extra=extra)


def comp_f(problem, Q: np.ndarray) -> np.ndarray:
    """Per-point objective (SI) of ``Q`` from the compiled functions."""
    comp = problem.compiled()
    return comp.evaluate("point_screen", Q, comp.parameters)[0][:, 0]


#: Re-solves at most when the motion between the points crosses an L_a/L_b/custom bound.
INTERIOR_ROUNDS = 4


#: Joint-limit margins of :func:`tighten_between_points` exceed the excess along the move by this
#: factor plus :data:`JOINT_MARGIN_RAD`: the bulge of the followed joint between the points barely
#: changes when the end points move inwards by it.
JOINT_MARGIN_FACTOR, JOINT_MARGIN_RAD = 1.25, 1e-7


def tighten_between_points(problem, Q: np.ndarray, lbg: np.ndarray, ubg: np.ndarray,
                           lbx: np.ndarray, ubx: np.ndarray):
    """Tighter bounds at the end points of segments whose motion crosses a bound between the points.

    The motion check (:mod:`nlpplan.planning.motion`) samples the straight-line move; where
    L_a, L_b or a custom bound fails between two points (typically a bound active at both), the
    bound of that constraint at both end points is moved inwards by the largest excess along the
    move; where a joint leaves its limit between the points (a joint at its limit at both ends
    bulges beyond it), that joint's limit at both end points is moved inwards by
    :data:`JOINT_MARGIN_FACTOR` times its excess plus :data:`JOINT_MARGIN_RAD`. Rounds accumulate,
    so the re-solve keeps the interior inside. Returns ``(lbg, ubg, lbx, ubx)``, or ``None``:
    nothing to tighten (the motion passes, or fails for a reason margins cannot fix: a twin, a flip).
    """
    from ..motion import check_motion

    motion = check_motion(problem, Q)
    comp = problem.compiled()
    index_failures = [f for f in motion.failures if f.check in comp.h_names and f.excess > 0]
    joint_failures = [f for f in motion.failures if f.check == "joint_limits" and f.joint >= 0 and f.excess > 0]
    if not motion.failures or len(index_failures) + len(joint_failures) != len(motion.failures):
        return None
    lbg, ubg, lbx, ubx = lbg.copy(), ubg.copy(), lbx.copy(), ubx.copy()
    width = len(_point_bounds(comp)[0])
    for f in index_failures:
        row = comp.g_names.index(f.check)
        for k in (f.segment, f.segment + 1):
            r = k * width + row
            bound = lbg[r] if f.side == "lower" else ubg[r]
            margin = f.excess + 1e-9 * abs(bound)
            if f.side == "lower":
                lbg[r] = lbg[r] + margin
            else:
                ubg[r] = ubg[r] - margin
    for f in joint_failures:
        margin = JOINT_MARGIN_FACTOR * f.excess + JOINT_MARGIN_RAD
        for k in (f.segment, f.segment + 1):
            r = 6 * k + f.joint
            if f.side == "lower":
                lbx[r] = min(lbx[r] + margin, ubx[r])
            else:
                ubx[r] = max(ubx[r] - margin, lbx[r])
    return lbg, ubg, lbx, ubx


def hold_wrist_bounds(problem, Q0: np.ndarray, lbx: np.ndarray, ubx: np.ndarray):
    """With ``configuration = "hold"``: q5 keeps, per pass, the sign of the start's first point.

    q5 = −offset5 is the wrist singularity where the wrist flip branch changes (closed-form
    robots); bounding q5 on one side keeps IPOPT's iterates off the other branch.
    """
    if problem.constraints.configuration != "hold" or not has_closed_form(problem.robot):
        return lbx, ubx
    lbx, ubx = lbx.copy(), ubx.copy()
    zero = -problem.robot.mdh[4, 3]
    passes = problem.task.pass_index
    for p in np.unique(passes):
        pts = np.nonzero(passes == p)[0]
        side = np.sign(Q0[pts[0], 4] - zero)
        if side > 0:
            lbx[6 * pts + 4] = np.maximum(lbx[6 * pts + 4], zero)
        elif side < 0:
            ubx[6 * pts + 4] = np.minimum(ubx[6 * pts + 4], zero)
    return lbx, ubx


def interpolate_knots(problem, knot_solution) -> np.ndarray:
    """Joint angles on every point from a DP on knots.

    The redundant angle is interpolated between the knots; at each point the IK solution nearest
    the previous point's posture is taken (branch tracking with
    :func:`~nlpplan.model.ik.nearest_solutions`), starting from the first knot's posture, and
    clipped to the joint limits.
    """
    knots = knot_solution.extra["knots"]
    angles = np.unwrap(knot_solution.extra["knot_angles"])
    Qk = knot_solution.extra["knot_q"]
    M = problem.n_points
    all_angles = np.interp(np.arange(M), knots, angles)
    T = problem.target_frames(np.arange(M), all_angles[:, None])[:, 0]
    lo, hi = problem.robot.joint_limits[:, 0], problem.robot.joint_limits[:, 1]
    Q = np.zeros((M, 6))
    Q[0] = Qk[0]
    pass_start = problem.task.pass_starts()
    held = {int(k): Qk[i] for i, k in enumerate(knots) if k > 0 and pass_start[k]}  # new pass: DP's posture
    if not has_closed_form(problem.robot):
        for k in range(1, M):
            if k in held:
                Q[k] = held[k]
                continue
            q, _, ok = nearest_solutions(problem.robot, T[k:k + 1], Q[k - 1:k])
            Q[k] = np.clip(q[0], lo, hi) if ok[0] else Q[k - 1]
        return Q
    branches, exists = closed_form_branches(problem.robot, flange_targets(problem.robot, T))
    guess = np.column_stack([np.interp(np.arange(M), knots, Qk[:, j]) for j in range(6)])
    guess[0] = Qk[0]
    return _track_branches(branches, exists, guess, held, lo, hi)


#: Sweeps of :func:`_track_branches` before it walks the rest point by point.
TRACKING_SWEEPS = 8


def _nearest_branch_step(branches, exists, previous, lo, hi):
    """:func:`~nlpplan.model.ik.nearest_solutions`' rule, batched: for each row, the ±2π twin of
    the branch nearest ``previous`` (Chebyshev; ties: lower branch), clipped to the limits; the
    previous posture where no branch exists. ``branches`` (n, B, 6), ``exists`` (n, B)."""
    moved = nearest_twin(branches, previous[:, None, :])
    dist = np.where(exists, np.max(np.abs(moved - previous[:, None, :]), axis=2), np.inf)
    best = np.argmin(dist, axis=1)
    rows = np.arange(previous.shape[0])
    chosen = np.clip(moved[rows, best], lo, hi)
    return np.where(np.isfinite(dist[rows, best])[:, None], chosen, previous)


def _track_branches(branches, exists, guess, held, lo, hi) -> np.ndarray:
    """``Q[k] = step(k, Q[k−1])`` from ``guess[0]`` (rows in ``held`` fixed), as the point-by-point
    walk computes it, bit for bit, but in a few vectorised sweeps.

    A sweep applies the step to every point at once from the previous sweep's postures. Its
    first j+1 rows are exact whenever its input's first j rows are (row 0 is given), so a sweep
    that changes nothing is the walk's result; after :data:`TRACKING_SWEEPS` the rest is walked
    point by point from the exact prefix. A good guess (the knots' postures, interpolated)
    settles in two or three sweeps, because the step depends on its input only through the
    branch and twin it picks.
    """
    M = guess.shape[0]
    held_rows = np.array(sorted(held), dtype=int)
    held_q = np.array([held[k] for k in held_rows]).reshape(-1, 6)
    current = guess.copy()
    exact = 1  # rows [0, exact) are the walk's
    for _ in range(TRACKING_SWEEPS):
        swept = current.copy()
        swept[1:] = _nearest_branch_step(branches[1:], exists[1:], current[:-1], lo, hi)
        if held_rows.size:
            swept[held_rows] = held_q
        same = np.all(swept == current, axis=1)
        differ = np.flatnonzero(~same[1:]) + 1
        current = swept
        if not differ.size:
            return current
        exact = int(differ[0]) + 1  # rows up to the first change were computed from exact rows
    for k in range(exact, M):
        current[k] = held[k] if k in held else _nearest_branch_step(
            branches[k:k + 1], exists[k:k + 1], current[k - 1:k], lo, hi)[0]
    return current


#: The grids the dwell point's starts come from, coarse to fine: the first is ``coarse_step_deg``;
#: finer ones are tried only when no start of the coarser ones passed the re-check (the last is
#: the grid method's default step, so "infeasible" means the grid found no posture either).
DWELL_REFINEMENT_DEG = (1.0, 0.1)


def _dwell_nodes(problem, step: float, spins) -> dict:
    """Every IK node of the dwell point on a grid of ``step`` rad (and spins), screened.

    Returns ``q`` (n, 6), ``cost`` (n,), ``violation`` (n,): the largest violation of a posture
    bound relative to the shared tolerance scale (0 = feasible, see planning/tolerance.py),
    ``names`` of the bound violated most per node, and the number of IK nodes evaluated.
    """
    comp = problem.compiled()
    qs, costs, viols, worst = [], [], [], []
    evaluations = 0
    for spin in spins:
        T = problem.target_frames([0], angle_grid(step), spin=float(spin))[0]
        q, _, _ = ik_nodes(problem.robot, T)
        evaluations += int(q.shape[0])
        if not q.shape[0]:
            continue
        f, h = comp.evaluate("point_screen", q, comp.parameters, rows=np.zeros(len(q), dtype=np.intp))
        excess = bound_violation(h, comp.h_lower, comp.h_upper)
        inside = within_bounds(h, comp.h_lower, comp.h_upper)
        rel = np.where(inside, 0.0, excess / np.maximum(bound_tolerance(h, comp.h_lower, comp.h_upper)
                                                        / INDEX_RTOL, 1e-300))
        rel = np.where(np.isfinite(rel), rel, np.inf)
        finite = np.isfinite(f[:, 0])
        qs.append(q[finite])
        costs.append(f[finite, 0])
        viols.append(rel[finite].max(axis=1) if rel.shape[1] else np.zeros(int(finite.sum())))
        worst.append(np.argmax(rel[finite], axis=1) if rel.shape[1] else np.zeros(int(finite.sum()), int))
    if not qs:
        return {"q": np.zeros((0, 6)), "cost": np.zeros(0), "violation": np.zeros(0),
                "worst": np.zeros(0, int), "evaluations": evaluations}
    return {"q": np.concatenate(qs), "cost": np.concatenate(costs), "violation": np.concatenate(viols),
            "worst": np.concatenate(worst), "evaluations": evaluations}


def _diverse(q: np.ndarray, order: np.ndarray, count: int, taken=()) -> list[np.ndarray]:
    """Up to ``count`` rows of ``q`` in ``order``, each > 0.2 rad (some joint) from those taken."""
    picked: list[np.ndarray] = []
    for i in order:
        if all(np.max(np.abs(q[i] - other)) > 0.2 for other in list(taken) + picked):
            picked.append(q[i])
        if len(picked) >= count:
            break
    return picked


def _dwell_start_stages(problem, options):
    """Stages of starts ``(description, [q0, ...], ik_nodes)``, tried in turn until one passes.

    Per grid (``coarse_step_deg``, then :data:`DWELL_REFINEMENT_DEG`): first the cheapest
    feasible nodes, then the least-violating ones (a narrow feasible set may hold no grid node).
    """
    spins = [0.0] if problem.spin == "fixed" else list(angle_grid(math.radians(30.0)))
    steps = [options["coarse_step_deg"]] + [s for s in DWELL_REFINEMENT_DEG if s < options["coarse_step_deg"]]
    for step_deg in steps:
        nodes = _dwell_nodes(problem, math.radians(step_deg), spins)
        q, cost, viol = nodes["q"], nodes["cost"], nodes["violation"]
        feasible = np.flatnonzero(viol == 0.0)
        picked = _diverse(q, feasible[np.argsort(cost[feasible], kind="stable")], options["starts"])
        if picked:
            yield f"{len(picked)} feasible nodes of a {step_deg:g}° grid", picked, nodes
        others = np.flatnonzero(viol > 0.0)
        closest = _diverse(q, others[np.lexsort((cost[others], viol[others]))], options["starts"], picked)
        if closest:
            yield f"{len(closest)} least-violating nodes of a {step_deg:g}° grid", closest, nodes


def _dwell_given_start(problem, options, initial_q, warm_solution):
    """The one start the caller gave (initial_q or warm_solution), checked; None when neither."""
    if warm_solution is not None:
        q0 = np.asarray(warm_solution.q, dtype=float)
        what = f"{warm_solution.method} solution"
        options["warm_start"] = f"{warm_solution.method} solution given"
    elif initial_q is not None:
        q0 = np.asarray(initial_q, dtype=float)
        what = "initial_q"
        options["warm_start"] = "given"
    else:
        return None
    if q0.size != 6 or not np.all(np.isfinite(q0)):
        raise ModelError(f"ipopt {what} for a dwell point must be 6 finite joint angles (rad), shape "
                         f"(6,) or (1, 6); got shape {q0.shape}"
                         + ("" if q0.size != 6 else " with non-finite values"))
    return q0.reshape(6)


def _better_dwell(problem, f: float, q: np.ndarray, best_f: float, best_q: np.ndarray) -> bool:
    """Whether a checked dwell answer beats the best so far: a lower objective, or within the DP's
    tie tolerance the posture nearest the joints' mid-range (as the DP's start rule), so that
    last-bit noise cannot pick between a posture and its ±2π twin (same pose, same objective)."""
    from .dp import TIE_RTOL

    if f < best_f - TIE_RTOL * abs(best_f):
        return True
    if f > best_f + TIE_RTOL * abs(best_f):
        return False
    limits = problem.robot.joint_limits
    mid, span = limits.mean(axis=1), limits[:, 1] - limits[:, 0]
    return float(np.sum(np.abs(q - mid) / span)) < float(np.sum(np.abs(best_q - mid) / span))


def _solve_dwell(problem, options, *, initial_q=None, warm_solution=None):
    clock = PhaseClock()
    given = _dwell_given_start(problem, options, initial_q, warm_solution)
    comp = problem.compiled()
    names = ("max_iter", "tol", "objective_scale", "log_file", "mu_init", "hessian", "linear_solver", "codegen")
    key = ("dwell_nlp",) + tuple(options[n] for n in names)
    if key not in comp._maps:  # the one-point NLP is built once per problem and options
        comp._maps[key] = build_nlp(problem, 1, **{n: options[n] for n in names})
    solver, lbx, ubx, lbg, ubg, p = comp._maps[key]
    clock.lap("build")
    clock.timings["solve"] = 0.0
    stages = iter([("the given start", [given], None)]) if given is not None else \
        _dwell_start_stages(problem, options)
    best = last = None
    nit = nfev = evaluations = n_starts = 0
    tried, nodes, counted = [], None, set()
    while True:
        clock.lap("solve")
        stage = next(stages, None)  # screening a grid of starts is build work
        clock.lap("build")
        if stage is None:
            break
        label, starts, nodes = stage
        tried.append(label)
        if nodes is not None and id(nodes) not in counted:
            counted.add(id(nodes))
            evaluations += nodes["evaluations"]
        for q0 in starts:
            n_starts += 1
            x, stats = _run(solver, q0, lbx, ubx, lbg, ubg, p)
            count = _iterations(stats, options["max_iter"])
            nit += count or 0
            nfev += int(stats.get("n_call_nlp_f", 0)) if count is not None else 0
            q = np.clip(x, problem.robot.joint_limits[:, 0], problem.robot.joint_limits[:, 1])
            f = float(comp.point_nlp(q, comp.parameters[0])[0])
            status = _status(stats)
            passes = status in ("optimal", "feasible") and check(problem, q[None, :])[1]
            last = (f, q, stats)
            if passes and (best is None or _better_dwell(problem, f, q, best[0], best[1])):
                best = (f, q, stats)
        if best is not None:
            break
    clock.lap("solve")
    timings = clock.timings
    where = "; ".join(tried)
    if best is not None:
        _, q, stats = best
        if given is not None:
            text = f"IPOPT: from the given start ({options['warm_start']})"
        elif len(tried) == 1 and "feasible nodes" in tried[0]:
            text = f"IPOPT: best of {n_starts} starts from a {options['coarse_step_deg']:g}° grid"
        else:
            text = f"IPOPT: best of {n_starts} starts ({where})"
        return finish(problem, "ipopt", q[None, :], status=_status(stats), message=text,
                      nit=nit, nfev=nfev + evaluations, timings=timings, options=options)
    if last is None:  # no IK node on any grid: nothing to start from
        grids = ", ".join(f"{s:g}°" for s in [options["coarse_step_deg"]] + list(DWELL_REFINEMENT_DEG)
                          if s <= options["coarse_step_deg"])
        raise InfeasibleError(f"{describe_point(problem, 0)} has no feasible posture: no IK solution "
                              f"within the joint limits at any angle of grids of {grids}")
    f, q, stats = last
    message = (f"IPOPT found no posture passing the re-check from {n_starts} starts ({where}); "
               f"last: {stats.get('return_status', 'unknown')}")
    if given is None and nodes is not None and not np.any(nodes["violation"] == 0.0):
        counts = np.bincount(nodes["worst"], minlength=len(comp.h_names))
        worst = ", ".join(f"{int(c)} violate {name} most" for c, name in zip(counts, comp.h_names) if c)
        raise InfeasibleError(f"{describe_point(problem, 0)} has no feasible posture: {message}; "
                              f"none of the {nodes['evaluations']} IK nodes of the finest grid is "
                              f"feasible ({worst})")
    return finish(problem, "ipopt", q[None, :], status=_status(stats), message=message,
                  nit=nit, nfev=nfev + evaluations, timings=timings, options=options)
