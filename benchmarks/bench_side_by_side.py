"""Benchmark: two ride jobs side by side on the machine's two cores, against one alone.

Run: ``python benchmarks/bench_side_by_side.py`` (about 20 s)

The job is the comfort MPC with the kinematic rail preview on ride_10 at 0 kg (2 rails x 6
s, realistic sensors), the tool's closed loop (its step loop on one BLAS thread). The peer,
in the same run, is the same kind of work written plainly -- a step loop of small matrix
products ``(5 x 144) @ (144 x 144)`` and some ``(300 x 300)`` products, numpy with its
default BLAS threads -- whose side-by-side slowdown is what the tool's loop avoids. Printed:
wall time alone, each of two side by side, and the ratio (1.0 is the ideal on two cores).
Measured 2026-12-21 on this machine: the peer alone 0.29 s, side by side 2.69 / 2.81 s
(9.7x); the ride job 1.77 s alone, 1.77 / 1.79 s side by side (1.01x). Before the tool's
loop ran on one BLAS thread, two 5 x 30 s ride jobs side by side took 350 s each against 32
s alone.
"""

from __future__ import annotations

import multiprocessing
import time


def _ride_job(_: int = 0) -> float:
    from elevdesign.control.factory import actuator_model, preview_comfort_mpc
    from elevdesign.model.plant import build_plant
    from elevdesign.problem.bundled import bundled_problem_path
    from elevdesign.problem.loader import load_problem
    from elevdesign.studies.ride_protocol import RideProtocol, run_rides

    problem = load_problem(bundled_problem_path())
    act = actuator_model(problem)
    plant = build_plant(problem, 0.0, actuators=act.locations)
    ctrl = preview_comfort_mpc(problem, plant, "ride_10")
    t = time.perf_counter()
    run_rides(problem, ctrl, "ride_10", label="bench", loads_kg=[0.0], plants=[plant],
              protocol=RideProtocol(duration_s=6.0, realisations=2))
    return time.perf_counter() - t


def _numpy_loop(_: int = 0) -> float:
    import numpy as np

    rng = np.random.default_rng(0)
    A, x = rng.random((144, 144)), rng.random((5, 144))
    M = rng.random((300, 300))
    t = time.perf_counter()
    for _k in range(20000):
        x @ A.T
    for _k in range(200):
        M @ M
    return time.perf_counter() - t


def _measure(job) -> tuple[float, list[float]]:
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(1) as pool:                   # a fresh process, as each job of a pair has
        alone = pool.apply(job, (0,))
    procs = [ctx.Pool(1) for _ in range(2)]
    try:
        pending = [p.apply_async(job, (i,)) for i, p in enumerate(procs)]
        pair = [r.get() for r in pending]
    finally:
        for p in procs:
            p.close()
            p.join()
    return alone, pair


def main() -> None:
    for name, job in (("numpy step loop, default BLAS threads (peer)", _numpy_loop),
                      ("elevdesign comfort-MPC ride job", _ride_job)):
        alone, pair = _measure(job)
        print(f"{name}: alone {alone:.2f} s, side by side {pair[0]:.2f} / {pair[1]:.2f} s, "
              f"ratio {max(pair) / alone:.2f}", flush=True)


if __name__ == "__main__":
    main()
