"""Experiment (not part of the tool): the perfect-information reference with less or more
information than a car could have.

Run: ``python docs/experiments/information_modes.py RIDE LOAD_KG MODE [PATH=VALUE ...]``
(10-60 s; the ride protocol, 5 x 30 s). The reference is
:func:`elevdesign.control.perfect_information.perfect_information_mpc` (the comfort MPC with
rail preview, designed at the load, fed the true state); MODE sets the rails it is handed:

- ``car``: what a car could know (every rail up to now, the bottom shoes' for the next L
  samples): the tool's reference, ``elevdesign compare --controllers ...,perfect_information``;
- ``now``: every rail up to now only, no preview (the walk's mean ahead);
- ``true``: every rail's true future over the L + 1 rows (the top shoes' too: clairvoyant
  over the preview's span, the walk beyond).

It prints the mean A95 x / y (mg), the peak stroke and force, and the mean comfort cost.
Measured 2026-12-21 (A95 x / y mg, comfort cost; the comfort bound's A95 in
docs/ACTIVE_SHOE.md): ride_6 0 kg car 2.81 / 5.11 (0.1435), now 5.31 / 6.97 (0.1596);
800 kg car 2.11 / 5.22 (0.1601), now 3.77 / 5.82 (0.1697); 1600 kg car 1.80 / 3.32
(0.1271), now 2.90 / 3.73 (0.1394) -- the realistic preview MPC: 5.33 / 6.75 (0.181), 3.85 /
5.72 (0.183), 2.88 / 4.00 (0.148): at 6 m/s its washed-out preview is worth about what no
preview is. ride_18 0 kg: car 8.91 / 11.67 (0.314), now 9.86 / 11.74 (0.330), true 7.07 /
9.84 (0.273), the relaxed comfort bound's cost 0.199: even the top shoes' true future over
0.26 s leaves the cost 1.37x the bound's. ride_10 0 kg true: 3.13 / 3.62.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from elevdesign.control.factory import actuator_model, comfort_cost, preview_comfort_mpc
from elevdesign.control.perfect_information import KnownRails, perfect_information_mpc
from elevdesign.model.plant import build_plant
from elevdesign.model.sensors import SensorModel
from elevdesign.problem.bundled import bundled_problem_path
from elevdesign.problem.loader import load_problem
from elevdesign.studies.ride_protocol import RideProtocol, run_rides

MODES = ("car", "now", "true")


class _Rails(KnownRails):
    """:class:`KnownRails` with the bottom shoes' preview removed (``now``) or every rail's
    future given (``true``)."""

    mode: str = "car"

    def rails_ahead(self, state, y, f_prev):
        k = state["count"]
        out = super().rails_ahead(state, y, f_prev)
        n_runs = out.shape[0]
        true = self._padded[:n_runs, k:k + self.lag + 1]
        if self.mode == "true":
            return true.copy()
        if self.mode == "now":
            return (self.decay ** np.arange(self.lag + 1))[None, :, None] * true[:, :1]
        return out


def main() -> None:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    ride, load, mode, overrides = args[0], float(args[1]), args[2], args[3:]
    if mode not in MODES:
        raise SystemExit(f"MODE {mode!r}: one of {MODES}")
    problem = load_problem(bundled_problem_path(), overrides)
    act = actuator_model(problem)
    plant = build_plant(problem, load, actuators=act.locations)
    runs = RideProtocol.of(problem).excitations(problem, ride)
    ref = perfect_information_mpc(preview_comfort_mpc(problem, plant, ride), plant, act, runs)
    known = ref.rail_preview
    rails = _Rails(rail_names=known.rail_names, rails_m=known.rails_m, lag=known.lag,
                   decay=known.decay, source=known.source)
    rails.mode = mode
    ref.rail_preview = rails
    t = time.perf_counter()
    _, (st,) = run_rides(problem, ref, ride, label=mode, loads_kg=[load], plants=[plant],
                         sensors=SensorModel(), costs={"comfort": comfort_cost(problem)})
    print(f"{ride} {load:g} kg {mode}: A95 x {np.mean(st.a95_x_mg):.2f} y "
          f"{np.mean(st.a95_y_mg):.2f} mg, stroke {1e3 * max(st.peak_stroke_m):.2f} mm, force "
          f"{max(st.peak_force_N):.0f} N, comfort cost {np.mean(st.costs['comfort']):.4g} "
          f"({time.perf_counter() - t:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
