"""Benchmark: wall time of ``elevdesign compare`` on the bundled paper problem (2 cores).

Run: ``python benchmarks/bench_compare.py [--skip-study]``

Target (issue 12): the whole comparison (every controller on the ride protocol, 5 x 30 s at
three loads, both clairvoyant bounds of every run, the robustness sweep) under 5 min. Peers
measured in the same run, for the two largest savings: the comfort MPC stepping one run at a
time (``vectorised=False``) against the batch step, on the protocol's five ride realisations
at one load; and the clairvoyant QP over the whole run (``method="qp"``) against the windowed
QP ``"auto"`` solves on a pulse.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np

from elevdesign import build_plant, excitation_for, load_problem
from elevdesign.control.clairvoyant import clairvoyant_bound
from elevdesign.control.factory import actuator_model, comfort_cost, mpc_controller, sensor_model
from elevdesign.problem.bundled import bundled_problem_path
from elevdesign.sim.closed_loop import simulate_closed_loop
from elevdesign.studies.compare import run_comparison
from elevdesign.studies.ride_protocol import RideProtocol


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--skip-study", action="store_true",
                        help="only the peer comparisons (not the 4-5 min comparison)")
    args = parser.parse_args()
    problem = load_problem(bundled_problem_path())
    if not args.skip_study:
        t0 = time.perf_counter()
        run_comparison(problem, workers=min(2, os.cpu_count() or 1))
        print(f"elevdesign compare (study, no files): {time.perf_counter() - t0:.1f} s "
              "(target < 300 s)")

    act = actuator_model(problem)
    model = build_plant(problem, problem.load.nominal_kg, actuators=act.locations)
    rides = RideProtocol.of(problem).excitations(problem, "ride_10")
    times, outs = {}, {}
    for vectorised in (False, True):
        mpc = mpc_controller(problem, model, estimator="kalman", cost="comfort")
        mpc.vectorised = vectorised
        t0 = time.perf_counter()
        res = simulate_closed_loop([model], rides, mpc, actuator=act,
                                   sensors=sensor_model(problem), outputs=["acc_floor_x_m_s2"])
        times[vectorised], outs[vectorised] = time.perf_counter() - t0, res.outputs
    same = np.abs(outs[True] - outs[False]).max() / np.abs(outs[False]).max()
    print(f"comfort MPC, 5 rides x 30 s: one run at a time {times[False]:.1f} s, batch step "
          f"{times[True]:.1f} s, ratio {times[False] / times[True]:.2f}x (outputs equal to "
          f"{same:.1e})")

    short = dataclasses.replace(problem, simulation=dataclasses.replace(
        problem.simulation, duration_s=problem.compare.duration_s))      # compare's pulses
    pulse = excitation_for(short, "pulse_xy")
    cost = comfort_cost(problem)
    t0 = time.perf_counter()
    whole = clairvoyant_bound(model, act, pulse, cost, problem.actuator.sample_time_s,
                              method="qp")
    t_whole = time.perf_counter() - t0
    t0 = time.perf_counter()
    window = clairvoyant_bound(model, act, pulse, cost, problem.actuator.sample_time_s)
    t_window = time.perf_counter() - t0
    print(f"comfort bound of pulse_xy ({pulse.time_s.size} steps): whole-run QP {t_whole:.1f} s "
          f"({whole.n_variables} variables), windowed {t_window:.1f} s ({window.n_variables}), "
          f"ratio {t_whole / t_window:.2f}x, costs equal to "
          f"{abs(window.cost / whole.cost - 1):.1e}")


if __name__ == "__main__":
    main()
