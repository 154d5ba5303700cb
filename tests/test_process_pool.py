"""Worker pools: one BLAS thread per process while a pool runs."""

from __future__ import annotations

import os

from elevdesign.process_pool import ONE_THREAD_ENVIRON, worker_pool


def _blas_threads(_job: int = 0) -> tuple[list[int], dict[str, str | None]]:
    import numpy  # noqa: F401  (both BLAS runtimes loaded)
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_info

    return ([i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"],
            {k: os.environ.get(k) for k in ONE_THREAD_ENVIRON})


def test_a_pool_runs_one_blas_thread_in_every_process_and_restores_this_ones():
    # Two processes each running OpenBLAS's threads on two cores spin against each other
    # (elevdesign/process_pool.py: 10x slower ride runs side by side, measured)
    before, _ = _blas_threads()
    with worker_pool(2) as pool:
        here, _ = _blas_threads()
        workers = pool.map(_blas_threads, [0, 1])
    after, _ = _blas_threads()
    assert here and all(n == 1 for n in here)
    for threads, environ in workers:
        assert threads and all(n == 1 for n in threads)
        assert environ == ONE_THREAD_ENVIRON
    assert after == before
