"""Shared pieces of nlpplan's CSV readers and writers: located cell parsing, atomic writes."""

from __future__ import annotations

import contextlib
import csv
import io
import math
import os
import tempfile
from pathlib import Path

from .errors import ConfigError


def is_number(text: str) -> bool:
    """Whether ``text`` parses as a float."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_number(text: str, column: str, source: str, line: int) -> float:
    """One CSV cell as a finite float, else a ConfigError at ``source: line N: column C``."""
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"column {column}: expected a number, got {text!r}",
                          source=source, key=f"line {line}") from None
    if not math.isfinite(value):
        raise ConfigError(f"column {column}: expected a finite number, got {text!r}",
                          source=source, key=f"line {line}")
    return value


def atomic_write_text(path, text: str, *, what: str = "file") -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and ``os.replace``.

    A failed or interrupted write leaves the old file (or none) and no temporary file behind.
    """
    target = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise ConfigError(f"cannot write {what}: {exc}", source=str(path)) from exc
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def csv_text(header, rows, comments=()) -> str:
    """CSV text (``\\n`` line ends) with optional ``# `` comment lines first."""
    buffer = io.StringIO()
    for line in comments:
        buffer.write(f"# {line}\n")
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buffer.getvalue()


def data_rows(lines, source: str, parse_header):
    """The header and the data rows of CSV text lines, skipping blank and ``#`` lines.

    ``parse_header(fields, source, line)`` validates the first row and returns the column
    names. Returns ``(header, [(line_number, stripped_fields), ...])``; ``header`` is None when
    there is no row at all. A row with the wrong number of fields is a ConfigError naming its line.
    """
    header = None
    rows = []
    for line, raw in enumerate(lines, start=1):
        stripped = raw.strip()
        if not stripped or stripped.startswith("#"):
            continue
        fields = [f.strip() for f in next(csv.reader([raw]))]
        if header is None:
            header = parse_header(fields, source, line)
            continue
        if len(fields) != len(header):
            raise ConfigError(f"expected {len(header)} fields ({', '.join(header)}), got "
                              f"{len(fields)}", source=source, key=f"line {line}")
        rows.append((line, fields))
    return header, rows
