"""Progress of long work (ladder building, DP recursion), reported to whoever listens.

Library code calls :func:`update`; by default nothing listens. The CLI installs a reporter with
:func:`reporting` that draws a one-line progress indicator on the terminal.
"""

from __future__ import annotations

import contextlib
import time
from typing import Callable

_listener: Callable[[str, int, int], None] | None = None
_last = 0.0
_last_stage: str | None = None


def update(stage: str, done: int, total: int) -> None:
    """Report ``done`` of ``total`` steps of ``stage`` (throttled to ~10 updates per second;
    the first update of a new stage and the last of each are always passed on)."""
    global _last, _last_stage
    if _listener is None:
        return
    now = time.monotonic()
    if done < total and now - _last < 0.1 and stage == _last_stage:
        return
    _last, _last_stage = now, stage
    _listener(stage, done, total)


@contextlib.contextmanager
def reporting(listener: Callable[[str, int, int], None]):
    """Send progress updates to ``listener(stage, done, total)`` inside the ``with`` block."""
    global _listener
    previous, _listener = _listener, listener
    try:
        yield
    finally:
        _listener = previous
