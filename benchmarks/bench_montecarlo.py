"""Benchmark: the Monte Carlo ride simulators and studies, against today's simulators.

Run: ``python benchmarks/bench_montecarlo.py [--cases 100] [--study 10000] [--scaling 1|0]``

1. Passive ride (ride_10, 30 s at 1 ms; 5 outputs as the issue measured, and the 10 a sample
   needs: floor accelerations and the 8 strokes),
   one car and one rail realisation per case (a Monte Carlo sample): the streaming paired
   simulator (:func:`elevdesign.sim.paired.paired_runs`) against ``simulate`` (a) batched
   over all cases under one shared ride (its best case: 1 excitation) and (b) one call per
   pair (what a population needs). Same run, ratios per case; the answers are compared.
2. Closed-loop PD + compensation ride (300 N limit, 2 ms lag): the compiled static-gain
   loop against ``simulate_closed_loop`` (one call per pair), per case.
3. A passive study of ``--study`` samples on a 2-worker LocalCluster (the target: under 3
   minutes), and the same study on 1 worker (target: 2 workers >= 1.7 x faster).
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from elevdesign import build_plants, car_parameters, load_problem
from elevdesign.control.factory import actuator_model, pd_controller
from elevdesign.montecarlo.runner import run_montecarlo
from elevdesign.sim.closed_loop import simulate_closed_loop
from elevdesign.sim.excitation import ride_realisations
from elevdesign.sim.paired import paired_runs
from elevdesign.sim.paired_closed_loop import closed_loop_paired_runs
from elevdesign.sim.simulator import simulate

PAPER = Path(__file__).resolve().parents[1] / "problems" / "paper.toml"
OUTPUTS = ["acc_floor_x_m_s2", "acc_floor_y_m_s2"] + [f"delta_{a}{i}_m" for a in "xy"
                                                      for i in (1, 2, 3, 4)]


def _rides(problem, n):
    return ride_realisations(problem, "ride_10", range(1000, 1000 + n))


def _best(fn, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, min(times), float(np.median(times))


def bench_passive(problem, n, outputs):
    loads = np.linspace(problem.load.min_kg, problem.load.rated_kg, n)
    plants = build_plants([car_parameters(problem, m) for m in loads], outputs=outputs)
    rides = _rides(problem, n)
    list(paired_runs(plants[:2], rides[:2]))                       # compile / warm caches
    fast, t_fast, m_fast = _best(lambda: [y.copy() for _, y in paired_runs(plants, rides)])
    _, t_batch, _ = _best(lambda: simulate(plants, rides[0], store_states=False), 2)
    k = min(n, 10)
    ref, t_pair, _ = _best(lambda: [simulate(plants[i], rides[i], store_states=False)
                                    for i in range(k)], 1)
    dev = max(np.max(np.abs(fast[i] - ref[i].outputs[0, 0])
                     / np.maximum(np.abs(ref[i].outputs[0, 0]).max(axis=0), 1e-300))
              for i in range(k))
    print(f"passive ride, {n} cases, {len(outputs)} outputs: paired {1e3 * t_fast / n:.2f} ms/case (median "
          f"{1e3 * m_fast / n:.2f}); simulate batched under one ride {1e3 * t_batch / n:.2f} "
          f"ms/case ({t_batch / t_fast:.1f}x); simulate per pair {1e3 * t_pair / k:.1f} "
          f"ms/case ({(t_pair / k) / (t_fast / n):.1f}x); max relative deviation {dev:.1e}")


def bench_closed_loop(problem, n):
    loads = np.linspace(problem.load.min_kg, problem.load.rated_kg, n)
    plants = build_plants([car_parameters(problem, m) for m in loads],
                          actuators=problem.actuator.locations)
    rides = _rides(problem, n)
    ctrl, act = pd_controller(problem), actuator_model(problem)
    outs = OUTPUTS[:4]
    list(closed_loop_paired_runs(plants[:2], rides[:2], ctrl, actuator=act, outputs=outs))
    fast, t_fast, m_fast = _best(lambda: [y.copy() for _, y in closed_loop_paired_runs(
        plants, rides, ctrl, actuator=act, outputs=outs)])
    k = min(n, 5)
    ref, t_ref, _ = _best(lambda: [simulate_closed_loop(plants[i], rides[i], ctrl, actuator=act,
                                                        outputs=outs) for i in range(k)], 1)
    dev = max(np.max(np.abs(fast[i] - ref[i].outputs[0, 0])
                     / np.maximum(np.abs(ref[i].outputs[0, 0]).max(axis=0), 1e-300))
              for i in range(k))
    print(f"closed-loop PD ride, {n} cases: compiled loop {1e3 * t_fast / n:.2f} ms/case "
          f"(median {1e3 * m_fast / n:.2f}); simulate_closed_loop per pair "
          f"{1e3 * t_ref / k:.0f} ms/case ({(t_ref / k) / (t_fast / n):.0f}x); max relative "
          f"deviation {dev:.1e}")


def bench_study(problem, samples, workers):
    with tempfile.TemporaryDirectory() as tmp:
        run = run_montecarlo(problem, Path(tmp) / "s", samples=samples, workers=workers)
    return run.wall_time_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=100)
    parser.add_argument("--study", type=int, default=10000)
    parser.add_argument("--scaling", type=int, default=1,
                        help="1: also run the study on 1 worker (the speed-up); 0: skip")
    args = parser.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, python "
          f"{platform.python_version()}")
    problem = load_problem(PAPER)
    bench_passive(problem, args.cases, OUTPUTS[:4] + ["x_m"])     # the 4-5 outputs
    bench_passive(problem, args.cases, OUTPUTS)                   # what a Monte Carlo sample needs
    bench_closed_loop(problem, args.cases)
    if args.study:
        t2 = bench_study(problem, args.study, 2)
        print(f"passive study, {args.study} samples on 2 workers: {t2:.1f} s "
              f"({1e3 * t2 / args.study:.1f} ms/sample wall; target < 180 s)", flush=True)
        if args.scaling:
            t1 = bench_study(problem, args.study, 1)
            print(f"the same study on 1 worker: {t1:.1f} s: 2 workers {t1 / t2:.2f}x faster "
                  "(target >= 1.7x; cluster start included)")


if __name__ == "__main__":
    main()
