"""Solution methods, chosen at solve time: ``nlpplan.solve(problem, method=...)``."""

from __future__ import annotations

import dataclasses
import difflib
import inspect

from ...errors import ModelError
from .conventional import solve_conventional
from .dp import solve_dp
from .greedy import solve_greedy
from .grid import solve_grid
from .ipopt import solve_ipopt
from .options import check_options, option_defaults
from .pso import solve_pso
from .windows import solve_windowed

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
    if method == "ipopt":
        window, why = _window_points(problem, checked)
        if window and problem.n_points > window:
            params = {**option_defaults(solve_ipopt), **checked, "window_points": window}
            sol = solve_windowed(problem, params)   # the path in overlapping windows
            if why:  # the memory chose windows: say so where the user reads the outcome
                sol.extra["window_choice"] = why
                sol = dataclasses.replace(sol, message=f"{sol.message} ({why})")
            return sol
        checked.pop("window_points", None)
    # each honours its ``threads`` (nlpplan.cores) and keeps its C compile apart (common.PhaseClock)
    return METHODS[method](problem, **checked)


def _window_points(problem, checked: dict) -> tuple[int, str | None]:
    """IPOPT's window size for ``problem``: the option, or for ``"auto"`` (the default) the
    memory's choice (:func:`.window_size.auto_window_points`) with its reason."""
    value = checked.get("window_points", "auto")
    if value != "auto":
        return int(value), None
    from .window_size import auto_window_points

    return auto_window_points(problem.n_points)
