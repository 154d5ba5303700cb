"""Lazy exports for the package and its subpackages (PEP 562).

A package lists which of its modules defines each public name; the module is imported
the first time one of its names is read, so ``import elevdesign`` (or any subpackage)
loads no plotting library, no LMI solver and no optimiser until something asks for it.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable, Mapping, Sequence
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(package: str, modules: Mapping[str, Sequence[str]]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """``__getattr__``, ``__dir__`` and ``__all__`` for a package with lazy exports.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    modules : mapping of str to sequence of str
        Module path relative to the package (``"plant"``, ``"model.plant"``) -> the public
        names it defines. A name may appear once only.

    Returns
    -------
    tuple
        ``(__getattr__, __dir__, __all__)`` to assign at the package's top level.

    Raises
    ------
    ValueError
        If a name is listed under two modules.
    """
    owner: dict[str, str] = {}
    for module, names in modules.items():
        for name in names:
            if name in owner:
                raise ValueError(f"{package}: {name!r} is exported by both {owner[name]!r} "
                                 f"and {module!r}")
            owner[name] = module

    def get_attribute(name: str) -> Any:
        module = owner.get(name)
        if module is None:
            if importlib.util.find_spec(f"{package}.{name}") is not None:  # a submodule
                return importlib.import_module(f"{package}.{name}")
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    def list_attributes() -> list[str]:
        return sorted(owner)

    return get_attribute, list_attributes, list(owner)
