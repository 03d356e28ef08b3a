"""The whole-path NLP assembled from per-point compiled blocks (planning/solvers/path_nlp.py).

Independent truth: the NLP written the direct way — the per-point function mapped over the
points, the smoothness rows as CasADi expressions, every derivative by CasADi's automatic
differentiation of the whole NLP (how nlpplan built it before; kept here as the reference).
"""

import math
import warnings
from dataclasses import replace

import casadi as ca
import time

import numpy as np
import pytest

import nlpplan
from nlpplan import progress
from nlpplan.model import codegen
from nlpplan.planning.ladder import transition_bounds
from nlpplan.planning.problem import CustomConstraint
from nlpplan.planning.solvers import ipopt as ipopt_mod
from nlpplan.planning.solvers import path_nlp

from conftest import PROBLEMS, problem_variant

needs_compiler = pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler on this machine")


@pytest.fixture(autouse=True, scope="module")
def fresh_code_cache(tmp_path_factory):
    """This module compiles into its own cache: a library built from older block definitions
    elsewhere on the machine can never stand in for the code under test."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("NLPPLAN_CACHE_DIR", str(tmp_path_factory.mktemp("nlp_code_cache")))
        yield


def reference_nlp(comp, M, finite, objective_scale, timed=None):
    """The NLP as one CasADi expression graph (automatic derivatives of everything)."""
    X = ca.MX.sym("Q", 6, M)
    Pm = ca.MX.sym("P", comp.parameters.shape[1], M)
    f_row, G = (comp.point_nlp.map(M, "serial") if M > 1 else comp.point_nlp)(X, Pm)
    g_parts = [ca.vec(G)]
    x, f = ca.vec(X), objective_scale * ca.sum2(f_row)
    if M > 1 and finite.any():
        D = X[:, 1:] - X[:, :-1]
        rows = [D]
        if timed is not None:
            dt = ca.MX.sym("dt", M - 1)
            x = ca.vertcat(x, dt)
            f = f + objective_scale * timed[1] * ca.sum1(dt)
            R = ca.DM(timed[0]) @ dt.T
            rows = [D - R, D + R, D]
        for part in rows:
            g_parts.append(ca.vertcat(*[part[j, k] for k in range(M - 1) for j in range(6) if finite[k, j]]))
    return {"x": x, "p": ca.vec(Pm), "f": f, "g": ca.vertcat(*g_parts)}


OPTS = {"print_time": False, "ipopt.sb": "yes", "ipopt.print_level": 0, "ipopt.tol": 1e-9,
        "ipopt.constr_viol_tol": 1e-10, "ipopt.bound_relax_factor": 0.0, "ipopt.mu_init": 1e-6,
        "calc_lam_p": False}


def _solvers(problem, finite, timed, *, codegen_on=True, threads=1, max_iter=3):
    comp = problem.compiled()
    M = problem.n_points
    blocks = path_nlp.point_blocks(comp, codegen=codegen_on)
    A = path_nlp.linear_rows(M, finite, None if timed is None else timed[0])
    nlp, derivatives = path_nlp.assemble(blocks, M, A, objective_scale=1e6,
                                         time_weight=0.0 if timed is None else timed[1],
                                         n_times=0 if timed is None else M - 1, threads=threads)
    opts = {**OPTS, "ipopt.max_iter": max_iter}
    ours = ca.nlpsol("ours", "ipopt", nlp, {**opts, **ipopt_mod.NLPSOL_SETUP, **derivatives})
    ref = ca.nlpsol("ref", "ipopt", reference_nlp(comp, M, finite, 1e6, timed), opts)
    return ours, ref, blocks


def _random_point(problem, finite, timed, seed):
    rng = np.random.default_rng(seed)
    M = problem.n_points
    lim = problem.robot.joint_limits
    Q = lim[:, 0] + (lim[:, 1] - lim[:, 0]) * rng.uniform(0.1, 0.9, size=(M, 6))
    x = Q.ravel()
    if timed is not None:
        x = np.concatenate([x, rng.uniform(0.5, 2.0, M - 1)])
    n_g = problem.compiled().point_nlp.size1_out(1) * M + 3 * int(finite.sum()) * (timed is not None) \
        + int(finite.sum()) * (timed is None)
    return x, rng.normal(size=n_g), float(rng.uniform(0.5, 2.0))


CASES = [("fixed times, every bound", False, None), ("variable times", True, None),
         ("pass boundary and free joints", False, 0.3), ("variable times, masked", True, 0.3)]


@pytest.mark.parametrize("label, timed_on, drop", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("codegen_on", [True, False], ids=["compiled", "vm"])
def test_every_derivative_equals_automatic_differentiation_of_the_whole_nlp(label, timed_on, drop, codegen_on):
    if codegen_on and codegen.compiler() is None:
        pytest.skip("no C compiler on this machine")
    p = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    finite = np.isfinite(transition_bounds(p)[:, :6])
    if drop:  # a pass boundary (segment 1 unbounded) and some joints without a finite bound
        finite = finite.copy()
        finite[1] = False
        finite[np.random.default_rng(3).uniform(size=finite.shape) < drop] = False
    timed = (np.array([0.4, 0.3, 0.5, 0.9, 0.8, 1.1]), 0.7e-6) if timed_on else None
    ours, ref, _ = _solvers(p, finite, timed, codegen_on=codegen_on)
    x, lam_g, lam_f = _random_point(p, finite, timed, seed=11)
    P = p.compiled().parameters.ravel()
    for name, args in [("nlp_f", (x, P)), ("nlp_g", (x, P)), ("nlp_grad_f", (x, P)), ("nlp_jac_g", (x, P)),
                       ("nlp_hess_l", (x, P, lam_f, lam_g))]:
        mine = ours.get_function(name)(*args)
        theirs = ref.get_function(name)(*args)
        mine = mine if isinstance(mine, (list, tuple)) else [mine]
        theirs = theirs if isinstance(theirs, (list, tuple)) else [theirs]
        for a, b in zip(mine, theirs):
            a, b = np.array(ca.densify(a)), np.array(ca.densify(b))
            if name == "nlp_hess_l":  # both upper triangles of the same symmetric matrix
                a, b = np.triu(a + a.T - np.diag(np.diag(a))), np.triu(b + b.T - np.diag(np.diag(b)))
            scale = max(np.abs(b).max(), 1e-300)
            assert a.shape == b.shape, (name, a.shape, b.shape)
            np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-11 * scale, err_msg=f"{name} ({label})")


@pytest.mark.parametrize("problem_file", ["milling_path.toml", "milling_pocket_corners.toml"])
def test_same_iterates_as_the_symbolic_nlp_after_a_fixed_number_of_iterations(problem_file):
    p = nlpplan.load_problem(PROBLEMS / problem_file)
    M = p.n_points
    comp = p.compiled()
    steps = transition_bounds(p)[:, :6]
    finite = np.isfinite(steps)
    timed = ipopt_mod._time_terms(p, M)
    lbg, ubg = ipopt_mod._constraint_bounds(comp, M, steps, timed)
    Q0 = nlpplan.solve(p, "dp", gamma_step_deg=2.0).q
    lim = p.robot.joint_limits
    lbx, ubx = np.tile(lim[:, 0], M), np.tile(lim[:, 1], M)
    x0 = Q0.ravel()
    if timed is not None:
        lo, hi = p.segment_time_bounds()
        lbx, ubx = np.concatenate([lbx, lo]), np.concatenate([ubx, hi])
        x0 = np.concatenate([x0, ipopt_mod.initial_segment_times(p, Q0)])
    for iterations in (2, 6):
        ours, ref, _ = _solvers(p, finite, timed, max_iter=iterations)
        args = dict(x0=x0, p=comp.parameters.ravel(), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        a, b = ours(**args), ref(**args)
        assert ours.stats()["iter_count"] == ref.stats()["iter_count"]
        fa, fb = float(a["f"]), float(b["f"])
        assert abs(fa - fb) <= 1e-12 * abs(fb), (iterations, fa, fb)
        np.testing.assert_allclose(np.array(a["x"]), np.array(b["x"]), rtol=0, atol=1e-9)


def test_threaded_and_serial_evaluation_agree_bit_for_bit():
    p = nlpplan.load_problem(PROBLEMS / "milling_pocket_corners.toml")
    serial = nlpplan.solve(p, "ipopt", threads=1)
    threaded = nlpplan.solve(nlpplan.load_problem(PROBLEMS / "milling_pocket_corners.toml"), "ipopt", threads=2)
    assert serial.status == threaded.status
    assert np.array_equal(serial.q, threaded.q) and serial.fun == threaded.fun
    assert serial.nit == threaded.nit


def test_without_a_compiler_the_virtual_machine_gives_the_same_plan(monkeypatch):
    p = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    compiled = nlpplan.solve(p, "ipopt")
    monkeypatch.setattr(codegen, "compiler", lambda: None)
    monkeypatch.setattr(codegen, "_warned", False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        vm = nlpplan.solve(nlpplan.load_problem(PROBLEMS / "milling_path.toml"), "ipopt")
    assert sum("no C compiler" in str(w.message) for w in caught) == 1
    assert vm.status == compiled.status and vm.nit == compiled.nit
    assert abs(vm.fun - compiled.fun) <= 1e-12 * abs(compiled.fun)
    np.testing.assert_allclose(vm.q, compiled.q, rtol=0, atol=1e-10)
    assert vm.timings["compile"] == 0.0


@needs_compiler
def test_the_compile_does_not_depend_on_the_number_of_points(tmp_path, monkeypatch):
    monkeypatch.setenv("NLPPLAN_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(codegen, "_loaded", {})  # forget libraries loaded earlier in this process
    stages = []
    with progress.reporting(lambda stage, done, total: stages.append((stage, done, total))):
        short = nlpplan.solve(nlpplan.load_problem(PROBLEMS / "milling_path.toml"), "ipopt")
    assert short.timings["compile"] > 0  # an empty cache: compiled once, and said so while it ran
    assert any(s.startswith("compiling the NLP's per-point C code") and "once" in s and d == 0 for s, d, _ in stages)
    parts = sum(v for k, v in short.timings.items() if k != "total")
    assert parts == pytest.approx(short.timings["total"], rel=1e-9)  # compile is apart, not extra
    assert min(short.timings.values()) >= 0
    libraries = sorted(f.name for f in tmp_path.glob("nlp_*.so"))
    assert len(libraries) == len(path_nlp.CODE_FILES)
    longer = problem_variant(tmp_path, "milling_path.toml", [("points = 5", "points = 23")])
    sol = nlpplan.solve(nlpplan.load_problem(longer), "ipopt")
    assert sol.success and sol.timings["compile"] == 0.0
    assert sorted(f.name for f in tmp_path.glob("nlp_*.so")) == libraries


@needs_compiler
@pytest.mark.parametrize("file, method", [("milling_path.toml", "dp"), ("milling_path.toml", "greedy"),
                                          ("milling_path.toml", "conventional"), ("milling_path.toml", "ipopt"),
                                          ("bonnet_point.toml", "grid"), ("bonnet_point.toml", "pso"),
                                          ("bonnet_point.toml", "ipopt")])
def test_every_method_reports_exactly_the_compile_it_ran(tmp_path, monkeypatch, file, method):
    """On an empty cache each method compiles its screens (and IPOPT its blocks) on first use,
    inside a ladder build, a warm start, a screening of starts or the re-check: "compile" is the
    compiler's measured time in the call, no phase keeps any of it, and the parts add up."""
    monkeypatch.setenv("NLPPLAN_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(codegen, "_loaded", {})
    problem = nlpplan.load_problem(PROBLEMS / file)
    before, t0 = codegen.seconds_compiling(), time.perf_counter()
    sol = nlpplan.solve(problem, method)
    wall, spent = time.perf_counter() - t0, codegen.seconds_compiling() - before
    assert sol.success and spent > 0
    assert sol.timings["compile"] == pytest.approx(spent, rel=1e-9, abs=1e-9)
    assert sum(v for k, v in sol.timings.items() if k != "total") == pytest.approx(sol.timings["total"], rel=1e-9)
    assert wall - 0.05 <= sol.timings["total"] <= wall  # every second once: the compile is not also in a phase
    assert min(sol.timings.values()) >= 0


EDITS = {
    "robot": [('builtin = "kuka_kr600_r2830"', 'builtin = "abb_irb2600"'),
              ("process_limits_deg = { q2 = [-120, -30] }", "")],
    "tool": [("translation_mm = [412, 0, 160]", "translation_mm = [412, 0, 170]")],
    "objective": [('index = "csf"                    #', 'index = "deflection"  #')],
    "constraint layout": None,  # a custom constraint adds a row of g (below)
}


def _key(path):
    return path_nlp.point_blocks(nlpplan.load_problem(path).compiled(), codegen=False).key


def test_the_cache_key_changes_with_robot_tool_objective_and_constraint_layout(tmp_path):
    base = _key(PROBLEMS / "milling_path.toml")
    assert _key(PROBLEMS / "milling_path.toml") == base  # same content, same key
    same_points = problem_variant(tmp_path, "milling_path.toml", [("points = 5", "points = 40")], "n.toml")
    assert _key(same_points) == base  # the number of points is not part of the code
    bounds = problem_variant(tmp_path, "milling_path.toml", [("La_max = 10", "La_max = 12")], "b.toml")
    assert _key(bounds) == base  # bounds are run-time inputs
    keys = {}
    for what, edits in EDITS.items():
        if what == "constraint layout":  # a custom constraint adds a row of g
            plain = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
            row = CustomConstraint("q5_floor", lambda ctx: ctx.q[4], lower=-math.pi)
            problem = replace(plain, custom_constraints=(row,))
            keys[what] = path_nlp.point_blocks(problem.compiled(), codegen=False).key
            continue
        keys[what] = _key(problem_variant(tmp_path, "milling_path.toml", edits, f"{what[:5]}.toml"))
    for what, key in keys.items():
        assert key != base, f"changing the {what} kept the cache key"
    assert len(set(keys.values())) == len(keys)


def test_linear_rows_match_a_hand_built_matrix():
    M = 4
    finite = np.array([[True] * 6, [False] * 6, [True, False, True, False, True, True]])
    rates = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    A = np.array(ca.densify(path_nlp.linear_rows(M, finite, rates)))
    nx = 6 * M + M - 1
    rows = []
    for sign in (-1.0, 1.0, 0.0):
        for k in range(M - 1):
            for j in range(6):
                if finite[k, j]:
                    r = np.zeros(nx)
                    r[6 * (k + 1) + j] += 1.0
                    r[6 * k + j] -= 1.0
                    r[6 * M + k] += sign * rates[j]
                    rows.append(r)
    np.testing.assert_array_equal(A, np.array(rows))
    plain = np.array(ca.densify(path_nlp.linear_rows(M, finite)))
    np.testing.assert_array_equal(plain, np.array(rows)[-int(finite.sum()):, :6 * M])


def test_threaded_ladder_screens_and_dp_agree_bit_for_bit_with_serial():
    p = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    comp = p.compiled()
    Q = p.robot.random_configurations(5000, seed=4, margin=0.05)
    P = np.repeat(comp.parameters[:1], len(Q), axis=0)
    for name in ("point_screen", "point_check"):
        serial = comp.evaluate(name, Q, P, threads=1)
        threaded = comp.evaluate(name, Q, P, threads=2)
        for a, b in zip(serial, threaded):
            assert np.array_equal(a, b, equal_nan=True)
    one = nlpplan.solve(p, "dp", gamma_step_deg=2.0, threads=1)
    two = nlpplan.solve(nlpplan.load_problem(PROBLEMS / "milling_path.toml"), "dp", gamma_step_deg=2.0, threads=2)
    assert np.array_equal(one.q, two.q) and one.fun == two.fun
    from nlpplan import cores

    assert cores._THREADS.get() is None  # the option applies to that call only


def test_threads_option_is_validated():
    p = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    for bad in (0, -1, 1.5, "2"):
        with pytest.raises(nlpplan.ModelError, match="threads"):
            nlpplan.solve(p, "dp", threads=bad)


@needs_compiler
def test_compiled_blocks_and_the_virtual_machine_give_identical_iterates():
    """``codegen = false`` runs the same per-point functions in CasADi's VM: the same plan, bit for bit."""
    p = nlpplan.load_problem(PROBLEMS / "milling_pocket_corners.toml")
    assert path_nlp.point_blocks(p.compiled()).compiled  # really C on one side
    warm = nlpplan.solve(p, "dp")
    compiled = nlpplan.solve(p, "ipopt", warm_solution=warm, codegen=True)
    vm = nlpplan.solve(p, "ipopt", warm_solution=warm, codegen=False)
    assert compiled.nit == vm.nit and compiled.fun == vm.fun
    assert np.array_equal(compiled.q, vm.q)


def test_the_threads_option_reaches_every_evaluation_of_the_call(monkeypatch):
    """Also the problems a method derives: the DP on knots of a decimated problem, IPOPT's
    warm-start DP (a CompiledProblem of their own)."""
    from nlpplan.planning.problem import CompiledProblem

    seen = []
    runner, point_map = CompiledProblem._runner, path_nlp._point_map
    monkeypatch.setattr(CompiledProblem, "_runner",
                        lambda self, name, width, threads=1: seen.append(("screen", threads))
                        or runner(self, name, width, threads))
    monkeypatch.setattr(path_nlp, "_point_map",
                        lambda blocks, name, M, threads, shared=(): seen.append(("nlp", threads))
                        or point_map(blocks, name, M, threads, shared))
    p = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    for threads in (1, 2):
        seen.clear()
        nlpplan.solve(p, "ipopt", knot_every=2, gamma_step_deg=5.0, threads=threads)
        assert {kind for kind, _ in seen} == {"screen", "nlp"}
        widths = {t for kind, t in seen if kind == "nlp"}
        assert widths == {threads}, (threads, seen)
        # a screen narrower than two points per thread runs serially; none runs wider
        assert {t for kind, t in seen if kind == "screen"} <= {1, threads}
        if threads == 2:
            assert ("screen", 2) in seen
        else:
            assert {t for _, t in seen} == {1}


def test_dwell_ties_between_twins_go_to_the_posture_nearest_mid_range():
    """The dwell multi-start compares answers of equal objective (a posture and its ±2π twin
    give the same pose): last-bit noise must not choose, the DP's mid-range rule does."""
    p = nlpplan.load_problem(PROBLEMS / "bonnet_point.toml")
    sol = nlpplan.solve(p, "ipopt")
    lim = p.robot.joint_limits
    q, f = sol.q[0], sol.fun
    twin = q.copy()
    twin[5] += -2 * math.pi if q[5] > 0 else 2 * math.pi  # q6's twin: inside its ±400° range here
    assert lim[5, 0] <= twin[5] <= lim[5, 1]
    mid, span = lim.mean(axis=1), lim[:, 1] - lim[:, 0]
    assert np.sum(np.abs(q - mid) / span) < np.sum(np.abs(twin - mid) / span)  # the centred one won
    assert not ipopt_mod._better_dwell(p, f * (1 - 1e-12), twin, f, q)  # a tie keeps the centred one
    assert ipopt_mod._better_dwell(p, f * (1 + 1e-12), q, f, twin)
    assert ipopt_mod._better_dwell(p, f * (1 - 1e-6), twin, f, q)  # a real improvement wins


def test_the_lb_minors_function_builds_without_sources(monkeypatch, tmp_path):
    """A pyc-only install has no source to key the on-disk cache by: build, do not crash or cache."""
    import inspect

    from nlpplan.model import indices

    monkeypatch.setenv("NLPPLAN_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(indices, "_MINOR_TERMS", [])
    monkeypatch.setattr(inspect, "getsource", lambda obj: (_ for _ in ()).throw(OSError("no source")))
    fn = indices._minor_terms_function()
    J = np.random.default_rng(2).normal(size=(6, 6))
    det, adj_sq = (float(v) for v in fn(J))
    assert det == pytest.approx(np.linalg.det(J), rel=1e-10)
    cof = np.linalg.det(J) * np.linalg.inv(J).T  # cofactors = the 5x5 minors up to sign
    assert adj_sq == pytest.approx(float(np.sum(cof ** 2)), rel=1e-10)
    assert not list(tmp_path.glob("lb_minor_terms_*"))
