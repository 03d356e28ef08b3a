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


def update(stage: str, done: int, total: int) -> None:
    """Report ``done`` of ``total`` steps of ``stage`` (throttled to ~10 updates per second)."""
    global _last
    if _listener is None:
        return
    now = time.monotonic()
    if done < total and now - _last < 0.1:
        return
    _last = now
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
