"""Benchmark: batched exact simulator vs scipy solve_ivp, paper model, 30 s at 1 ms.

Run: ``python benchmarks/bench_simulate.py [--cases 1000] [--ivp-cases 5]``

The batch is ``--cases`` parameter cases (loads 0..rated x shoe stiffness 2e4..8e4 N/m)
under the paper's 1 cm x 0.2 s pulse at shoe 1 in x and y. The peer is scipy's
``solve_ivp`` (RK45, rtol 1e-8, atol 1e-12), integrating each constant-input piece
separately (so it is not slowed by the pulse edges) and reporting the same 1 ms samples.
Both are timed in this run; the ratio is per case. The two answers are compared too.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np

from elevdesign import build_plants, car_parameters, excitation_for, load_problem, simulate
from elevdesign.sim.reference import simulate_solve_ivp

PAPER = Path(__file__).resolve().parents[1] / "problems" / "paper.toml"
OUTPUTS = ["x_m", "y_m", "yaw_rad", "pitch_rad", "tilt_rad"]


def solve_ivp_case(plant, exc):
    """The peer: solve_ivp RK45 at the tolerance the issue names."""
    return simulate_solve_ivp(plant, exc, method="RK45", rtol=1e-8, atol=1e-12).outputs[0, 0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=1000)
    parser.add_argument("--ivp-cases", type=int, default=5)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    problem = load_problem(PAPER)
    exc = excitation_for(problem, "pulse_xy")
    n_load = 40
    n_ke = max(1, args.cases // n_load)
    loads = np.linspace(problem.load.min_kg, problem.load.rated_kg, n_load)
    kes = np.linspace(2e4, 8e4, n_ke)
    params, labels = [], []
    for ke in kes:
        for m in loads:
            params.append(car_parameters(problem, m, **{f"ke_{ax}{i}_N_m": ke for ax in "xy"
                                                        for i in (1, 2, 3, 4)}))
            labels.append(f"ke={ke:.0f},load={m:.0f}")
    params, labels = params[:args.cases], labels[:args.cases]
    t0 = time.perf_counter()
    plants = build_plants(params, outputs=OUTPUTS)
    t_build = time.perf_counter() - t0

    def timed(fn, repeat):
        times, out = [], None
        for _ in range(repeat):
            del out  # free the previous answer first, so its memory is what gets reused
            t0 = time.perf_counter()
            out = fn()
            times.append(time.perf_counter() - t0)
        return out, times

    # The first run in a fresh process pays for first-touching new memory (~1.2 GB of
    # outputs); on this VM that alone costs ~3 s, whatever code writes it. It is reported;
    # the figure that counts is the median of the warm runs that follow.
    res, cold = timed(lambda: simulate(plants, exc, store_states=False, case_labels=labels), 1)
    del res
    res, warm = timed(lambda: simulate(plants, exc, store_states=False, case_labels=labels),
                      args.repeat)
    per_case_batch = float(np.median(warm)) / len(plants)

    pick = np.linspace(0, len(plants) - 1, args.ivp_cases).astype(int)
    solve_ivp_case(plants[pick[0]], exc)  # warm-up
    ref, ivp_times = timed(lambda: [solve_ivp_case(plants[c], exc) for c in pick], 1)
    per_case_ivp = ivp_times[0] / len(pick)
    dev = max(np.abs(res.outputs[c, 0] - r).max() for c, r in zip(pick, ref, strict=True))
    ride = excitation_for(problem, "ride_10")
    _, ride_times = timed(lambda: simulate(plants, ride, store_states=False), 1)

    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    print(f"paper model, 26 states, 30 s at 1 ms ({exc.time_s.size} samples), pulse_xy at shoe 1")
    print(f"plants built (CasADi map): {len(plants)} in {t_build:.3f} s")
    print(f"batched simulator : {len(plants)} cases, median of {args.repeat} warm runs "
          f"{np.median(warm):.2f} s = {per_case_batch * 1e3:.2f} ms per case "
          f"(first, cold run: {cold[0]:.2f} s)")
    print(f"solve_ivp (RK45, rtol 1e-8): {len(pick)} cases in {ivp_times[0]:.2f} s = "
          f"{per_case_ivp * 1e3:.1f} ms per case")
    print(f"ratio (solve_ivp / batched, per case): {per_case_ivp / per_case_batch:.0f}x warm, "
          f"{per_case_ivp / (cold[0] / len(plants)):.0f}x cold (target >= 100x)")
    print(f"max |difference| of outputs, batched vs solve_ivp: {dev:.2e} (m or rad)")
    print(f"running ride ride_10 (input changes every sample), batched: "
          f"{ride_times[0] / len(plants) * 1e3:.2f} ms per case")


if __name__ == "__main__":
    main()
