"""Everything a report or an exporter needs from the methods' solutions, computed in one step.

:func:`plan_outcome` turns the runs of one problem (method -> Solution or failure record) into
an :class:`Outcome`, a frozen plain record in SI units: the best method, the executed time law
of every plan, the conventional reference plan and its time law, the optimisation map's cells,
the dwell point's sweep, the compliance ellipsoid data, and the deflection compensation with its
Monte Carlo band. Every part is timed (``Outcome.timings``, seconds). The writers in
:mod:`nlpplan.files.report` only format and write it; they never go back into planning.

The parts share their ladders: the map takes the cells a DP or greedy ladder of this run
recorded; without one it builds a ladder of the map's own (subsampled) points only. The
conventional reference reuses a DP/greedy ladder on its grid, and otherwise screens only the
angles it needs (:func:`nlpplan.planning.solvers.conventional.solve_conventional`).

Two cores at work (:mod:`nlpplan.beside`): when no method of the run brings a ladder to share,
the parts that do not wait for the methods (the conventional reference, its time law, the map's
own ladder) are :func:`plan_independent` — the solve command starts them on a forked child
before the methods run (:func:`start_independent`) and hands them to :func:`plan_outcome`. The
time laws of several plans are computed two at a time. Either way the values are the ones a
serial run computes (``NLPPLAN_SERIAL=1``; ``tests/test_beside.py``).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from ..errors import NlpplanError
from .compensation import Compensation, CompensationSettings, ErrorBand, compensate, error_band
from .ladder import MAP_MAX_POINTS, CellMap, _subsample, angle_grid, build_ladder
from .result import Solution
from .verify import TOLERANCES

__all__ = ["CompensationOutcome", "Ellipsoid", "EllipsoidPosture", "Independent", "MapCells", "Outcome",
           "Sweep", "best_method", "compensation_settings", "conventional_reference", "plan_independent",
           "plan_outcome", "ranked_objective", "start_independent", "start_time_law", "time_law_of"]

SWEEP_STEP_DEG = 1.0  #: α grid of the dwell-point sweep and of the ellipsoid's conventional posture
#: Relative objective difference below which two methods are reported "equal" (the re-check's
#: own tolerance on indices).
TIE_RELATIVE = TOLERANCES["index"]


@dataclass(frozen=True)
class MapCells:
    """The optimisation map: ``cells`` (a :class:`~nlpplan.planning.ladder.CellMap`), the real
    point index of each of its rows (``points``), the grid angles of its columns (rad), the grid
    step (deg), where the ladder came from, whether it is a subsample of the full ladder, and the
    pass starts (real point indices)."""

    cells: CellMap
    points: np.ndarray
    angles: np.ndarray
    step_deg: float
    source: str
    subsampled: bool
    pass_starts: tuple


@dataclass(frozen=True)
class Sweep:
    """Dwell point: the best feasible objective (SI, NaN where none) per grid angle (rad)."""

    angles: np.ndarray
    best: np.ndarray


@dataclass(frozen=True)
class EllipsoidPosture:
    """One posture of the ellipsoid plot: angle (rad), q (rad), objective (SI), the symmetrised
    translational compliance (3, 3) m/N at ``compliance_at``."""

    angle: float
    q: np.ndarray
    objective: float
    compliance: np.ndarray


@dataclass(frozen=True)
class Ellipsoid:
    """Compliance at one point: the best method's optimum and the conventional posture (the
    feasible node of the :data:`SWEEP_STEP_DEG` grid nearest angle 0, lowest cost among its
    branches; None when none is feasible)."""

    method: str
    point: int
    compliance_at: str
    position: np.ndarray
    force: np.ndarray
    optimum: EllipsoidPosture
    conventional: EllipsoidPosture | None
    grid_step_deg: float = SWEEP_STEP_DEG


@dataclass(frozen=True)
class CompensationOutcome:
    """Compensation of every solved method: ``results`` (method -> Compensation), ``refused``
    (method -> the reason), the Monte Carlo ``band`` of ``band_method`` (None when the stiffness
    is taken as exact or nothing was compensated)."""

    settings: CompensationSettings
    results: Mapping[str, Compensation]
    refused: Mapping[str, str]
    band_method: str | None = None
    band: ErrorBand | None = None


@dataclass(frozen=True)
class Outcome:
    """The methods' solutions and everything derived from them (SI), each part timed."""

    runs: Mapping[str, object]
    best: str | None
    time_laws: Mapping[str, object]
    reference: object = None
    reference_time_law: object = None
    optimisation_map: MapCells | None = None
    sweep: Sweep | None = None
    ellipsoid: Ellipsoid | None = None
    compensation: CompensationOutcome | None = None
    #: Milling tasks with a conventional plan: every plan's objective beside its predicted
    #: deflection (:func:`nlpplan.planning.deflection.deflection_comparison`, plain data, m).
    deflection: Mapping | None = None
    #: Problems with a ``[cell]``: per plan (methods and ``conventional``) the smallest clearance
    #: at every CL point (:class:`nlpplan.cell.collision.Clearances`), and the cell's required one (m).
    clearances: Mapping[str, object] | None = None
    clearance_required: float | None = None
    timings: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Independent:
    """The parts of an :class:`Outcome` that need no method's solution (:func:`plan_independent`):
    the conventional reference (Solution or failure record), its time law, the map's cells
    (None for fewer than 2 points) and the seconds each took."""

    reference: object
    reference_time_law: object
    optimisation_map: MapCells | None
    timings: Mapping[str, float]


# ---------------------------------------------------------------------------------------------
def plan_outcome(problem, runs: Mapping[str, object], *, compensate: bool | None = None,
                 reference=None, conventional: bool = False,
                 independent=None, time_laws_started: Mapping[str, object] | None = None) -> Outcome:
    """Everything the report and the exporters need from ``runs`` (method -> Solution or a
    failure record ``{"status", "message"}``), in report order.

    ``compensate`` (default: the problem file's ``[compensation] enabled``) adds the
    compensation of every solved method and the band of the best. ``reference``: the
    conventional plan (Solution or failure record) when already known; a ``conventional`` run
    in ``runs`` serves otherwise; with ``conventional=True`` and neither, it is planned here.
    ``independent``: :func:`plan_independent` of this problem, or the handle
    :func:`start_independent` returned (collected here; the wait is timed as ``waiting_beside``):
    its reference (with ``conventional=True``) and map are used; its stage times are recorded as
    ``beside_<stage>`` (they ran beside the methods, not after them). ``time_laws_started``:
    method -> the handle :func:`start_time_law` returned for that method's Solution in ``runs``
    (started when it finished, while the next methods ran); collected here.
    """
    timings: dict[str, float] = {}

    def timed(name, fn, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            timings[name] = timings.get(name, 0.0) + time.perf_counter() - t0

    runs = dict(runs)
    if compensate is None:
        compensate = compensation_settings(problem).enabled
    best = best_method(problem, runs)
    solved = any(isinstance(r, Solution) for r in runs.values())
    if independent is not None and not isinstance(independent, Independent):
        independent = timed("waiting_beside", independent.result)
    if independent is not None:
        timings.update({f"beside_{k}": float(v) for k, v in independent.timings.items()})
    if reference is None:
        reference = runs.get("conventional")
    if reference is None and conventional and solved:
        reference = independent.reference if independent is not None \
            else timed("conventional", conventional_reference, problem, runs)
    plans = {m: r for m, r in runs.items() if isinstance(r, Solution)}
    if isinstance(reference, Solution) and not any(r is reference for r in plans.values()) \
            and (independent is None or reference is not independent.reference):
        plans[_REFERENCE] = reference
    laws = timed("time_laws", _time_laws, problem, plans, time_laws_started or {})
    reference_law = None
    if isinstance(reference, Solution):
        if independent is not None and reference is independent.reference:
            reference_law = independent.reference_time_law
        else:
            reference_law = laws.pop(_REFERENCE, None) if _REFERENCE in laws \
                else next(laws[m] for m, r in plans.items() if r is reference)
    sweep_ladder = sweep = None
    if problem.kind == "dwell":
        sweep_ladder = timed("sweep", _sweep_ladder, problem, None)
        sweep = timed("sweep", _sweep_of, sweep_ladder)
    ellipsoid = timed("ellipsoid", _ellipsoid, problem, runs, best, sweep_ladder)
    if independent is not None and _map_from_own_ladder(runs):
        cells = independent.optimisation_map if solved and _has_postures(runs) else None
    else:
        cells = timed("optimisation_map", optimisation_map_cells, problem, runs)
    comp = timed("compensation", _compensation, problem, runs, best) if compensate else None
    deflection = timed("deflection", _deflection, problem, runs, reference)
    clearances, required = timed("clearance", _clearances, problem, runs, reference)
    return Outcome(runs=runs, best=best, time_laws=laws, reference=reference,
                   reference_time_law=reference_law, optimisation_map=cells, sweep=sweep,
                   ellipsoid=ellipsoid, compensation=comp, deflection=deflection,
                   clearances=clearances, clearance_required=required, timings=timings)


_REFERENCE = "\0conventional reference"  # the reference's key among the plans whose time laws are computed


def _time_laws(problem, plans: Mapping[str, Solution], started: Mapping[str, object]) -> dict:
    """The time law of every plan: those ``started`` beside collected, the others two at a time
    (:func:`nlpplan.beside.map_pair`) up to :data:`BESIDE_MAX_POINTS` points."""
    from ..beside import map_pair

    names = [name for name in plans if name not in started]
    try:
        if problem.n_points > BESIDE_MAX_POINTS:  # one law's memory at a time
            laws = [time_law_of(problem, plans[name]) for name in names]
        else:
            laws = map_pair(lambda name: time_law_of(problem, plans[name]), names)
        got = dict(zip(names, laws))
        for name, handle in started.items():
            if name in plans:
                got[name] = handle.result()
    finally:  # whatever was not collected (a plan no longer in the runs, an error) is stopped
        for handle in started.values():
            handle.cancel()
    return {name: got[name] for name in plans}


def start_time_law(problem, solution):
    """:func:`time_law_of` ``solution`` started beside the caller (a :class:`nlpplan.beside.Beside`),
    or None for a plan without a path or a path over :data:`BESIDE_MAX_POINTS` points."""
    from ..beside import start

    if not isinstance(solution, Solution) or problem.n_points < 2 or problem.n_points > BESIDE_MAX_POINTS:
        return None
    return start(time_law_of, problem, solution)


def plan_independent(problem) -> Independent:
    """What the report needs that waits for no method (see :class:`Independent`): the
    conventional reference planned on its own, its time law, the map on a ladder of its own."""
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    reference = conventional_reference(problem, {})
    timings["conventional"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    law = time_law_of(problem, reference) if isinstance(reference, Solution) else None
    timings["time_laws"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    cells = _map_cells(problem, *_map_ladder(problem, {})) if problem.n_points >= 2 else None
    timings["optimisation_map"] = time.perf_counter() - t0
    return Independent(reference, law, cells, timings)


#: Longer paths compute their plans' time laws one at a time, not two side by side (each law's
#: memory: ~2.3 kB a point).
BESIDE_MAX_POINTS = 200_000
#: What the child of :func:`plan_independent` takes of its own per CL point (bytes): the
#: conventional reference's screen and plan, then its time law (4.7 kB a point measured at
#: 100,000 points: 171 MB loaded, 637 MB at the child's peak; docs/windows.md), with a margin.
INDEPENDENT_BYTES_PER_POINT = 6_000
#: Share of the memory available at the start that the child may take beside the methods.
INDEPENDENT_MEMORY_SHARE = 0.5


def independent_fits(n_points: int, available: int | None = None) -> bool:
    """True when the child of :func:`plan_independent` fits beside the methods: always up to
    :data:`BESIDE_MAX_POINTS` points; beyond, when its estimated memory
    (:data:`INDEPENDENT_BYTES_PER_POINT` a point) is at most :data:`INDEPENDENT_MEMORY_SHARE` of
    ``available`` bytes (default: what the system has available now). A windowed solve's own
    memory does not grow with the window count, so on a machine with room the million-point
    command plans its report beside the solve; with less, after it (the same values)."""
    if n_points <= BESIDE_MAX_POINTS:
        return True
    from .solvers.window_size import available_memory

    room = available_memory() if available is None else int(available)
    return n_points * INDEPENDENT_BYTES_PER_POINT <= INDEPENDENT_MEMORY_SHARE * room


def independent_applies(problem, methods, cluster: bool = False) -> bool:
    """True when :func:`plan_independent` computes what the outcome of ``methods`` would, and is
    worth a child of its own: a path or raster of 2 or more points whose child fits the memory
    (:func:`independent_fits`), no ``conventional`` run of its own, and no method that brings
    a ladder to share (DP, greedy). With a Dask ``cluster`` for the windows (whose local workers
    each load the whole problem), only up to :data:`BESIDE_MAX_POINTS` points."""
    if cluster and problem.n_points > BESIDE_MAX_POINTS:
        return False
    return problem.kind in ("path", "raster") and 2 <= problem.n_points \
        and not {"conventional", "dp", "greedy"} & set(methods) and independent_fits(problem.n_points)


def start_independent(problem, methods, cluster: bool = False):
    """:func:`plan_independent` started beside the caller (a :class:`nlpplan.beside.Beside`;
    ``.result()`` collects it), or None when it does not apply (:func:`independent_applies`)."""
    from ..beside import start

    if not independent_applies(problem, methods, cluster):
        return None
    return start(plan_independent, problem)


def _map_from_own_ladder(runs: Mapping[str, object]) -> bool:
    """True when no run holds a ladder with cells (the map then builds its own)."""
    return not any(isinstance(runs.get(m), Solution) and runs[m].extra.get("ladder") is not None
                   and runs[m].extra["ladder"].cells is not None for m in ("dp", "greedy"))


def _has_postures(runs: Mapping[str, object]) -> bool:
    return any(isinstance(r, Solution) and r.table is not None for r in runs.values())


#: Above this many CL points a plan's clearances are measured exactly only where they come
#: closer than CLEARANCE_WITHIN (m); farther points get that value as a lower bound.
EXACT_CLEARANCE_POINTS = 2000
CLEARANCE_WITHIN = 0.05


def _clearances(problem, runs: Mapping[str, object], reference):
    """The smallest clearance at each CL point of every plan, for a problem with a cell."""
    from ..cell.scene import cell_of

    cell = cell_of(problem)
    if cell is None:
        return None, None
    from ..cell.collision import collision_scene

    scene = collision_scene(problem)
    plans = {m: r for m, r in runs.items() if isinstance(r, Solution) and r.q is not None}
    if isinstance(reference, Solution) and reference.q is not None and "conventional" not in plans:
        plans["conventional"] = reference
    out = {}
    for method, solution in plans.items():
        Q = np.asarray(solution.q, dtype=float)
        finite = np.all(np.isfinite(Q), axis=1)
        if not finite.all():
            continue
        within = None if len(Q) <= EXACT_CLEARANCE_POINTS else max(CLEARANCE_WITHIN, 2 * cell.clearance)
        out[method] = scene.clearances(Q, within=within)
    return out, float(cell.clearance)


def _deflection(problem, runs: Mapping[str, object], reference):
    """The objective beside the predicted deflection of every solved plan and the conventional
    one (milling only: the components are the cutting frame's), or None."""
    from .deflection import deflection_comparison

    if problem.task.kind != "milling" or not isinstance(reference, Solution) or reference.q is None:
        return None
    plans = {m: r.q for m, r in runs.items()
             if isinstance(r, Solution) and r.q is not None and m != "conventional"
             and np.all(np.isfinite(r.q))}
    if not plans or not np.all(np.isfinite(reference.q)):
        return None
    plans["conventional"] = reference.q
    return deflection_comparison(problem, plans, reference="conventional")


# ---------------------------------------------------------------------------------------------
# the best method
# ---------------------------------------------------------------------------------------------
def ranked_objective(problem, solution: Solution) -> float:
    """What methods are ranked by (SI): the objective, plus ``time_weight · Σ Δt`` when the
    segment times are variables (the methods minimise that sum)."""
    fun = float(solution.fun)
    solved = 0 if solution.table is None else len(solution.table)
    if problem.variable_times and "planned_cycle_time" in solution.extra and solved == problem.n_points:
        return fun + problem.objective.time_weight * float(solution.extra["planned_cycle_time"])
    return fun


def best_method(problem, runs: Mapping[str, object]) -> str | None:
    """The successful method, solved on every point, with the lowest finite ranked objective."""
    best, best_value = None, math.inf
    for method, run in runs.items():
        if not isinstance(run, Solution) or not run.success or run.table is None \
                or len(run.table) != problem.n_points:
            continue
        value = ranked_objective(problem, run)
        if math.isfinite(value) and value < best_value:
            best, best_value = method, value
    return best


# ---------------------------------------------------------------------------------------------
# time laws
# ---------------------------------------------------------------------------------------------
def time_law_of(problem, solution):
    """The executed time law of ``solution`` (:class:`~nlpplan.planning.time_law.TimeLaw`), or
    None when it has no full posture sequence. Falls back to the planned times, saying why, when
    ``[time_law] enabled = false`` or the robot states no joint accelerations."""
    from .time_law import executed_time_law, say_once, time_law_for

    if not isinstance(solution, Solution) or solution.table is None or problem.n_points < 2 \
            or len(solution.table) != problem.n_points or not np.all(np.isfinite(solution.q)) \
            or not np.any(np.isfinite(problem.task.segment_times)):  # independent points: no path
        return None
    disabled = (problem.settings.get("_time_law") or {}).get("enabled") is False
    if not disabled and problem.robot.max_joint_acceleration is None:
        reason = (f"planned segment times: robot {problem.robot.name} states no joint accelerations "
                  "([joints] max_acceleration_deg_per_s2), so the executed time law was not computed")
        say_once(reason)
        return executed_time_law(problem, solution, use_toppra=False, fallback_reason=reason)
    return time_law_for(problem, solution)  # the exporter's rule for [time_law] enabled


# ---------------------------------------------------------------------------------------------
# the conventional reference
# ---------------------------------------------------------------------------------------------
def _shared_ladder(problem, runs: Mapping[str, object], options: Mapping):
    """A full ladder of this run (DP's, else greedy's) on the grid ``options`` name, or None."""
    want = [float(options.get(k, d)) for k, d in (("gamma_step_deg", 1.0), ("angle_min_deg", -180.0),
                                                   ("angle_max_deg", 180.0))]
    for name in ("dp", "greedy"):
        run = runs.get(name)
        if not isinstance(run, Solution) or run.extra.get("ladder") is None \
                or run.options.get("knot_every", 1) != 1:
            continue
        got = [float(run.options.get(k, d)) for k, d in (("gamma_step_deg", 1.0), ("angle_min_deg", -180.0),
                                                          ("angle_max_deg", 180.0))]
        if got == want and len(run.extra["ladder"].layers) == problem.n_points:
            return run.extra["ladder"]
    return None


def conventional_reference(problem, runs: Mapping[str, object]):
    """The conventional plan every report compares against: a Solution, or a failure record
    ``{"status": "infeasible", "message": ...}``. Reuses a DP/greedy ladder of ``runs`` on the
    same grid; otherwise the conventional method screens only the angles it needs."""
    from .solvers import solve as run_method

    if "conventional" in runs:
        return runs["conventional"]
    options = problem.settings.get("conventional", {})
    ladder = _shared_ladder(problem, runs, options)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the methods already said what applies here
            if ladder is not None:
                return run_method(problem, "conventional", ladder=ladder)
            narrow = _angle_zero_ladder(problem, options)
            if narrow is not None:
                try:
                    return run_method(problem, "conventional", ladder=narrow)
                except NlpplanError:
                    pass  # some point needs another angle: the full grid decides (and says why)
            return run_method(problem, "conventional")
    except NlpplanError as exc:
        return {"status": "infeasible", "message": str(exc)}


def _angle_zero_ladder(problem, options: Mapping):
    """A ladder of every point at the grid angle(s) nearest 0 only: what the conventional plan
    takes wherever a feasible posture there is reachable.

    The conventional plan picks, at each point, the reachable node nearest angle 0; while a node
    at angle 0 is reachable at every point, its choices on this ladder are, step by step, the
    ones it makes on the full grid (the angle-0 nodes rank first there, in the same order). Where
    it is not, the plan on this ladder fails and the full grid is used instead. None when the
    grid has no angle to offer."""
    step, lower, upper = (math.radians(float(options.get(k, d))) for k, d in
                          (("gamma_step_deg", 1.0), ("angle_min_deg", -180.0), ("angle_max_deg", 180.0)))
    try:
        grid = angle_grid(step, lower, upper)
    except NlpplanError:
        return None
    distance = np.abs(np.angle(np.exp(1j * grid)))
    return build_ladder(problem, grid[distance <= distance.min() + 1e-12])


# ---------------------------------------------------------------------------------------------
# the optimisation map
# ---------------------------------------------------------------------------------------------
def optimisation_map_cells(problem, runs: Mapping[str, object]) -> MapCells | None:
    """The map of a path or raster (None for one point, or when no method has postures)."""
    if problem.n_points < 2 or not _has_postures(runs):
        return None
    return _map_cells(problem, *_map_ladder(problem, runs))


def _map_cells(problem, ladder, index, source) -> MapCells:
    from .solvers.conventional import pass_starts

    cells = ladder.cells
    step = float(math.degrees(ladder.angles[1] - ladder.angles[0])) if ladder.angles.size > 1 else 360.0
    points = index[cells.points]
    subsampled = bool(cells.points.size < problem.n_points or cells.angle_index.size < ladder.angles.size)
    return MapCells(cells, points, ladder.angles[cells.angle_index], step, source, subsampled,
                    tuple(int(index[s]) for s in pass_starts(problem) if s < len(index)))


def _map_ladder(problem, runs: Mapping[str, object]):
    """(ladder, real point index per ladder point, where it came from)."""
    for name, source in (("dp", "the DP's ladder"), ("greedy", "the greedy method's ladder")):
        run = runs.get(name)
        if isinstance(run, Solution) and run.extra.get("ladder") is not None \
                and run.extra["ladder"].cells is not None:
            ladder = run.extra["ladder"]
            knots = run.extra.get("knots")
            index = np.asarray(knots, dtype=int) if knots is not None else np.arange(len(ladder.layers))
            return ladder, index, source
    points = _subsample(problem.n_points, MAP_MAX_POINTS)  # only the points the map records
    return build_ladder(problem, angle_grid(math.radians(1.0)), points=points), \
        np.arange(problem.n_points), "a 1° ladder built for the map (no DP in this run)"


# ---------------------------------------------------------------------------------------------
# dwell sweep and ellipsoid
# ---------------------------------------------------------------------------------------------
def _sweep_ladder(problem, point: int | None):
    points = None if point is None else [point]
    return build_ladder(problem, angle_grid(math.radians(SWEEP_STEP_DEG)), points=points)


def _sweep_of(ladder) -> Sweep:
    layer = ladder.layers[0]
    best = np.full(ladder.angles.size, np.inf)
    np.minimum.at(best, layer.angle_index, layer.cost)
    best[~np.isfinite(best)] = np.nan
    return Sweep(ladder.angles, best)


def _ellipsoid(problem, runs: Mapping[str, object], best: str | None, ladder) -> Ellipsoid | None:
    """Translational compliance at the best optimum and at the conventional posture."""
    if best is None:
        return None
    sol = runs[best]
    k = 0 if problem.n_points == 1 else problem.n_points // 2
    at = problem.objective.compliance_at
    optimum = _posture(problem, sol.q[k], float(sol.gamma[k]), float(sol.table["objective"].iloc[k]), at)
    if ladder is None:  # the conventional posture is a node at angle 0 when one is reachable: only
        # that angle first (exact: the 1° grid holds 0), the whole sweep only when none is
        # (a numeric-IK robot pays seconds per target: 360 ran over half an hour on the UR10e)
        ladder = build_ladder(problem, np.zeros(1), points=[k])
        if not ladder.layers[0].size:
            ladder = _sweep_ladder(problem, k)
    layer = ladder.layers[0]
    conventional = None
    if layer.size:
        angles = ladder.angles[layer.angle_index]
        distance = np.abs(np.angle(np.exp(1j * angles)))
        nearest = distance <= distance.min() + 1e-12
        i = int(np.flatnonzero(nearest)[np.argmin(layer.cost[nearest])])
        conventional = _posture(problem, layer.q[i], float(angles[i]), float(layer.cost[i]), at)
    return Ellipsoid(best, int(k), at, np.asarray(problem.points[k], dtype=float),
                     np.asarray(problem.task.forces[k], dtype=float), optimum, conventional)


def _posture(problem, q, angle: float, objective: float, at: str) -> EllipsoidPosture:
    C = np.asarray(problem.robot.compliance(q, at=at))[:3, :3]
    return EllipsoidPosture(float(angle), np.asarray(q, dtype=float), float(objective), 0.5 * (C + C.T))


# ---------------------------------------------------------------------------------------------
# compensation
# ---------------------------------------------------------------------------------------------
def compensation_settings(problem) -> CompensationSettings:
    """The problem file's ``[compensation]`` table (defaults when it has none)."""
    value = problem.settings.get("_compensation")
    return value if isinstance(value, CompensationSettings) else CompensationSettings()


def _compensation(problem, runs: Mapping[str, object], best: str | None) -> CompensationOutcome:
    """Compensate every solved method (a refusal is kept with its reason); the band of the best."""
    cfg = compensation_settings(problem)
    results, refused = {}, {}
    for method, run in runs.items():
        if not isinstance(run, Solution) or run.table is None or len(run.q) != problem.n_points \
                or not np.all(np.isfinite(run.q)):
            continue
        try:
            results[method] = compensate(problem, run, tol=cfg.tol, max_iter=cfg.max_iter)
        except NlpplanError as exc:
            refused[method] = str(exc)
    target = best if best in results else next(iter(results), None)
    band = None
    if target is not None and cfg.stiffness_rel_std > 0:
        band = error_band(problem, results[target], stiffness_rel_std=cfg.stiffness_rel_std,
                          samples=cfg.samples, seed=cfg.seed)
    return CompensationOutcome(cfg, results, refused, target if band is not None else None, band)
