"""Cutter-location (CL) files in our CSV format: read, write, and turn into a milling task.

Files are in mm with the unit in the column name; a :class:`CLPath` holds m.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..csvfiles import atomic_write_text, data_rows, is_number, parse_number
from ..errors import ConfigError, ModelError
from ..model.frames import MIN_FEED_ANGLE
from ..units import m_to_mm, mm_to_m
from .arrays import FILE_UNIT_TOL, REORIENTATION_SPEED, _check_finite, _check_unit, _default_labels, _per_point, _readonly, _rows
from .milling_paths import milling_task
from .points import TaskPoints, _pass_index, _readonly_ints
from .workpiece import WorkpieceFrame

#: Speed of the rapid (linking) moves (m/s) where the problem file gives no ``[path] rapid_mm_per_s``.
DEFAULT_RAPID_SPEED = 0.25


# --------------------------------------------------------------------------- CL CSV files

_REQUIRED = ("x_mm", "y_mm", "z_mm", "i", "j", "k")
_FEED_DIR = ("fx", "fy", "fz")
_OPTIONAL = _FEED_DIR + ("feed_mm_per_s", "ae_mm", "ap_mm", "pass")
#: Every column a CL CSV may have, in the order :func:`write_cl_csv` writes them.
CL_COLUMNS = _REQUIRED + _OPTIONAL


@dataclass(frozen=True, eq=False, repr=False)
class CLPath:
    """CL points as read from / written to a CAM CSV, SI, workpiece frame.

    ``positions`` (M, 3) m; ``axes`` (M, 3) unit cutter axes (tool tip → spindle);
    optional ``feed_dirs`` (M, 3) non-zero (any length), ``feed_speed`` (M,) m/s > 0,
    ``ae``/``ap`` (M,) m ≥ 0. ``source`` and ``lines`` (file line of each point) name points
    in error messages.

    From CAM programs (APT, or a CSV ``pass`` column) also: ``pass_index`` (M,) ints (0, 1, …
    in order; ``None`` = one pass), ``rapid_lengths`` (passes − 1,) m: the length of the move
    programmed between the last point of a pass and the first of the next (its rapid and
    approach moves), ``spindle_rpm`` (M,) > 0 and ``diameter`` (M,) m > 0 (the tool in use),
    and ``notes``: what the reader ignored or assumed, one line each. A point's feed and
    spindle speed are those of the move leaving it (the last point of a pass: of the move that
    reached it), so segment ``k → k+1`` runs at ``feed_speed[k]``.

    The program's other moves and settings (APT; empty or None elsewhere): ``rapids``, every
    rapid move that is not itself a CL point, in program order (:class:`RapidMove`: where it
    ends, m, its axis, its line, and ``before``, the CL point it precedes, ``n_points`` for
    the retracts after the last cut; the rapid that ends at a pass's first point is that
    point); ``tool_changes`` (:class:`ToolChange`); ``work_planes`` (:class:`WorkPlane`, the
    ``CSYS`` planes named by the program) and ``plane_index`` (M,) ints, the plane in force at
    each point (−1: none); ``setup`` (M,) ints, the ``SETUP/START`` number (−1: none);
    ``drilling`` (M,) bools, points a canned cycle reached by feeding along the tool axis
    (no milling force, see docs/cl-files.md); ``dwell`` (M,) s ≥ 0 spent at each point;
    ``events`` (:class:`ProgramEvent`: spindle, coolant, tool changes, ... at the point they
    precede). After :func:`~nlpplan.tasks.linking.with_linking_points` (the rapids made points,
    ``rapids`` empty): ``linking`` (M,) bools, points reached by a rapid that are not cut, and
    ``rapid_in`` (M,) bools, points the move reaching them is a rapid (``rapid_in[0]``: the
    program opens with a rapid there).
    """

    positions: np.ndarray
    axes: np.ndarray
    feed_dirs: np.ndarray | None = None
    feed_speed: np.ndarray | None = None
    ae: np.ndarray | None = None
    ap: np.ndarray | None = None
    source: str | None = None
    lines: tuple | None = None
    pass_index: np.ndarray | None = None
    rapid_lengths: np.ndarray | None = None
    spindle_rpm: np.ndarray | None = None
    diameter: np.ndarray | None = None
    notes: tuple = ()
    rapids: tuple = ()
    tool_changes: tuple = ()
    work_planes: tuple = ()
    plane_index: np.ndarray | None = None
    setup: np.ndarray | None = None
    drilling: np.ndarray | None = None
    dwell: np.ndarray | None = None
    events: tuple = ()
    linking: np.ndarray | None = None
    rapid_in: np.ndarray | None = None

    def __post_init__(self):
        pos = _rows(self.positions, None, "positions")
        n = pos.shape[0]
        if n < 1:
            raise ModelError("a CL path needs at least one point")
        _check_finite(pos, "positions")
        axes = _rows(self.axes, n, "axes")
        _check_finite(axes, "axes")
        _check_unit(axes, "axes")
        object.__setattr__(self, "positions", _readonly(pos))
        object.__setattr__(self, "axes", _readonly(axes))
        if self.feed_dirs is not None:
            fd = _rows(self.feed_dirs, n, "feed_dirs")
            _check_finite(fd, "feed_dirs")
            if np.any(np.linalg.norm(fd, axis=1) == 0.0):
                raise ModelError(f"feed_dirs[{int(np.argmin(np.linalg.norm(fd, axis=1)))}] is zero")
            object.__setattr__(self, "feed_dirs", _readonly(fd))
        for name, positive in (("feed_speed", True), ("ae", False), ("ap", False),
                               ("spindle_rpm", True), ("diameter", True)):
            value = getattr(self, name)
            if value is None:
                continue
            arr = _per_point(value, n, name)
            ok = np.isfinite(arr) & ((arr > 0.0) if positive else (arr >= 0.0))
            if not np.all(ok):
                k = int(np.argmax(~ok))
                raise ModelError(f"{name}[{k}] = {arr[k]:g} must be finite and "
                                 f"{'> 0' if positive else '≥ 0'}")
            object.__setattr__(self, name, _readonly(arr))
        if self.lines is not None:
            if len(self.lines) != n:
                raise ModelError(f"lines must have {n} entries, got {len(self.lines)}")
            object.__setattr__(self, "lines", tuple(int(x) for x in self.lines))
        passes = _pass_index(self.pass_index, n)  # validated as TaskPoints does
        object.__setattr__(self, "pass_index", _readonly_ints(passes))
        n_gaps = int(passes[-1])
        if self.rapid_lengths is None:
            rapid = np.zeros(0) if n_gaps == 0 else None
        else:
            rapid = np.asarray(self.rapid_lengths, dtype=float)
            if rapid.shape != (n_gaps,) or not np.all(np.isfinite(rapid) & (rapid >= 0.0)):
                raise ModelError(f"rapid_lengths must be {n_gaps} finite lengths ≥ 0 m (one per "
                                 f"pass boundary), got {self.rapid_lengths!r}")
        if rapid is None:  # not programmed: the straight line between the passes
            ends = np.flatnonzero(np.diff(passes))
            rapid = np.linalg.norm(pos[ends + 1] - pos[ends], axis=1)
        object.__setattr__(self, "rapid_lengths", _readonly(rapid))
        object.__setattr__(self, "notes", tuple(str(x) for x in self.notes))
        for name in ("rapids", "tool_changes", "work_planes", "events"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        for r in self.rapids:
            if not isinstance(r, RapidMove) or not 0 <= r.before <= n:
                raise ModelError(f"rapids must be RapidMoves before CL points 0..{n}, got {r!r}")
        for name, kind in (("plane_index", np.int64), ("setup", np.int64), ("drilling", bool),
                           ("dwell", float), ("linking", bool), ("rapid_in", bool)):
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.asarray(value, dtype=kind)
            if arr.shape != (n,):
                raise ModelError(f"{name} must have {n} entries, got shape {arr.shape}")
            if kind is float and not np.all(np.isfinite(arr) & (arr >= 0.0)):
                raise ModelError(f"{name} must be finite and ≥ 0")
            if name == "plane_index" and (np.any(arr < -1) or np.any(arr >= len(self.work_planes))):
                raise ModelError(f"plane_index must name one of the {len(self.work_planes)} work "
                                 "planes or be -1")
            arr = arr.copy()  # its own dtype (ints, bools, floats), read-only
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __repr__(self) -> str:
        return f"CLPath(n_points={self.n_points}, source={self.source!r})"

    @property
    def n_points(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_passes(self) -> int:
        return int(self.pass_index[-1]) + 1

    def labels(self):
        """How error messages name each point ("line 12 (CL point 10 at (x, y, z) mm)"): a
        sequence that words a label when it is read."""
        return _default_labels(self.positions, self.lines)


@dataclass(frozen=True)
class RapidMove:
    """A rapid move of a CAM program that is not a CL point: it ends at ``position`` (m,
    workpiece frame) with tool axis ``axis``, programmed at file line ``line``, before CL point
    ``before`` (``n_points``: after the last one)."""

    position: tuple
    axis: tuple
    line: int
    before: int


@dataclass(frozen=True)
class ProgramEvent:
    """Something the program does that is not a move: ``kind`` (one of :data:`EVENT_KINDS`),
    its ``value`` (tool number, rpm and direction, coolant kind, dwell seconds, the axes sent
    to a machine position), the file ``line``, and ``point``: the index of the CL point it
    precedes (``n_points``: after the last one)."""

    kind: str
    value: object
    line: int
    point: int


@dataclass(frozen=True)
class ToolChange:
    """``LOAD/TOOL``/``LOADTL`` at file ``line``: tool ``number`` (None where not given), in use
    from CL point ``first_point`` on; lengths (m, None where the program gives none): ``flute``
    and ``extension`` (``CSI_SET_FLUTE_LENGTH``/``CSI_SET_EXTENSION_LENGTH``), ``height`` (the
    7th value of ``CUTTER``, or ``TLDATA``'s length), kept for tool geometry."""

    line: int
    number: int | None
    first_point: int
    flute: float | None = None
    extension: float | None = None
    height: float | None = None


@dataclass(frozen=True)
class WorkPlane:
    """A ``CSYS`` work plane at file ``line``: ``rotation`` (3×3, columns = the plane's X, Y, Z
    axes in the program frame) and ``origin`` (m). The CL points are NOT mapped through it: in
    the CAM programs seen they are already in the program frame (docs/cl-files.md)."""

    line: int
    rotation: tuple
    origin: tuple


def _parse_header(fields: list[str], source: str, line: int) -> list[str]:
    names = [f.strip().lower() for f in fields]
    where = {"source": source, "key": f"line {line}"}
    if all(is_number(f) for f in names):
        raise ConfigError("no header row: the first row holds numbers; the file must start with "
                          f"a header naming its columns ({', '.join(_REQUIRED)}, ...)", **where)
    for col, name in enumerate(names, start=1):
        if not name:
            raise ConfigError(f"header column {col} has an empty name", **where)
        if name not in CL_COLUMNS:
            close = difflib.get_close_matches(name, CL_COLUMNS, n=1, cutoff=0.5)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ConfigError(f"unknown column {name!r}; {hint}known columns: "
                              f"{', '.join(CL_COLUMNS)}", **where)
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ConfigError(f"column(s) {', '.join(duplicates)} appear more than once", **where)
    missing = [n for n in _REQUIRED if n not in names]
    if missing:
        raise ConfigError(f"missing required column(s) {', '.join(missing)}", **where)
    present = [n for n in _FEED_DIR if n in names]
    if present and len(present) != 3:
        raise ConfigError(f"feed direction needs all of fx, fy, fz; got only {', '.join(present)}",
                          **where)
    return names


def _file_direction(values: list[float], name: str, source: str, line: int) -> list[float]:
    """A unit direction read from a file: zero or |v| off by more than FILE_UNIT_TOL is an error."""
    vec = np.array(values)
    norm = float(np.linalg.norm(vec))
    shown = ", ".join(repr(v) for v in values)
    if norm < 1e-12:
        raise ConfigError(f"{name} = ({shown}) is a zero vector", source=source, key=f"line {line}")
    if abs(norm - 1.0) > FILE_UNIT_TOL:
        raise ConfigError(f"{name} = ({shown}) has length {norm:.6g}; it must be a unit vector "
                          f"(within {FILE_UNIT_TOL:g})", source=source, key=f"line {line}")
    if abs(norm - 1.0) > 1e-12:  # leave already-unit vectors untouched (exact round trips)
        vec = vec / norm
    return list(vec)


#: Length units of CL files: mm per unit.
LENGTH_UNITS = {"mm": 1.0, "m": 1000.0, "in": 25.4}
#: Columns whose values are lengths (or lengths per second) in the file's length unit.
_LENGTH_COLUMNS = ("x_mm", "y_mm", "z_mm", "ae_mm", "ap_mm", "feed_mm_per_s")


def _named_columns(columns, source: str) -> list[str]:
    """Validated ``columns`` names of a file without our header (``""`` skips a column)."""
    if not isinstance(columns, (list, tuple)) or not all(isinstance(c, str) for c in columns):
        raise ConfigError(f"columns must be a list of column names (\"\" skips a column), got "
                          f"{columns!r}", source=source)
    names = [c.strip().lower() for c in columns]
    used = [n for n in names if n]
    for name in used:
        if name not in CL_COLUMNS:
            close = difflib.get_close_matches(name, CL_COLUMNS, n=1, cutoff=0.5)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ConfigError(f"columns: unknown column {name!r}; {hint}known columns: "
                              f"{', '.join(CL_COLUMNS)}", source=source)
    duplicates = sorted({n for n in used if used.count(n) > 1})
    if duplicates:
        raise ConfigError(f"columns: {', '.join(duplicates)} appear more than once", source=source)
    missing = [n for n in _REQUIRED if n not in used]
    if missing:
        raise ConfigError(f"columns: missing required column(s) {', '.join(missing)}", source=source)
    present = [n for n in _FEED_DIR if n in used]
    if present and len(present) != 3:
        raise ConfigError(f"columns: the feed direction needs all of fx, fy, fz; got only "
                          f"{', '.join(present)}", source=source)
    return names


def _read_rows(path, columns=None, skip_rows: int = 0):
    """(source, header names, [(line, fields)]); ``columns`` names a file without our header."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read CL file: {exc}", source=source) from exc
    if isinstance(skip_rows, bool) or not isinstance(skip_rows, int) or skip_rows < 0:
        raise ConfigError(f"skip_rows must be an integer >= 0, got {skip_rows!r}", source=source)
    lines = text.splitlines()
    kept = [""] * min(skip_rows, len(lines)) + lines[skip_rows:]  # blank: line numbers stay
    if columns is not None:
        names = _named_columns(columns, source)
        import csv

        all_rows = []
        for line, raw in enumerate(kept, start=1):
            stripped = raw.strip()
            if not stripped or stripped.startswith("#"):
                continue
            fields = [f.strip() for f in next(csv.reader([raw]))]
            if len(fields) != len(names):
                raise ConfigError(f"expected {len(names)} fields (columns = {list(columns)!r}), "
                                  f"got {len(fields)}", source=source, key=f"line {line}")
            all_rows.append((line, fields))
        if not all_rows:
            raise ConfigError(f"no CL points after the first {skip_rows} rows", source=source)
        keep = [k for k, n in enumerate(names) if n]
        return source, [names[k] for k in keep], [(line, [f[k] for k in keep])
                                                 for line, f in all_rows]
    header, rows = data_rows(kept, source, _parse_header)
    if header is None:
        raise ConfigError(f"empty CL file: expected a header row ({', '.join(_REQUIRED)}, ...)",
                          source=source)
    if not rows:
        raise ConfigError("no CL points after the header", source=source)
    return source, header, rows


def read_cl_csv(path, *, columns=None, skip_rows: int = 0, length_unit: str = "mm") -> CLPath:
    """Read a CAM CL CSV (mm) into a :class:`CLPath` (m, workpiece frame).

    Columns (header required, names case-insensitive, any order): ``x_mm, y_mm, z_mm, i, j, k``
    and optionally ``fx, fy, fz`` (feed direction, all three), ``feed_mm_per_s``, ``ae_mm``,
    ``ap_mm``, ``pass`` (the cutting pass of each point: integers 0, 1, … in order; the robot
    may reconfigure between passes). Blank lines and lines starting with ``#`` are skipped.
    Cutter axes must be unit within 1e-3 and are then normalised. Every problem raises
    :class:`ConfigError` naming the file and line, e.g. ``path.csv: line 12: column k:
    expected a number, got ''``.

    Other people's files: ``skip_rows`` drops the first N lines (titles, their own header);
    ``columns`` names the columns of a file without our header (``""`` skips a column, e.g.
    an index); ``length_unit`` (``"mm"``, ``"m"`` or ``"in"``) is the unit of every length
    column (positions, ``ae``/``ap``, the feed per second) in the file.
    """
    if length_unit not in LENGTH_UNITS:
        raise ConfigError(f"length_unit must be one of {', '.join(map(repr, LENGTH_UNITS))}, got "
                          f"{length_unit!r}", source=str(path))
    scale = LENGTH_UNITS[length_unit]
    source, header, rows = _read_rows(path, columns, skip_rows)
    table = {name: [] for name in header}
    lines = []
    for line, fields in rows:
        values = {col: parse_number(text, col, source, line) for col, text in zip(header, fields)}
        axis = _file_direction([values["i"], values["j"], values["k"]], "cutter axis (i, j, k)",
                               source, line)
        values["i"], values["j"], values["k"] = axis
        if "fx" in values and not any(values[c] for c in _FEED_DIR):
            raise ConfigError("feed direction (fx, fy, fz) is a zero vector", source=source,
                              key=f"line {line}")
        if "feed_mm_per_s" in values and values["feed_mm_per_s"] <= 0.0:
            raise ConfigError(f"column feed_mm_per_s: the feed must be > 0, got "
                              f"{values['feed_mm_per_s']!r}", source=source, key=f"line {line}")
        for col in ("ae_mm", "ap_mm"):
            if col in values and values[col] < 0.0:
                raise ConfigError(f"column {col}: must be ≥ 0, got {values[col]!r}",
                                  source=source, key=f"line {line}")
        if "pass" in values and (values["pass"] != round(values["pass"]) or values["pass"] < 0):
            raise ConfigError(f"column pass: expected an integer >= 0, got {values['pass']!r}",
                              source=source, key=f"line {line}")
        for col in _LENGTH_COLUMNS:
            if col in values and scale != 1.0:
                values[col] = values[col] * scale
        for col, value in values.items():
            table[col].append(value)
        lines.append(line)
    if "pass" in table:
        passes = np.array(table["pass"], dtype=np.int64)
        steps = np.diff(passes)
        bad = np.flatnonzero((steps != 0) & (steps != 1))
        if passes[0] != 0 or bad.size:
            k = 0 if passes[0] != 0 else int(bad[0]) + 1
            want = "0 (passes count from 0)" if k == 0 else f"{passes[k - 1]} or {passes[k - 1] + 1}"
            raise ConfigError(f"column pass: passes must count 0, 1, 2, … in file order (an empty "
                              f"or reordered pass); expected {want}, got {passes[k]}",
                              source=source, key=f"line {lines[k]}")
    def columns(names) -> np.ndarray:
        return np.array([table[n] for n in names]).T

    def optional(name):
        return mm_to_m(table[name]) if name in table else None

    return CLPath(
        positions=mm_to_m(columns(("x_mm", "y_mm", "z_mm"))),
        axes=columns(("i", "j", "k")),
        feed_dirs=columns(_FEED_DIR) if "fx" in table else None,
        feed_speed=optional("feed_mm_per_s"),
        ae=optional("ae_mm"),
        ap=optional("ap_mm"),
        source=source,
        lines=tuple(lines),
        pass_index=np.array(table["pass"], dtype=np.int64) if "pass" in table else None,
    )


def _to_mm_exact(values) -> np.ndarray:
    """mm values whose conversion back (``mm_to_m``) gives ``values`` bit for bit when possible.

    ``m_to_mm`` then ``mm_to_m`` is off by one ulp for ~2% of doubles; try the neighbouring
    doubles of the mm value. Every m value that was itself read from mm has an exact preimage.
    """
    m = np.asarray(values, dtype=float)
    mm = np.array(m_to_mm(m))
    for step in (1, -1, 2, -2):
        wrong = mm_to_m(mm) != m
        if not np.any(wrong):
            break
        base = np.array(m_to_mm(m[wrong]))
        target = np.inf if step > 0 else -np.inf
        cand = base
        for _ in range(abs(step)):
            cand = np.nextafter(cand, target)
        hit = mm_to_m(cand) == m[wrong]
        idx = np.flatnonzero(wrong)[hit]
        mm[idx] = cand[hit]
    return mm


def write_cl_csv(path, cl: CLPath) -> None:
    """Write ``cl`` as a CL CSV (mm) that :func:`read_cl_csv` reads back to identical arrays.

    Floats are written at repr precision; the file is replaced atomically.
    """
    if not isinstance(cl, CLPath):
        raise ModelError(f"write_cl_csv needs a CLPath, got {type(cl).__name__}")
    columns = {"x_mm": _to_mm_exact(cl.positions[:, 0]), "y_mm": _to_mm_exact(cl.positions[:, 1]),
               "z_mm": _to_mm_exact(cl.positions[:, 2]), "i": cl.axes[:, 0], "j": cl.axes[:, 1],
               "k": cl.axes[:, 2]}
    if cl.feed_dirs is not None:
        columns.update(fx=cl.feed_dirs[:, 0], fy=cl.feed_dirs[:, 1], fz=cl.feed_dirs[:, 2])
    for name, value in (("feed_mm_per_s", cl.feed_speed), ("ae_mm", cl.ae), ("ap_mm", cl.ap)):
        if value is not None:
            columns[name] = _to_mm_exact(value)
    if cl.n_passes > 1:
        columns["pass"] = cl.pass_index
    names = [n for n in CL_COLUMNS if n in columns]
    lines = [",".join(names)]
    for k in range(cl.n_points):
        lines.append(",".join(str(int(columns[n][k])) if n == "pass" else repr(float(columns[n][k]))
                              for n in names))
    atomic_write_text(path, "\n".join(lines) + "\n", what="CL file")


def milling_task_from_cl(cl: CLPath, *, feed_speed=None, force_components=None,
                         workpiece: WorkpieceFrame | None = None,
                         min_feed_angle: float = MIN_FEED_ANGLE,
                         rapid_speed: float | None = None,
                         reorientation_speed: float = REORIENTATION_SPEED) -> TaskPoints:
    """:func:`milling_task` from a :class:`CLPath`; errors name the file and line.

    The feed speed comes from the file's ``feed_mm_per_s`` column or from ``feed_speed``
    (m/s), not both. A repeated position with a new cutter axis is a reorientation in place
    taking angle / ``reorientation_speed`` (rad/s). Passes carry over
    (``TaskPoints.pass_index``); without ``feed_dirs`` each point's feed direction is its pass's
    path tangent (never the rapid between passes). The segment across a pass boundary takes the
    time of the move between the passes: ``rapid_lengths / rapid_speed`` (m/s), or at the feed
    of the pass's last point when ``rapid_speed`` is None (it only matters with
    ``[constraints] between_passes = "smooth"``).

    Linking points (``cl.linking``, from :func:`~nlpplan.tasks.linking.with_linking_points`)
    are points like any other but not cut: zero force, the workpiece X axis made ⟂ to their
    tool axis as their reference (as a drilling point), and every segment touching one at
    ``rapid_speed`` (default :data:`DEFAULT_RAPID_SPEED`); ``data["linking"]`` marks them and
    ``data["rapid"]`` the points whose leaving segment is a rapid (1.0, else 0.0).
    """
    from dataclasses import replace

    if (cl.feed_speed is None) == (feed_speed is None):
        where = "both in the file and as an argument" if feed_speed is not None else "nowhere"
        raise ConfigError(f"the feed speed must come from the file (feed_mm_per_s) or the "
                          f"feed_speed argument; it was given {where}", source=cl.source)
    if rapid_speed is not None and not (np.isfinite(rapid_speed) and rapid_speed > 0.0):
        raise ModelError(f"rapid_speed must be finite and > 0 m/s, got {rapid_speed!r}")
    speed = cl.feed_speed if cl.feed_speed is not None else feed_speed
    linking = (np.zeros(cl.n_points, dtype=bool) if cl.linking is None
               else np.asarray(cl.linking, dtype=bool))
    feed_dirs = cl.feed_dirs
    if feed_dirs is None and cl.n_points > 1:
        feed_dirs = np.tile([1.0, 0.0, 0.0], (cl.n_points, 1))
        cut = ~linking  # tangents of the cut alone: a retract is no feed direction
        if np.count_nonzero(cut) > 1:
            feed_dirs[cut] = pass_tangents(cl.positions[cut], cl.pass_index[cut], cl.axes[cut],
                                           min_feed_angle)
    no_cut = linking if cl.drilling is None else (linking | np.asarray(cl.drilling, dtype=bool))
    if np.any(no_cut):
        feed_dirs, force_components = _drilling_points(cl, feed_dirs, force_components,
                                                       min_feed_angle, no_cut)
    if np.any(linking) and np.ndim(speed) == 0:
        speed = np.full(cl.n_points, float(speed))
    v_rapid = DEFAULT_RAPID_SPEED if rapid_speed is None else rapid_speed
    if np.any(linking):
        speed = np.where(linking, v_rapid, speed)
    try:
        task = milling_task(cl.positions, cl.axes, feed_speed=speed, feed_dirs=feed_dirs,
                            force_components=force_components, ae=cl.ae, ap=cl.ap,
                            workpiece=workpiece, min_feed_angle=min_feed_angle,
                            point_labels=cl.labels(), reorientation_speed=reorientation_speed)
    except ModelError as exc:
        if cl.source is None:
            raise
        raise ConfigError(str(exc), source=cl.source) from exc
    times = np.array(task.segment_times)
    if cl.dwell is not None and np.any(cl.dwell[:-1] > 0.0):  # a dwell: time spent at the point
        times = times + cl.dwell[:-1]
        task = replace(task, segment_times=times)
    data = dict(task.data)
    if cl.linking is not None:
        # The linking moves (segments touching a linking point) at the rapid speed; a rapid that
        # only turns the tool keeps its reorientation time.
        lengths = np.linalg.norm(np.diff(cl.positions, axis=0), axis=1)
        rapid = (linking[:-1] | linking[1:]) & (lengths > 1e-9)
        times[rapid] = lengths[rapid] / v_rapid
        data["linking"] = linking.astype(float)
        data["rapid"] = np.r_[(linking[:-1] | linking[1:]) | np.asarray(cl.rapid_in[1:], bool), False].astype(float)
        task = replace(task, segment_times=times, data=data)
    if cl.n_passes == 1:
        return task
    ends = np.flatnonzero(np.diff(cl.pass_index))  # last point of each pass but the final one
    old = ~(linking[ends] | linking[ends + 1])  # boundaries without a linking point: the rapid between
    v = task.data["feed_speed"][ends] if rapid_speed is None else np.full(ends.size, rapid_speed)
    times[ends[old]] = np.maximum(cl.rapid_lengths[old], 1e-9) / v[old]
    return replace(task, segment_times=times, pass_index=cl.pass_index)


def _drilling_points(cl: CLPath, feed_dirs, force_components, min_angle: float, drill=None):
    """Feed directions and forces with a canned cycle's drilling points taken out of milling.

    A drill feeds along its own axis: it has no feed direction across it, and the milling force
    model does not apply. Its cutting frame takes the workpiece X axis made perpendicular to
    the tool axis (Y where X is along it); any would do, its force is zero (no thrust model:
    docs/cl-files.md). Other points keep their direction and force.
    """
    drill = np.asarray(cl.drilling if drill is None else drill, dtype=bool)
    dirs = np.array(feed_dirs if feed_dirs is not None else np.tile([1.0, 0.0, 0.0], (cl.n_points, 1)),
                    dtype=float)
    for k in np.flatnonzero(drill):
        a = cl.axes[k]
        for ref in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
            d = ref - np.dot(ref, a) * a
            if np.linalg.norm(d) > math.sin(max(min_angle, 1e-3)):
                dirs[k] = d / np.linalg.norm(d)
                break
    if force_components is None:
        return dirs, None
    if callable(force_components):
        def forces(point, inner=force_components):
            return np.zeros(3) if drill[point.index] else inner(point)
        return dirs, forces
    arr = np.array(np.broadcast_to(np.asarray(force_components, dtype=float), (cl.n_points, 3)))
    arr[drill] = 0.0
    return dirs, arr


def pass_tangents(positions: np.ndarray, pass_index: np.ndarray, axes: np.ndarray | None = None,
                  min_angle: float = MIN_FEED_ANGLE) -> np.ndarray:
    """(M, 3) feed directions from the path: ``p_{k+1} − p_k`` within each pass (the last point
    of a pass reuses its pass's previous segment; a one-point pass takes the chord to its
    neighbour). With ``axes``, a point whose tangent runs along its cutter axis (a plunge or a
    retract: within ``min_angle`` of 0° or 180°) borrows the tangent of the nearest point of its
    pass that has a usable one (where none has, the tangent stays and is reported as an error).
    """
    pos = np.asarray(positions, dtype=float)
    passes = np.asarray(pass_index)
    n = len(pos)
    if n < 2:
        return np.zeros_like(pos)
    step = np.diff(pos, axis=0)
    fwd = np.vstack([step, step[-1:]])  # p_{k+1} − p_k (the last point: its previous segment)
    bwd = np.vstack([step[:1], step])  # p_k − p_{k−1} (the first point: its next segment)
    same = passes[1:] == passes[:-1]
    same_next = np.r_[same, False]
    same_prev = np.r_[False, same]
    has_next = np.r_[np.ones(n - 1, dtype=bool), False]
    out = np.where((same_next | (~same_prev & has_next))[:, None], fwd, bwd)
    if axes is None:
        return out
    a = np.asarray(axes, dtype=float)
    length = np.linalg.norm(out, axis=1)
    cos = np.abs(np.sum(out * a, axis=1)) / np.maximum(length, 1e-300)
    along = (length < 1e-12) | (cos > math.cos(min_angle))
    if not along.any():
        return out
    idx = np.arange(n)
    prev_ok = np.maximum.accumulate(np.where(~along, idx, -1))  # nearest usable at or before k
    next_ok = np.minimum.accumulate(np.where(~along, idx, n)[::-1])[::-1]  # at or after k
    fixed = out.copy()
    for k in np.flatnonzero(along):
        options = [j for j in (prev_ok[k], next_ok[k]) if 0 <= j < n and passes[j] == passes[k]]
        if options:
            fixed[k] = out[min(options, key=lambda j: (abs(j - k), j))]
    return fixed
