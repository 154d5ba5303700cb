"""Exceptions raised by elevdesign.

Every exception subclasses a built-in so that callers can catch it generically
(``except ValueError``) while the CLI can catch exactly ours and turn it into a
clear message and exit status instead of a traceback.
"""

from __future__ import annotations

__all__ = ["ElevdesignError", "ProblemError", "ModelError", "SolverError", "Interrupted"]


class ElevdesignError(Exception):
    """Base class of every error elevdesign raises on purpose."""


class ProblemError(ElevdesignError, ValueError):
    """A problem file (or a ``--set`` override) is malformed or out of range.

    Parameters
    ----------
    source : str
        The file (or ``--set`` argument) the bad value came from.
    field : str
        Dotted TOML path of the offending field, e.g. ``shoes.ke_x``.
    message : str
        What is wrong and what is allowed, e.g. ``value -3.0 is out of range; allowed > 0 N/m``.
    """

    def __init__(self, source: str, field: str, message: str) -> None:
        self.source = source
        self.field = field
        self.message = message
        super().__init__(f"{source}: field '{field}': {message}")


class ModelError(ElevdesignError, ValueError):
    """A model cannot be built or evaluated with the parameters given."""


class SolverError(ElevdesignError, RuntimeError):
    """A numerical solver failed.

    Parameters
    ----------
    solver : str
        Name of the solver (e.g. ``"IPOPT"``, ``"Clarabel"``).
    status : str
        The solver's own status string.
    remedy : str
        What the user can try next.
    """

    def __init__(self, solver: str, status: str, remedy: str) -> None:
        self.solver = solver
        self.status = status
        self.remedy = remedy
        super().__init__(f"solver {solver} failed with status '{status}'. {remedy}")


class Interrupted(BaseException):
    """The run was asked to stop (SIGINT / Ctrl-C or SIGTERM).

    A ``BaseException``, like ``KeyboardInterrupt``, so that no ``except Exception`` in a
    computation swallows it.

    Parameters
    ----------
    signum : int
        The signal number (2 SIGINT, 15 SIGTERM); the CLI exits with ``128 + signum``.
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"interrupted by signal {signum}")
