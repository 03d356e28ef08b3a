"""Generated C code: same numbers as CasADi's VM, cached by source, clean fallback without a compiler."""

import warnings
from pathlib import Path

import numpy as np
import pytest

import nlpplan
from nlpplan.model import codegen

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"


def _inputs(problem, n=50):
    comp = problem.compiled()
    Q = problem.robot.random_configurations(n, seed=9, margin=0.1)
    return comp, Q, np.repeat(comp.parameters[:1], n, axis=0)


def test_compiled_and_vm_agree_and_the_cache_is_reused(tmp_path, monkeypatch):
    if codegen.compiler() is None:
        pytest.skip("no C compiler on this machine")
    monkeypatch.setenv("NLPPLAN_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(codegen, "_loaded", {})  # forget libraries loaded earlier in this process
    p = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    comp, Q, P = _inputs(p)
    fast = codegen.compiled(comp.point_report)
    assert fast.class_name() == "External"
    libs = list(tmp_path.glob("point_report_*.so"))
    assert len(libs) == 1
    mtime = libs[0].stat().st_mtime_ns
    again = codegen.compiled(comp.point_report)  # same source: loaded, not rebuilt
    assert again is fast and libs[0].stat().st_mtime_ns == mtime
    vm = np.array(comp.point_report.map(len(Q))(Q.T, P.T))
    c = np.array(fast.map(len(Q))(Q.T, P.T))
    np.testing.assert_allclose(c, vm, rtol=1e-12, atol=1e-300)


def test_without_a_compiler_nlpplan_falls_back_and_says_so_once(monkeypatch):
    monkeypatch.setattr(codegen, "compiler", lambda: None)
    monkeypatch.setattr(codegen, "_warned", False)
    p = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    comp, Q, P = _inputs(p)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        a = codegen.compiled(comp.point_screen)
        b = codegen.compiled(comp.point_report)
    assert a is comp.point_screen and b is comp.point_report
    messages = [str(w.message) for w in caught if "no C compiler" in str(w.message)]
    assert len(messages) == 1
    # the planners still work on the VM
    sol = nlpplan.solve(nlpplan.load_problem(PROBLEMS / "milling_path.toml"), "dp", gamma_step_deg=10.0)
    assert sol.success


@pytest.mark.parametrize("threads", [1, 2])
def test_evaluate_with_parameter_rows_equals_the_gathered_parameters(threads):
    """``rows=`` gathers each node's point parameters into the evaluation buffer; same numbers, bit
    for bit, as passing the gathered (N, P) matrix (a partial last chunk and its padding too)."""
    p = nlpplan.load_problem(PROBLEMS / "milling_pocket_corners.toml")
    comp = p.compiled()
    n = 1000
    Q = p.robot.random_configurations(n, seed=4, margin=0.1)
    rows = np.random.default_rng(2).integers(0, p.n_points, n)
    for name in ("point_screen", "point_report"):
        want = comp.evaluate(name, Q, comp.parameters[rows], chunk=256, threads=threads)
        got = comp.evaluate(name, Q, comp.parameters, chunk=256, threads=threads, rows=rows)
        assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(got, want))
        assert not np.array_equal(want[0], comp.evaluate(name, Q, comp.parameters[rows[::-1]], chunk=256)[0])
    with pytest.raises(ValueError, match="one entry per row"):
        comp.evaluate("point_screen", Q, comp.parameters, rows=rows[:-1])


def _fake_compiler(tmp_path, body: str) -> str:
    script = tmp_path / "fakecc"
    script.write_text("#!/bin/sh\n" + body + "\n")
    script.chmod(0o755)
    return str(script)


def _layout_and_build(problem):
    comp = problem.compiled()
    return {"g_screen": (("point_screen",), ("-O0",))}, (lambda: {"point_screen": comp.point_screen})


def test_a_background_compile_that_is_cancelled_leaves_no_compiler_running(tmp_path, monkeypatch):
    monkeypatch.setenv("NLPPLAN_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", _fake_compiler(tmp_path, "sleep 60"))
    layout, build = _layout_and_build(nlpplan.load_problem(PROBLEMS / "milling_path.toml"))
    pending = codegen.start_library(layout, "k1", build)
    procs = [job[0] for job in pending._job.running]
    assert procs and all(p.poll() is None for p in procs)  # started at once, still running
    pending.cancel()
    assert all(p.poll() is not None for p in procs)
    assert not list((tmp_path / "cache").glob("*.so")) and not list((tmp_path / "cache").glob("tmp*"))


def test_a_failing_compiler_falls_back_to_the_vm_and_says_so_once(tmp_path, monkeypatch):
    monkeypatch.setenv("NLPPLAN_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", _fake_compiler(tmp_path, "echo 'fatal: no space' >&2; exit 3"))
    monkeypatch.setattr(codegen, "_warned", False)
    layout, build = _layout_and_build(nlpplan.load_problem(PROBLEMS / "milling_path.toml"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        functions, spent = codegen.start_library(layout, "k2", build).result()
        again, _ = codegen.compiled_library(layout, "k3", build)
    assert functions is None and again is None and spent >= 0
    assert sum("compiling generated C code failed" in str(w.message) for w in caught) == 1
    assert not list((tmp_path / "cache").glob("*.so"))


@pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler on this machine")
def test_a_background_compile_collected_after_its_timeout_is_not_a_failure(tmp_path, monkeypatch):
    """The caller may collect long after the compilers ended (a long warm start): that is success,
    not a timeout (the timeout is for compilers still running)."""
    import casadi as ca
    import time

    monkeypatch.setenv("NLPPLAN_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(codegen._CompileJob, "TIMEOUT_S", 0.5)
    x = ca.SX.sym("x")
    fn = ca.Function("tiny_square", [x], [x * x])
    pending = codegen.start_library({"g_tiny": (("tiny_square",), ("-O0",))}, "k4", lambda: {"tiny_square": fn})
    time.sleep(1.5)  # the compiler is long done; the deadline has passed
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        functions, _ = pending.result()
    assert functions is not None and float(functions["tiny_square"](3.0)) == 9.0
    assert len(list((tmp_path / "cache").glob("g_tiny_k4.so"))) == 1
