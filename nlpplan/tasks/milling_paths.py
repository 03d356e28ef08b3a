"""Milling paths: CL points on lines (seed 001 Eq. 12) and the milling task built from CL points.

Cutter axis ``a`` (tip → spindle), feed direction ``f`` ⟂ ``a``, side ``s = a × f``; forces are the
signed (feed, normal, axial) Altintas components acting on the tool (see :mod:`nlpplan.tasks.points`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..errors import ModelError
from ..model.frames import MIN_FEED_ANGLE, cutting_frame, feed_axis_angle
from .arrays import (MIN_SEGMENT_LENGTH, REORIENTATION_SPEED, _check_finite, _default_labels, _per_point, _positive_speed, _rows,
                     _segment_times, _unit_rows)
from .points import TaskPoints
from .workpiece import WorkpieceFrame


# --------------------------------------------------------------------------- milling paths


def linear_path(start, end, n_points: int | None = None, spacing: float | None = None,
                include_end: bool = True, *, n_segments: int | None = None) -> np.ndarray:
    """CL points on a line, seed 001 Eq. 12: ``p_k = start + k·m``, ``m = (end − start)/M``.

    Give exactly one of ``n_segments`` (M), ``n_points`` or ``spacing`` (m). M segments give
    M + 1 points including both ends (seed 001's "four parts" → 5 points); with
    ``include_end=False`` the end point is dropped (M points, for chaining paths) and
    ``n_points`` = M. ``spacing`` is an upper bound: M = ceil(length/spacing) equal segments.
    ``start``, ``end``: (3,) m. Returns (N, 3) m; the last point equals ``end`` exactly.
    """
    p0 = np.asarray(start, dtype=float)
    p1 = np.asarray(end, dtype=float)
    if p0.shape != (3,) or p1.shape != (3,):
        raise ModelError(f"start and end must be 3-vectors (m), got shapes {p0.shape}, {p1.shape}")
    length = float(np.linalg.norm(p1 - p0))
    if not np.isfinite(length) or length < MIN_SEGMENT_LENGTH:
        raise ModelError(f"start and end must be distinct finite points, got {p0} and {p1} m")
    given = [x is not None for x in (n_segments, n_points, spacing)]
    if sum(given) != 1:
        raise ModelError("give exactly one of n_segments, n_points or spacing")
    if n_segments is not None:
        segments = int(n_segments)
        if segments != n_segments or segments < 1:
            raise ModelError(f"n_segments must be an integer ≥ 1, got {n_segments!r}")
    elif n_points is not None:
        least = 2 if include_end else 1
        if int(n_points) != n_points or n_points < least:
            raise ModelError(f"n_points must be an integer ≥ {least}, got {n_points!r}")
        segments = int(n_points) - 1 if include_end else int(n_points)
    else:
        if not np.isfinite(spacing) or spacing <= 0.0:
            raise ModelError(f"spacing must be > 0 m, got {spacing!r}")
        ratio = length / float(spacing)
        segments = max(1, int(np.ceil(ratio - 1e-9 * max(1.0, ratio))))
    step = (p1 - p0) / segments
    count = segments + 1 if include_end else segments
    points = p0 + np.arange(count)[:, None] * step
    if include_end:
        points[-1] = p1
    return points


def _path_tangents(p: np.ndarray, labels: Sequence[str]) -> np.ndarray:
    """Per point ``p_{k+1} − p_k`` (the last reuses the previous); a zero-length segment (a
    reorientation in place) takes the nearest non-zero segment, the previous one first."""
    tangent = np.diff(p, axis=0)
    moving = np.flatnonzero(np.linalg.norm(tangent, axis=1) >= MIN_SEGMENT_LENGTH)
    if moving.size == 0:
        raise ModelError(f"the CL points from {labels[0]} on never move: no path tangent, give feed_dirs")
    pick = np.searchsorted(moving, np.arange(len(tangent)), side="right") - 1  # last moving ≤ k
    pick = np.where(pick >= 0, moving[np.maximum(pick, 0)], moving[0])
    tangent = tangent[pick]
    return np.vstack([tangent, tangent[-1:]])


@dataclass(frozen=True, eq=False)
class CLPoint:
    """What a force callable gets for one CL point (base frame, SI)."""

    index: int
    position: np.ndarray  #: (3,) m
    axis: np.ndarray  #: a, unit
    feed_dir: np.ndarray  #: f, unit ⟂ a
    side: np.ndarray  #: s = a × f
    feed_speed: float  #: m/s
    ae: float | None  #: radial width of cut, m
    ap: float | None  #: axial depth of cut, m


ForceSpec = Callable[[CLPoint], Sequence[float]]


def _force_components(spec, n: int, point, labels: Sequence[str]) -> np.ndarray:
    """(M, 3) signed (feed, normal, axial) components in N from None, (3,), (M, 3) or a callable
    (called with ``point(k)``, the :class:`CLPoint` of point k)."""
    if spec is None:
        return np.zeros((n, 3))
    if callable(spec):
        comps = np.zeros((n, 3))
        for k in range(n):
            point_k = point(k)
            value = np.asarray(spec(point_k), dtype=float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ModelError(
                    f"force_components callable returned {value!r} for {labels[k]}; expected "
                    "3 finite numbers (feed, normal, axial) in N"
                )
            comps[k] = value
        return comps
    comps = _rows(spec, n, "force_components")
    _check_finite(comps, "force_components")
    return comps


def milling_task(positions, axes, *, feed_speed, feed_dirs=None, force_components=None,
                 ae=None, ap=None, workpiece: WorkpieceFrame | None = None,
                 min_feed_angle: float = MIN_FEED_ANGLE,
                 point_labels: Sequence[str] | None = None,
                 reorientation_speed: float = REORIENTATION_SPEED) -> TaskPoints:
    """Milling :class:`TaskPoints` from CL points.

    * ``positions`` (M, 3) m and ``axes`` (M, 3) or one (3,) cutter axis (tool tip → spindle,
      normalised here) in the workpiece frame; ``workpiece`` maps them to the base (identity by
      default).
    * ``feed_dirs`` (M, 3) or (3,), workpiece frame; default: the path tangent
      ``p_{k+1} − p_k``, the last point reusing the previous segment's.
    * ``feed_speed`` v_f (m/s), scalar or (M,); segment i (from point i−1 to i) takes
      ``Δt_i = |p_i − p_{i−1}| / v_f[i−1]``.
    * ``force_components``: signed (F_feed, F_normal, F_axial) N acting on the tool, as None
      (zero), one (3,), (M, 3), or a callable ``f(CLPoint) -> (3,)``; the base-frame force is
      ``F_feed·f + F_normal·s + F_axial·a``.
    * ``ae``, ``ap`` (m): optional, stored in ``data`` (and passed to the callable).
    * ``point_labels``: how errors name each point (default "CL point k at (x, y, z) mm").
    * ``reorientation_speed`` (rad/s): a repeated CL position whose cutter axis turns by θ is a
      reorientation in place taking ``θ / reorientation_speed`` (default 30°/s); the default
      feed direction there is the neighbouring segment's tangent.

    Errors (:class:`ModelError`): duplicate points (same position and axis), non-positive feed,
    a feed direction within ``min_feed_angle`` of the cutter axis, zero axis/feed vectors.
    """
    frame = workpiece if workpiece is not None else WorkpieceFrame()
    p_wp = _rows(positions, None, "positions")
    n = p_wp.shape[0]
    if n < 1:
        raise ModelError("a milling task needs at least one CL point")
    _check_finite(p_wp, "positions")
    labels = point_labels if point_labels is not None else _default_labels(p_wp)
    if len(labels) != n:
        raise ModelError(f"point_labels must have {n} entries, got {len(labels)}")
    p_base = frame.to_base_points(p_wp)
    a_base = frame.to_base_vectors(_unit_rows(_rows(axes, n, "axes"), "cutter axis", labels))
    if feed_dirs is None:
        if n < 2:
            raise ModelError("a single CL point has no path tangent: give feed_dirs")
        f_wp = _path_tangents(p_wp, labels)
    else:
        f_wp = _rows(feed_dirs, n, "feed_dirs")
    speed = _positive_speed(feed_speed, n, labels)
    times = _segment_times(p_base, speed, labels, a_base, reorientation_speed) if n > 1 else np.zeros(0)
    f_base = frame.to_base_vectors(_unit_rows(f_wp, "feed direction", labels))
    angle = feed_axis_angle(a_base, f_base)
    bad = np.minimum(angle, np.pi - angle) < min_feed_angle
    if np.any(bad):
        k = int(np.argmax(bad))
        raise ModelError(
            f"feed direction of {labels[k]} is parallel to the cutter axis (angle "
            f"{np.degrees(angle[k]):.6g}°, must stay {np.degrees(min_feed_angle):.3g}° away from "
            "0° and 180°)"
        )
    f, s, a = cutting_frame(a_base, f_base, min_angle=min_feed_angle)
    data = {"feed_speed": speed}
    extras = {}
    for name, value in (("ae", ae), ("ap", ap)):
        if value is not None:
            arr = _per_point(value, n, name)
            if np.any(~(arr >= 0.0)) or not np.all(np.isfinite(arr)):
                k = int(np.argmax(~(arr >= 0.0) | ~np.isfinite(arr)))
                raise ModelError(f"{name} of {labels[k]} is {arr[k]:g} m; "
                                 "it must be finite and ≥ 0")
            data[name] = arr
            extras[name] = arr
    def point(k: int) -> CLPoint:   # only a force callable reads them: none exist otherwise
        return CLPoint(k, p_base[k], a[k], f[k], s[k], float(speed[k]),
                       float(extras["ae"][k]) if "ae" in extras else None,
                       float(extras["ap"][k]) if "ap" in extras else None)

    comps = _force_components(force_components, n, point, labels)
    forces = comps[:, :1] * f + comps[:, 1:2] * s + comps[:, 2:3] * a
    data.update(force_feed=comps[:, 0], force_normal=comps[:, 1], force_axial=comps[:, 2])
    return TaskPoints(positions=p_base, axes=a, refs=f, forces=forces, normals=a,
                      segment_times=times, kind="milling", data=data)


