"""Memory (and, for fleet studies, run time) a job will need, estimated before any work.

A simulation stores every output (and optionally every state) of every case and scenario at
every step; a ride synthesises its rail profiles at a fine spatial step. Both are estimated
from the problem's fields and refused (with the fields, the estimate and the limit) when they
exceed a limit: by default half of the memory available now (``MemAvailable``), or what the
caller passes (``elevdesign simulate --max-memory GB``).
"""

from __future__ import annotations

import os

from .errors import ModelError

__all__ = ["available_memory_bytes", "default_memory_limit_bytes", "check_memory",
           "montecarlo_run_time_s", "check_run_time", "format_duration"]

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


#: measured on the 2-core reference machine (benchmarks/bench_montecarlo.py): seconds per
#: simulation step of one Monte Carlo sample (ride synthesis, simulation, figures), per worker
MONTECARLO_SECONDS_PER_STEP = {"passive": 0.75e-6, "pd": 1.0e-6, "skyhook": 1.0e-6}
#: starting an embedded Dask cluster, s
CLUSTER_START_S = 3.0


def montecarlo_run_time_s(samples: int, steps_per_sample: int, controller: str,
                          workers: int) -> float:
    """Estimated wall time of a Monte Carlo study (a reference-machine estimate), s.

    Parameters
    ----------
    samples : int
        Samples still to compute.
    steps_per_sample : int
        Simulation steps of one ride.
    controller : str
        ``"passive"``, ``"pd"`` or ``"skyhook"``.
    workers : int
        Worker processes (0: this process).

    Returns
    -------
    float
    """
    per = MONTECARLO_SECONDS_PER_STEP.get(controller, 1.3e-6) * steps_per_sample
    if workers <= 0:
        return samples * per
    parallel = workers if workers == 1 else 0.83 * workers   # measured 1.66-1.88x on 2 cores
    return CLUSTER_START_S + samples * per / parallel


def check_run_time(estimate_s: float, what: str, fields: str, limit_s: float | None) -> None:
    """Refuse a job whose run-time estimate exceeds ``limit_s`` (no limit: None).

    Parameters
    ----------
    estimate_s : float
        The estimate, s.
    what : str
        What would run, for the message.
    fields : str
        The fields (and options) that set its size.
    limit_s : float or None
        The limit, s.

    Raises
    ------
    ModelError
        Naming the estimate, the limit and the fields.
    """
    if limit_s is not None and estimate_s > limit_s:
        raise ModelError(f"{what} would take about {format_duration(estimate_s)} (estimate on "
                         f"the 2-core reference machine), above --max-time "
                         f"{format_duration(limit_s)}; reduce {fields}, or raise --max-time")


def format_duration(seconds: float) -> str:
    """``"45 s"``, ``"12 min"``, ``"3.4 h"``.

    Parameters
    ----------
    seconds : float
        A duration, s.
    """
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
