"""Worker processes that stop with the job: Ctrl-C is the main process's to handle, and a
job that stops early terminates its workers at once instead of waiting for them.

Used by the design job (its side process), the comparison (the clairvoyant QPs) and the
sampled and regional certificates (one SDP per process).
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.pool
import signal
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

__all__ = ["worker_pool", "map_in_pool"]


def _worker_signals() -> None:
    """In a worker: ignore SIGINT (sent to the whole process group by Ctrl-C; the main
    process stops the job) and take SIGTERM's default (the pool's terminate kills at once)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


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
    pool = multiprocessing.get_context("spawn").Pool(processes, initializer=_worker_signals)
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
