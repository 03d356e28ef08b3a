"""Identification of the six milling coefficients from measured average forces (seed 001 §2.2).

For one cut geometry the average forces are linear in the feed per tooth,
``F̄_q = F_qc · c + F_qe``, and the paper fits slopes and intercepts per geometry. Here the six
coefficients are fitted directly: for any cut, ``F̄ = A(cut) @ k`` with ``A`` the (3, 6) matrix
of :func:`nlpplan.process.milling.average_force_matrix`, so all records — several feeds, and
optionally several ``ae``, ``ap`` and spindle speeds — are stacked into one linear
least-squares problem. With a single geometry this is exactly the slope/intercept method.

Units: SI inside (m, m/s, N, N/m², N/m); the CSV file format uses ``ae_mm``, ``ap_mm``,
``vf_mm_per_s`` and ``Fx_N``, ``Fy_N``, ``Fz_N`` (Fx feed, Fy normal, Fz axial, forces on the
tool in the Altintas convention of :mod:`nlpplan.process.milling`). A dynamometer fixed under
the workpiece measures the force on the workpiece: negate it, and map its axes onto feed /
normal / axial, before identifying.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Iterable, Mapping

import numpy as np

from .. import units
from ..csvfiles import atomic_write_text, csv_text, data_rows, is_number, parse_number
from ..errors import ConfigError, ModelError
from .milling import (COEFFICIENT_NAMES, MODES, Cutter, MillingCoefficients,
                      average_force_matrix)

__all__ = [
    "ForceRecord",
    "IdentificationResult",
    "identify_coefficients",
    "read_force_csv",
    "write_force_csv",
    "CSV_COLUMNS",
]

#: Columns of the force CSV, in the order :func:`write_force_csv` writes them.
CSV_COLUMNS = ("spindle_rpm", "ae_mm", "ap_mm", "vf_mm_per_s", "Fx_N", "Fy_N", "Fz_N")
_RECORD_FIELDS = ("spindle_rpm", "ae", "ap", "vf", "Fx", "Fy", "Fz")
_AXES = ("Fx", "Fy", "Fz")
#: Smallest singular value, relative to the largest, of the column-scaled regression matrix for
#: the design to count as determining all six coefficients.
_RANK_TOLERANCE = 1e-9


@dataclass(frozen=True)
class ForceRecord:
    """One measured cut: spindle speed (rev/min), ``ae``, ``ap`` (m), ``vf`` (m/s) and the
    measured average forces ``Fx`` (feed), ``Fy`` (normal), ``Fz`` (axial) in N."""

    spindle_rpm: float
    ae: float
    ap: float
    vf: float
    Fx: float
    Fy: float
    Fz: float

    def forces(self) -> np.ndarray:
        """Measured (Fx, Fy, Fz) as a (3,) array in N."""
        return np.array([self.Fx, self.Fy, self.Fz], dtype=float)


@dataclass(frozen=True)
class IdentificationResult:
    """Outcome of :func:`identify_coefficients`.

    ``coefficients`` fitted (SI); ``standard_errors`` their 1-σ standard errors from the
    residual variance pooled over the three axes (None when there are no spare degrees of
    freedom); ``predicted`` and ``residuals`` (measured − predicted) are (n, 3) in N; ``rms``
    (3,) in N and ``r_squared`` (3,) per axis Fx, Fy, Fz (NaN for an axis whose measurements do
    not vary);
    ``condition_number`` of the column-scaled regression matrix.
    """

    coefficients: MillingCoefficients
    standard_errors: MillingCoefficients | None
    predicted: np.ndarray
    residuals: np.ndarray
    rms: np.ndarray
    r_squared: np.ndarray
    n_records: int
    condition_number: float
    teeth: int
    diameter: float
    mode: str

    def report(self) -> str:
        """Human-readable summary in N/mm², N/mm and N."""
        values = self.coefficients.to_file_units()
        errors = (self.standard_errors.to_file_units() if self.standard_errors is not None
                  else None)
        lines = [
            f"Milling coefficient identification: {self.n_records} records, "
            f"{self.teeth} teeth, D = {self.diameter / units.MM:g} mm, {self.mode} milling, "
            f"condition number {self.condition_number:.3g}",
        ]
        for key, value in values.items():
            name, unit = key.split("_", 1)
            unit = unit.replace("N_per_mm2", "N/mm²").replace("N_per_mm", "N/mm")
            spread = f" ± {errors[key]:.4f}" if errors is not None else ""
            lines.append(f"  {name:<4} = {value:12.4f}{spread} {unit}")
        for axis, rms, r2 in zip(_AXES, self.rms, self.r_squared):
            lines.append(f"  {axis}: rms residual {rms:.4g} N, R² = {r2:.6f}")
        return "\n".join(lines)


def _as_records(records) -> list[ForceRecord]:
    """Records as ForceRecords: accepts ForceRecord, mappings with the SI field names, or a
    pandas DataFrame with those columns."""
    if hasattr(records, "to_dict") and hasattr(records, "columns"):
        records = records.to_dict("records")
    if isinstance(records, (str, bytes)) or not isinstance(records, Iterable):
        raise ModelError(
            f"records must be a sequence of ForceRecord or mappings with keys "
            f"{', '.join(_RECORD_FIELDS)} (got {type(records).__name__})")
    out = []
    for index, record in enumerate(records):
        if isinstance(record, ForceRecord):
            out.append(record)
            continue
        if not isinstance(record, Mapping):
            raise ModelError(f"records[{index}] must be a ForceRecord or a mapping "
                             f"(got {type(record).__name__})")
        missing = [name for name in _RECORD_FIELDS if name not in record]
        unknown = sorted(str(k) for k in set(record) - set(_RECORD_FIELDS))
        if missing or unknown:
            raise ModelError(
                f"records[{index}]: missing key(s) {missing}, unknown key(s) {unknown}; "
                f"expected {', '.join(_RECORD_FIELDS)} (SI: rev/min, m, m, m/s, N, N, N)")
        out.append(ForceRecord(**{name: record[name] for name in _RECORD_FIELDS}))
    return out


def _measured(record: ForceRecord, index: int) -> np.ndarray:
    """Measured forces of one record, checked finite."""
    forces = []
    for axis in _AXES:
        value = getattr(record, axis)
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ModelError(f"records[{index}].{axis} must be a number in N "
                             f"(got {value!r})") from None
        if not math.isfinite(number):
            raise ModelError(f"records[{index}].{axis} must be finite (got {number!r} N)")
        forces.append(number)
    return np.array(forces)


def _design(records: list[ForceRecord], teeth, diameter, mode):
    """Stacked regression matrix (3n, 6) and measurements (n, 3)."""
    Cutter(teeth=teeth, diameter=diameter)  # validates teeth and diameter once
    if mode not in MODES:
        raise ModelError(f"mode must be 'down' or 'up' (got {mode!r}); climb milling is "
                         "'down', conventional milling is 'up'")
    blocks, measured = [], []
    for index, record in enumerate(records):
        try:
            blocks.append(average_force_matrix(teeth, diameter, record.spindle_rpm, record.ae,
                                               record.ap, record.vf, mode))
        except ModelError as exc:
            raise ModelError(f"records[{index}]: {exc}") from None
        measured.append(_measured(record, index))
    return np.concatenate(blocks, axis=0), np.array(measured)


def _underdetermined_message(null_vector: np.ndarray, records: list[ForceRecord],
                             teeth) -> str:
    """Explain which coefficients a rank-deficient design cannot separate."""
    involved = [name for name, w in zip(COEFFICIENT_NAMES, np.abs(null_vector))
                if w > 0.05 * np.max(np.abs(null_vector))]
    feeds = np.sort([r.vf / (int(teeth) * r.spindle_rpm / 60.0) for r in records])
    n_feeds = 1 + int(np.sum(np.diff(feeds) > 1e-9 * feeds[-1]))
    return (
        f"the {len(records)} record(s) cannot determine all six cutting coefficients "
        f"(not separable: {', '.join(involved)}); they contain {n_feeds} distinct feed(s) "
        "per tooth — measure at least two different feeds per tooth (seed 001 used five)")


def identify_coefficients(records, teeth: int, diameter: float,
                          mode: str = "down") -> IdentificationResult:
    """Least-squares fit of Ktc, Kte, Krc, Kre, Kac, Kae to measured average forces.

    ``records``: ForceRecords (e.g. from :func:`read_force_csv`), mappings with keys
    spindle_rpm, ae, ap, vf, Fx, Fy, Fz, or a DataFrame with those columns (SI: rev/min, m,
    m/s, N). ``teeth`` flutes, ``diameter`` in m, ``mode`` "down" or "up" for all records.
    Columns are scaled to unit norm before solving. Raises ModelError if the records cannot
    determine all six coefficients (e.g. one feed per tooth at one geometry).
    """
    rows = _as_records(records)
    if not rows:
        raise ModelError("records is empty; need measured forces at two or more feeds")
    matrix, measured = _design(rows, teeth, diameter, mode)
    target = measured.reshape(-1)
    scale = np.linalg.norm(matrix, axis=0)
    if np.any(scale == 0.0):
        raise ModelError("the records carry no information on "
                         + ", ".join(n for n, s in zip(COEFFICIENT_NAMES, scale) if s == 0.0))
    scaled = matrix / scale
    _, singular, vt = np.linalg.svd(scaled, full_matrices=False)
    if singular.size < 6 or singular[-1] < _RANK_TOLERANCE * singular[0]:
        raise ModelError(_underdetermined_message(vt[-1] / scale, rows, teeth))
    solution, *_ = np.linalg.lstsq(scaled, target, rcond=None)
    k = solution / scale
    predicted = (matrix @ k).reshape(-1, 3)
    residuals = measured - predicted
    dof = target.size - 6
    if dof > 0:
        variance = float(residuals.reshape(-1) @ residuals.reshape(-1)) / dof
        inverse = vt.T @ np.diag(singular ** -2.0) @ vt
        standard_errors = MillingCoefficients.from_array(
            np.sqrt(variance * np.diag(inverse)) / scale)
    else:
        standard_errors = None
    rms = np.sqrt(np.mean(residuals ** 2, axis=0))
    total = np.sum((measured - measured.mean(axis=0)) ** 2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        r_squared = np.where(total > 0.0, 1.0 - np.sum(residuals ** 2, axis=0) / total, np.nan)
    for array in (predicted, residuals, rms, r_squared):
        array.setflags(write=False)
    return IdentificationResult(
        coefficients=MillingCoefficients.from_array(k),
        standard_errors=standard_errors,
        predicted=predicted,
        residuals=residuals,
        rms=rms,
        r_squared=r_squared,
        n_records=len(rows),
        condition_number=float(singular[0] / singular[-1]),
        teeth=int(teeth),
        diameter=float(diameter),
        mode=mode,
    )


# --------------------------------------------------------------------------- CSV

_POSITIVE_COLUMNS = ("spindle_rpm", "ae_mm", "ap_mm", "vf_mm_per_s")


def _parse_number(text: str, column: str, source: str, line: int) -> float:
    """One CSV cell as a finite float (> 0 for rpm, depths, feed), else a located ConfigError."""
    value = parse_number(text, column, source, line)
    if column in _POSITIVE_COLUMNS and value <= 0.0:
        raise ConfigError(f"column {column}: must be > 0, got {text!r}",
                          source=source, key=f"line {line}")
    return value


def _check_header(fields: list[str], source: str, line: int) -> list[str]:
    """Header names, stripped; every column of :data:`CSV_COLUMNS` exactly once."""
    names = [name.strip() for name in fields]
    expected = ", ".join(CSV_COLUMNS)
    if all(is_number(name) for name in names if name):
        raise ConfigError(f"missing header row; expected the columns {expected}",
                          source=source, key=f"line {line}")
    unknown = [n for n in names if n not in CSV_COLUMNS]
    duplicate = sorted({n for n in names if names.count(n) > 1})
    missing = [n for n in CSV_COLUMNS if n not in names]
    problems = []
    if unknown:
        problems.append("unknown column(s) " + ", ".join(repr(n) for n in unknown))
    if duplicate:
        problems.append("duplicate column(s) " + ", ".join(repr(n) for n in duplicate))
    if missing:
        problems.append("missing column(s) " + ", ".join(missing))
    if problems:
        raise ConfigError(f"{'; '.join(problems)}; expected the columns {expected}",
                          source=source, key=f"line {line}")
    return names


def read_force_csv(path) -> tuple[ForceRecord, ...]:
    """Read measured average forces from a CSV file; returns ForceRecords in SI.

    Columns (header required, any order): ``spindle_rpm`` (rev/min), ``ae_mm``, ``ap_mm``,
    ``vf_mm_per_s``, ``Fx_N``, ``Fy_N``, ``Fz_N``. Blank lines and lines starting with ``#``
    are skipped. Every problem is a ConfigError naming the file and line number.
    """
    source = os.fspath(path)
    try:
        with open(source, newline="", encoding="utf-8-sig") as handle:
            text_lines = handle.read().splitlines()
    except OSError as exc:
        raise ConfigError(f"cannot read the file: {exc.strerror or exc}", source=source) \
            from None
    header, rows = data_rows(text_lines, source, _check_header)
    records = []
    for line_number, fields in rows:
        values = {column: _parse_number(cell.strip(), column, source, line_number)
                  for column, cell in zip(header, fields)}
        records.append(ForceRecord(
            spindle_rpm=values["spindle_rpm"],
            ae=float(units.mm_to_m(values["ae_mm"])),
            ap=float(units.mm_to_m(values["ap_mm"])),
            vf=float(units.mm_to_m(values["vf_mm_per_s"])),
            Fx=values["Fx_N"], Fy=values["Fy_N"], Fz=values["Fz_N"],
        ))
    if header is None:
        raise ConfigError(f"empty file; expected a header row {', '.join(CSV_COLUMNS)} "
                          "and data rows", source=source)
    if not records:
        raise ConfigError("no data rows after the header", source=source)
    return tuple(records)


def write_force_csv(path, records) -> None:
    """Write records (as accepted by :func:`identify_coefficients`) to a CSV file in the
    format of :func:`read_force_csv`; atomic (temporary file, then rename)."""
    rows = _as_records(records)
    table = [[repr(float(v)) for v in (r.spindle_rpm, units.m_to_mm(r.ae), units.m_to_mm(r.ap),
                                       units.m_to_mm(r.vf), r.Fx, r.Fy, r.Fz)] for r in rows]
    atomic_write_text(path, csv_text(CSV_COLUMNS, table), what="force CSV")
