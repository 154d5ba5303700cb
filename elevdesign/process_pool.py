"""Worker processes that stop with the job: Ctrl-C is the main process's to handle, and a
job that stops early terminates its workers at once instead of waiting for them.

Used by the design job (its side process) and the comparison (the clairvoyant QPs).
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.pool
import signal
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["worker_pool"]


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
