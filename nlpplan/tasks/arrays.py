"""Constants and array checks shared by the task builders (points, paths, CL files, polishing)."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..errors import ModelError
from ..units import m_to_mm

UNIT_TOL = 1e-6
#: Tolerance on |v| − 1 for direction vectors read from files (normalised when within it).
FILE_UNIT_TOL = 1e-3
#: Segments shorter than this (m) count as zero-length (their Δt would be 0).
MIN_SEGMENT_LENGTH = 1e-9
#: Default angular speed (rad/s) of the cutter axis turning in place: a repeated CL position
#: with a new cutter axis (a reorientation, common in CAM output) takes angle / this speed.
REORIENTATION_SPEED = math.radians(30.0)
#: Cutter-axis change (rad) below which a repeated CL position is a duplicate point.
MIN_REORIENTATION_ANGLE = 1e-9
#: sin(angle) below which the surface normal counts as parallel to the workpiece Y axis.
PARALLEL_TOL = 1e-6

KINDS = ("milling", "polishing")
_REDUNDANCY = {"milling": "gamma", "polishing": "alpha"}


# --------------------------------------------------------------------------- small helpers


def _readonly(arr) -> np.ndarray:
    out = np.array(arr, dtype=float)
    out.setflags(write=False)
    return out


def _rows(value, n: int | None, name: str) -> np.ndarray:
    """``value`` as an (n, 3) float array; a single (3,) vector is repeated when n is given."""
    arr = np.asarray(value, dtype=float)
    if arr.shape == (3,) and n is not None:
        arr = np.broadcast_to(arr, (n, 3))
    if arr.ndim != 2 or arr.shape[1] != 3 or (n is not None and arr.shape[0] != n):
        want = f"({n}, 3)" if n is not None else "(M, 3)"
        raise ModelError(f"{name} must have shape {want}, got shape {arr.shape}")
    return np.array(arr)


def _per_point(value, n: int, name: str) -> np.ndarray:
    """A scalar or an (n,) sequence as an (n,) float array."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise ModelError(f"{name} must be a scalar or have shape ({n},), got shape {arr.shape}")
    return np.array(arr)


class PointLabels(Sequence):
    """How error messages name each CL point ("CL point 10 at (x, y, z) mm", with ``lines``:
    "line 12 (CL point 10 at (x, y, z) mm)"), worded only when a message asks for one: a
    list of every label took ~0.1 kB a point while a task was built, which no valid path reads
    (issue 30)."""

    def __init__(self, positions: np.ndarray, lines=None):
        self._positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        self._lines = None if lines is None else list(lines)

    def __len__(self) -> int:
        return self._positions.shape[0]

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        k = range(len(self))[k]  # negative indices; IndexError beyond the end
        x, y, z = m_to_mm(self._positions[k])
        text = f"CL point {k} at ({x:.3f}, {y:.3f}, {z:.3f}) mm"
        return text if self._lines is None else f"line {self._lines[k]} ({text})"


def _default_labels(positions: np.ndarray, lines=None) -> PointLabels:
    return PointLabels(positions, lines)


def _unit_rows(arr: np.ndarray, name: str, labels: Sequence[str]) -> np.ndarray:
    """Normalise each row of ``arr``; a zero or non-finite row is an error naming its point."""
    norm = np.linalg.norm(arr, axis=1)
    bad = ~np.isfinite(norm) | (norm < 1e-12)
    if np.any(bad):
        k = int(np.argmax(bad))
        raise ModelError(f"{name} of {labels[k]} is a zero or non-finite vector {arr[k]}")
    return arr / norm[:, None]


def _check_finite(arr: np.ndarray, name: str) -> None:
    if not np.all(np.isfinite(arr)):
        k = int(np.argwhere(~np.isfinite(arr))[0][0])
        raise ModelError(f"{name}[{k}] is not finite: {arr[k]}")


def _check_unit(arr: np.ndarray, name: str) -> None:
    err = np.abs(np.linalg.norm(arr, axis=1) - 1.0)
    if np.any(~(err <= UNIT_TOL)):
        k = int(np.argmax(~(err <= UNIT_TOL)))
        raise ModelError(
            f"{name}[{k}] must be a unit vector, got length {np.linalg.norm(arr[k]):.9g} "
            f"(tolerance {UNIT_TOL:g})"
        )


def _segment_times(positions: np.ndarray, speed: np.ndarray, labels: Sequence[str], axes=None,
                   reorientation_speed: float = REORIENTATION_SPEED) -> np.ndarray:
    """Δt_i = |p_i − p_{i−1}| / v_{i−1} (s): each segment moves at its start point's speed.

    A zero-length segment (a repeated position) is a reorientation in place when ``axes`` (M, 3)
    turn by an angle θ between its points: ``Δt_i = θ / reorientation_speed`` (rad/s). With the
    same axis it is a duplicate point (Δt would be 0): an error. (Segment times are fixed data
    here; the corners issue will make them variables of the time law.)
    """
    lengths = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    times = lengths / speed[:-1]
    short = lengths < MIN_SEGMENT_LENGTH
    if not np.any(short):
        return times
    if axes is None:
        turn = np.zeros(lengths.shape)
    else:
        a0, a1 = axes[:-1], axes[1:]
        turn = np.arctan2(np.linalg.norm(np.cross(a0, a1), axis=1), np.sum(a0 * a1, axis=1))
    still = short & (turn < MIN_REORIENTATION_ANGLE)
    if np.any(still):
        i = int(np.argmax(still)) + 1
        what = (" at the same cutter axis (a duplicate CL point: remove it)" if axes is not None else "")
        raise ModelError(
            f"zero-length segment between {labels[i - 1]} and {labels[i]} "
            f"(length {lengths[i - 1] * 1e3:.3g} mm){what}; its duration would be 0 s"
        )
    if not (math.isfinite(reorientation_speed) and reorientation_speed > 0):
        raise ModelError(f"reorientation speed must be finite and > 0 rad/s, got {reorientation_speed!r}")
    times[short] = turn[short] / reorientation_speed
    return times


def _positive_speed(speed, n: int, labels: Sequence[str], name: str = "feed speed") -> np.ndarray:
    v = _per_point(speed, n, name)
    bad = ~np.isfinite(v) | (v <= 0.0)
    if np.any(bad):
        k = int(np.argmax(bad))
        raise ModelError(f"{name} of {labels[k]} is {v[k]:g} m/s; it must be finite and > 0")
    return v

