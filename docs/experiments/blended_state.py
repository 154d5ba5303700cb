"""Experiment (not part of the tool): the preview MPC's feedback state blended from two filters.

Run: ``python docs/experiments/blended_state.py RIDE LOADS_KG CORNER_HZ {rides,corners}
[PATH=VALUE ...]`` (``LOADS_KG`` comma-separated; ``rides``: the ride protocol, 5 x 30 s;
``corners``: :func:`elevdesign.studies.corner_rides.corner_ride_robustness`, ke/ce +/-25 %,
10 s; ``CORNER_HZ < 0``: the comfort MPC with preview as built).

Why: on ride_18 at 0 kg the preview filter's own state in the feedback takes the comfort MPC
with preview from 11.68 / 8.58 to 7.75 / 6.81 mg (docs/experiments/preview_diagnosis.py), but
that filter believes in persistent rails and rides 3x passive at ke -25 %. Here the feedback
state is the robust filter's plus the *high-passed* difference of the two filters' plant
states (one-pole, ``CORNER_HZ``): the robust filter at low frequency, where a spring-rate error
looks like a rail, the preview filter above. The rails ahead are the preview's, as built (2 Hz
washout).

Measured 2026-12-20 (A95 x / y mg, mean of 5 x 30 s; the comfort bound's in the ACTIVE_SHOE.md
table; the default controller in brackets):

- 2 Hz, corner rides of ride_10 at 0 kg: every corner 4.20-4.31 / 4.91-5.89 against passive
  6.24-13.55 / 7.25-9.54, strokes <= 0.93 mm: robust (the preview filter's state alone: 18.3 /
  20.5 in x at ke -25 %).
- 2 Hz rides, 0 / 800 / 1600 kg: ride_10 5.02 / 4.39, 3.97 / 5.12, 3.50 / 4.29 (worse in x than
  the default 3.92 / 3.93, 3.43 / 4.78, 3.26 / 3.98); ride_6 4.39 / 5.91, 3.06 / 5.30, 2.36 /
  3.53 (better: 5.33 / 6.75, 3.85 / 5.72, 2.88 / 4.00; x 1.54 / 1.31 / 1.23 of the bound, y
  1.54 / 0.97 / 1.24); ride_18 9.66 / 7.42, 7.84 / 11.50, 6.33 / 8.98 (better: x 2.10 / 2.09 /
  1.87 of the bound, was 2.54 / 2.36 / 2.12). The 1.5x count stays 2 of 9 (ride_6 800 / 1600
  kg instead of ride_10 0 / 800 kg).
- Corner frequency, ride_10 / ride_6 at 0 kg: 0.5 Hz 5.39 / 4.92, 4.11 / 5.55; 1 Hz 5.42 /
  4.75, 4.09 / 5.53; 4 Hz 4.40 / 4.10, 4.79 / 6.29. On ride_10 every blend is worse than
  either filter alone (robust 3.92, preview filter's 3.78 unwashed): the blended state mixes
  two models' estimates of the rollers and the car, which no single model predicts from.
- Blending the *commands* instead (two comfort MPCs, one on each filter's state, the force
  the robust one's plus the high-passed difference, 2 Hz; both filters and both controllers'
  Wd states fed the applied force -- fed their own, it diverges to 30 mg): corner rides of
  ride_10 at 0 kg 3.67-4.46 / 4.57-5.44 mg (<= 1.28 mm), robust too; rides at 0 kg ride_10
  4.95 / 4.14, ride_6 4.75 / 5.99, ride_18 10.89 / 11.10: no better than the state blend.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any

import numpy as np

from elevdesign.control.factory import actuator_model, preview_comfort_mpc
from elevdesign.model.plant import build_plant
from elevdesign.problem.bundled import bundled_problem_path
from elevdesign.problem.loader import load_problem
from elevdesign.studies.corner_rides import corner_ride_robustness
from elevdesign.studies.ride_protocol import run_rides


@dataclasses.dataclass
class BlendedFilter:
    """Plant state = robust filter's + high-pass(fine filter's - robust filter's); the rails
    the robust filter's. The batch interface of
    :class:`elevdesign.control.estimator.DisturbanceKalmanFilter` (``next_estimate``), the
    estimate laid out ``(x, w_robust, z_robust, z_fine, low-pass)``."""

    robust: Any
    fine: Any
    corner_hz: float
    sample_time_s: float

    def __post_init__(self) -> None:
        self.sensors = self.robust.sensors
        self.n_plant, self.n_rail = self.robust.n_plant, self.robust.n_rail
        self.alpha = 1 - np.exp(-2 * np.pi * self.corner_hz * self.sample_time_s)
        self.nr, self.nf = self.robust.A.shape[0], self.fine.A.shape[0]

    def reset(self) -> None:
        """Nothing to reset: the state travels in the estimate."""

    def next_estimate(self, z_prev: np.ndarray | None, y: np.ndarray, f_prev: np.ndarray
                      ) -> np.ndarray:
        """The blended estimate after measuring ``y`` (see the class)."""
        n, head = self.n_plant, self.n_plant + self.n_rail
        if z_prev is None:
            zr = self.robust.next_estimate(None, y, f_prev)
            zf = self.fine.next_estimate(None, y, f_prev)
            low = zf[..., :n] - zr[..., :n]
        else:
            zr = self.robust.next_estimate(z_prev[..., head:head + self.nr], y, f_prev)
            zf = self.fine.next_estimate(z_prev[..., head + self.nr:head + self.nr + self.nf],
                                         y, f_prev)
            low = z_prev[..., head + self.nr + self.nf:]
            low = low + self.alpha * ((zf[..., :n] - zr[..., :n]) - low)
        x = zf[..., :n] - low
        return np.concatenate([x, zr[..., n:head], zr, zf, low], axis=-1)


def main() -> None:
    ride, loads = sys.argv[1], [float(v) for v in sys.argv[2].split(",")]
    corner, what = float(sys.argv[3]), sys.argv[4]
    problem = load_problem(bundled_problem_path(), sys.argv[5:])
    T = problem.actuator.sample_time_s

    def design(plant: Any) -> Any:
        c = preview_comfort_mpc(problem, plant, ride)
        if corner >= 0:
            c = dataclasses.replace(c, estimator=BlendedFilter(c.estimator, c.rail_preview.filter,
                                                               corner, T))
        return c

    if what == "corners":
        res = corner_ride_robustness(problem, "blended", design, ride, loads, tolerance=0.25)
        for c in res.rides:
            print(f"{ride} {corner:g} Hz {c.load_kg:g} kg {c.corner}: x {c.a95_x_mg:.2f} "
                  f"(passive {c.passive_a95_x_mg:.2f}) y {c.a95_y_mg:.2f} (passive "
                  f"{c.passive_a95_y_mg:.2f}) mg, stroke {1e3 * c.peak_stroke_m:.2f} mm, force "
                  f"{c.peak_force_N:.0f} N", flush=True)
        return
    act = actuator_model(problem)
    for load in loads:
        plant = build_plant(problem, load, actuators=act.locations)
        _, (st,) = run_rides(problem, design(plant), ride, label="blended", loads_kg=[load],
                             plants=[plant])
        print(f"{ride} {corner:g} Hz {load:g} kg: A95 x {np.mean(st.a95_x_mg):.2f} y "
              f"{np.mean(st.a95_y_mg):.2f} mg, stroke {1e3 * max(st.peak_stroke_m):.2f} mm, "
              f"force {max(st.peak_force_N):.0f} N", flush=True)


if __name__ == "__main__":
    main()
