"""One posture-planning problem, stated once and compiled into CasADi functions.

A :class:`Problem` is robot + tool + task (:class:`~nlpplan.tasks.TaskPoints`) + objective +
constraints. :meth:`Problem.compiled` builds, once, the per-point CasADi functions every method
evaluates: IPOPT symbolically (mapped over the points), the baselines numerically in batches.
So all methods optimise exactly the same objective under exactly the same constraints.

Per point k the parameters are the task data (position, cutter axis, reference and side
directions, surface normal, force, signed force components, precession, the index k). Custom
constraints and objectives are functions of a :class:`PointContext` of symbols.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from ..cores import resolve_threads
from ..model import indices as ix
from ..errors import ModelError
from ..model.kinematics import JOINT_COUNT, symbolic_pose
from ..tasks.points import TaskPoints

OBJECTIVES = ("csf", "normal_compliance", "deflection", "deflection_shaping")
CONFIGURATIONS = ("hold", "free")
_UNSET = object()


@dataclass(frozen=True)
class Objective:
    """What is minimised, summed over the points (SI units).

    * ``csf`` (milling default): seed 001's ``w_a oeo(a)|F_axial| + w_s oeo(s)|F_normal|`` (m).
    * ``normal_compliance`` (polishing default): ``n^T c_fd n`` (m/N); reports show ``k_n``.
    * ``deflection``: ``|c_fd F|`` (m), the predicted deflection under the full force.
    * ``deflection_shaping`` (milling): ``sqrt((w_a a·c_fd F)² + (w_s s·c_fd F)² + (w_f f·c_fd F)²)``
      (m), the part of that deflection that shapes the part: along the cutter axis and normal to
      the machined wall (the CSV's ``deflection_axial``/``deflection_normal``), same weights as C_sf.
    """

    index: str = "csf"
    weight_axial: float = 1.0
    weight_normal: float = 1.0
    weight_feed: float = 0.0
    compliance_at: str = "tcp"
    #: m/s: what one second of planned cycle time costs, added as ``time_weight · Σ Δt_k`` when
    #: the segment times are variables (``Constraints.feed_override_min < 1``; problem files:
    #: ``time_weight_um_per_s``, default 1 µm/s, see docs/problem-files.md).
    time_weight: float = 1e-6

    def __post_init__(self):
        if not (math.isfinite(self.time_weight) and self.time_weight >= 0):
            raise ModelError(f"objective time_weight must be a finite value >= 0 m/s, got {self.time_weight}")
        if self.index not in OBJECTIVES:
            raise ModelError(f"objective index: expected one of {OBJECTIVES}, got {self.index!r}")
        if self.compliance_at not in ("tcp", "flange"):
            raise ModelError(f"compliance_at: expected 'tcp' or 'flange', got {self.compliance_at!r}")


@dataclass(frozen=True)
class Constraints:
    """Posture constraints: ``L_a <= La_max``, ``L_b >= Lb_min``, smoothness δ (docs/maths.md §3).

    ``smoothness`` δ ∈ (0, 1] bounds ``|Δq_j| <= δ ω_max,j Δt``; ``None`` means no bound.
    ``configuration``: ``"hold"`` (default) keeps the IK branch (shoulder, elbow, wrist flip) and
    the turn of every joint (no ±2π twin) within a pass; ``"free"`` lets a plan change them
    wherever the motion check between the points still passes. Between passes the robot may
    always reconfigure.
    ``smoothness`` δ ∈ (0, 1] bounds ``|Δq_j| <= δ ω_max,j Δt_k``; ``None`` means no bound.
    ``between_passes``: across a pass boundary (``TaskPoints.pass_index``) the robot may
    reconfigure (``"free"``, the default: no smoothness row there), or the bound holds with the
    time of the move between the passes (``"smooth"``).
    ``feed_override_min`` ∈ (0, 1]: each segment time ``Δt_k`` may grow from ``L_k / v_k`` up
    to ``L_k / (v_k · feed_override_min)`` (1 = the fixed times of seed 001).
    """

    La_max: float = math.inf
    Lb_min: float = 0.0
    smoothness: float | None = 1.0
    characteristic_length: float = 1.0
    configuration: str = "hold"
    between_passes: str = "free"
    feed_override_min: float = 1.0

    def __post_init__(self):
        if not 0.0 < self.feed_override_min <= 1.0:
            raise ModelError(f"feed_override_min must be in (0, 1], got {self.feed_override_min}")
        if not self.La_max >= 1.0:
            raise ModelError(f"La_max must be >= 1 (L_a is 1 at mid-range), got {self.La_max}")
        if not 0.0 <= self.Lb_min < 1.0:
            raise ModelError(f"Lb_min must be in [0, 1), got {self.Lb_min}")
        if self.smoothness is not None and not 0.0 < self.smoothness <= 1.0:
            raise ModelError(f"smoothness δ must be in (0, 1], got {self.smoothness}")
        if not self.characteristic_length > 0:
            raise ModelError(f"characteristic_length must be > 0 m, got {self.characteristic_length}")
        if self.configuration not in CONFIGURATIONS:
            raise ModelError(f"configuration: expected one of {CONFIGURATIONS}, got {self.configuration!r}")
        if self.between_passes not in ("free", "smooth"):
            raise ModelError(f"between_passes: expected 'free' or 'smooth', got {self.between_passes!r}")


@dataclass(frozen=True)
class PointContext:
    """Symbols of one CL/dwell point, handed to custom constraints and objectives.

    ``q`` (6), ``T`` (4x4 base←TCP), ``position``/``rotation`` of the TCP, ``J`` (6x6 at the
    compliance point), ``C`` (6x6) and ``c_fd`` (3x3), ``indices`` (dict of named index
    expressions: ``La``, ``Lb``, ``objective``, ``csf``, ``k_n``, ``deflection`` (3),
    ``deflection_norm``, ``deflection_shaping``), and the point's data: ``target``, ``axis``,
    ``ref``, ``side``, ``normal``, ``force`` (3, base), ``force_components`` (feed, normal,
    axial), ``k`` (index).
    """

    q: ca.SX
    T: ca.SX
    position: ca.SX
    rotation: ca.SX
    J: ca.SX
    C: ca.SX
    c_fd: ca.SX
    indices: dict
    target: ca.SX
    axis: ca.SX
    ref: ca.SX
    side: ca.SX
    normal: ca.SX
    force: ca.SX
    force_components: ca.SX
    k: ca.SX


@dataclass(frozen=True)
class CustomConstraint:
    """A named per-point bound ``lower <= fn(ctx) <= upper`` (SI units of the expression)."""

    name: str
    fn: Callable[[PointContext], object]
    lower: float = -math.inf
    upper: float = math.inf

    def __post_init__(self):
        if not self.lower <= self.upper:
            raise ModelError(f"custom constraint {self.name!r}: lower {self.lower} > upper {self.upper}")


@dataclass(frozen=True)
class CustomObjective:
    """A per-point term ``weight * fn(ctx)`` added to the summed objective (SI)."""

    name: str
    fn: Callable[[PointContext], object]
    weight: float = 1.0


# Layout of the per-point parameter vector.
_PARAM_LAYOUT = (("target", 3), ("axis", 3), ("ref", 3), ("side", 3), ("normal", 3), ("force", 3),
                 ("force_components", 3), ("precession", 1), ("k", 1))
PARAM_SIZE = sum(n for _, n in _PARAM_LAYOUT)


def _split_params(p):
    out, i = {}, 0
    for name, n in _PARAM_LAYOUT:
        out[name] = p[i:i + n]
        i += n
    return out


# Columns of the per-point report function.
REPORT_COLUMNS = ("objective", "csf", "k_n", "oeo_axial", "oeo_normal", "oeo_feed", "La", "Lb",
                  "deflection_x", "deflection_y", "deflection_z", "deflection_axial",
                  "deflection_normal", "deflection_feed", "deflection_norm", "position_error",
                  "axis_error")


#: :meth:`Problem.angle_of` evaluates the tool frames of this many points at once (bounded memory:
#: ~0.35 kB a point for the whole path at once, issue 30).
ANGLE_CHUNK = 20000


class CompiledProblem:
    """The CasADi functions of one problem (built once, see :meth:`Problem.compiled`).

    * ``point_nlp(q, p) -> (f, g)``: the per-point objective (SI) and constraint vector with
      bounds ``g_lower``/``g_upper`` and names ``g_names``.
    * ``point_screen(q, p) -> (f, h)``: objective and the posture constraints only (for IK
      nodes, whose task equalities hold by construction): ``h`` = [La, Lb, custom...] with
      bounds ``h_lower``/``h_upper``.
    * ``point_report(q, p) -> r``: the :data:`REPORT_COLUMNS` for reports.
    * ``point_check(q, p) -> (r, g)``: both, for the numeric re-check.
    """

    def __init__(self, problem: "Problem"):
        self.problem = problem
        robot = problem.robot
        q = ca.SX.sym("q", JOINT_COUNT)
        p = ca.SX.sym("p", PARAM_SIZE)
        d = _split_params(p)
        pose = symbolic_pose(robot, q)
        at = problem.objective.compliance_at
        J = pose.jacobian(at)
        C = pose.compliance(at)
        c_fd = ix.translational_block(C)
        T = pose.T_tcp
        position, rotation = T[0:3, 3], T[0:3, 0:3]
        tool = robot.tool
        axis_index = tool.axis_index if tool is not None else 2
        ref_index = (axis_index + 1) % 3
        tool_axis = rotation[:, axis_index]
        tool_ref = rotation[:, ref_index]
        fc = d["force_components"]
        La = ix.joint_limit_index_expr(q, robot.joint_limits)
        Lb = ix.singularity_index_of_pose(pose, problem.constraints.characteristic_length, at)
        if problem.task.kind == "milling":
            axis_dir, side_dir, ref_dir = d["axis"], d["side"], d["ref"]
        else:
            # Polishing: α turns the bonnet axis itself, so project on the frame the posture
            # realises (bonnet axis, spin reference, their cross product), not on α = 0.
            axis_dir, ref_dir = tool_axis, tool_ref
            side_dir = ca.cross(tool_axis, tool_ref)
        oeo_a = ix.directional_compliance_expr(c_fd, axis_dir)
        oeo_s = ix.directional_compliance_expr(c_fd, side_dir)
        oeo_f = ix.directional_compliance_expr(c_fd, ref_dir)
        obj = problem.objective
        csf = ix.csf_from_oeo(oeo_a, oeo_s, fc[2], fc[1], obj.weight_axial, obj.weight_normal,
                              oeo_f, fc[0], obj.weight_feed)
        normal_c = ix.normal_compliance_expr(c_fd, d["normal"])
        delta = ix.deflection_expr(c_fd, d["force"])
        delta_norm = ca.sqrt(ca.sumsqr(delta) + 1e-300)
        shaping = ix.shaping_deflection_of(delta, axis_dir, side_dir, ref_dir, obj.weight_axial,
                                           obj.weight_normal, obj.weight_feed)
        base = {"csf": csf, "normal_compliance": normal_c, "deflection": delta_norm,
                "deflection_shaping": shaping}[obj.index]
        named = {"La": La, "Lb": Lb, "csf": csf, "k_n": 1.0 / normal_c, "normal_compliance": normal_c,
                 "deflection": delta, "deflection_norm": delta_norm, "oeo_axial": oeo_a,
                 "oeo_normal": oeo_s, "deflection_shaping": shaping}
        ctx = PointContext(q=q, T=T, position=position, rotation=rotation, J=J, C=C, c_fd=c_fd,
                           indices=named, target=d["target"], axis=d["axis"], ref=d["ref"],
                           side=d["side"], normal=d["normal"], force=d["force"],
                           force_components=fc, k=d["k"])
        f = base
        for term in problem.custom_objectives:
            f = f + term.weight * _scalar_expr(term.fn(ctx), f"custom objective {term.name!r}")
        named["objective"] = f
        customs = [_scalar_expr(c.fn(ctx), f"custom constraint {c.name!r}") for c in problem.custom_constraints]

        # Task equalities (docs/maths.md §6): TCP position (in mm, for scaling) and two axis equations.
        kind = problem.task.kind
        eq = [(position - d["target"]) * 1e3]
        eq_names = ["position_x_mm", "position_y_mm", "position_z_mm"]
        ineq, ineq_lo, ineq_hi, ineq_names = [], [], [], []
        if kind == "milling":
            eq += [ca.dot(d["ref"], tool_axis), ca.dot(d["side"], tool_axis)]
            eq_names += ["axis_ref", "axis_side"]
            ineq.append(ca.dot(tool_axis, d["axis"]))
            ineq_lo.append(0.0)
            ineq_hi.append(math.inf)
            ineq_names.append("axis_direction")
            axis_error = ca.atan2(ca.norm_2(ca.cross(tool_axis, d["axis"])), ca.dot(tool_axis, d["axis"]))
        else:
            rho = d["precession"]
            eq.append(ca.dot(tool_axis, d["normal"]) - ca.cos(rho))
            eq_names.append("precession")
            axis_error = ca.fabs(ca.acos(ca.fmin(ca.fmax(ca.dot(tool_axis, d["normal"]), -1), 1)) - rho)
            if problem.spin == "fixed":
                eq.append(ca.dot(tool_ref, ca.cross(d["normal"], tool_axis)))
                eq_names.append("spin_reference")
                ineq.append(-ca.dot(tool_ref, d["normal"]))
                ineq_lo.append(0.0)
                ineq_hi.append(math.inf)
                ineq_names.append("spin_direction")
        n_eq = sum(int(e.numel()) for e in eq)
        h = [La, Lb] + customs
        cons = problem.constraints
        h_lo = [-math.inf, cons.Lb_min] + [c.lower for c in problem.custom_constraints]
        h_hi = [cons.La_max, math.inf] + [c.upper for c in problem.custom_constraints]
        h_names = ["La", "Lb"] + [c.name for c in problem.custom_constraints]

        g = ca.vertcat(*eq, *ineq, *h)
        self.g_lower = np.array([0.0] * n_eq + ineq_lo + h_lo)
        self.g_upper = np.array([0.0] * n_eq + ineq_hi + h_hi)
        self.g_names = eq_names + ineq_names + h_names
        self.n_eq = n_eq
        self.h_lower, self.h_upper, self.h_names = np.array(h_lo), np.array(h_hi), h_names
        self.point_nlp = ca.Function("point_nlp", [q, p], [f, g], ["q", "p"], ["f", "g"])
        self.point_screen = ca.Function("point_screen", [q, p], [f, ca.vertcat(*h)], ["q", "p"], ["f", "h"])
        position_error = ca.norm_2(position - d["target"])
        report = ca.vertcat(f, csf, 1.0 / normal_c, oeo_a, oeo_s, oeo_f, La, Lb, delta,
                            ca.dot(delta, axis_dir), ca.dot(delta, side_dir), ca.dot(delta, ref_dir),
                            delta_norm, position_error, axis_error)
        self.point_report = ca.Function("point_report", [q, p], [report], ["q", "p"], ["r"])
        # The re-check needs the report and the constraint vector: one pass over the points.
        self.point_check = ca.Function("point_check", [q, p], [report, g], ["q", "p"], ["r", "g"])
        self.tool_frame = ca.Function("tool_frame", [q], [ca.horzcat(tool_axis, tool_ref, position)],
                                      ["q"], ["axis_ref_pos"])
        self._parameters = None   # (M, PARAM_SIZE): built when first read
        self._maps: dict = {}

    def view_for(self, problem: "Problem") -> "CompiledProblem":
        """These compiled functions for ``problem`` — the same points' structure (a window of
        this problem's path, its workpiece moved): the same functions, runners and caches
        (``_maps`` is the same dict), ``problem``'s own parameters (built when first read).
        ``problem.compiled()`` returns the view from then on. The view and ``problem`` refer to
        each other: a caller that makes many frees each when done
        (:func:`nlpplan.planning.solvers.windows.release_window`), or only Python's cyclic
        collector would, late."""
        view = object.__new__(type(self))
        view.__dict__.update(self.__dict__)
        view.problem = problem
        view._parameters = None
        object.__setattr__(problem, "_compiled", view)
        return view

    @property
    def parameters(self) -> np.ndarray:
        """Every point's parameters, (M, PARAM_SIZE) (:meth:`Problem.parameter_matrix`), built
        when first read and kept until :meth:`release_parameters`."""
        if self._parameters is None:
            self._parameters = self.problem.parameter_matrix()
        return self._parameters

    @parameters.setter
    def parameters(self, value: np.ndarray) -> None:
        self._parameters = value

    def parameter_rows(self, start: int, stop: int) -> np.ndarray:
        """Rows ``[start, stop)`` of :attr:`parameters`; only those rows are built when the
        whole matrix is not (a long path's re-check, chunk by chunk)."""
        if self._parameters is not None:
            return self._parameters[start:stop]
        return self.problem.parameter_matrix(start, stop)

    def release_parameters(self) -> None:
        """Drop the whole path's parameter matrix (a copy of task columns, 184 bytes a point);
        :attr:`parameters` builds it again when next read."""
        self._parameters = None

    def clearance_rows(self):
        """IPOPT's per-point clearance rows (:class:`nlpplan.cell.sdf.ClearanceRows`: the link
        and tool balls against the distance field of the cell's objects), or ``None`` without a
        cell. Only the IPOPT blocks carry them (``solvers/path_nlp.py``): ``point_nlp``,
        the screens and the re-check stay as they are (the exact mesh check decides)."""
        if ("clearance_rows",) not in self._maps:
            from ..cell.sdf import clearance_rows

            self._maps[("clearance_rows",)] = clearance_rows(self.problem)
        return self._maps[("clearance_rows",)]

    # -- batched numeric evaluation ---------------------------------------------------------------
    def _fast(self, name: str) -> ca.Function:
        """The compiled (generated C) twin of a per-point function, or the function itself."""
        key = ("fast", name)
        if key not in self._maps:
            from ..model.codegen import compiled

            self._maps[key] = compiled(getattr(self, name))
        return self._maps[key]

    def evaluate(self, name: str, Q: np.ndarray, P: np.ndarray, chunk: int = 8192,
                 threads: int | None = None, rows: np.ndarray | None = None) -> list[np.ndarray]:
        """Evaluate the function ``name`` on rows of ``Q`` (N, 6) and ``P`` (N, PARAM_SIZE).

        ``rows`` (N,): row i uses the parameters ``P[rows[i]]`` instead (P then holds each point's
        parameters once, e.g. :attr:`parameters`): they are gathered chunk by chunk straight into
        the evaluation buffer, so no (N, PARAM_SIZE) copy is made (3 GB for a 1° ladder at 10,000
        points).

        Returns one (N, n_i) array per output. The mapped function runs on fixed-size chunks
        through CasADi's zero-copy buffers (a row-major (W, n) array is the column-major (n, W)
        matrix CasADi expects), so no per-element conversion happens in Python. ``threads``
        (default: the enclosing method's ``threads`` option, else every core the process may use,
        :mod:`nlpplan.cores`) evaluate a chunk in parallel; each row's result is the same as in a
        serial run, bit for bit.
        """
        Q = np.asarray(Q, dtype=float)
        P = np.asarray(P, dtype=float)
        n = Q.shape[0]
        if rows is not None:
            rows = np.asarray(rows, dtype=np.intp)
            if rows.shape != (n,):
                raise ValueError(f"evaluate: rows must have one entry per row of Q ({n}), got {rows.shape}")
        count = resolve_threads(threads)
        fn = self._fast(name)
        outs = [np.zeros((n, int(fn.size1_out(i)))) for i in range(fn.n_out())]
        start = 0
        while start < n:
            size = min(chunk, n - start)
            width = chunk if size == chunk else _next_power_of_two(size)
            runner = self._runner(name, width, count if width >= 2 * count else 1)
            q_block, p_block, results = runner["q"], runner["p"], runner["out"]
            q_block[:size] = Q[start:start + size]
            if rows is None:
                p_block[:size] = P[start:start + size]
            else:
                np.take(P, rows[start:start + size], axis=0, out=p_block[:size])
            q_block[size:] = Q[start]  # padding rows must stay finite: copy a real row
            p_block[size:] = p_block[0]
            runner["eval"]()
            for i, r in enumerate(results):
                outs[i][start:start + size] = r[:size]
            start += size
        return outs

    def _runner(self, name: str, width: int, threads: int = 1) -> dict:
        """A mapped function with preallocated, bound input/output arrays (cached per width)."""
        key = ("runner", name, width, threads)
        if key not in self._maps:
            fast = self._fast(name)
            mapped = fast.map(width, "thread", threads) if threads > 1 else fast.map(width, "serial")
            q = np.zeros((width, JOINT_COUNT))
            p = np.zeros((width, PARAM_SIZE))
            out = [np.zeros((width, int(mapped.size1_out(i)))) for i in range(mapped.n_out())]
            buf, f_eval = mapped.buffer()
            buf.set_arg(0, memoryview(q))
            buf.set_arg(1, memoryview(p))
            for i, o in enumerate(out):
                buf.set_res(i, memoryview(o))
            self._maps[key] = {"q": q, "p": p, "out": out, "eval": f_eval, "buffer": buf}
        return self._maps[key]


def _next_power_of_two(n: int) -> int:
    return 1 << max(0, (n - 1).bit_length())


def _scalar_expr(value, what: str):
    if isinstance(value, (int, float)):
        return ca.SX(value)
    if not isinstance(value, (ca.SX, ca.MX, ca.DM)) or value.numel() != 1:
        raise ModelError(f"{what} must return a scalar CasADi expression of the context, got {value!r}")
    return value


@dataclass(frozen=True, eq=False)
class Problem:
    """Robot (tool attached, process limits applied) + task + objective + constraints.

    ``spin`` (polishing only): ``"fixed"`` keeps the bonnet's spin reference at 0; ``"free"``
    lets it vary (a second redundancy). ``settings`` holds per-method option defaults from a
    problem file; ``source`` is the file it came from. ``workpiece``: the
    :class:`~nlpplan.tasks.workpiece.WorkpieceFrame` the task was given in (``None`` = the base
    frame); exports write poses in it.
    """

    robot: object
    task: TaskPoints
    objective: Objective = field(default_factory=Objective)
    constraints: Constraints = field(default_factory=Constraints)
    custom_constraints: tuple = ()
    custom_objectives: tuple = ()
    name: str = "problem"
    spin: str = "fixed"
    settings: dict = field(default_factory=dict)
    source: str | None = None
    seed: int = 0
    description: str = ""
    workpiece: object = None

    def __post_init__(self):
        if self.robot.tool is None:
            raise ModelError("the robot needs a tool (robot.with_tool(...)): the TCP and cutter axis")
        self.robot.require_stiffness()   # every index needs the compliance
        if self.spin not in ("fixed", "free"):
            raise ModelError(f"spin: expected 'fixed' or 'free', got {self.spin!r}")
        if self.task.kind == "polishing" and self.objective.index == "csf":
            raise ModelError("objective 'csf' needs milling force components; a polishing task "
                             "minimises 'normal_compliance' (or 'deflection')")
        if self.task.kind == "polishing" and self.objective.index == "deflection_shaping":
            raise ModelError("objective 'deflection_shaping' projects on a milling cutter axis and wall "
                             "normal; a polishing task minimises 'normal_compliance' (or 'deflection')")
        if self.spin == "free" and (self.task.kind != "polishing" or self.task.n_points != 1):
            raise ModelError("spin = 'free' is only available for a single dwell point")
        object.__setattr__(self, "custom_constraints", tuple(self.custom_constraints))
        object.__setattr__(self, "custom_objectives", tuple(self.custom_objectives))
        object.__setattr__(self, "_compiled", None)
        object.__setattr__(self, "_warned_redundancy", False)
        object.__setattr__(self, "_redundancy_message", _UNSET)

    # -- the public view the team's checks read ------------------------------------------------
    @property
    def points(self) -> np.ndarray:
        return self.task.positions

    @property
    def n_points(self) -> int:
        return self.task.n_points

    @property
    def kind(self) -> str:
        """``"path"`` (milling path), ``"dwell"`` (one dwell point) or ``"raster"`` (dwell points)."""
        if self.task.kind == "milling":
            return "path"
        return "dwell" if self.task.n_points == 1 else "raster"

    @property
    def tool_axes(self) -> np.ndarray | None:
        return self.task.axes if self.task.kind == "milling" else None

    @property
    def normals(self) -> np.ndarray:
        return self.task.normals

    @property
    def precession(self) -> np.ndarray | None:
        if self.task.kind != "polishing":
            return None
        return np.array([d.precession for d in self.task.dwell_points])

    @property
    def max_joint_step(self) -> np.ndarray:
        """(M−1, 6) rad: ``δ ω_max Δt_max`` per segment, the widest step the longest allowed
        segment time permits (inf without a smoothness bound); ``Δt_max = Δt`` for fixed times.

        Segments that cross a pass boundary are unbounded (inf) unless
        ``constraints.between_passes == "smooth"``: every method reads this one array, so the
        DP and greedy restart their chain there and IPOPT has no smoothness row there.
        """
        dt = self.segment_time_bounds()[1][:, None]
        delta = self.constraints.smoothness
        if delta is None:
            return np.full((self.n_points - 1, JOINT_COUNT), np.inf)
        step = delta * self.robot.max_joint_speed[None, :] * dt
        if self.constraints.between_passes == "free":
            step[self.pass_boundaries] = np.inf
        return step

    @property
    def pass_index(self) -> np.ndarray:
        """(M,) ints: the cutting pass of each point (0, 1, … in order; CAM programs)."""
        return self.task.pass_index

    @property
    def pass_boundaries(self) -> np.ndarray:
        """(M−1,) bool: segment k → k+1 crosses from one pass to the next."""
        return self.task.pass_starts()[1:]

    # -- segment times (one rule for every method) ---------------------------------------------
    @property
    def variable_times(self) -> bool:
        """Whether the segment times are variables (``feed_override_min < 1`` and a smoothness bound)."""
        return (self.constraints.feed_override_min < 1.0 and self.constraints.smoothness is not None
                and self.n_points > 1)

    @property
    def joint_rate_bound(self) -> np.ndarray:
        """(6,) rad/s: ``δ ω_max``, the joint speed the smoothness rows allow (inf without δ)."""
        delta = self.constraints.smoothness
        if delta is None:
            return np.full(JOINT_COUNT, np.inf)
        return delta * self.robot.max_joint_speed

    def segment_time_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(M−1,) s each: the programmed ``L_k / v_k`` and the longest ``L_k / (v_k · override_min)``."""
        lo = self.task.segment_times
        return lo, lo / self.constraints.feed_override_min

    def segment_times_for(self, QA: np.ndarray, QB: np.ndarray, k) -> np.ndarray:
        """Shortest segment times (s) from postures ``QA`` to ``QB`` on segments ``k`` (broadcast):
        ``Δt = max(L_k / v_k, max_j |Δq_j| / (δ ω_j))``. Beyond ``segment_time_bounds()[1]`` the
        transition is infeasible; the caller checks."""
        lo = self.task.segment_times[k]
        with np.errstate(divide="ignore", invalid="ignore"):
            need = np.max(np.abs(np.asarray(QB) - np.asarray(QA)) / self.joint_rate_bound, axis=-1)
        return np.maximum(lo, np.nan_to_num(need, nan=0.0))

    def planned_segment_times(self, Q: np.ndarray) -> np.ndarray:
        """(M−1,) s: the planned segment times of postures Q (M, 6) (the rule above; fixed
        times: ``L_k / v_k``)."""
        if not self.variable_times:
            return np.array(self.task.segment_times, dtype=float)
        Q = np.asarray(Q, dtype=float)
        return self.segment_times_for(Q[:-1], Q[1:], np.arange(self.n_points - 1))

    @property
    def constraint_bounds(self) -> dict:
        return {"La_max": self.constraints.La_max, "Lb_min": self.constraints.Lb_min}

    # -- compiled form ---------------------------------------------------------------------------
    def compiled(self) -> CompiledProblem:
        if self._compiled is None:
            object.__setattr__(self, "_compiled", CompiledProblem(self))
        return self._compiled

    def parameter_matrix(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """The compiled functions' parameters of points ``[start, stop)`` (default: every
        point), (n, PARAM_SIZE): position, axis, ref, side, normal, force, cutting-force
        components, precession, point index."""
        task = self.task
        s = slice(*slice(start, stop).indices(task.n_points))   # as whole[start:stop] would cut
        m = len(range(task.n_points)[s])
        fc = np.zeros((m, 3))
        for i, key in enumerate(("force_feed", "force_normal", "force_axial")):
            if key in task.data:
                fc[:, i] = task.data[key][s]
        rho = (np.array([d.precession for d in task.dwell_points[s]], dtype=float).reshape(m)
               if task.kind == "polishing" else np.zeros(m))
        index = task.data["point_index"][s] if "point_index" in task.data else np.arange(m, dtype=float) + s.start
        return np.column_stack([task.positions[s], task.axes[s], task.refs[s], task.sides[s], task.normals[s],
                                task.forces[s], fc, rho, index])

    def target_frames(self, point_indices, angles, spin=0.0) -> np.ndarray:
        """Base←TCP targets (len(points), G, 4, 4) for redundant angles ``angles`` rad.

        ``angles`` is (G,) for the same grid at every point, or (len(points), G) per point.
        Only the requested points are computed (cost O(len(points)·G), not O(M·G)); the frames
        are the task's own (:meth:`TaskPoints.tcp_frames`), so there is one construction.
        """
        idx = np.atleast_1d(np.asarray(point_indices, dtype=int))
        ang = np.asarray(angles, dtype=float)
        ang = np.broadcast_to(ang if ang.ndim == 2 else ang[None, :], (idx.size, ang.shape[-1]))
        return self.task.tcp_frames(ang, axis_name=self.robot.tool.axis_name,
                                    spin=np.broadcast_to(np.asarray(spin, dtype=float), ang.shape),
                                    points=idx)

    def angle_of(self, Q: np.ndarray) -> np.ndarray:
        """The redundant angle (γ or α, rad) realised by configurations Q (M, 6), one per point."""
        comp = self.compiled()
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        n = Q.shape[0]
        if not n:
            return np.zeros(0)
        axis, ref = np.empty((n, 3)), np.empty((n, 3))
        for a in range(0, n, ANGLE_CHUNK):  # chunks: the frames of one chunk exist at a time
            b = min(n, a + ANGLE_CHUNK)
            key = ("tool_frame_map", b - a)
            if key not in comp._maps:
                comp._maps[key] = comp.tool_frame.map(b - a, "serial")
            frames = np.array(comp._maps[key](Q[a:b].T)).reshape(3, b - a, 3)  # (xyz, point, col)
            axis[a:b], ref[a:b] = frames[:, :, 0].T, frames[:, :, 1].T
        if self.task.kind == "milling":
            sides, refs = np.asarray(self.task.sides)[:n], np.asarray(self.task.refs)[:n]
            out = _atan2(_rowwise_dot(ref, sides), _rowwise_dot(ref, refs))
        else:
            # α of the bonnet axis' tangent part, measured from the zero reference about n
            # (no check of the precession here: the re-check reports that constraint).
            dwell = self.task.dwell_points[:n]
            zero = np.array([d.alpha_zero for d in dwell])
            across = np.cross(np.array([d.normal for d in dwell]), zero)
            out = _atan2(_rowwise_dot(axis, across), _rowwise_dot(axis, zero))
        return np.where(out <= -math.pi, math.pi, out)  # (-pi, pi], as frames.gamma_of

    def redundancy_warning(self) -> str | None:
        """A message when a rotation about the tool axis cannot change the objective (docs/maths.md §5)."""
        if self.custom_objectives:
            return None
        if self.task.kind != "milling":
            if self.spin != "free":
                return None  # α tilts the bonnet axis itself: always a real redundancy
            effect = ix.redundancy_effect(self.robot, samples=6, seed=self.seed)
            if not np.isnan(effect) and effect < 1e-9:
                return ("spin = 'free' cannot change the objective: the bonnet axis is the joint-6 "
                        "axis and the TCP lies on it (docs/maths.md §5), so the spin only moves q6; use "
                        "spin = 'fixed' (same optimum, a 1-D search)")
            return None
        effect = ix.redundancy_effect(self.robot, samples=6, seed=self.seed)
        if not np.isnan(effect) and effect < 1e-9:
            return ("the redundant rotation about the tool axis cannot change the objective: the "
                    "cutter axis is the joint-6 axis and the TCP lies on it (docs/maths.md §5), so only L_a and "
                    "joint-6 limits/smoothness depend on γ. Mount the spindle across the flange "
                    "(e.g. tool.axis = 'x' with an offset) for a real redundancy.")
        return None

    def warn_if_degenerate(self) -> str | None:
        """Warn (once per problem) when the redundancy cannot change the objective; the message."""
        if self._redundancy_message is _UNSET:
            object.__setattr__(self, "_redundancy_message", self.redundancy_warning())
        message = self._redundancy_message
        if message and not self._warned_redundancy:
            warnings.warn(message, RedundancyWarning, stacklevel=3)
            object.__setattr__(self, "_warned_redundancy", True)
        return message


def _rowwise_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a[k] @ b[k]`` for every row, through the same matmul kernel (bit for bit)."""
    return (a[:, None, :] @ b[:, :, None])[:, 0, 0]


def _atan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``math.atan2`` element by element: the C library's, which numpy's SIMD arctan2 is not
    (they differ in the last bit), so angles stay the ones written before vectorising."""
    return np.array([math.atan2(a, b) for a, b in zip(y.tolist(), x.tolist())])


class RedundancyWarning(UserWarning):
    """The declared redundancy cannot change the objective."""
