"""nlpplan: stiffness-aware posture planning for machining and polishing robots.

Kinematics and stiffness indices are CasADi expressions (the single source of truth); posture
problems become constrained NLPs solved by IPOPT, compared against the papers' own baselines.
"""

from . import indices
from .errors import ConfigError, InfeasibleError, ModelError, NlpplanError, SolverError
from .problem import (Constraints, CustomConstraint, CustomObjective, Objective, PointContext, Problem,
                      RedundancyWarning)
from .problem_file import load_problem
from .process import milling
from .result import Solution
from .robot import BUILTIN_ROBOTS, Robot, SeriesCompliance, Tool, load_robot, load_tool
from .solvers import applicable_methods, solve

__version__ = "0.1.0"

__all__ = [
    "BUILTIN_ROBOTS",
    "ConfigError",
    "Constraints",
    "CustomConstraint",
    "CustomObjective",
    "InfeasibleError",
    "ModelError",
    "NlpplanError",
    "Objective",
    "PointContext",
    "Problem",
    "RedundancyWarning",
    "Robot",
    "SeriesCompliance",
    "Solution",
    "SolverError",
    "Tool",
    "applicable_methods",
    "indices",
    "load_problem",
    "load_robot",
    "load_tool",
    "milling",
    "solve",
]
