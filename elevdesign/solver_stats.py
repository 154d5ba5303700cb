"""One type for what every solver reports: IPOPT (design), the QPs (MPC, clairvoyant bound) and
the LMIs (certificates), after cvxpy's ``SolverStats``."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

__all__ = ["SolverStats"]


@dataclass(frozen=True)
class SolverStats:
    """What one solve (or a series of solves) reported.

    Attributes
    ----------
    solver : str
        The solver's name, e.g. ``"ipopt"``, ``"clarabel"``, ``"daqp"``.
    status : str
        The solver's own status word (``Solve_Succeeded``, ``optimal``, ``Solved``...).
    success : bool
        Whether the result may be used.
    iterations : int or None
        Iterations of the solve (None if the solver does not say).
    solve_time_s : float
        Wall time of the solve, s.
    message : str
        What to try when it failed, or extra detail; empty otherwise.
    """

    solver: str
    status: str
    success: bool
    iterations: int | None
    solve_time_s: float
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict.

        Returns
        -------
        dict
            The fields by name.
        """
        return asdict(self)
