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


@functools.cache
def serial_casadi_blas() -> int | None:
    """Make the OpenBLAS that CasADi ships (IPOPT's MUMPS calls it) use one thread; returns the
    count it had, or None where CasADi links another BLAS (nothing is changed then).

    Why: OpenBLAS starts a thread per core, and its idle threads spin (``sched_yield``) for a
    while after each call, on the cores nlpplan's per-point blocks then run on. The KKT systems
    of nlpplan's NLPs are banded (each point couples only to its neighbours), so MUMPS's dense
    fronts are small and gain nothing from a second BLAS thread. Measured on the seed
    10,000-point path (2-core VM, 4 interleaved rounds, one process): the IPOPT run took
    2.49–2.66 s with 2 threads for the blocks and 1 BLAS thread, 2.60–2.89 s with the default
    BLAS threads; its Hessian callbacks 0.58–0.64 s against 0.66–0.72 s. Once per process, for
    the whole process: IPOPT's linear algebra is serial whatever a method's ``threads`` says.

    The copy changed is the one IPOPT's plugin has loaded (the process's memory map names it):
    the wheel holds the library under several file names, and opening another name would load
    a second copy that IPOPT never calls.
    """
    import ctypes

    import casadi

    loaded = _casadi_openblas_loaded()
    if not loaded:  # IPOPT's plugin not loaded yet (loading it twice would warn): load it now
        try:
            casadi.load_nlpsol("ipopt")
        except RuntimeError:
            return None
        loaded = _casadi_openblas_loaded()
    before = None
    for library in loaded:
        try:
            blas = ctypes.CDLL(library)
            before = int(blas.openblas_get_num_threads())
            blas.openblas_set_num_threads(1)
        except (OSError, AttributeError):
            continue
    return before


def _casadi_openblas_loaded() -> list[str]:
    """Paths of the CasADi OpenBLAS copies mapped into this process (Linux; else none)."""
    try:
        with open("/proc/self/maps") as maps:
            paths = {line.split(maxsplit=5)[-1].strip() for line in maps if "libcasadi-tp-openblas" in line}
    except OSError:
        return []
    return sorted(p for p in paths if p.startswith("/"))
