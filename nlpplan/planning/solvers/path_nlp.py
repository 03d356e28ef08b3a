"""The whole-path NLP assembled from per-point blocks, compiled once per problem structure.

IPOPT asks for f, g, ∇f, ∂g/∂x and the upper triangle of the Hessian of the Lagrangian
(docs/maths.md §6). Each is a sum or a block-diagonal stacking of per-point terms in the six
joint angles of one point, plus linear rows (smoothness, the timed rows of variable segment
times, the held step bound) whose Jacobian is one constant sparse matrix ``A``:

* f  = s·Σ_k f_k(q_k) + s·w·Σ_k Δt_k          ∇f = [s·∇f_k ...; s·w·1]
* g  = [g_k(q_k) ...; A x]                     ∂g/∂x = [blockdiag(∂g_k/∂q_k); A]
* ∇²L = blockdiag(∇²_q (s·σ·f_k + λ_kᵀ g_k))  (the linear parts have none)

So only five per-point functions exist as code: ``pt_f``, ``pt_g``, ``pt_grad_f`` (f, ∇f),
``pt_jac_g`` (g, ∂g/∂q) and ``pt_hess`` (upper triangle of ∇²_q of σ f + λᵀ g, σ = s·λ_f).
They are generated as C and compiled once per *content* of the
per-point function (robot, tool, objective, custom terms, constraint rows: its serialisation is
the cache key), never per number of points, and mapped over the M points in CasADi (``map``,
compiled, by the loop each library carries (``model/point_loops.py``: chunks of points on a
persistent pool of ``threads``); in CasADi's virtual machine by ``map``, ``"thread"`` with
``threads`` > 1). Either way each mapped block is a column of its nonzeros, point after point
(:func:`_point_map`), and the block nonzeros go straight into the matrices: column-major, a
(n, 6M) horizontal stack of per-point blocks has the nonzeros of the block-diagonal (nM, 6M)
matrix in the same order.

Without a compiler (or ``codegen = false``) the same functions run in CasADi's virtual machine:
same assembly, same numbers (``tests/test_per_point_nlp.py``).
"""

from __future__ import annotations

import functools
import threading
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ...cores import resolve_threads
from ...errors import ModelError
from ...model import point_loops
from ...model.codegen import cache_dir, content_key
from .block_functions import symbolic_blocks as _symbolic_blocks

#: Bump when the per-point functions' definition changes (part of the cache key).
BLOCKS_VERSION = "pt-blocks-3"
_loops_lock = threading.Lock()
_loop_failure_said: list = []  # the loop's load failure, said once per process


@dataclass
class PointBlocks:
    """The per-point functions of one problem and how they were obtained."""

    functions: dict          # name -> casadi.Function (compiled twin or the VM function)
    n_g: int                 # rows of g per point
    n_p: int                 # parameters per point
    compiled: bool           # generated C (True) or CasADi's virtual machine
    key: str                 # the cache key (content hash)
    libraries: dict = field(default_factory=dict)  # name -> the .so holding it and its loop (compiled)
    loops: dict = field(default_factory=dict)      # name -> PointLoop; (name, M, threads, shared) -> MappedPoints
    optimised: bool = False  # the Hessian and Jacobian from the -O1 files (OPTIMISED_HESSIAN)


#: What goes into which C file, at which optimisation level (compiled concurrently). Measured
#: on the seed path's problem (2-core VM, gcc 12, L_b in joint frame 3): the Hessian (29,500
#: instructions) compiles in ~1.0–1.6 s at -O0 and runs at ~21–32 µs per point, against ~6–11 s
#: and ~10–16 µs at -O1, -Og or -O1 with lighter register allocation (it dominates the compile;
#: splitting its C function into parts did not make -O1 cheap: 5.7 s); the constraint Jacobian
#: (5,900 instructions) runs at 5.8 µs per point at -O0 and 2.0 µs at -O1, but its compile grows
#: from 0.3–0.5 s to 1.0 s on a core the cold first solve's warm start also needs, for ~0.1 s of a
#: warm 10,000-point solve (6 Jacobians on 2 threads): kept at -O0 (``codegen = "optimised"``
#: compiles it at -O1 too); f, g and ∇f are small and gain from -O1.
CODE_FILES = {"nlp_hess": (("pt_hess",), ("-O0", "-ffp-contract=off")),
              "nlp_jac": (("pt_jac_g",), ("-O0", "-ffp-contract=off")),
              "nlp_point": (("pt_f", "pt_g", "pt_grad_f"), ("-O1",))}


#: ``codegen = "optimised"``: the Hessian and the constraint Jacobian in C files of their own
#: compiled at -O1 instead (measured as above: Hessian ~10 µs a point against ~31 µs at -O0,
#: Jacobian 2.0 against 5.8 µs, the same numbers bit for bit, a compile of ~6–11 s against ~1.3 s).
#: Worth it where those calls outweigh a compile paid once per problem structure: long paths
#: solved again and again (a 10,000-point solve calls the Hessian 5–6 times: ~1.2 s of CPU saved
#: per solve). Not the default: a cold first solve waits for it.
OPTIMISED_HESSIAN = ("nlp_hess_opt", ("-O1", "-ffp-contract=off"))
OPTIMISED_JACOBIAN = ("nlp_jac_opt", ("-O1", "-ffp-contract=off"))
#: ``-ffp-contract=off`` in both tiers' Hessian and Jacobian files: no fused multiply-add where
#: the target has one (aarch64; baseline x86-64 has none; clang contracts even at -O0), so the
#: -O1 files compute what the -O0 ones do, bit for bit, and a default solve that finds them in
#: the cache (:func:`_tier`) plans exactly what it plans without them.

#: What ``codegen`` may be: compiled (``True``), CasADi's virtual machine (``False``), or compiled
#: with the optimised Hessian (``"optimised"``).
CODEGEN_CHOICES = (True, False, "optimised")


def check_codegen(codegen) -> None:
    """A one-line error unless ``codegen`` is one of :data:`CODEGEN_CHOICES`."""
    if not any(codegen is c or (isinstance(c, str) and codegen == c) for c in CODEGEN_CHOICES):
        raise ModelError(f"codegen: expected true, false or \"optimised\", got {codegen!r}")


#: The C flags of every block of a problem with clearance rows (a cell): the rows' B-spline
#: evaluations (de Boor, tensor contraction) are loops that -O0 leaves 3x slower (measured on a
#: 40-ball block: 9.9 ms at -O0, 3.2 ms at -O1, 2.8 ms at -O2); the longer compile is cached.
CELL_FLAGS = ("-O1",)


@functools.cache
def _definition_source() -> str:
    """The source of the per-point block definitions (part of the cache key: an edit there must
    never load a library built from the old definitions); empty where no source is shipped.
    Read once per process (``inspect`` took 0.04 s of every IPOPT solve's set-up)."""
    import inspect

    try:
        from ...cell import sdf

        return inspect.getsource(_symbolic_blocks) + inspect.getsource(sdf.ClearanceRows)
    except (OSError, TypeError):
        return ""


_STAGE = "compiling the NLP's per-point C code (once, cached)"


def _memo(codegen, hessian: str) -> tuple:
    return ("point_blocks", bool(codegen), hessian == "exact", codegen == "optimised")


def _library(comp, hessian: str, optimised: bool = False):
    """``(cache key, C file layout)`` of ``comp``'s per-point blocks (``optimised``: the Hessian
    and the Jacobian from :data:`OPTIMISED_HESSIAN`'s and :data:`OPTIMISED_JACOBIAN`'s files; the
    point file is the same one)."""
    clearance = comp.clearance_rows()
    key = content_key(BLOCKS_VERSION, repr(CODE_FILES), repr(OPTIMISED_HESSIAN), repr(OPTIMISED_JACOBIAN),
                      _definition_source(),
                      point_loops.LOOP_C, comp.point_nlp.serialize(),
                      "" if clearance is None else clearance.key + repr(CELL_FLAGS))
    layout = {name: files for name, files in CODE_FILES.items() if hessian == "exact" or name != "nlp_hess"}
    if optimised:
        fast = {}
        for name, files in layout.items():  # same order: the largest first, as in CODE_FILES
            swap = {"nlp_hess": OPTIMISED_HESSIAN, "nlp_jac": OPTIMISED_JACOBIAN}.get(name)
            fast[swap[0] if swap else name] = (files[0], swap[1]) if swap else files
        layout = fast
    if clearance is not None:   # the distance field's B-spline code runs 3x faster at -O1 than at -O0
        layout = {name: (fns, CELL_FLAGS) for name, (fns, _) in layout.items()}
    return key, layout


def _tier(comp, codegen, hessian: str):
    """The ``codegen`` a solve uses: the default (``True``) becomes ``"optimised"`` (unless
    ``NLPPLAN_TIER_UP=0``) when the cache already holds the optimised Hessian and Jacobian of
    this structure (the same numbers bit for bit, ~3x faster calls); otherwise the default
    stays, and this process leaves the optimised files to be compiled after it ends
    (:mod:`nlpplan.planning.solvers.tier_up`)."""
    from . import tier_up

    if codegen is not True or comp.clearance_rows() is not None or not tier_up.enabled():
        return codegen  # a cell's blocks are -O1 already; NLPPLAN_TIER_UP=0: -O0 only
    memo = ("tier", hessian)  # decided once per problem object: its solves keep one tier
    if memo not in comp._maps:
        key, layout = _library(comp, hessian, True)
        comp._maps[memo] = "optimised" if tier_up.present(layout, key) else True
        if comp._maps[memo] is True:
            tier_up.leave_for_later(layout, key, comp.point_nlp)
    return comp._maps[memo]


def start_point_blocks(comp, *, codegen=True, hessian: str = "exact") -> None:
    """Start compiling ``comp``'s per-point blocks if the cache lacks them, so the compilers run
    while the caller does other work (IPOPT: its warm start); :func:`point_blocks` collects them.
    :func:`cancel_point_blocks` stops compilers nobody will collect."""
    codegen = _tier(comp, codegen, hessian)
    memo = _memo(codegen, hessian)
    if not codegen or memo in comp._maps or ("pending",) + memo in comp._maps:
        return
    from ...model.codegen import start_library

    key, layout = _library(comp, hessian, codegen == "optimised")
    comp._maps[("pending",) + memo] = start_library(layout, key, lambda: _symbolic_blocks(comp.point_nlp, comp.clearance_rows()),
                                                    stage=_STAGE, append_c=point_loops.LOOP_C)


def cancel_point_blocks(comp) -> None:
    """Stop the compilers :func:`start_point_blocks` started that :func:`point_blocks` did not collect."""
    for memo in [m for m in comp._maps if m[:2] == ("pending", "point_blocks")]:
        comp._maps.pop(memo).cancel()


def point_blocks(comp, *, codegen=True, hessian: str = "exact") -> PointBlocks:
    """The per-point functions of ``comp`` (a CompiledProblem): compiled C when possible.

    Cached per problem object (``comp._maps``) and on disk by content (the per-point function's
    serialisation: robot, tool, objective, constraint rows; the block definitions; the C files'
    flags), so a new path length or a new problem of the same structure compiles nothing.
    ``hessian = "limited-memory"`` neither builds nor compiles the Hessian block. Progress says
    "compiling … (once)" while the compiler runs; a compile :func:`start_point_blocks` started
    is collected here, and only the time it still keeps the caller waiting counts as compile.
    The default ``codegen = True`` loads the optimised Hessian and Jacobian where the cache holds
    them (:func:`_tier`); :attr:`PointBlocks.optimised` says which ran.
    """
    codegen = _tier(comp, codegen, hessian)
    memo = _memo(codegen, hessian)
    if memo in comp._maps:
        return comp._maps[memo]
    point_nlp = comp.point_nlp
    clearance = comp.clearance_rows()
    n_g = int(point_nlp.size1_out(1)) + (0 if clearance is None else clearance.count)
    n_p = int(point_nlp.size1_in(1))
    functions, libraries, loops = None, {}, {}
    if codegen:
        start_point_blocks(comp, codegen=codegen, hessian=hessian)  # unless started already
        pending = comp._maps.pop(("pending",) + memo)
        functions, _ = pending.result()
        key = pending.key
        if functions is not None:
            libraries = {name: pending.library_of(name) for name in functions}
        try:
            loops = {name: point_loops.PointLoop(functions[name], Path(lib)) for name, lib in libraries.items()}
        except OSError as exc:
            libraries = {}
            if not _loop_failure_said:
                _loop_failure_said.append(True)
                warnings.warn(f"the compiled per-point loop does not load ({exc}): nlpplan maps the compiled "
                              f"blocks in CasADi instead (same numbers, less parallel); clear {cache_dir()}",
                              RuntimeWarning, stacklevel=2)
    else:
        key, _ = _library(comp, hessian, codegen == "optimised")
    compiled = functions is not None
    if functions is None:
        functions = _symbolic_blocks(point_nlp, clearance)
    blocks = PointBlocks(functions, n_g, n_p, compiled, key, libraries, loops,
                         optimised=compiled and codegen == "optimised")
    comp._maps[memo] = blocks
    return blocks


def linear_rows(M: int, finite: np.ndarray, rates=None) -> ca.DM:
    """The constant matrix ``A`` of the linear rows over ``x = [vec(Q) (6M); Δt (M−1)]``.

    Rows in the NLP's order: without variable times one row ``q_{k+1,j} − q_{k,j}`` per finite
    bound (row-major (segment, joint)); with times (``rates`` = δ ω_j) the rows
    ``Δq − δω_j Δt_k``, then ``Δq + δω_j Δt_k``, then ``Δq`` (the static bound), each block in
    that order.
    """
    nx = 6 * M + (M - 1 if rates is not None else 0)
    k, j = np.nonzero(finite)  # row-major order of (segment, joint)
    n = k.size
    base_rows = np.arange(n)
    pieces = []  # (row offsets, columns, values) per block

    def step_block(offset, rate_sign):
        rows = [offset + base_rows, offset + base_rows]
        cols = [6 * (k + 1) + j, 6 * k + j]
        vals = [np.ones(n), -np.ones(n)]
        if rate_sign:
            rows.append(offset + base_rows)
            cols.append(6 * M + k)
            vals.append(rate_sign * np.asarray(rates, dtype=float)[j])
        pieces.append((np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)))

    if rates is None:
        step_block(0, 0)
        n_rows = n
    else:
        step_block(0, -1.0)
        step_block(n, +1.0)
        step_block(2 * n, 0)
        n_rows = 3 * n
    if not n_rows:
        return ca.DM(ca.Sparsity(0, nx))
    rows = np.concatenate([p[0] for p in pieces])
    cols = np.concatenate([p[1] for p in pieces])
    vals = np.concatenate([p[2] for p in pieces])
    order = np.lexsort((rows, cols))  # column-major (CCS) order
    rows, cols, vals = rows[order], cols[order], vals[order]
    colind = np.zeros(nx + 1, dtype=np.int64)
    np.add.at(colind, cols + 1, 1)
    colind = np.cumsum(colind)
    sparsity = ca.Sparsity(n_rows, nx, colind.tolist(), rows.tolist())
    return ca.DM(sparsity, vals)


def _mapped(fn: ca.Function, M: int, threads: int) -> ca.Function:
    if M == 1:
        return fn
    return fn.map(M, "thread", threads) if threads > 1 else fn.map(M, "serial")


def _point_map(blocks: PointBlocks, name: str, M: int, threads: int, shared: tuple[bool, ...] = ()):
    """``call(*inputs) -> outputs``: the per-point function ``name`` over M points, on columns of
    nonzeros (input j: M·nnz_in(j) values, point after point, or nnz_in(j) where ``shared[j]``;
    output j: M·nnz_out(j)). Compiled: the library's own loop on ``threads`` pool threads
    (:class:`~nlpplan.model.point_loops.MappedPoints`); else CasADi's ``map`` in the VM."""
    fn = blocks.functions[name]
    if name in blocks.libraries and M > 1:  # one point: the function itself, no loop
        memo = (name, M, threads, tuple(shared))
        with _loops_lock:  # two threads assembling at once share one callback (none is dropped)
            mapped_points = blocks.loops.get(memo)
            if mapped_points is None:
                mapped_points = blocks.loops[memo] = point_loops.MappedPoints(blocks.loops[name], M, shared, threads)
        return lambda *inputs: mapped_points.call(list(inputs))
    mapped = _mapped(fn, M, threads)
    shared = tuple(shared) + (False,) * (fn.n_in() - len(shared))

    def call(*inputs):
        matrices = [ca.repmat(ca.reshape(x, fn.size1_in(j), fn.size2_in(j)), 1, M) if shared[j]
                    else ca.reshape(x, fn.size1_in(j), fn.size2_in(j) * M) for j, x in enumerate(inputs)]
        return [ca.vec(out.nz[:]) for out in mapped.call(matrices)]
    return call


def _block_diagonal(block: ca.Sparsity, M: int, n_rows: int, n_cols: int) -> ca.Sparsity:
    """``blockdiag(block, ..., block)`` (M times) in the top-left corner of (n_rows, n_cols).

    ``kron(I_M, block)`` in CasADi's own code: 2 ms at 10,000 points against 40 ms for the same
    pattern built in numpy and handed over as Python lists."""
    pattern = ca.kron(ca.Sparsity.diag(M), block)
    if pattern.size() != (n_rows, n_cols):
        pattern.resize(n_rows, n_cols)  # the rows and columns after the blocks stay empty
    return pattern


def _stacked(top: ca.Sparsity, top_nonzeros: ca.MX, bottom: ca.DM) -> ca.MX:
    """``vertcat(MX(top, top_nonzeros), bottom)`` as one gather of the nonzeros. (CasADi stacks
    sparse matrices by transposing them: at 10,000 points the gather is 2–5 ms faster per
    constraint Jacobian, serial time beside ~25 ms of threaded blocks.)

    Column-major, column c of the stack holds top's nonzeros of column c, then bottom's: the
    gather is computed from the two column pointers (numpy), the pattern is CasADi's own
    vertcat of the two patterns (0.07 s at 10,000 points, 0.2 s through a DM of positions)."""
    pattern = ca.vertcat(top, bottom.sparsity())
    top_col = np.asarray(top.colind(), dtype=np.int64)
    bottom_col = np.asarray(bottom.sparsity().colind(), dtype=np.int64)
    n_top, n_bottom = int(top_col[-1]), int(bottom_col[-1])
    gather = np.empty(n_top + n_bottom, dtype=np.int64)
    # top nonzero t of column c lands after the bottom nonzeros of the columns before c; bottom
    # nonzero b of column c after the top nonzeros of the columns up to and including c
    gather[np.arange(n_top) + np.repeat(bottom_col[:-1], np.diff(top_col))] = np.arange(n_top)
    gather[np.arange(n_bottom) + np.repeat(top_col[1:], np.diff(bottom_col))] = n_top + np.arange(n_bottom)
    values = ca.vertcat(top_nonzeros, ca.MX(ca.DM(bottom.nonzeros())))
    return ca.MX(pattern, values[gather.tolist()])


def assemble(blocks: PointBlocks, M: int, A: ca.DM, *, objective_scale: float, time_weight: float = 0.0,
             n_times: int = 0, hessian: str = "exact", threads: int | None = None, keep=None):
    """``(nlp dict, nlpsol derivative options)`` of the whole path from the per-point blocks.

    ``keep`` ((n_g·M,) bool, point after point): the per-point rows the NLP holds (the blocks
    still compute every row; the others are left out of g, its Jacobian, and get a zero
    multiplier in the Hessian); None: every row."""
    threads = resolve_threads(threads)
    fn = blocks.functions
    n_g, n_p = blocks.n_g, blocks.n_p
    nx = 6 * M + n_times
    kept = None if keep is None else np.flatnonzero(np.asarray(keep, dtype=bool)).tolist()
    n_rows = n_g * M if kept is None else len(kept)
    x, p = ca.MX.sym("x", nx), ca.MX.sym("p", n_p * M)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_rows + A.size1())

    def held(values):   # the rows the NLP holds, of the blocks' n_g·M
        return values if kept is None else values[kept]
    s = float(objective_scale)
    dt = x[6 * M:] if n_times else None

    def objective(f_points):
        f = s * ca.sum1(f_points)
        return f + s * time_weight * ca.sum1(dt) if n_times else f

    q = x[:6 * M]
    f = objective(_point_map(blocks, "pt_f", M, threads)(q, p)[0])
    g_points = held(_point_map(blocks, "pt_g", M, threads)(q, p)[0])
    A_mx = ca.MX(A)
    g = ca.vertcat(g_points, ca.mtimes(A_mx, x)) if A.size1() else g_points
    nlp = {"x": x, "p": p, "f": f, "g": g}

    f_points, grad = _point_map(blocks, "pt_grad_f", M, threads)(q, p)
    grad_x = s * grad
    if n_times:
        grad_x = ca.vertcat(grad_x, ca.DM.ones(n_times) * (s * time_weight))
    grad_f = ca.Function("nlp_grad_f", [x, p], [objective(f_points), grad_x], ["x", "p"], ["f", "grad_f_x"])

    G2, J = _point_map(blocks, "pt_jac_g", M, threads)(q, p)
    G2 = held(G2)
    block_diagonal = _block_diagonal(fn["pt_jac_g"].sparsity_out(1), M, n_g * M, nx)
    if kept is not None:   # the held rows' pattern and, through the mapping, their nonzeros
        block_diagonal, mapping = block_diagonal.sub(kept, list(range(nx)))
        J = J[list(mapping)]
    if A.size1():
        J_full = _stacked(block_diagonal, J, A)
        G2 = ca.vertcat(G2, ca.mtimes(A_mx, x))
    else:
        J_full = ca.MX(block_diagonal, J)
    jac_g = ca.Function("nlp_jac_g", [x, p], [G2, J_full], ["x", "p"], ["g", "jac_g_x"])
    options = {"grad_f": grad_f, "jac_g": jac_g}
    if hessian == "exact":
        lam_points = lam_g[:n_rows]
        if kept is not None:   # rows left out: multiplier 0
            spread = ca.DM(ca.Sparsity.triplet(n_g * M, n_rows, kept, list(range(n_rows))), 1.0)
            lam_points = ca.mtimes(spread, lam_points)
        H = _point_map(blocks, "pt_hess", M, threads, shared=(False, False, True))(q, p, s * lam_f,
                                                                                 lam_points)[0]
        hess_block = fn["pt_hess"].sparsity_out(0)
        H_full = ca.MX(_block_diagonal(hess_block, M, nx, nx), H)
        options["hess_lag"] = ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [H_full],
                                          ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return nlp, options

