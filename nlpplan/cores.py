"""How many threads the parallel evaluations use: the ``threads`` method option, resolved.

Default: the cores this process may run on (its CPU affinity, which ``taskset`` and cpusets
narrow; a CPU *quota* such as ``docker --cpus`` does not show there, so set ``threads`` under
one). Results never depend on it: every parallel map evaluates the same per-point functions into
the same places (threaded and serial runs agree bit for bit; ``tests/test_per_point_nlp.py``).

A method's ``threads`` option holds for everything that method runs, including the problems it
derives (the DP on knots of a decimated problem, IPOPT's warm-start DP): :func:`threads_used`
sets it for the duration of a call, and :func:`resolve_threads` reads it.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import os

_THREADS: contextvars.ContextVar[int | None] = contextvars.ContextVar("nlpplan_threads", default=None)


def available_cores() -> int:
    """The number of cores this process may use (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # no affinity API (macOS, Windows)
        return max(1, os.cpu_count() or 1)


def resolve_threads(threads: int | None = None) -> int:
    """``threads`` as given; else the count of the enclosing :func:`threads_used`; else every core."""
    if threads is None:
        threads = _THREADS.get()
    return available_cores() if threads is None else max(1, int(threads))


@contextlib.contextmanager
def threads_used(threads: int | None):
    """Inside the block, parallel evaluations use ``threads`` (None: keep the enclosing choice)."""
    if threads is None:
        yield
        return
    token = _THREADS.set(int(threads))
    try:
        yield
    finally:
        _THREADS.reset(token)


def honours_threads(method):
    """Decorator of a ``solve_<method>(problem, *, threads=None, ...)``: its ``threads`` option
    applies to every evaluation the call makes (see :func:`threads_used`)."""
    @functools.wraps(method)
    def wrapper(*args, **kwargs):
        with threads_used(kwargs.get("threads")):
            return method(*args, **kwargs)
    return wrapper
