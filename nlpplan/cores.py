"""How many threads the parallel evaluations use: the ``threads`` method option, resolved.

Default: the cores this process may run on (its CPU affinity, which container limits and
``taskset`` narrow), not the machine's count. Results never depend on it: every parallel map
evaluates the same per-point functions into the same places (threaded and serial runs agree bit
for bit; ``tests/test_per_point_nlp.py``).
"""

from __future__ import annotations

import os


def available_cores() -> int:
    """The number of cores this process may use (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # no affinity API (macOS, Windows)
        return max(1, os.cpu_count() or 1)


def resolve_threads(threads: int | None) -> int:
    """``threads`` as given, or :func:`available_cores` for None."""
    return available_cores() if threads is None else max(1, int(threads))
