"""nlpplan: stiffness-aware posture planning for machining and polishing robots.

Kinematics and stiffness indices are CasADi expressions (the single source of truth); posture
problems become constrained NLPs solved by IPOPT, compared against the papers' own baselines.
"""

from . import indices
from .errors import ConfigError, InfeasibleError, ModelError, NlpplanError, SolverError
from .robot import BUILTIN_ROBOTS, Robot, SeriesCompliance, Tool, load_robot, load_tool

__version__ = "0.1.0"

__all__ = [
    "BUILTIN_ROBOTS",
    "ConfigError",
    "InfeasibleError",
    "ModelError",
    "NlpplanError",
    "Robot",
    "SeriesCompliance",
    "SolverError",
    "Tool",
    "indices",
    "load_robot",
    "load_tool",
]
