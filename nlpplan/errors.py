"""All exceptions nlpplan raises on purpose.

Every error a user can cause derives from :class:`NlpplanError`, so the CLI can turn it into
one clear line and a non-zero exit code without a traceback.
"""

from __future__ import annotations


class NlpplanError(Exception):
    """Base class of every deliberate nlpplan error."""


class ConfigError(NlpplanError, ValueError):
    """Bad input: a file, a key or a value that the user must fix.

    ``source`` is the file (or other origin) and ``key`` the dotted key path inside it; both are
    put in front of the message so the user sees exactly where to look.
    """

    def __init__(self, message: str, *, source: str | None = None, key: str | None = None):
        self.source = source
        self.key = key
        self.detail = message
        prefix = ""
        if source:
            prefix += f"{source}: "
        if key:
            prefix += f"{key}: "
        super().__init__(prefix + message)


class ModelError(NlpplanError, ValueError):
    """A robot, tool or process model that cannot be built or evaluated as asked."""


class InfeasibleError(NlpplanError):
    """No posture satisfies the task and the constraints (unreachable point, empty band, ...)."""


class SolverError(NlpplanError):
    """A numerical solver failed in a way the caller asked to be raised."""
