"""The compiled per-point loop on a thread pool (model/point_loops.py).

Independent truth: CasADi's own ``map`` of the same compiled function (and of the VM function),
whose nonzeros the loop must reproduce bit for bit, for every thread count and chunking.
"""

import casadi as ca
import numpy as np
import pytest

import nlpplan
from nlpplan.model import codegen, point_loops
from nlpplan.planning.solvers import path_nlp

from conftest import PROBLEMS

needs_compiler = pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler on this machine")


@pytest.fixture(scope="module")
def blocks(tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("NLPPLAN_CACHE_DIR", str(tmp_path_factory.mktemp("loop_code_cache")))
        comp = nlpplan.load_problem(PROBLEMS / "milling_pocket_corners.toml").compiled()
        yield comp, path_nlp.point_blocks(comp)


@pytest.mark.parametrize("start, M, threads, seconds_per_point",
                         [(0, 1, 1, 1e-3), (0, 5, 2, 1e-5), (0, 5, 2, 1.0), (32, 1000, 2, 1e-7), (32, 1000, 2, 2e-6),
                          (0, 1007, 2, 2e-5), (0, 1000, 3, 2e-5), (7, 3001, 8, 1e-4)])
def test_chunks_cover_every_point_once_in_order(start, M, threads, seconds_per_point):
    pieces = point_loops.chunks(start, M, threads, seconds_per_point)
    assert pieces[0][0] == start and pieces[-1][1] == M
    assert all(a < b for a, b in pieces)
    assert all(b == c for (_, b), (c, _) in zip(pieces[:-1], pieces[1:]))
    work = (M - start) * seconds_per_point
    if threads == 1 or work < 2 * point_loops.MIN_CHUNK_SECONDS:
        assert pieces == [(start, M)]
    else:
        assert len(pieces) == min(threads * point_loops.CHUNKS_PER_THREAD,
                                  int(work / point_loops.MIN_CHUNK_SECONDS), M - start)
        assert max(b - a for a, b in pieces) - min(b - a for a, b in pieces) <= 1


def _inputs(fn, M, shared, rng):
    """Random inputs of ``fn`` for M points: (columns for the loop, matrices for CasADi's map)."""
    columns, matrices = [], []
    for j in range(fn.n_in()):
        rows = fn.nnz_in(j)
        if shared[j]:
            value = rng.uniform(-2, 2, rows)
            columns.append(ca.DM(value))
            matrices.append(ca.DM(np.tile(value[:, None], (1, M))))
        else:
            value = rng.uniform(-2, 2, (rows, M))
            columns.append(ca.DM(value.T.ravel()))
            matrices.append(ca.DM(value))
    return columns, matrices


@needs_compiler
@pytest.mark.parametrize("name", ["pt_f", "pt_g", "pt_grad_f", "pt_jac_g", "pt_hess"])
@pytest.mark.parametrize("threads", [1, 2, 3])
def test_the_loop_equals_casadis_map_bit_for_bit(blocks, name, threads):
    comp, b = blocks
    assert b.compiled and name in b.libraries
    fn = b.functions[name]
    M = 1000 + 7  # chunks of unequal length
    shared = (False, False, True) if name == "pt_hess" else ()
    columns, matrices = _inputs(fn, M, shared + (False,) * (fn.n_in() - len(shared)), np.random.default_rng(3))
    timed = point_loops.PointLoop(fn, b.libraries[name])  # its first call times 32 points
    forced = point_loops.PointLoop(fn, b.libraries[name])
    forced.seconds_per_point = 1e-3  # every block through the pool, in the most chunks
    theirs = fn.map(M, "serial").call(matrices)
    vm = path_nlp._symbolic_blocks(comp.point_nlp)[name].map(M, "serial").call(matrices)
    for loop in (timed, forced):
        mapped = point_loops.MappedPoints(loop, M, shared, threads)
        for call in ("first", "second"):  # the second reuses the chunks of the first
            ours = mapped.call(columns)
            for j, (a, c, v) in enumerate(zip(ours, theirs, vm)):
                expected = np.array(c.nonzeros())
                assert np.array_equal(np.array(a.nonzeros()), expected), (name, j, call)
                np.testing.assert_allclose(expected, np.array(v.nonzeros()), rtol=1e-12,
                                           atol=1e-12 * np.abs(expected).max())
    if threads > 1:
        assert len(mapped._chunks) == min(threads * point_loops.CHUNKS_PER_THREAD, M)


@needs_compiler
def test_an_output_nobody_asks_for_is_not_written_and_the_rest_is_right(blocks):
    """CasADi passes NULL for an output no expression uses; the loop must skip it, not crash."""
    _, b = blocks
    fn = b.functions["pt_grad_f"]
    M = 300
    loop = point_loops.MappedPoints(point_loops.PointLoop(fn, b.libraries["pt_grad_f"]), M, (), 2)
    q, p = ca.MX.sym("q", 6 * M), ca.MX.sym("p", fn.nnz_in(1) * M)
    only_grad = ca.Function("only_grad", [q, p], [loop(q, p)[1]])
    columns, matrices = _inputs(fn, M, (False, False), np.random.default_rng(5))
    expected = np.array(fn.map(M, "serial").call(matrices)[1].nonzeros())
    assert np.array_equal(np.array(only_grad(*columns).nonzeros()), expected)


@needs_compiler
def test_the_assembled_nlp_uses_the_loop_and_equals_the_map_assembly(blocks, monkeypatch):
    """The same whole-path functions through the loop and through CasADi's map of the compiled
    blocks (the library's functions without their library: the map path): equal bit for bit."""
    comp, b = blocks
    M = 200
    A = path_nlp.linear_rows(M, np.ones((M - 1, 6), dtype=bool))
    looped = path_nlp.assemble(b, M, A, objective_scale=1e3, threads=2)
    assert any(isinstance(v, point_loops.MappedPoints) for v in b.loops.values())
    mapped = path_nlp.assemble(path_nlp.PointBlocks(b.functions, b.n_g, b.n_p, True, b.key), M, A,
                               objective_scale=1e3, threads=2)
    rng = np.random.default_rng(11)
    x = rng.uniform(-1, 1, 6 * M)
    p = np.tile(comp.parameters[0], M)
    lam_g = rng.uniform(-1, 1, b.n_g * M + A.size1())
    for name in ("grad_f", "jac_g", "hess_lag"):
        args = [x, p] + ([2.0, lam_g] if name == "hess_lag" else [])
        for a, c in zip(looped[1][name].call(args), mapped[1][name].call(args)):
            assert np.array_equal(np.array(a.nonzeros()), np.array(c.nonzeros())), name
    f = [ca.Function("f", [looped[0]["x"], looped[0]["p"]], [looped[0]["f"], looped[0]["g"]]),
         ca.Function("f", [mapped[0]["x"], mapped[0]["p"]], [mapped[0]["f"], mapped[0]["g"]])]
    (fa, ga), (fc, gc) = (fn(x, p) for fn in f)
    assert float(fa) == float(fc) and np.array_equal(np.array(ga), np.array(gc))


def test_the_loop_is_part_of_the_cache_key(blocks, monkeypatch):
    comp, _ = blocks
    before, _ = path_nlp._library(comp, "exact")
    monkeypatch.setattr(point_loops, "LOOP_C", point_loops.LOOP_C + "\n/* changed */\n")
    after, _ = path_nlp._library(comp, "exact")
    assert before != after


def _evaluate_in_child(queue, fn, library, columns, M):
    had_pools = bool(point_loops._pools)
    loop = point_loops.PointLoop(fn, library)
    loop.seconds_per_point = 1e-3  # through the pool
    values = [np.array(out.nonzeros()) for out in point_loops.MappedPoints(loop, M, (), 2).call(columns)]
    queue.put((had_pools, bool(point_loops._pools), values))


@needs_compiler
@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="no fork on this platform")
def test_a_forked_child_evaluates_on_a_pool_of_its_own(blocks):
    """The parent's pool threads do not exist in a forked child (a multiprocessing worker):
    the child's evaluation must still run, and give the parent's numbers."""
    import multiprocessing

    _, b = blocks
    fn, M = b.functions["pt_g"], 500
    columns, _ = _inputs(fn, M, (False, False), np.random.default_rng(8))
    loop = point_loops.PointLoop(fn, b.libraries["pt_g"])
    loop.seconds_per_point = 1e-3  # through the pool
    parent = point_loops.MappedPoints(loop, M, (), 2)
    expected = [np.array(out.nonzeros()) for out in parent.call(columns)]  # the pool now exists
    assert point_loops._pools
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_evaluate_in_child, args=(queue, fn, b.libraries["pt_g"], columns, M))
    child.start()
    try:
        had_pools, has_pools, got = queue.get(timeout=60)
    finally:
        child.join(10)
        if child.is_alive():
            child.kill()
    assert not had_pools and has_pools  # the inherited pool was forgotten, a new one started
    assert all(np.array_equal(a, c) for a, c in zip(got, expected))


@needs_compiler
def test_an_interrupted_wait_returns_only_after_every_running_chunk_has_ended(blocks, monkeypatch):
    """Ctrl-C while the pool works: CasADi frees the buffers once the call unwinds, so no chunk
    may still be writing by then (and the rest are never started)."""
    import concurrent.futures
    import threading
    import time

    _, b = blocks
    fn, M = b.functions["pt_g"], 2000
    loop = point_loops.PointLoop(fn, b.libraries["pt_g"])
    running, ended = [], []
    real_run = loop.run

    def slow_run(*args):
        running.append(threading.get_ident())
        time.sleep(0.05)
        out = real_run(*args)
        ended.append(threading.get_ident())
        return out

    monkeypatch.setattr(loop, "run", slow_run)
    loop.seconds_per_point = 1e-3  # known: no timed first points on this thread
    mapped = point_loops.MappedPoints(loop, M, (), 2)
    real_result = concurrent.futures.Future.result

    def interrupted(self, timeout=None):
        monkeypatch.setattr(concurrent.futures.Future, "result", real_result)
        deadline = time.monotonic() + 10
        while not running and time.monotonic() < deadline:  # Ctrl-C while a chunk is running
            time.sleep(0.001)
        raise KeyboardInterrupt

    monkeypatch.setattr(concurrent.futures.Future, "result", interrupted)
    columns, _ = _inputs(fn, M, (False, False), np.random.default_rng(2))
    with pytest.raises(Exception):
        mapped.call(columns)
    assert running and len(ended) == len(running)
    assert len(running) < len(point_loops.chunks(0, M, 2, 1e-3))  # the queued chunks were cancelled


def test_ipopt_leaves_casadis_blas_to_one_thread():
    """MUMPS's BLAS threads would spin on the cores the blocks run on (nlpplan.cores): the copy
    IPOPT calls is set to one thread, and no second copy is loaded beside it."""
    import ctypes

    from nlpplan import cores

    p = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    nlpplan.solve(p, "ipopt", knot_every=4, gamma_step_deg=5.0)  # IPOPT's plugin is loaded now
    loaded = cores._casadi_openblas_loaded()
    if not loaded:
        pytest.skip("this CasADi links another BLAS (or this is not Linux)")
    for library in loaded:
        ctypes.CDLL(library).openblas_set_num_threads(2)
    cores.serial_casadi_blas.cache_clear()
    nlpplan.solve(p, "ipopt", knot_every=4, gamma_step_deg=5.0)
    assert cores._casadi_openblas_loaded() == loaded
    assert [ctypes.CDLL(library).openblas_get_num_threads() for library in loaded] == [1] * len(loaded)


@needs_compiler
def test_a_library_without_the_loop_is_refused_and_the_blocks_fall_back_to_casadis_map(blocks, monkeypatch):
    comp, b = blocks
    from nlpplan.model.codegen import cache_dir

    x = ca.SX.sym("x")
    codegen.compiled(ca.Function("no_loop_here", [x], [2 * x]))  # compiled() libraries carry no loop
    without_loop = next(cache_dir().glob("no_loop_here_*.so"))
    with pytest.raises(OSError, match="no_loop_here_"):
        point_loops.PointLoop(b.functions["pt_f"], without_loop)

    def refuse(self, fn, library):
        raise OSError(f"{library}: refused in this test")

    monkeypatch.setattr(point_loops.PointLoop, "__init__", refuse)
    monkeypatch.setattr(path_nlp, "_loop_failure_said", [])
    fresh = nlpplan.load_problem(PROBLEMS / "milling_pocket_corners.toml").compiled()
    with pytest.warns(RuntimeWarning, match="loop does not load"):
        fallback = path_nlp.point_blocks(fresh)
    assert fallback.compiled and not fallback.libraries
    M = 50
    A = path_nlp.linear_rows(M, np.ones((M - 1, 6), dtype=bool))
    _, options = path_nlp.assemble(fallback, M, A, objective_scale=1e3, threads=2)
    assert not any(isinstance(v, point_loops.MappedPoints) for v in fallback.loops.values())
    x = np.random.default_rng(1).uniform(-1, 1, 6 * M)
    assert np.all(np.isfinite(np.array(options["jac_g"](x, np.tile(fresh.parameters[0], M))[1].nonzeros())))


@needs_compiler
def test_one_point_uses_the_function_itself(blocks):
    """The dwell point's one-point NLP: no loop, no callback in between."""
    _, b = blocks
    before = set(b.loops)
    q, p = ca.MX.sym("q", 6), ca.MX.sym("p", b.n_p)
    (g,) = path_nlp._point_map(b, "pt_g", 1, 2)(q, p)
    assert set(b.loops) == before
    args = [np.linspace(-1, 1, 6), np.linspace(0.1, 1, b.n_p)]
    assert np.array_equal(np.array(ca.Function("g", [q, p], [g])(*args)).ravel(),
                          np.array(b.functions["pt_g"](*args)).ravel())


@needs_compiler
def test_the_solver_keeps_its_callbacks_alive_without_the_problem():
    """CasADi holds no reference to a Python callback: the solver must, or a solver used after
    its problem is gone would call freed callbacks."""
    import gc

    from nlpplan.planning.solvers import ipopt as ipopt_mod

    p = nlpplan.load_problem(PROBLEMS / "milling_pocket_corners.toml")
    solver, lbx, ubx, lbg, ubg, par = ipopt_mod.build_nlp(
        p, p.n_points, max_iter=3, tol=1e-8, objective_scale=1e6, log_file=None, mu_init=None,
        hessian="exact", linear_solver="mumps", threads=2)
    x0 = np.clip(0.0, lbx, ubx)
    del p
    gc.collect()
    out = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=par)
    assert solver.stats()["return_status"] in ("Maximum_Iterations_Exceeded", "Solve_Succeeded")
    assert np.all(np.isfinite(np.array(out["x"])))
