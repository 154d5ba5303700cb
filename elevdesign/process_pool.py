"""Worker processes that stop with the job: Ctrl-C is the main process's to handle, and a
job that stops early terminates its workers at once instead of waiting for them.

Used by the design job (its side process), the comparison (the clairvoyant QPs) and the
sampled and regional certificates (one SDP per process).

One BLAS thread per process while a pool runs (the workers from their start, this process for
the pool's life), as Dask does for its workers (``distributed.nanny.pre-spawn-environ``): the
work is many small matrix products, and two processes each running OpenBLAS's threads on the
machine's two cores spin against each other -- measured: two 5 x 30 s ride runs of the comfort
MPC side by side took 350 s each against 32 s alone; a loop of (5 x 144) @ (144 x 144) and
(300 x 300) products 2.2-2.8 s side by side against 0.3-0.54 s alone, 0.56-0.85 s with one
thread each (``benchmarks/bench_side_by_side.py``).
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.pool
import os
import signal
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

__all__ = ["worker_pool", "map_in_pool", "ONE_THREAD_ENVIRON"]

#: the thread counts of the BLAS and OpenMP runtimes in a worker (read when they load)
ONE_THREAD_ENVIRON = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                      "MKL_NUM_THREADS": "1"}


def _worker_start() -> None:
    """In a worker: ignore SIGINT (sent to the whole process group by Ctrl-C; the main
    process stops the job), take SIGTERM's default (the pool's terminate kills at once), and
    one BLAS thread (set before the job's first numerical import, so every runtime reads it;
    any already loaded is limited at once)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.environ.update(ONE_THREAD_ENVIRON)
    from threadpoolctl import threadpool_limits
    threadpool_limits(1)


@contextmanager
def worker_pool(processes: int) -> Iterator[multiprocessing.pool.Pool]:
    """A spawned :class:`multiprocessing.pool.Pool`, closed and joined when the block ends
    normally and terminated when it ends with any exception (an error, Ctrl-C, SIGTERM).

    Parameters
    ----------
    processes : int
        Number of worker processes.

    Yields
    ------
    multiprocessing.pool.Pool
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):              # this process too, while the workers run
        pool = multiprocessing.get_context("spawn").Pool(processes, initializer=_worker_start)
        try:
            yield pool
        except BaseException:
            pool.terminate()
            pool.join()
            raise
        pool.close()
        pool.join()


def map_in_pool(fn: Callable[[Any], Any], args: Sequence[Any], workers: int,
                done: Callable[[int, int], None] | None = None) -> list[Any]:
    """``[fn(a) for a in args]``, on ``workers`` processes when there are more than one (and
    more than one job), in the order of ``args``; the main process wakes every 0.5 s, so
    Ctrl-C stops the job at once (the pool is terminated).

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled to the workers).
    args : sequence
        One argument per job.
    workers : int
        Processes (1: everything here, in order).
    done : callable, optional
        Called with ``(jobs finished, jobs)`` as each job finishes.
    """
    say = done or (lambda _k, _n: None)
    if workers <= 1 or len(args) <= 1:
        out = []
        for a in args:
            out.append(fn(a))
            say(len(out), len(args))
        return out
    with worker_pool(min(workers, len(args))) as pool:
        pending = [pool.apply_async(fn, (a,)) for a in args]
        results: list[Any] = [None] * len(args)
        finished = [False] * len(args)
        while not all(finished):
            for i, r in enumerate(pending):
                if not finished[i] and r.ready():
                    results[i], finished[i] = r.get(), True
                    say(sum(finished), len(args))
            time.sleep(0.5)
    return results
