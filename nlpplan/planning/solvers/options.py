"""Method options: one validation for the problem-file loader and for ``solve(problem, method, ...)``.

Each option is typed by its default in the method's signature; numeric options are finite,
most must be ≥ 0 and some > 0; string options take one of a fixed set of values. IPOPT's
``linear_solver`` accepts only the solvers the installed IPOPT can load (probed once).
"""

from __future__ import annotations

import functools
import inspect
import math
import numbers

from ...errors import ModelError

#: Allowed values of string method options (``linear_solver``: see :func:`available_linear_solvers`).
OPTION_CHOICES = {"warm_start": ("dp", "greedy", "given"), "hessian": ("exact", "limited-memory"),
                  "collisions": ("avoid", "ignore")}
#: The linear solvers IPOPT knows by name; which of them load is probed at run time.
IPOPT_LINEAR_SOLVERS = ("mumps", "ma27", "ma57", "ma77", "ma86", "ma97", "pardiso", "spral")
#: Numeric method options that must be > 0 (the rest must be >= 0 unless they are angles).
POSITIVE_OPTIONS = {"gamma_step_deg", "spin_step_deg", "coarse_step_deg", "particles", "iterations",
                    "max_iter", "tol", "objective_scale", "starts", "knot_every", "mu_init", "threads"}
ANGLE_OPTIONS = {"angle_min_deg", "angle_max_deg"}
#: Options that are data, not settings: checked by the method itself, never read from a file.
DATA_OPTIONS = ("log_file", "initial_q", "warm_solution", "ladder")
#: Numeric options whose value may also be None (the method's own default behaviour).
NULLABLE_OPTIONS = {"mu_init", "threads"}
#: Integer options whose default is None (so the type cannot come from the default).
INTEGER_OPTIONS = {"seed", "threads"}


#: ``[methods.ipopt] window_overlap``'s default (points): how far two windows of a windowed solve
#: overlap (docs/windows.md measures what the middle of a window needs on the shipped paths).
WINDOW_OVERLAP = 20


#: Probes one linear solver per line in a child process: an unavailable HSL solver can crash
#: the process that tried it (seen with ma97 at exit), so the planner's own process never does.
_PROBE = """
import sys
import casadi as ca
x = ca.SX.sym("x")
for name in sys.argv[1:]:
    try:
        s = ca.nlpsol("probe", "ipopt", {"x": x, "f": (x - 1.0) ** 2},
                      {"print_time": False, "ipopt.sb": "yes", "ipopt.print_level": 0,
                       "ipopt.linear_solver": name})
        s(x0=0.0)
        ok = s.stats().get("return_status") == "Solve_Succeeded"
    except RuntimeError:
        ok = False
    print(name, int(ok), flush=True)
"""


@functools.lru_cache(maxsize=1)
def available_linear_solvers() -> tuple[str, ...]:
    """The linear solvers the installed IPOPT can use (probed once per process, in a child).

    MUMPS, IPOPT's default, is always listed: without it IPOPT could not solve at all.
    """
    import subprocess
    import sys

    others = [name for name in IPOPT_LINEAR_SOLVERS if name != "mumps"]
    found, pending = set(), list(others)
    while pending:  # a child that crashed is re-run on the solvers it did not report
        try:
            run = subprocess.run([sys.executable, "-c", _PROBE, *pending], capture_output=True,
                                 text=True, timeout=120, check=False)
            lines = [line.split() for line in run.stdout.splitlines()]
        except (OSError, subprocess.SubprocessError):
            break
        reported = [fields[0] for fields in lines if len(fields) == 2]
        found.update(fields[0] for fields in lines if len(fields) == 2 and fields[1] == "1")
        rest = [name for name in pending if name not in reported]
        # A crash after some reports is re-run on the rest; a crash before any report was the
        # first solver's own: count it unavailable.
        pending = rest if reported else rest[1:]
    return ("mumps",) + tuple(name for name in others if name in found)


def _check_linear_solver(value) -> str:
    if value == "mumps":  # IPOPT's default: no probe needed
        return value
    available = available_linear_solvers()
    if not isinstance(value, str):
        raise ModelError(f"expected one of {', '.join(map(repr, available))}, got {value!r}")
    if value not in available:
        known = "" if value in IPOPT_LINEAR_SOLVERS else " (not a linear solver IPOPT knows)"
        raise ModelError(f"linear solver {value!r} is not available in the installed IPOPT{known}; "
                         f"available: {', '.join(map(repr, available))}")
    return value


def check_option(key: str, value, default):
    """``value`` of option ``key`` (typed by the method's ``default``); ModelError when invalid.

    The message states what was expected and what was given, without the key (callers locate it).
    """
    if value is None and (default is None or key in NULLABLE_OPTIONS):
        return None
    if key == "codegen" and value == "optimised":  # ipopt: the Hessian compiled at -O1 (path_nlp.py)
        return value
    if key == "window_points":  # ipopt: "auto" (one NLP while it fits the memory), 0 or n >= 2
        if value == "auto":
            return value
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
            raise ModelError(f'expected "auto", 0 (one NLP) or a number of points >= 2, got {value!r}')
        return int(value)
    if isinstance(default, bool):
        if not isinstance(value, bool):
            if key == "codegen":
                raise ModelError(f'expected true, false or "optimised", got {value!r}')
            raise ModelError(f"expected true or false, got {value!r}")
        return value
    if key == "linear_solver":
        return _check_linear_solver(value)
    allowed_values = OPTION_CHOICES.get(key)
    if allowed_values is not None or isinstance(default, str):
        if not isinstance(value, str) or (allowed_values and value not in allowed_values):
            allowed = f"one of {', '.join(map(repr, allowed_values))}" if allowed_values else "a string"
            raise ModelError(f"expected {allowed}, got {value!r}")
        return value
    integer = (isinstance(default, int) and not isinstance(default, bool)) or key in INTEGER_OPTIONS
    if integer:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ModelError(f"expected an integer, got {value!r}")
        minimum = 1 if key in POSITIVE_OPTIONS else 0
        if value < minimum:
            raise ModelError(f"must be >= {minimum}, got {value}")
        return int(value)
    unit = " deg" if key.endswith("_deg") else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ModelError(f"expected a number{' (deg)' if unit else ''}, got {value!r}")
    if not math.isfinite(value):
        raise ModelError(f"expected a finite number{' (deg)' if unit else ''}, got {value!r}")
    value = float(value)
    if key in POSITIVE_OPTIONS and not value > 0:
        raise ModelError(f"must be > 0{unit}, got {value:g}")
    if key in ANGLE_OPTIONS and not -360.0 <= value <= 360.0:
        raise ModelError(f"must be within [-360, 360] deg, got {value:g}")
    if key not in POSITIVE_OPTIONS and key not in ANGLE_OPTIONS and value < 0:
        raise ModelError(f"must be >= 0{unit}, got {value:g}")
    return value


def option_defaults(fn) -> dict:
    return {name: par.default for name, par in inspect.signature(fn).parameters.items()}


def check_angle_range(options: dict) -> None:
    lo, hi = options.get("angle_min_deg", -180.0), options.get("angle_max_deg", 180.0)
    if not lo < hi:
        raise ModelError(f"must be below angle_max_deg ({lo:g} >= {hi:g} deg)")


def check_options(method: str, fn, options: dict) -> dict:
    """Every option of ``method`` checked as the problem-file loader checks it; a new dict."""
    defaults = option_defaults(fn)
    out = {}
    for key, value in options.items():
        if key in DATA_OPTIONS:
            out[key] = value
            continue
        try:
            out[key] = check_option(key, value, defaults[key])
        except ModelError as exc:
            raise ModelError(f"method {method!r} option {key}: {exc}") from None
    try:
        check_angle_range(out)
    except ModelError as exc:
        raise ModelError(f"method {method!r} option angle_min_deg: {exc}") from None
    return out
