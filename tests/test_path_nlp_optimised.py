"""``codegen = "optimised"`` (planning/solvers/path_nlp.py): the IPOPT Hessian block compiled at
-O1 in a C file of its own, the other blocks shared with the default build.

Independent truth: the default (-O0) compiled Hessian of the same problem, and IPOPT's plan
with the default blocks; -O1 without fast-math must give the same numbers bit for bit."""

import numpy as np
import pytest

import nlpplan
from nlpplan.errors import ModelError
from nlpplan.model import codegen
from nlpplan.planning.solvers import path_nlp

from conftest import PROBLEMS, problem_variant

needs_compiler = pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler on this machine")


def test_the_optimised_layout_moves_only_the_hessian_to_its_own_file():
    comp = nlpplan.load_problem(PROBLEMS / "milling_path.toml").compiled()
    key, plain = path_nlp._library(comp, "exact")
    key_opt, fast = path_nlp._library(comp, "exact", True)
    assert key == key_opt  # the Jacobian and point files are the very same libraries
    group, flags = path_nlp.OPTIMISED_HESSIAN
    assert fast[group] == (("pt_hess",), ("-O1",)) and flags == ("-O1",)
    assert "nlp_hess" not in fast and plain["nlp_hess"] == (("pt_hess",), ("-O0",))
    assert {k: v for k, v in fast.items() if k != group} == {k: v for k, v in plain.items() if k != "nlp_hess"}
    assert list(fast)[0] == group  # the longest compile starts first
    # limited-memory IPOPT builds no Hessian, optimised or not
    assert path_nlp._library(comp, "limited-memory", True)[1] == path_nlp._library(comp, "limited-memory")[1]


@needs_compiler
def test_optimised_hessian_equals_the_default_one_bit_for_bit_and_so_does_the_plan():
    problem = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    comp = problem.compiled()
    default = path_nlp.point_blocks(comp, codegen=True)
    fast = path_nlp.point_blocks(comp, codegen="optimised")
    assert fast is not default and fast.compiled and default.compiled
    assert fast.libraries["pt_hess"].name.startswith(path_nlp.OPTIMISED_HESSIAN[0] + "_")
    assert default.libraries["pt_hess"].name.startswith("nlp_hess_")
    assert fast.libraries["pt_jac_g"] == default.libraries["pt_jac_g"]
    rng = np.random.default_rng(7)
    limits = problem.robot.joint_limits
    for k in range(problem.n_points):
        q = limits[:, 0] + (limits[:, 1] - limits[:, 0]) * rng.uniform(0.2, 0.8, 6)
        lam = rng.normal(size=default.n_g)
        a = np.array(default.functions["pt_hess"](q, comp.parameters[k], 1e6, lam))
        b = np.array(fast.functions["pt_hess"](q, comp.parameters[k], 1e6, lam))
        assert np.any(a != 0) and np.array_equal(a, b)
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
