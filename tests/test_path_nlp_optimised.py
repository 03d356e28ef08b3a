"""``codegen = "optimised"`` (planning/solvers/path_nlp.py): the IPOPT Hessian and constraint
Jacobian blocks compiled at -O1 in C files of their own, the point file shared with the default.

Independent truth: the default (-O0) compiled blocks of the same problem, and IPOPT's plan with
the default blocks; -O1 without fast-math must give the same numbers bit for bit."""

import numpy as np
import pytest

import nlpplan
from nlpplan.errors import ModelError
from nlpplan.model import codegen
from nlpplan.planning.solvers import path_nlp

from conftest import PROBLEMS, problem_variant

needs_compiler = pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler on this machine")


def test_the_optimised_layout_moves_only_the_hessian_and_jacobian_to_files_of_their_own():
    comp = nlpplan.load_problem(PROBLEMS / "milling_path.toml").compiled()
    key, plain = path_nlp._library(comp, "exact")
    key_opt, fast = path_nlp._library(comp, "exact", True)
    assert key == key_opt  # the point file is the very same library
    hess, jac = path_nlp.OPTIMISED_HESSIAN, path_nlp.OPTIMISED_JACOBIAN
    # -O1 without contracting a*b+c into one rounding (an FMA): the -O0 files' numbers exactly
    exact = ("-O1", "-ffp-contract=off")
    assert fast[hess[0]] == (("pt_hess",), exact) and fast[jac[0]] == (("pt_jac_g",), exact)
    plain_flags = ("-O0", "-ffp-contract=off")
    assert plain["nlp_hess"] == (("pt_hess",), plain_flags) and plain["nlp_jac"] == (("pt_jac_g",), plain_flags)
    assert "nlp_hess" not in fast and "nlp_jac" not in fast and fast["nlp_point"] == plain["nlp_point"]
    assert list(fast) == [hess[0], jac[0], "nlp_point"]  # the longest compile starts first
    # limited-memory IPOPT builds no Hessian
    assert list(path_nlp._library(comp, "limited-memory", True)[1]) == [jac[0], "nlp_point"]


@needs_compiler
def test_optimised_hessian_equals_the_default_one_bit_for_bit_and_so_does_the_plan():
    problem = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    comp = problem.compiled()
    default = path_nlp.point_blocks(comp, codegen=True)
    fast = path_nlp.point_blocks(comp, codegen="optimised")
    assert fast is not default and fast.compiled and default.compiled
    assert fast.libraries["pt_hess"].name.startswith(path_nlp.OPTIMISED_HESSIAN[0] + "_")
    assert default.libraries["pt_hess"].name.startswith("nlp_hess_")
    assert fast.libraries["pt_jac_g"].name.startswith(path_nlp.OPTIMISED_JACOBIAN[0] + "_")
    assert fast.libraries["pt_f"] == default.libraries["pt_f"]
    rng = np.random.default_rng(7)
    limits = problem.robot.joint_limits
    for k in range(problem.n_points):
        q = limits[:, 0] + (limits[:, 1] - limits[:, 0]) * rng.uniform(0.2, 0.8, 6)
        lam = rng.normal(size=default.n_g)
        a = np.array(default.functions["pt_hess"](q, comp.parameters[k], 1e6, lam))
        b = np.array(fast.functions["pt_hess"](q, comp.parameters[k], 1e6, lam))
        assert np.any(a != 0) and np.array_equal(a, b)
        for plain_out, fast_out in zip(default.functions["pt_jac_g"](q, comp.parameters[k]),
                                       fast.functions["pt_jac_g"](q, comp.parameters[k])):
            assert np.any(np.array(plain_out) != 0) and np.array_equal(np.array(plain_out), np.array(fast_out))
    plain = nlpplan.solve(problem, "ipopt", codegen=True)
    optimised = nlpplan.solve(problem, "ipopt", codegen="optimised")
    assert plain.success and optimised.success
    assert optimised.fun == plain.fun and np.array_equal(optimised.q, plain.q)


def test_other_codegen_values_are_refused_in_one_line(tmp_path):
    problem = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    from nlpplan.planning.solvers.ipopt import solve_ipopt

    for bad in ("fast", 1, "Optimised"):
        with pytest.raises(ModelError, match=r'codegen: expected true, false or "optimised", got'):
            nlpplan.solve(problem, "ipopt", codegen=bad)  # the method options' check
        with pytest.raises(ModelError, match=r'^ipopt codegen: expected true, false or "optimised", got'):
            solve_ipopt(problem, codegen=bad)  # the solver's own, for direct callers
    path = problem_variant(tmp_path, "milling_path.toml", [("[methods.ipopt]\n", '[methods.ipopt]\ncodegen = "fast"\n')])
    with pytest.raises(Exception, match=r'codegen: expected true, false or "optimised", got \'fast\'') as info:
        nlpplan.load_problem(path)
    assert "\n" not in str(info.value)
    ok = problem_variant(tmp_path, "milling_path.toml", [("[methods.ipopt]\n", '[methods.ipopt]\ncodegen = "optimised"\n')],
                         out="ok.toml")
    assert nlpplan.load_problem(ok).settings["ipopt"]["codegen"] == "optimised"
