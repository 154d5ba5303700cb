"""Memory a job will need, estimated before anything large is allocated.

A simulation stores every output (and optionally every state) of every case and scenario at
every step; a ride synthesises its rail profiles at a fine spatial step. Both are estimated
from the problem's fields and refused (with the fields, the estimate and the limit) when they
exceed a limit: by default half of the memory available now (``MemAvailable``), or what the
caller passes (``elevdesign simulate --max-memory GB``).
"""

from __future__ import annotations

import os

from .errors import ModelError

__all__ = ["available_memory_bytes", "default_memory_limit_bytes", "check_memory"]

#: share of the available memory a job may plan to use by default
DEFAULT_SHARE = 0.5


def available_memory_bytes() -> int:
    """Memory available to new allocations now (Linux ``MemAvailable``; else physical), bytes.

    Returns
    -------
    int
    """
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not Linux or macOS
        return 8 * 2 ** 30


def default_memory_limit_bytes() -> int:
    """:data:`DEFAULT_SHARE` of :func:`available_memory_bytes`.

    Returns
    -------
    int
    """
    return int(DEFAULT_SHARE * available_memory_bytes())


def check_memory(estimate_bytes: float, what: str, fields: str,
                 limit_bytes: float | None = None) -> None:
    """Refuse a job whose memory estimate exceeds the limit.

    Parameters
    ----------
    estimate_bytes : float
        The estimate, bytes.
    what : str
        What would be allocated, e.g. ``"the simulation's outputs"``.
    fields : str
        The problem fields that set its size, for the message.
    limit_bytes : float, optional
        The limit (default :func:`default_memory_limit_bytes`).

    Raises
    ------
    ModelError
        With the estimate, the limit and the fields to change.
    """
    limit = default_memory_limit_bytes() if limit_bytes is None else float(limit_bytes)
    if estimate_bytes > limit:
        raise ModelError(f"{what} would need about {estimate_bytes / 2 ** 30:.3g} GiB, more "
                         f"than the {limit / 2 ** 30:.3g} GiB allowed (half of the memory "
                         f"available, or --max-memory); shorten or coarsen it: {fields}")
