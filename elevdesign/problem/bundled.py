"""Problem files shipped inside the package (so commands run with no input at all)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["bundled_problem_path"]


def bundled_problem_path(name: str = "paper") -> Path:
    """Path of a problem file shipped with elevdesign (``"paper"``: Ren et al. 2024).

    The copy in the repository's ``problems/`` folder is the one to edit; a test keeps
    the two identical.

    Parameters
    ----------
    name : str
        Problem name (``"paper"``).
    """
    return Path(str(resources.files("elevdesign.problem") / "data" / f"{name}.toml"))
