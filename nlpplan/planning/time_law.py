"""The executed time law: how fast the robot really moves along the planned postures.

Once the postures ``q_k`` are fixed, the joint path is the cubic spline through them,
parametrised by ``s`` = the TCP's arc length along the CL polyline of its pass. The time law
``s(t)`` is the time-optimal one (TOPP-RA, the ``toppra`` library) under

* joint speed limits ``|q̇_j| ≤ ω_j`` (the robot's ``max_joint_speed``, the full limit: the
  smoothness factor δ is a planning margin, not a controller limit),
* joint acceleration limits ``|q̈_j| ≤ a_j`` (``max_joint_acceleration``); a robot that states
  none (``max_joint_acceleration`` None, e.g. freshly imported from a URDF) gets the law on the
  speed limits alone (source ``"toppra_speed_only"``, said in the message),
* the programmed feed ``ṡ ≤ v_k`` on segment k: a virtual 7th coordinate equal to ``s`` whose
  speed limit is the feed (so the robot never cuts faster than programmed),

starting and ending each pass at rest. Rapid moves between passes are not timed (a pass start's
time equals the previous pass's end). Constraints hold exactly at the grid points (the waypoints
and ``grid_per_segment − 1`` points inside each segment; by default an adaptive grid, refined
where the sampled law exceeds a joint limit by more than ``LIMIT_TOLERANCE``, see
:data:`GRID_START_POINTS`); in between the spline's curvature can exceed a joint limit by a
fraction of a percent (see the tests).

When ``toppra`` (a dependency) is missing or fails, the law falls back to the planned segment
times — the solution's ``extra["dt"]`` (its feed overrides), else the task's — at constant speed
per segment and says so: once as a :class:`TimeLawWarning` and always in :attr:`TimeLaw.message`
/ :attr:`TimeLaw.source`.

The plain entry points for reports and exporters: :func:`time_law_for` (honours the problem's
``[time_law] enabled``) and :func:`executed_time_law`.
"""

from __future__ import annotations

import importlib
import math
import sys
import types
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import ModelError

#: Grid intervals per segment for TOPP-RA: at most 32 (the sampled law then exceeds a joint
#: limit by < 0.1 % between grid points on the tests' paths).
GRID_PER_SEGMENT_MAX = 32
#: The adaptive grid (no ``grid_per_segment`` given): a pass starts with ~``GRID_START_POINTS``
#: grid points (1 to 32 per segment); every segment where the sampled law (5 points inside each
#: grid interval, evenly in s) exceeds a joint speed or acceleration limit by more than ``LIMIT_TOLERANCE``
#: gets ``_REFINE_FACTOR`` times more intervals, with its neighbours, up to 32, and the pass is
#: solved again. The feed cap needs no refinement: s-dot squared is linear in s between grid
#: points, so the speed never exceeds the larger of its two ends.
GRID_START_POINTS = 2000
LIMIT_TOLERANCE = 1e-3
_REFINE_FACTOR = 16
_SAMPLE_FRACTIONS = np.array([1 / 6, 2 / 6, 3 / 6, 4 / 6, 5 / 6])
#: Extra grid points halving the first and last interval of a pass (start and stop at rest)
#: down to ``_END_INTERVAL`` m (finer intervals make TOPP-RA's controllable sets ill-conditioned).
_END_REFINEMENT = 24
_END_INTERVAL = 1e-6
#: m: a shorter segment is a reorientation in place (the task's own minimum segment length).
_ZERO_LENGTH = 1e-9
_SAID: set = set()


class TimeLawWarning(UserWarning):
    """The executed time law could not be computed with TOPP-RA; planned times used instead."""

    @classmethod
    def reissue(cls, message) -> None:
        """Say ``message`` (raised on a forked child, :mod:`nlpplan.beside`) here, once."""
        say_once(str(message))


@dataclass(frozen=True, eq=False)
class TimeLaw:
    """Per-point times and per-segment TCP speeds of one executed (or fallback) time law (SI).

    * ``t`` (M,) s: time at each point (0 at the first; rapids between passes take 0 s; a
      reorientation in place, a zero-length segment, takes its planned time at rest).
    * ``segment_speed`` (M−1,) m/s: mean TCP speed on segment k → k+1 (``L_k / Δt_k``); NaN on a
      segment that crosses a pass boundary (a rapid move).
    * ``programmed_feed`` (M−1,) m/s: the CAM feed of each segment (NaN across a pass boundary).
    * ``planned_dt`` (M−1,) s: the planned segment times the postures were chosen for.
    * ``source``: ``"toppra"`` (time-optimal law), ``"toppra_speed_only"`` (the robot states no
      joint accelerations: joint speed limits and the feed only) or ``"planned"`` (fallback);
      ``message`` says which and why.
    * ``pieces``: per pass (split where a rapid meets a cut) ``(first point, last point, t0, trajectory)`` with the
      pass's trajectory (:class:`PassTrajectory`, callable ``traj(t, order)``, local time) — empty for the fallback.
    """

    t: np.ndarray
    segment_speed: np.ndarray
    programmed_feed: np.ndarray
    planned_dt: np.ndarray
    source: str
    message: str
    pieces: tuple = field(default=(), repr=False)

    @property
    def cycle_time(self) -> float:
        """Executed cycle time (s), rapids excluded."""
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    @property
    def planned_cycle_time(self) -> float:
        """Σ planned Δt_k (s) over the cutting segments."""
        return float(np.nansum(self.planned_dt))

    @property
    def dt(self) -> np.ndarray:
        """(M−1,) s: executed segment times (0 across a pass boundary)."""
        return np.diff(self.t)

    @property
    def feed_override(self) -> np.ndarray:
        """(M−1,) executed / programmed feed (≤ 1 up to rounding; NaN across a pass boundary)."""
        return self.segment_speed / self.programmed_feed

    def sample(self, dt: float) -> dict:
        """The executed motion sampled every ``dt`` s per pass: ``t``, ``q`` (N, 6), ``s`` (N,)
        and ``pass`` (N,) (the toppra law only; the fallback has no continuous law)."""
        if not self.pieces:
            raise ModelError(f"the time law has no continuous trajectory to sample ({self.message})")
        out = {"t": [], "q": [], "s": [], "pass": []}
        for p, (_, _, t0, traj) in enumerate(self.pieces):
            duration = traj.duration
            n = max(2, int(math.ceil(duration / dt)) + 1)
            local = np.linspace(0.0, duration, n)
            x = np.atleast_2d(traj(local))
            out["t"].append(t0 + local)
            out["q"].append(x[:, :6])
            out["s"].append(x[:, 6])
            out["pass"].append(np.full(n, p))
        return {k: np.concatenate(v) for k, v in out.items()}


def say_once(message: str) -> None:
    """Warn with ``message`` once per process (the fallback must never be silent)."""
    if message not in _SAID:
        _SAID.add(message)
        warnings.warn(message, TimeLawWarning, stacklevel=3)


def executed_time_law(problem, solution, *, planned_dt=None, grid_per_segment: int | None = None,
                      use_toppra: bool = True, fallback_reason: str | None = None) -> TimeLaw:
    """The time-optimal law of ``solution``'s postures on ``problem``'s path (see the module).

    ``solution``: a :class:`~nlpplan.planning.result.Solution` or an (M, 6) array of joint angles
    (rad). ``planned_dt`` (M−1,) s: the planned segment times (default: the solution's
    ``extra["dt"]`` when the segment times were variables, else the task's ``L_k / v_k``).
    Without ``problem.robot.max_joint_acceleration`` the law runs on the joint speed limits and
    the feed alone (source ``"toppra_speed_only"``). ``use_toppra=False`` forces the fallback
    (the planned times), whose message is ``fallback_reason``.
    """
    Q = np.asarray(getattr(solution, "q", solution), dtype=float).reshape(-1, 6)
    task = problem.task
    M = task.n_points
    if Q.shape[0] != M or not np.all(np.isfinite(Q)):
        raise ModelError(f"time law: need {M} finite postures (M x 6 rad), got shape {Q.shape}")
    if planned_dt is None:
        extra = getattr(solution, "extra", {}) or {}
        planned_dt = extra.get("dt", None)
    fixed_dt = np.asarray(task.segment_times, dtype=float)
    planned_dt = fixed_dt if planned_dt is None else np.asarray(planned_dt, dtype=float)
    lengths = np.linalg.norm(np.diff(task.positions, axis=0), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        feed = lengths / fixed_dt
    robot = problem.robot
    if grid_per_segment is None:
        grid_per_segment = (problem.settings.get("_time_law") or {}).get("grid_per_segment")
    rapid = np.asarray(task.data.get("rapid", np.zeros(M)), dtype=float)[:-1] > 0
    rest = np.zeros(M, dtype=bool)  # where a rapid meets a cut: the robot arrives at rest
    rest[1:-1] = rapid[1:] != rapid[:-1]
    return time_optimal_law(lengths, Q, feed, robot.max_joint_speed, robot.max_joint_acceleration,
                            planned_dt=planned_dt, pass_starts=task.pass_starts(), rest_points=rest,
                            grid_per_segment=grid_per_segment, use_toppra=use_toppra,
                            fallback_reason=fallback_reason, robot_name=robot.name)


def time_law_for(problem, solution, *, planned_dt=None) -> TimeLaw:
    """:func:`executed_time_law` as the problem file asks for it: ``[time_law] enabled = false``
    gives the planned segment times (the solution's, or ``planned_dt``), saying so."""
    settings = problem.settings.get("_time_law") or {}
    if settings.get("enabled") is False:
        return executed_time_law(problem, solution, planned_dt=planned_dt, use_toppra=False,
                                 fallback_reason="planned segment times: [time_law] enabled = false")
    return executed_time_law(problem, solution, planned_dt=planned_dt)


def time_optimal_law(lengths, Q, feed, max_speed, max_acceleration, *, planned_dt=None,
                     pass_starts=None, rest_points=None, grid_per_segment: int | None = None,
                     use_toppra: bool = True, fallback_reason: str | None = None,
                     robot_name: str = "the robot") -> TimeLaw:
    """The law on plain data: segment lengths (M−1,) m, postures (M, 6) rad, feeds (M−1,) m/s,
    joint limits (6,) rad/s and rad/s² (``max_acceleration`` None: speed limits only), planned
    segment times (M−1,) s, pass starts (M,) bool, ``rest_points`` (M,) bool: points inside a
    pass where the motion stops and starts again (a rapid meeting a cut: TOPP-RA runs on each
    side separately, so a long rapid and a short cut do not share one joint spline)."""
    Q = np.asarray(Q, dtype=float)
    M = Q.shape[0]
    lengths = np.asarray(lengths, dtype=float).reshape(M - 1)
    feed = np.asarray(feed, dtype=float).reshape(M - 1).copy()
    planned_dt = (lengths / feed if planned_dt is None else np.asarray(planned_dt, dtype=float)).copy()
    starts = np.zeros(M, bool) if pass_starts is None else np.asarray(pass_starts, bool).copy()
    starts[0] = True
    # A zero-length segment with a finite time is a reorientation in place (the TCP stands,
    # the joints turn): it keeps its planned time, and the TOPP-RA passes split around it.
    reorient = (lengths < _ZERO_LENGTH) & np.isfinite(planned_dt) & (planned_dt > 0) & ~starts[1:]
    # Segment k → k+1 is a rapid (untimed) when point k+1 starts a pass, or when the task gives
    # it no finite time (independent points: inf segment times, zero feed).
    rapid = starts[1:] | (~(np.isfinite(feed) & (feed > 0)) & ~reorient)
    starts[1:] |= rapid | reorient
    feed[rapid] = np.nan
    planned_dt[rapid] = 0.0
    if grid_per_segment is not None and grid_per_segment < 1:
        raise ModelError(f"time law: grid_per_segment must be >= 1, got {grid_per_segment}")
    if not use_toppra:
        return _planned_law(lengths, feed, planned_dt, rapid,
                            fallback_reason or "planned segment times (toppra not asked for)")
    try:
        import_toppra()  # a dependency of nlpplan; imported here, where it is used
    except ImportError:
        message = ("toppra is not installed (a dependency of nlpplan: pip install toppra): the "
                   "executed time law falls back to the planned segment times")
        say_once(message)
        return _planned_law(lengths, feed, planned_dt, rapid, message)
    t = np.zeros(M)
    pieces = []
    bounds = np.flatnonzero(np.append(starts, True))
    for a, b in zip(bounds[:-1], bounds[1:]):  # points a .. b-1 form one pass
        t0 = t[a - 1] + (planned_dt[a - 1] if reorient[a - 1] else 0.0) if a > 0 else 0.0
        t[a] = t0
        if b - a < 2:
            continue
        cuts = [a] + ([] if rest_points is None else
                      [int(r) for r in np.flatnonzero(np.asarray(rest_points, bool)[a + 1:b - 1]) + a + 1]) + [b - 1]
        for u, w in zip(cuts[:-1], cuts[1:]):  # points u .. w, at rest at both ends
            try:
                local, traj = _toppra_pass(lengths[u:w], Q[u:w + 1], feed[u:w], np.asarray(max_speed, float),
                                           None if max_acceleration is None else np.asarray(max_acceleration, float),
                                           grid_per_segment)
            except _ToppraFailed as exc:
                message = (f"toppra failed on the pass starting at point {a} ({exc}): the executed time law "
                           "falls back to the planned segment times")
                say_once(message)
                return _planned_law(lengths, feed, planned_dt, rapid, message)
            t[u:w + 1] = t[u] + local
            pieces.append((int(u), int(w), float(t[u]), PassTrajectory.of(traj)))
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.where(rapid, np.nan, np.where(reorient, 0.0, lengths / np.diff(t)))
    if max_acceleration is None:
        return TimeLaw(t, speed, feed, planned_dt, "toppra_speed_only",
                       f"time-optimal law (TOPP-RA) on the joint speed limits alone: {robot_name} states "
                       "no joint accelerations ([joints] max_acceleration_deg_per_s2), so every "
                       "acceleration is taken as unlimited; TCP speed capped at the programmed feed",
                       tuple(pieces))
    return TimeLaw(t, speed, feed, planned_dt, "toppra",
                   "time-optimal law (TOPP-RA): joint speed and acceleration limits, TCP speed "
                   "capped at the programmed feed", tuple(pieces))


class _ToppraFailed(Exception):
    pass


@dataclass(frozen=True, eq=False)
class PassTrajectory:
    """The executed trajectory of one pass as plain arrays: toppra's ``ParametrizeConstAccel``
    (the law) over its ``SplineInterpolator`` (the path, a SciPy cubic spline), read out.

    The law: on grid interval i the path parameter has the constant acceleration ``us[i]``, so
    ``s(t) = ss[i] + sd[i]·τ + us[i]·τ²/2``, ``ṡ = sd[i] + us[i]·τ``, τ = t − ts[i] (toppra's own
    rule, ``ParametrizeConstAccel._eval_params``). The path: on knot interval k the cubic
    ``x(s) = Σ_m coef[m, k]·(s − knots[k])^(3−m)`` (SciPy ``PPoly``'s layout; outside the knots
    the end pieces continue, as SciPy extrapolates). ``x`` is (q1..q6, arc length).

    Why not keep toppra's object: unpickling it imports toppra, SciPy's interpolation and
    matplotlib's pyplot (0.95 s of every ``nlpplan solve`` whose time laws ran on a forked child,
    measured with cProfile on the 10,000-point command), and its evaluation loops in Python per
    sample. Same numbers bit for bit (``tests/test_time_law.py`` compares it with toppra's
    evaluation) at local times in [0, duration]; before 0 toppra would take its last grid
    interval, this class the first (nlpplan samples only inside)."""

    ts: np.ndarray      # (G,) s: time at each grid point, from 0
    ss: np.ndarray      # (G,) path parameter (arc length, m) at each grid point
    sd: np.ndarray      # (G,) path speed ṡ at each grid point
    us: np.ndarray      # (G−1,) path acceleration s̈ per grid interval
    knots: np.ndarray   # (K,) the spline's breakpoints (the waypoints' arc lengths)
    coef: np.ndarray    # (4, K−1, 7) the spline's coefficients, highest power first

    @classmethod
    def of(cls, traj) -> "PassTrajectory":
        """Read out toppra's trajectory (its ``ParametrizeConstAccel`` over a ``SplineInterpolator``)."""
        spline = traj._path.cspl
        return cls(np.array(traj._ts, dtype=float), np.array(traj._ss, dtype=float),
                   np.array(traj._velocities, dtype=float), np.array(traj._us, dtype=float),
                   np.array(spline.x, dtype=float), np.array(spline.c, dtype=float))

    @property
    def duration(self) -> float:
        return float(self.ts[-1] - self.ts[0])

    def __call__(self, t, order: int = 0) -> np.ndarray:
        """Position (``order`` 0), velocity (1) or acceleration (2) at local times ``t`` (N, 7)."""
        t = np.asarray(t, dtype=float)
        scalar = t.ndim == 0
        t = np.atleast_1d(t)
        i = np.clip(np.searchsorted(self.ts, t, side="right") - 1, 0, self.us.size - 1)
        tau = t - self.ts[i]
        s = self.ss[i] + tau * self.sd[i] + 0.5 * tau ** 2 * self.us[i]
        if order == 0:
            out = self._path(s, 0)
        elif order == 1:
            out = self._path(s, 1) * (self.sd[i] + tau * self.us[i])[:, None]
        elif order == 2:
            out = self._path(s, 2) * ((self.sd[i] + tau * self.us[i]) ** 2)[:, None] \
                + self._path(s, 1) * self.us[i][:, None]
        else:
            raise ModelError(f"time law: derivative order {order} is not available (0, 1 or 2)")
        return out[0] if scalar else out

    def _path(self, s: np.ndarray, order: int) -> np.ndarray:
        """The spline as toppra evaluates it, operation for operation (so bit for bit): its
        ``cspl``, ``cspld = cspl.derivative()`` and ``cspldd``, each a SciPy ``PPoly`` summed
        term by term in rising powers (``scipy.interpolate._ppoly.evaluate``: Σ c_m·(x^m)), the
        derivatives' coefficients scaled as ``PPoly.derivative`` scales them (3·c3, 2·c2; then
        (3·c3)·2)."""
        k = np.clip(np.searchsorted(self.knots, s, side="right") - 1, 0, self.knots.size - 2)
        x = (s - self.knots[k])[:, None]
        c3, c2, c1, c0 = self.coef[:, k, :]
        x2 = x * x
        if order == 0:
            return ((c0 + c1 * x) + c2 * x2) + c3 * (x2 * x)
        if order == 1:
            return (c1 + (c2 * 2.0) * x) + (c3 * 3.0) * x2
        return c2 * 2.0 + ((c3 * 3.0) * 2.0) * x


class _PyplotOnFirstUse(types.ModuleType):
    """Stands in for ``matplotlib.pyplot`` while toppra is imported (see :func:`import_toppra`):
    the first attribute anyone asks of it imports the real module and answers from there."""

    def __getattr__(self, name):
        if sys.modules.get("matplotlib.pyplot") is self:
            del sys.modules["matplotlib.pyplot"]
        real = importlib.import_module("matplotlib.pyplot")
        return getattr(real, name)


def import_toppra():
    """``import toppra``, without the ``matplotlib.pyplot`` it imports at module level.

    toppra 0.6's ``algorithm.algorithm`` and ``parametrizer`` import pyplot only for their
    debugging plots (``compute_feasible_sets`` plots, ``plot_parametrization``), which nlpplan
    never calls; importing pyplot took 0.37 s of the 0.9 s ``import toppra`` costs every process
    that computes a time law (measured with ``python -X importtime``), twice per ``nlpplan solve``
    (the reference's and the methods' laws run in children of their own). While toppra is
    imported, ``sys.modules["matplotlib.pyplot"]`` is a stand-in that imports the real pyplot on
    its first use, and it is removed right after, so ``import matplotlib.pyplot`` anywhere else
    gets the real module. Where pyplot is imported already, nothing is replaced."""
    if sys.modules.get("toppra") is not None:  # (None: a blocked import, which raises below)
        return sys.modules["toppra"]
    stand_in = None
    if "matplotlib.pyplot" not in sys.modules:
        stand_in = _PyplotOnFirstUse("matplotlib.pyplot")
        sys.modules["matplotlib.pyplot"] = stand_in
    try:
        import toppra
    finally:
        if stand_in is not None and sys.modules.get("matplotlib.pyplot") is stand_in:
            del sys.modules["matplotlib.pyplot"]
    return toppra


def _toppra_pass(lengths, Q, feed, max_speed, max_acceleration, per_segment: int | None):
    """TOPP-RA on one pass: (times at the waypoints from 0, the trajectory); ``max_acceleration``
    None: the joint speed limits and the feed alone. ``per_segment`` None: the adaptive grid
    (:data:`GRID_START_POINTS`, refined where the sampled law exceeds a limit)."""
    toppra = import_toppra()

    s_way = np.concatenate([[0.0], np.cumsum(lengths)])
    X = np.column_stack([Q, s_way])  # the virtual 7th coordinate: the arc length itself
    path = toppra.SplineInterpolator(s_way, X)
    if per_segment is not None:
        return _toppra_on_grid(path, s_way, np.full(len(lengths), int(per_segment)), feed, max_speed,
                               max_acceleration)[:2]
    counts = np.full(len(lengths), int(np.clip(GRID_START_POINTS // max(len(lengths), 1), 1, GRID_PER_SEGMENT_MAX)))
    while True:
        t_way, traj, worst = _toppra_on_grid(path, s_way, counts, feed, max_speed, max_acceleration)
        refine = (worst > 1.0 + LIMIT_TOLERANCE) & (counts < GRID_PER_SEGMENT_MAX)
        if not np.any(refine):
            return t_way, traj
        refine[1:] |= refine[:-1].copy()  # and the neighbours: the spline's bend spans them
        refine[:-1] |= refine[1:].copy()
        counts = np.where(refine, np.minimum(counts * _REFINE_FACTOR, GRID_PER_SEGMENT_MAX), counts)


def _grid_velocity_constraint(vlim_grid):
    """Joint speed limits and the per-grid-point feed cap, ``vlim_grid`` (N, 7, 2) built once as
    arrays on the grid (toppra's ``JointVelocityConstraintVarying`` calls a Python function per
    grid point, a quarter of the law's time on a long path)."""
    import toppra.constraint as constraint
    from toppra._CythonUtils import _create_velocity_constraint_varying

    class GridVelocityConstraint(constraint.JointVelocityConstraintVarying):
        def compute_constraint_params(self, path, gridpoints):
            _, _, xbound_ = _create_velocity_constraint_varying(path(gridpoints, 1), vlim_grid)
            xbound = np.array(xbound_)
            xbound[:, 0] = xbound_[:, 1]
            xbound[:, 1] = -xbound_[:, 0]
            return None, None, None, None, None, None, xbound

    return GridVelocityConstraint(lambda s: vlim_grid[0])


def _toppra_on_grid(path, s_way, counts, feed, max_speed, max_acceleration):
    """TOPP-RA with ``counts[k]`` grid intervals on segment k: (times at the waypoints, the
    trajectory, per segment the worst sampled ratio |q̇_j|/ω_j, |q̈_j|/a_j between grid points)."""
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    lengths = np.diff(s_way)
    seg = np.repeat(np.arange(len(lengths)), counts)
    first_of = np.concatenate([[0], np.cumsum(counts)[:-1]])
    frac = (np.arange(seg.size) - first_of[seg]) / counts[seg]
    grid = np.append(s_way[seg] + lengths[seg] * frac, s_way[-1])
    # TOPP-RA holds s̈ constant per grid interval, so the interval that starts (ends) at rest is
    # crossed at half the speed it reaches: refine geometrically towards both ends of the pass.
    first, last = grid[1] - grid[0], grid[-1] - grid[-2]
    count = int(np.clip(np.ceil(np.log2(max(first, last) / _END_INTERVAL)), 0, _END_REFINEMENT))
    halves = 0.5 ** np.arange(1, count + 1)
    grid = np.unique(np.concatenate([grid, grid[0] + first * halves, grid[-1] - last * halves]))
    seg_of_grid = np.minimum(np.searchsorted(s_way, grid, side="right") - 1, len(lengths) - 1)
    # Feed cap per grid point: the segment's feed; at a waypoint the slower of its two segments.
    cap = feed[seg_of_grid].copy()
    at = np.searchsorted(s_way, grid)
    inner = (at > 0) & (at < len(s_way) - 1) & (s_way[np.minimum(at, len(s_way) - 1)] == grid)
    cap[inner] = np.minimum(cap[inner], feed[seg_of_grid[inner] - 1])
    vmax = np.tile(np.append(max_speed, 0.0), (grid.size, 1))
    vmax[:, 6] = cap
    constraints = [_grid_velocity_constraint(np.stack([-vmax, vmax], axis=2))]
    if max_acceleration is not None:
        big = 1e6 * float(np.max(max_acceleration))  # the virtual coordinate has no acceleration limit
        constraints.append(constraint.JointAccelerationConstraint(
            np.append(max_acceleration, big), discretization_scheme=constraint.DiscretizationType.Interpolation))
    try:
        instance = algo.TOPPRA(constraints, path, gridpoints=grid, solver_wrapper="seidel",
                               parametrizer="ParametrizeConstAccel")
        traj = instance.compute_trajectory(0.0, 0.0)
    except Exception as exc:  # toppra raises assorted errors on degenerate input: report them
        raise _ToppraFailed(f"{type(exc).__name__}: {exc}") from None
    if traj is None:
        raise _ToppraFailed(f"return code {instance.problem_data.return_code}")
    sd = np.asarray(instance.problem_data.sd_vec, dtype=float)
    t_grid = np.concatenate([[0.0], np.cumsum(2.0 * np.diff(grid) / (sd[:-1] + sd[1:]))])
    if not np.all(np.isfinite(t_grid)):
        raise _ToppraFailed("non-finite times (a zero path speed inside the pass)")
    # Between grid points the spline can bend past a limit: sample each grid interval inside, in
    # s (the law's own form: s̈ constant per interval, ṡ² linear in s; q̇ = q'ṡ, q̈ = q's̈ + q''ṡ²).
    ds = np.diff(grid)
    sd2 = sd ** 2
    acc = (sd2[1:] - sd2[:-1]) / (2.0 * ds)
    at = (grid[:-1, None] + ds[:, None] * _SAMPLE_FRACTIONS[None, :]).ravel()
    speed = np.sqrt(np.maximum(sd2[:-1, None] + (sd2[1:] - sd2[:-1])[:, None] * _SAMPLE_FRACTIONS[None, :], 0.0)).ravel()
    d1 = np.asarray(path(at, 1))[:, :6]
    ratio = np.abs(d1 * speed[:, None]) / max_speed
    if max_acceleration is not None:
        d2 = np.asarray(path(at, 2))[:, :6]
        qdd = d1 * np.repeat(acc, _SAMPLE_FRACTIONS.size)[:, None] + d2 * (speed ** 2)[:, None]
        ratio = np.maximum(ratio, np.abs(qdd) / max_acceleration)
    worst = np.zeros(len(lengths))
    np.maximum.at(worst, np.repeat(seg_of_grid[:-1], _SAMPLE_FRACTIONS.size), ratio.max(axis=1))
    return t_grid[np.searchsorted(grid, s_way)], traj, worst


def _planned_law(lengths, feed, planned_dt, rapid, message) -> TimeLaw:
    t = np.concatenate([[0.0], np.cumsum(planned_dt)])
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.where(rapid, np.nan, np.where(lengths < _ZERO_LENGTH, 0.0, lengths / planned_dt))
    return TimeLaw(t, speed, feed, planned_dt, "planned", message)
