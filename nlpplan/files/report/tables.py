"""The per-point tables of a results folder: ``<method>.csv``, ``cl_points.csv``, ``sweep.csv``."""

from __future__ import annotations

import csv
import io

import numpy as np

from ...errors import ModelError
from ...planning.outcome import time_law_of
from ...planning.problem import REPORT_COLUMNS
from ...planning.result import Solution
from ...units import m_to_mm, rad_to_deg
from .layout import (CORNER_AXIS_DEG, CORNER_TURN_DEG, INDEX_COLUMNS, OBJECTIVE_UNITS, TIME_COLUMNS,
                     _N_PER_MM, _UM, _check_column_map)


def cl_points_frame(problem):
    """What the task read, one row per point, in report units (the ``cl_points.csv`` table).

    Columns: ``point``, ``pass``, ``pass_start`` (1 at the first point of each pass), the point
    in the base frame (``x_mm``…) and in the workpiece frame (``x_wp_mm``…), its unit
    direction in both (``i, j, k`` and ``i_wp, j_wp, k_wp``: the cutter axis of a milling point,
    the surface normal of a dwell point, whose position is the surface point, not the bonnet
    centre), ``feed_mm_per_s`` where the task has one, and ``segment_time_s`` (to the next
    point; ``inf`` where nothing bounds it, ``nan`` at the last point).
    """
    import pandas as pd

    task = problem.task
    frame = problem.workpiece
    R = np.eye(3) if frame is None else np.asarray(frame.R)
    p = np.zeros(3) if frame is None else np.asarray(frame.p)
    if task.kind == "polishing":
        points = np.array([d.point for d in task.dwell_points])
        dirs = np.array(task.normals)
    else:
        points, dirs = np.array(task.positions), np.array(task.axes)
    points_wp = (points - p) @ R  # R^T (x − p), row by row
    dirs_wp = dirs @ R
    table = {"point": np.arange(task.n_points), "pass": task.pass_index,
             "pass_start": task.pass_starts().astype(int)}
    for name, values in (("", m_to_mm(points)), ("_wp", m_to_mm(points_wp))):
        for j, axis in enumerate("xyz"):
            table[f"{axis}{name}_mm"] = values[:, j]
    for name, values in (("", dirs), ("_wp", dirs_wp)):
        for j, axis in enumerate("ijk"):
            table[f"{axis}{name}"] = values[:, j]
    if "feed_speed" in task.data:
        table["feed_mm_per_s"] = m_to_mm(task.data["feed_speed"])
    table["segment_time_s"] = np.append(np.asarray(task.segment_times, dtype=float), np.nan)
    return pd.DataFrame(table)


def _time_columns(problem, solution: Solution, law) -> dict:
    """The :data:`TIME_COLUMNS` of a solution (NaN where no full posture sequence exists)."""
    n = len(solution.table)
    nan = np.full(n, np.nan)
    if law is None:
        if n == 1:
            return {"dt_s": np.zeros(1), "feed_override": np.ones(1), "t_s": np.zeros(1),
                    "feed_programmed_mm_per_s": nan, "feed_executed_mm_per_s": nan}
        return dict.fromkeys(TIME_COLUMNS, nan)
    starts = problem.task.pass_starts()
    nominal = np.asarray(problem.task.segment_times, dtype=float)
    dt = np.asarray(solution.extra.get("dt", nominal), dtype=float)
    into = lambda values, fill: np.concatenate([[fill], values])  # noqa: E731 (segment k-1 -> point k)
    dt_col = np.where(starts, 0.0, into(dt, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        override = np.where(starts, 1.0, into(nominal / dt, 1.0))
    return {"dt_s": dt_col, "feed_override": override, "t_s": law.t,
            "feed_programmed_mm_per_s": np.where(starts, np.nan, into(law.programmed_feed, np.nan) * 1e3),
            "feed_executed_mm_per_s": np.where(starts, np.nan, into(law.segment_speed, np.nan) * 1e3)}


def corner_points(problem) -> list[int]:
    """Points where the path turns by more than :data:`CORNER_TURN_DEG` or the cutter axis by
    more than :data:`CORNER_AXIS_DEG` from the previous point (pass starts excluded)."""
    task = problem.task
    if task.n_points < 2:
        return []
    starts = task.pass_starts()
    seg = np.diff(task.positions, axis=0)
    seg = seg / np.maximum(np.linalg.norm(seg, axis=1, keepdims=True), 1e-300)
    turn = np.degrees(np.arccos(np.clip(np.sum(seg[1:] * seg[:-1], axis=1), -1.0, 1.0)))
    axes = task.axes
    tilt = np.degrees(np.arccos(np.clip(np.sum(axes[1:] * axes[:-1], axis=1), -1.0, 1.0)))
    corner = np.zeros(task.n_points, dtype=bool)
    corner[1:-1] |= turn > CORNER_TURN_DEG  # the direction changes at the point between segments
    corner[1:] |= tilt > CORNER_AXIS_DEG
    corner &= ~starts
    return [int(k) for k in np.flatnonzero(corner)]


def csv_frame(problem, solution: Solution, *, time_law=None):
    """The per-point table of ``solution`` in report units, in the CSV's column order.

    ``point`` (the problem's point index), ``angle_deg`` (γ or α), ``q1_deg``..``q6_deg``, the
    objective (``objective_um`` or ``objective_um_per_N``), then every index of
    :data:`~nlpplan.problem.REPORT_COLUMNS` with its unit in the name, then the
    :data:`TIME_COLUMNS` (``time_law``: the solution's TimeLaw; computed here when None).
    """
    import pandas as pd

    table = solution.table
    if table is None:
        raise ModelError(f"method {solution.method!r} has no postures to tabulate "
                         f"(status {solution.status!r})")
    _check_column_map()
    n = len(table)
    points = np.asarray(table["point"], dtype=int)
    knots = solution.extra.get("knots") if isinstance(solution.extra, dict) else None
    if knots is not None and len(knots) == n:
        points = np.asarray(knots, dtype=int)  # DP on knots: the real point indices
    columns = {"point": points, "angle_deg": rad_to_deg(table["angle"].to_numpy())}
    for j in range(1, 7):
        columns[f"q{j}_deg"] = rad_to_deg(table[f"q{j}"].to_numpy())
    unit, _, factor, _ = OBJECTIVE_UNITS[problem.objective.index]
    columns[f"objective_{unit}"] = table["objective"].to_numpy() * factor
    for name in REPORT_COLUMNS:
        if name == "objective":
            continue
        column, scale, _ = INDEX_COLUMNS[name]
        values = table[name].to_numpy(dtype=float)
        columns[column] = rad_to_deg(values) if scale is None else values * scale
    columns.update(motion_columns(problem, solution, points))
    if time_law is None:
        time_law = time_law_of(problem, solution)
    columns.update(_time_columns(problem, solution, time_law))
    return pd.DataFrame(columns)


def motion_columns(problem, solution: Solution, points: np.ndarray) -> dict:
    """The :data:`MOTION_COLUMNS` of ``solution``'s rows (real point indices ``points``).

    ``path_mm``: TCP path length from the first point; ``pass``: the pass of the point;
    ``joint_step_max_deg``: the largest joint step from the previous row (NaN on the first);
    ``motion_step_max_deg``: the largest joint step between two samples of the motion check on
    the segment ending here (NaN where not checked: first row, pass starts).
    """
    task = problem.task
    length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(task.positions, axis=0), axis=1))])
    Q = np.asarray(solution.q, dtype=float)
    step = np.full(len(points), np.nan)
    if len(points) > 1:
        step[1:] = rad_to_deg(np.max(np.abs(np.diff(Q, axis=0)), axis=1))
    sampled = np.full(len(points), np.nan)
    motion = solution.extra.get("motion") if isinstance(solution.extra, dict) else None
    if motion is not None and len(motion.samples) == len(points) - 1:
        sampled[1:] = np.where(motion.samples > 0, rad_to_deg(motion.max_sample_step), np.nan)
    return {"path_mm": m_to_mm(length[points]), "pass": task.pass_index[points].astype(int),
            "joint_step_max_deg": step, "motion_step_max_deg": sampled}


def objective_stats(table, factor: float) -> dict:
    """Sum, per-point mean and max of the objective, and the max predicted deflection (µm).

    ``table``: a Solution's per-point SI table; ``factor``: SI -> report unit of the objective.
    """
    f = np.asarray(table["objective"], dtype=float) * factor
    out = {"sum": float(np.sum(f)), "mean_per_point": float(np.mean(f)),
           "max_per_point": float(np.max(f)), "max_deflection_um": None}
    if "deflection_norm" in table:
        out["max_deflection_um"] = float(np.max(np.asarray(table["deflection_norm"], float)) * _UM)
    return out


def _sweep_frame(problem, sweep):
    """Best feasible node cost per grid angle (report units); k_n = 1/cost for n^T c n."""
    import pandas as pd

    best = sweep.best
    unit, _, factor, _ = OBJECTIVE_UNITS[problem.objective.index]
    columns = {"angle_deg": rad_to_deg(sweep.angles), f"objective_{unit}": best * factor}
    if problem.objective.index == "normal_compliance" and not problem.custom_objectives:
        with np.errstate(divide="ignore", invalid="ignore"):
            columns["k_n_N_per_mm"] = np.where(best > 0, 1.0 / best, np.nan) * _N_PER_MM
    return pd.DataFrame(columns)


#: Rows :func:`write_csv` formats at a time.
CSV_CHUNK_ROWS = 20000


def write_csv(frame, path, *, float_format: str = "%.9g", na_rep: str = "nan") -> None:
    """``frame.to_csv(path, index=False, float_format=..., lineterminator="\\n", na_rep=...)``,
    byte for byte, at a fraction of its cost (issue 26 item 16: pandas formats each value through
    a Python closure and a missing-value test, ~0.5 s per 10,000-point method CSV; one ``%``
    per row formats the same values in C).

    Float columns are formatted with ``float_format`` (NaN as ``na_rep``), integers and booleans
    with ``str``, text quoted where the csv module's minimal quoting needs it (pandas writes
    through the same module); any other column type is left to pandas."""
    import pandas as pd

    specs, sources = [], []   # per column: its % spec and how one chunk of rows becomes values
    for name in frame.columns:
        column = frame[name]
        dtype = column.dtype
        kind = dtype.kind if isinstance(dtype, np.dtype) else "O" if isinstance(dtype, pd.StringDtype) else None
        if kind == "O":
            values = column.tolist()
            if not all(isinstance(v, str) for v in values):
                kind = None
        if kind == "f":
            data = column.to_numpy()
            if na_rep == "nan":  # ``%`` itself writes NaN as "nan" (and ±inf as "inf", "-inf")
                specs.append(float_format)
                sources.append(lambda a, b, d=data: d[a:b].tolist())
            else:
                specs.append("%s")
                sources.append(lambda a, b, d=data: [na_rep if v != v else float_format % v for v in d[a:b].tolist()])
        elif kind in ("i", "u", "b"):
            specs.append("%s")
            sources.append(lambda a, b, d=column.to_numpy(): d[a:b].tolist())
        elif kind == "O":
            specs.append("%s")
            sources.append(lambda a, b, v=values: [_csv_field(t) for t in v[a:b]])
        else:  # anything else (NaN in text, dates, categories): pandas' own writer
            frame.to_csv(path, index=False, float_format=float_format, lineterminator="\n", na_rep=na_rep)
            return
    header = io.StringIO()
    csv.writer(header, lineterminator="\n").writerow([str(c) for c in frame.columns])
    row = ",".join(specs) + "\n"
    n = len(frame)
    with open(path, "w", encoding="utf-8", newline="") as handle:
        handle.write(header.getvalue())
        if sources:
            # rows in chunks: the Python values and text of one chunk exist at a time (issue 30:
            # a million-row CSV at once held ~1.3 GB of Python floats)
            for a in range(0, n, CSV_CHUNK_ROWS):
                b = min(n, a + CSV_CHUNK_ROWS)
                handle.write("".join([row % values for values in zip(*(src(a, b) for src in sources))]))


def _csv_field(text: str) -> str:
    """``text`` as the csv module's minimal quoting writes it inside a row of several fields."""
    if any(c in text for c in ',"\r\n'):
        return '"' + text.replace('"', '""') + '"'
    return text
