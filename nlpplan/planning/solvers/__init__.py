"""Solution methods, chosen at solve time: ``nlpplan.solve(problem, method=...)``."""

from __future__ import annotations

import difflib
import inspect

from ...errors import ModelError
from .conventional import solve_conventional
from .dp import solve_dp
from .greedy import solve_greedy
from .grid import solve_grid
from .ipopt import solve_ipopt
from .options import check_options
from .pso import solve_pso

METHODS = {"ipopt": solve_ipopt, "dp": solve_dp, "greedy": solve_greedy, "pso": solve_pso,
           "grid": solve_grid, "conventional": solve_conventional}


def applicable_methods(problem) -> list[str]:
    """The methods that make sense for this problem, in report order."""
    if problem.n_points == 1:
        return ["ipopt", "pso", "grid"]
    methods = ["ipopt", "dp", "greedy"]
    if problem.n_points <= 3:
        methods.append("grid")
    return methods


def method_options(method: str) -> list[str]:
    fn = METHODS[method]
    return [p for p in inspect.signature(fn).parameters if p not in ("problem", "ladder")]


def solve(problem, method: str = "ipopt", **options):
    """Solve ``problem`` with ``method``; options override the problem file's ``[methods.<m>]``."""
    if method not in METHODS:
        hint = difflib.get_close_matches(method, METHODS, n=1)
        extra = f" (did you mean {hint[0]!r}?)" if hint else ""
        raise ModelError(f"unknown method {method!r}{extra}; choose from {', '.join(METHODS)}")
    merged = dict(problem.settings.get(method, {}))
    merged.update(options)
    allowed = method_options(method)
    if "ladder" in inspect.signature(METHODS[method]).parameters:
        allowed = allowed + ["ladder"]  # a prebuilt ladder on the same grid (internal reuse)
    for key in merged:
        if key not in allowed:
            hint = difflib.get_close_matches(key, allowed, n=1)
            extra = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise ModelError(f"method {method!r}: unknown option {key!r}{extra}; allowed: {', '.join(allowed)}")
    checked = check_options(method, METHODS[method], merged)
    # ``threads``: every batched evaluation inside this call (ladder screens, the warm start's
    # DP, IPOPT's per-point blocks) uses the same count; results do not depend on it.
    from ...model.codegen import seconds_compiling

    compiling = seconds_compiling()
    with problem.compiled().threads_used(checked.get("threads")):
        solution = METHODS[method](problem, **checked)
    _compile_apart(solution.timings, seconds_compiling() - compiling)
    return solution


#: Where a method spends time that may include compiling generated C (first use of a function).
_PHASES_THAT_COMPILE = ("warm_start", "build", "check", "solve")


def _compile_apart(timings: dict, spent: float) -> None:
    """Report the C compile of this call as ``timings["compile"]`` (summary.json, reports).

    ``spent`` is measured exactly (the compiler's wall time in this call). IPOPT already counts
    the compile of its NLP blocks; the screens compiled on first use (point_screen,
    point_check, ...) ran inside a warm start, a ladder build or the re-check, so their seconds
    move from those phases, in that order (compiles happen at a phase's start), to ``compile``.
    The total is unchanged and no phase goes below zero.
    """
    extra = spent - timings.get("compile", 0.0)
    timings.setdefault("compile", 0.0)
    for phase in _PHASES_THAT_COMPILE:
        if extra <= 1e-9:
            break
        moved = min(extra, timings.get(phase, 0.0))
        if moved > 0:
            timings[phase] -= moved
            timings["compile"] += moved
            extra -= moved
