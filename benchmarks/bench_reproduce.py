"""Benchmark: wall time of ``elevdesign reproduce`` on the bundled paper problem (2 cores).

Run: ``python benchmarks/bench_reproduce.py [--out DIR]``

Target: the whole study (simulations, sweeps, figures, REPORT.md) under 60 s. The peer
measured in the same run is the obvious implementation of the active sweeps: the same
closed-loop runs one at a time instead of batched.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from elevdesign import build_plants, car_parameters, excitation_for, load_problem
from elevdesign.control.factory import actuator_model, pd_controller
from elevdesign.model.plant import uniform_shoe_parameters
from elevdesign.problem.bundled import bundled_problem_path
from elevdesign.report.reproduce import write_reproduction
from elevdesign.sim.closed_loop import simulate_closed_loop
from elevdesign.studies.reproduce import reproduce_study


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default=None, help="output folder (default: a temp folder)")
    args = parser.parse_args()
    problem = load_problem(bundled_problem_path())
    out = args.out or tempfile.mkdtemp(prefix="elevdesign-reproduce-")

    t0 = time.perf_counter()
    report = reproduce_study(problem)
    t_study = time.perf_counter() - t0
    report, _ = write_reproduction(report, out)
    t_total = time.perf_counter() - t0
    print(f"elevdesign reproduce: study {t_study:.1f} s, with figures and report "
          f"{t_total:.1f} s (target < 60 s) -> {out}")

    # batched vs one-at-a-time closed loop, 9 stiffnesses x 1 load, PD + compensation
    params = [car_parameters(problem, 0.0, **uniform_shoe_parameters({"ke_x": k, "ke_y": k}))
              for k in np.arange(1, 10) * 1e4]
    ctrl = pd_controller(problem, ke_N_m=np.array([[p["ke_x1_N_m"], p["ke_y1_N_m"]] for p in params]))
    plants = build_plants(params, actuators=problem.actuator.locations)
    exc = excitation_for(problem, "pulse_xy")
    t0 = time.perf_counter()
    simulate_closed_loop(plants, exc, ctrl, actuator=actuator_model(problem), outputs=["x_m"])
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    for k, plant in enumerate(plants):
        single = pd_controller(problem, ke_N_m=[params[k]["ke_x1_N_m"], params[k]["ke_y1_N_m"]])
        simulate_closed_loop(plant, exc, single, actuator=actuator_model(problem), outputs=["x_m"])
    t_single = time.perf_counter() - t0
    print(f"closed loop, 9 cars x 30 s at 1 kHz: batched {t_batch:.2f} s, one at a time "
          f"{t_single:.2f} s, ratio {t_single / t_batch:.1f}x")


if __name__ == "__main__":
    main()
