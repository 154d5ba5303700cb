"""Run a Monte Carlo study's chunks on Dask: an embedded ``LocalCluster`` by default, an
existing cluster with ``scheduler="tcp://HOST:PORT"``, or this process (``workers=0``).

The chunks are independent tasks (:func:`~.evaluate.evaluate_samples` on a range of sample
indices). The client, not the workers, writes each finished chunk to the study folder, so
remote workers need no shared file system; a chunk lost with its worker is rescheduled by
Dask. At most a few chunks per worker are in flight, so a million samples do not put a
million futures on the scheduler.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import logging
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ElevdesignError, Interrupted, ModelError
from ..interrupts import raise_if_stopped
from ..model.plant import require_inertial_rollers
from ..problem.specs import Problem
from ..resources import check_run_time, format_duration, montecarlo_run_time_s
from ..run_output import package_version
from .evaluate import MONTECARLO_CONTROLLERS, evaluate_samples
from .population import Population, population
from .store import StudyIdentity, StudyStore, chunk_plan

__all__ = ["MonteCarloRun", "run_montecarlo", "problem_fingerprint", "ProgressSink"]

#: progress callback: (samples done, samples total, message or "")
ProgressSink = Callable[[int, int, str], None]
_IN_FLIGHT_PER_WORKER = 3
_WORKER_TRIM_THRESHOLD = 256 * 2**20   # bytes of free heap a worker keeps
_WORKER_MMAP_THRESHOLD = 64 * 2**20     # arrays below this come from the heap, not mmap


class ClusterError(ElevdesignError):
    """The Dask cluster could not be started or reached, or a task kept failing."""


@dataclass(frozen=True)
class MonteCarloRun:
    """A finished study.

    Attributes
    ----------
    folder : pathlib.Path
        The study folder.
    identity : StudyIdentity
        What the study is.
    columns : dict of str to numpy.ndarray
        Every sample's row (draws and figures), in sample order.
    computed_chunks, resumed_chunks : int
        Chunks computed by this run, and found complete from an earlier one.
    wall_time_s : float
        Time of this run, s.
    engine : str
        ``"in-process"``, ``"LocalCluster(W workers)"`` or the scheduler address.
    dashboard : str
        The Dask dashboard's address, or ``""`` when there is none.
    """

    folder: Path
    identity: StudyIdentity
    columns: dict[str, np.ndarray]
    computed_chunks: int
    resumed_chunks: int
    wall_time_s: float
    engine: str
    dashboard: str


def problem_fingerprint(problem: Problem) -> str:
    """SHA-256 of the validated problem (every field, overrides applied; not its file name).

    Parameters
    ----------
    problem : Problem
        The study.
    """
    return hashlib.sha256(repr(dataclasses.replace(problem, source="")).encode()).hexdigest()


def _population_record(problem: Problem, pop: Population) -> dict[str, Any]:
    return {"scenario": pop.scenario_name, "ride": dataclasses.asdict(pop.ride),
            "spreads": dataclasses.asdict(pop.spec), "duration_s": pop.spec.duration_s,
            "dt_s": problem.simulation.dt_s}


def run_montecarlo(problem: Problem, out: str | Path, *, samples: int | None = None,
                   controller: str = "passive", seed: int | None = None, workers: int = 2,
                   scheduler: str | None = None, resume: bool = False,
                   progress: ProgressSink | None = None,
                   command_line: Sequence[str] = (),
                   max_time_s: float | None = None) -> MonteCarloRun:
    """Run (or resume) a Monte Carlo study into the folder ``out``.

    Parameters
    ----------
    problem : Problem
        The study; ``[montecarlo]`` sets the population, ride length and chunking.
    out : path-like
        Study folder (created; a non-empty folder needs ``resume``).
    samples : int, optional
        Number of samples (default ``montecarlo.samples``).
    controller : str
        ``"passive"``, ``"pd"`` or ``"skyhook"``.
    seed : int, optional
        Study seed (default ``montecarlo.seed``).
    workers : int
        Worker processes of the embedded ``LocalCluster``; 0 runs in this process.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:PORT``); ``workers`` is then
        ignored.
    resume : bool
        Continue the study in ``out``, skipping its finished chunks.
    progress : callable, optional
        Called as ``progress(done, total, message)``.
    command_line : sequence of str
        Recorded in the manifest.
    max_time_s : float, optional
        Refuse (before any work) a study whose run-time estimate exceeds this, s (with a
        remote scheduler the estimate assumes two workers).

    Returns
    -------
    MonteCarloRun
    """
    t0 = time.perf_counter()
    mc = problem.montecarlo
    samples = mc.samples if samples is None else int(samples)
    seed = mc.seed if seed is None else int(seed)
    if controller not in MONTECARLO_CONTROLLERS:
        raise ModelError(f"--controller {controller!r}: a Monte Carlo study runs one of "
                         f"{', '.join(MONTECARLO_CONTROLLERS)}")
    if not 1 <= samples <= 10_000_000:
        raise ModelError(f"--samples {samples}: allowed 1 .. 10000000")
    if not 0 <= seed < 2**32:
        raise ModelError(f"--seed {seed}: allowed 0 .. {2**32 - 1}")
    if scheduler is None and not 0 <= workers <= 64:
        raise ModelError(f"--workers {workers}: allowed 0 (this process) .. 64")
    require_inertial_rollers(problem)          # the samples' cars have rollers with mass
    pop = population(problem)                  # refuse a bad population before any work
    steps = int(round(mc.duration_s / problem.simulation.dt_s))
    effective_workers = workers if scheduler is None else 2     # a remote cluster: assumed 2
    if max_time_s is not None:
        check_run_time(montecarlo_run_time_s(samples, steps, controller, effective_workers),
                       f"a study of {samples} samples of {mc.duration_s:g} s", "--samples, "
                       "montecarlo.duration_s or simulation.dt_s (or add workers)", max_time_s)
    identity = StudyIdentity(problem_sha256=problem_fingerprint(problem), controller=controller,
                             seed=seed, chunk_size=mc.chunk_size, samples=samples,
                             package_version=package_version())
    store = StudyStore(out)
    store.start(identity, resume, {"command_line": list(command_line),
                                   "problem_source": problem.source,
                                   "population": _population_record(problem, pop)})
    plan = chunk_plan(samples, mc.chunk_size)
    done = store.done()
    todo = [c for c in plan if c not in done]
    report = progress or (lambda _d, _t, _m: None)
    finished = samples - sum(c for _, c in todo)
    estimate = montecarlo_run_time_s(samples - finished, steps, controller, effective_workers)
    if todo:
        report(finished, samples, f"{samples - finished} samples to ride, about "
                                  f"{format_duration(estimate)} (estimate for a 2-core machine)")
    report(finished, samples, f"{len(plan) - len(todo)} of {len(plan)} chunks already done"
           if resume else "")
    engine, dashboard = "in-process", ""
    if todo:
        if scheduler is None and workers == 0:
            for start, count in todo:
                raise_if_stopped()
                columns = evaluate_samples(problem, controller, range(start, start + count), seed)
                store.write_chunk(start, count, columns)
                finished += count
                report(finished, samples, "")
        else:
            engine, dashboard = _run_on_dask(problem, controller, seed, todo, store, workers,
                                             scheduler, finished, samples, report)
    columns = store.read(plan)
    if not np.array_equal(columns["sample"], np.arange(samples)):
        raise ElevdesignError(f"{store.folder}: the chunk files do not hold samples 0 .. "
                              f"{samples - 1} exactly once; remove the folder and rerun")
    return MonteCarloRun(folder=store.folder, identity=identity, columns=columns,
                         computed_chunks=len(todo), resumed_chunks=len(plan) - len(todo),
                         wall_time_s=time.perf_counter() - t0, engine=engine,
                         dashboard=dashboard)


def _run_on_dask(problem: Problem, controller: str, seed: int, todo: list[tuple[int, int]],
                 store: StudyStore, workers: int, scheduler: str | None, finished: int,
                 samples: int, report: ProgressSink) -> tuple[str, str]:
    """Submit the chunks to Dask, write each as it returns; (engine, dashboard)."""
    import dask
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    try:
        if scheduler is None:
            # Dask's nannies set MALLOC_TRIM_THRESHOLD_=64 KiB against fragmentation; the
            # ride simulation frees and reallocates multi-MB arrays every sample, and handing
            # them back to the OS each time doubled its cost (measured 38 -> 67 ms a sample).
            # Setting any malloc threshold also fixes glibc's mmap threshold at 128 KiB (every
            # large array then a fresh mapping, page-faulted anew): raise both (measured in a
            # worker: 29 ms a sample with the trim threshold alone, 18.7 ms with both).
            with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_":
                                  _WORKER_TRIM_THRESHOLD,
                                  "distributed.nanny.pre-spawn-environ.MALLOC_MMAP_THRESHOLD_":
                                  _WORKER_MMAP_THRESHOLD}), _workers_ignore_sigint():
                cluster = LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    dashboard_address=":0" if importlib.util.find_spec("bokeh") else None,
                    silence_logs=logging.ERROR)
            client = Client(cluster)
            engine = f"LocalCluster({workers} worker{'s' if workers != 1 else ''})"
        else:
            client = Client(scheduler, timeout="10s")
            engine = scheduler
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            cluster.close()
        where = scheduler or "a LocalCluster"
        raise ClusterError(f"Dask: cannot start or reach {where}: {exc}; check the address "
                           "(tcp://HOST:PORT of `dask scheduler`) or run with --workers 0 "
                           "(this process)") from exc
    dashboard = ""
    try:
        if cluster is not None and cluster.dashboard_link and \
                importlib.util.find_spec("bokeh"):
            dashboard = cluster.dashboard_link
        elif scheduler is not None:
            dashboard = client.dashboard_link or ""
        if dashboard:
            report(finished, samples, f"Dask dashboard: {dashboard}")
        n_workers = max(1, len(client.scheduler_info().get("workers", {})) or workers or 1)
        window = _IN_FLIGHT_PER_WORKER * n_workers
        problem_f = client.scatter(problem, broadcast=True)
        pending = list(todo)
        futures = as_completed()
        size_of = {}

        def submit(chunk: tuple[int, int]) -> None:
            start, count = chunk
            fut = client.submit(evaluate_samples, problem_f, controller,
                                list(range(start, start + count)), seed, pure=False, retries=3,
                                key=f"montecarlo-{store.folder.name}-{start}-{time.time_ns()}")
            size_of[fut.key] = chunk
            futures.add(fut)

        for _ in range(min(window, len(pending))):
            submit(pending.pop(0))
        for fut in futures:
            raise_if_stopped()
            start, count = size_of.pop(fut.key)
            if fut.status == "error":
                exc = fut.exception()
                raise ClusterError(f"Dask task of samples {start} .. {start + count - 1} "
                                   f"failed: {type(exc).__name__}: {exc}") from exc
            store.write_chunk(start, count, fut.result())
            finished += count
            report(finished, samples, "")
            if pending:
                submit(pending.pop(0))
    except BaseException as exc:
        # stopped or failed: do not wait for the workers' graceful shutdown (their finished
        # chunks are on disk; what they were computing is lost and recomputed on resume). A
        # stop ends the command: Dask's loggers stay quiet for the rest of the process (its
        # event-loop thread reports the broken comms a moment later)
        _close(client, cluster, timeout_s=0.5,
               stay_quiet=isinstance(exc, (Interrupted, KeyboardInterrupt)))
        raise
    _close(client, cluster, timeout_s=10.0)
    return engine, dashboard


@contextmanager
def _workers_ignore_sigint() -> Iterator[None]:
    """Start worker processes with SIGINT ignored (inherited through spawn): Ctrl-C in a
    terminal reaches the whole process group, and the study, not each worker, handles it
    (it stops them itself); otherwise every worker prints a KeyboardInterrupt traceback."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _close(client: Any, cluster: Any, timeout_s: float, stay_quiet: bool = False) -> None:
    """Close the client and the embedded cluster (its worker processes) within about
    ``timeout_s``; a short timeout (a stop or a failure) kills the workers and keeps Dask's
    loggers quiet meanwhile (their comms break mid-message, which Dask logs as errors with
    tracebacks), and afterwards too with ``stay_quiet``."""
    if timeout_s < 1.0:
        quiet = [logging.getLogger(n) for n in ("distributed", "tornado", "asyncio")]
        levels = [lg.level for lg in quiet]
        for lg in quiet:
            lg.setLevel(logging.CRITICAL + 1)
        try:
            _close_now(client, cluster, timeout_s)
        finally:
            if not stay_quiet:
                for lg, level in zip(quiet, levels, strict=True):
                    lg.setLevel(level)
        return
    _close_now(client, cluster, timeout_s)


def _close_now(client: Any, cluster: Any, timeout_s: float) -> None:
    try:
        client.close(timeout=timeout_s)
    except Exception:
        pass
    if cluster is not None:
        if timeout_s < 1.0:
            for worker in list(getattr(cluster, "workers", {}).values()):
                process = getattr(getattr(worker, "process", None), "process", None)
                if process is not None and process.is_alive():
                    process.kill()
        try:
            cluster.close(timeout=max(timeout_s, 1.0))
        except Exception:
            pass
