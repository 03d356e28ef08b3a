"""A compiled per-point function evaluated over many points, on a persistent thread pool.

IPOPT's callbacks evaluate the per-point blocks (``planning/solvers/path_nlp.py``) over every
point of the path. CasADi's ``map(M, "thread", n)`` starts n threads per call, gives each a fixed
share of the points, and enters CasADi's call machinery once per point. Measured on this project's
2-core VM (the seed 10,000-point path, its Hessian block at the IPOPT solution, 3 interleaved
rounds, ``bench/``-style medians): 1 thread 164–183 ms per call; CasADi's thread map with 2
threads 104–143 ms; this module's loop on 2 pool threads 98–107 ms, at 1.9 CPUs busy.

So the per-point C library carries a small loop of its own (:data:`LOOP_C`, appended to the
generated file and compiled with it): ``nlpplan_point_loop`` calls the generated function for
points ``[start, end)``, point k's input j at ``in[j] + k·stride_in[j]`` and output j at
``out[j] + k·stride_out[j]`` (stride 0: the same value for every point). :class:`MappedPoints`
is that loop as a CasADi function (a ``Callback`` on CasADi's own buffers, nothing copied),
whose inputs and outputs are the *nonzeros* of ``fn.map(M)``'s, in the same order. With
``threads`` > 1 it splits the points into :func:`chunks` and runs them on a pool that lives as
long as the process (``ctypes`` releases the GIL during each C call), so a core that is slowed
by the host does not hold the other one up: the chunks balance. How many chunks depends on the
function's cost per point, timed on the first few points of its first call.

The numbers are those of ``fn.map(M)`` bit for bit, whatever the thread count: every point is
one call of the same compiled function into its own place (``tests/test_point_loops.py``).
"""

from __future__ import annotations

import ctypes
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor, wait
from pathlib import Path

import casadi as ca
import numpy as np

#: The loop compiled into every per-point library (part of that library's cache key).
LOOP_C = r"""
/* nlpplan: one generated per-point function over points [start, end) (model/point_loops.py).
   Point k's input j is at in[j] + k*in_stride[j] (stride 0: shared by all points), its output
   j at out[j] + k*out_stride[j]; a NULL input or output stays NULL. arg, res, iw and w are
   the function's work arrays (its sz_arg, sz_res, sz_iw, sz_w), a set per chunk. mem = 0: the
   functions are generated from SX expressions and keep no memory between calls. */
typedef int (*nlpplan_point_fn)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
CASADI_SYMBOL_EXPORT int nlpplan_point_loop_int_size(void) { return (int) sizeof(casadi_int); }
CASADI_SYMBOL_EXPORT int nlpplan_point_loop(nlpplan_point_fn f,
    casadi_int n_in, const casadi_real** in, const casadi_int* in_stride,
    casadi_int n_out, casadi_real** out, const casadi_int* out_stride,
    const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w,
    casadi_int start, casadi_int end) {
  casadi_int k, j;
  for (k = start; k < end; ++k) {
    for (j = 0; j < n_in; ++j) arg[j] = in[j] ? in[j] + k * in_stride[j] : 0;
    for (j = 0; j < n_out; ++j) res[j] = out[j] ? out[j] + k * out_stride[j] : 0;
    if (f(arg, res, iw, w, 0)) return 1;
  }
  return 0;
}
"""

#: Chunks per thread (a slowed core hands its remaining chunks to the other), and the least work
#: in a chunk: the pool's dispatch costs ~20-50 µs a chunk, so at 10,000 points the objective
#: block (~0.25 µs a point) gets 4-5 chunks and the Hessian block (~17-30 µs) gets 16.
CHUNKS_PER_THREAD = 8
MIN_CHUNK_SECONDS = 0.5e-3
#: The points of the first call that run on the calling thread, timed: the function's cost per point.
TIMED_POINTS = 32

_INT = ctypes.c_longlong
_pools: dict[int, ThreadPoolExecutor] = {}
_pools_lock = threading.Lock()


def _pool(threads: int) -> ThreadPoolExecutor:
    with _pools_lock:
        if threads not in _pools:
            _pools[threads] = ThreadPoolExecutor(threads, thread_name_prefix="nlpplan-points")
        return _pools[threads]


def _forget_pools_in_a_forked_child() -> None:
    """A forked child has none of its parent's pool threads: a pool it inherited would never run
    a task (the solve would hang). It starts its own on first use."""
    global _pools_lock
    _pools.clear()
    _pools_lock = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pools_in_a_forked_child)


def chunks(start: int, end: int, threads: int, seconds_per_point: float) -> list[tuple[int, int]]:
    """``[(a, b), ...]`` covering ``range(start, end)`` in order: one piece for 1 thread or little
    work, else up to ``threads · CHUNKS_PER_THREAD`` of at least ``MIN_CHUNK_SECONDS`` each."""
    M = end - start
    n = 1 if threads <= 1 else min(threads * CHUNKS_PER_THREAD, int(M * seconds_per_point / MIN_CHUNK_SECONDS), M)
    if n <= 1:
        return [(start, end)]
    edges = np.linspace(start, end, n + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


class PointLoop:
    """The generated per-point function ``fn`` and the loop, from the library compiled from them."""

    def __init__(self, fn: ca.Function, library: Path):
        """Raises OSError when the library cannot serve (not loadable, no loop or no ``fn`` in it,
        another integer width): the caller then maps ``fn`` in CasADi instead."""
        try:
            lib = ctypes.CDLL(str(library))
            width = lib.nlpplan_point_loop_int_size()
            function = getattr(lib, fn.name())
        except (OSError, AttributeError) as exc:
            raise OSError(f"{library}: {exc}") from None
        if width != ctypes.sizeof(_INT):
            raise OSError(f"{library}: casadi_int is {width} bytes, nlpplan calls it with {ctypes.sizeof(_INT)}")
        self.name = fn.name()
        self._library = lib  # keeps the library loaded
        self._function = ctypes.cast(function, ctypes.c_void_p).value
        self._loop = lib.nlpplan_point_loop
        self._loop.restype = ctypes.c_int
        self._loop.argtypes = [ctypes.c_void_p, _INT, ctypes.c_void_p, ctypes.c_void_p, _INT, ctypes.c_void_p,
                               ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                               ctypes.c_void_p, _INT, _INT]
        self.n_in, self.n_out = fn.n_in(), fn.n_out()
        self.nnz_in = [fn.nnz_in(j) for j in range(self.n_in)]
        self.nnz_out = [fn.nnz_out(j) for j in range(self.n_out)]
        self.work = (fn.sz_arg(), fn.sz_res(), fn.sz_iw(), fn.sz_w())
        self.seconds_per_point: float | None = None  # measured on the first call (MappedPoints)

    def run(self, inputs, in_stride, outputs, out_stride, start: int, end: int) -> int:
        """Points ``[start, end)``; ``inputs``/``outputs``: ctypes arrays of addresses (0 = NULL)."""
        sz_arg, sz_res, sz_iw, sz_w = self.work
        arg, res = (ctypes.c_void_p * max(sz_arg, 1))(), (ctypes.c_void_p * max(sz_res, 1))()
        iw, w = (_INT * max(sz_iw, 1))(), (ctypes.c_double * max(sz_w, 1))()
        return self._loop(self._function, self.n_in, inputs, in_stride, self.n_out, outputs, out_stride,
                          arg, res, iw, w, start, end)


class MappedPoints(ca.Callback):
    """``fn`` over M points as a CasADi function of nonzero columns (see the module text).

    Input j: a column of ``M · nnz_in(j)`` values, or of ``nnz_in(j)`` where ``shared[j]`` (the
    same for every point); output j: a column of ``M · nnz_out(j)``. Keep a reference to it as
    long as any CasADi function that calls it lives (CasADi does not own a Python callback).
    """

    def __init__(self, loop: PointLoop, M: int, shared: tuple[bool, ...], threads: int):
        ca.Callback.__init__(self)
        if len(shared) > loop.n_in:
            raise ValueError(f"{loop.name} has {loop.n_in} inputs; 'shared' names {len(shared)}")
        self.loop, self.M, self.threads = loop, int(M), int(threads)
        self.shared = tuple(bool(s) for s in shared) + (False,) * (loop.n_in - len(shared))
        self._in_stride = (_INT * loop.n_in)(*[0 if s else n for s, n in zip(self.shared, loop.nnz_in)])
        self._out_stride = (_INT * loop.n_out)(*loop.nnz_out)
        self._chunks = None  # once the function's cost per point is known
        self.construct(f"{loop.name}_points{self.M}", {})

    def get_n_in(self):
        return self.loop.n_in

    def get_n_out(self):
        return self.loop.n_out

    def get_sparsity_in(self, j):
        return ca.Sparsity.dense(self.loop.nnz_in[j] * (1 if self.shared[j] else self.M), 1)

    def get_sparsity_out(self, j):
        return ca.Sparsity.dense(self.loop.nnz_out[j] * self.M, 1)

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        inputs = (ctypes.c_void_p * self.loop.n_in)(*[_address(a) for a in arg])
        outputs = (ctypes.c_void_p * self.loop.n_out)(*[_address(r) for r in res])
        run = self.loop.run
        if self.threads <= 1:
            return run(inputs, self._in_stride, outputs, self._out_stride, 0, self.M)
        pieces = self._chunks
        if pieces is None:
            start = 0
            if self.loop.seconds_per_point is None:  # time the first points here, caches warm
                start = min(self.M, TIMED_POINTS)
                for _ in range(2):  # the same points into the same places: the second run is timed
                    t0 = time.perf_counter()
                    if run(inputs, self._in_stride, outputs, self._out_stride, 0, start):
                        return 1
                self.loop.seconds_per_point = (time.perf_counter() - t0) / max(start, 1)
            pieces = chunks(start, self.M, self.threads, self.loop.seconds_per_point)
            if start == 0:
                self._chunks = pieces
            if start == self.M:
                return 0
        if len(pieces) == 1:
            return run(inputs, self._in_stride, outputs, self._out_stride, *pieces[0])
        pool = _pool(self.threads)
        futures = [pool.submit(run, inputs, self._in_stride, outputs, self._out_stride, a, b) for a, b in pieces]
        try:
            return int(any([f.result() for f in futures]))
        except BaseException:  # e.g. Ctrl-C: no chunk may still write once CasADi frees the buffers
            for f in futures:
                f.cancel()
            while True:
                try:
                    wait(futures)
                    break
                except BaseException:  # a second Ctrl-C: the running chunks still end first
                    continue
            raise


def _address(buffer) -> int | None:
    """The address of a CasADi buffer (a memoryview), None (NULL) for an absent or empty one."""
    if buffer is None or len(buffer) == 0:
        return None
    return np.frombuffer(buffer, dtype=np.uint8).ctypes.data
