"""Experiment (not part of the tool): where the comfort MPC with rail preview loses to the bound.

Run: ``python docs/experiments/preview_diagnosis.py RIDE LOAD_KG MODE [PATH=VALUE ...]``
(about 30-60 s; MODE below; the optional overrides are the problem file's, e.g.
``sensors.acceleration_bias_m_s2=0``). Add ``--preview-state`` to feed the MPC the preview
filter's own state estimate instead of the robust filter's.

The controller is :func:`elevdesign.control.factory.preview_comfort_mpc` designed at the load;
the ride protocol (5 x 30 s, the problem's sensors). MODE replaces what its rail preview hands
the MPC with knowledge no car has, one piece at a time:

- ``est``: nothing replaced (the controller as built);
- ``truebottom``: the bottom shoes' rails ahead (rows j < L) are the true ones;
- ``truetop``: ... and every rail now is the true one (decaying as the walk beyond);
- ``true``: every rail at every row is the true one (the top shoes' future too: clairvoyant).

It prints the A95 (mean over the realisations, mg), the peak stroke and force, and the
preview's rail error (RMS at rows 0, L/2, L-1, L, and the error / rail amplitude ratio of the
row-0 estimate per rail at 0.3-16 Hz, Welch; the error is of the unwashed rails). Measured
2026-12-20 on ride_10 without the washout (``control.mpc.preview_washout_hz=0``; x / y mg):
0 kg est 4.86 / 4.32, truebottom 4.78 / 4.25, truetop 4.79 / 4.51, true 4.10 / 3.86;
800 kg est 4.17 / 4.94, truebottom 4.15 / 4.94, truetop 3.78 / 4.91; bottom-rail error 3-4 %
of the rail at 1-8 Hz, the top rails' filtered error 6 % at 1 Hz rising to 50 % at 8 Hz;
``--preview-state`` est 3.78 / 4.06 at 0 kg, 3.42 / 4.12 at 1600 kg (docs/ACTIVE_SHOE.md).
With the default 1 Hz washout, est: 3.69 / 3.69 at 0 kg.

Measured 2026-12-20 (later) on ride_18 at 0 kg, the default 2 Hz washout (the comfort bound's
A95 there: 4.59 / 6.36 mg): est 11.68 / 8.58 (2.54x / 1.35x the bound); true 10.55 / 11.99
(clairvoyant rails *worse* in y than the washed estimate: the washout does not touch the true
rails); ``--preview-state`` est **7.75 / 6.81** (1.69x / 1.07x), true 7.05 / 9.86. Unwashed:
est 11.84 / 11.28. ``control.mpc.horizon=100`` gives the horizon-20 numbers to 0.01 mg (est
and true): the force limit does not bind inside the QP often enough for the horizon to matter,
so the gap at 18 m/s is neither the preview (clairvoyant rails through this MPC stay 2.3x in
x) nor the horizon, but the feedback's state estimate -- the robust filter, which believes in
no rail, against the preview filter's state, which is fragile: with it the corner rides of
ride_10 at 0 kg (``elevdesign.studies.corner_rides``, ke/ce +/-25 %, 10 s) reach 18.3 / 20.5
mg in x against passive 6.2 / 7.0 at ke -25 % (nominal 4.28 against 10.20).
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
from scipy.signal import welch

from elevdesign.control.factory import actuator_model, mpc_controller, rail_preview
from elevdesign.control.rail_preview import RailPreview
from elevdesign.model.car_model import RAIL_INPUTS
from elevdesign.model.plant import build_plant
from elevdesign.problem.bundled import bundled_problem_path
from elevdesign.problem.loader import load_problem
from elevdesign.studies.ride_protocol import RideProtocol, run_rides

MODES = ("est", "truebottom", "truetop", "true")


def main() -> None:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    ride, load, mode, overrides = args[0], float(args[1]), args[2], args[3:]
    if mode not in MODES:
        raise SystemExit(f"MODE {mode!r}: one of {MODES}")
    problem = load_problem(bundled_problem_path(), overrides)
    act = actuator_model(problem)
    protocol = RideProtocol.of(problem)
    excitations = protocol.excitations(problem, ride)
    plant = build_plant(problem, load, actuators=act.locations)
    base = rail_preview(problem, plant, ride)
    cols = [RAIL_INPUTS.index(n) for n in base.rail_names]
    truth = np.stack([e.rail_m[:, cols] for e in excitations])          # runs, samples, rails
    lag = base.lag
    padded = np.concatenate([truth, np.repeat(truth[:, -1:], lag + 2, axis=1)], axis=1)
    errors: list[np.ndarray] = []

    class Replaced(RailPreview):
        def rails_ahead(self, state, y, f_prev):
            k = state["count"]
            est = super().rails_ahead(state, y, f_prev)
            tru = padded[:est.shape[0], k:k + lag + 1]
            errors.append((est - tru)[:, [0, lag // 2, lag - 1, lag]])
            if mode == "true":
                return tru
            out = est.copy()
            if mode == "truetop":
                out = (self.decay ** np.arange(lag + 1))[None, :, None] * tru[:, :1]
            out[:, :lag, self._bottom] = tru[:, :lag, self._bottom]
            return est if mode == "est" else out

    preview = Replaced(**{f.name: getattr(base, f.name) for f in dataclasses.fields(RailPreview)
                          if f.init})
    ctrl = mpc_controller(problem, plant, estimator="kalman", disturbance_model=True,
                          cost="comfort", preview=preview)
    if "--preview-state" in sys.argv:
        ctrl = dataclasses.replace(ctrl, estimator=preview.filter)
    _, (st,) = run_rides(problem, ctrl, ride, label=mode, loads_kg=[load], plants=[plant])
    print(f"{ride} {load:g} kg {mode}: A95 x {np.mean(st.a95_x_mg):.2f} y "
          f"{np.mean(st.a95_y_mg):.2f} mg, stroke {1e3 * max(st.peak_stroke_m):.2f} mm, force "
          f"{max(st.peak_force_N):.0f} N")
    err = np.stack(errors[1000:], axis=1)            # runs, samples, 4 rows, rails (1 s on)
    for i, row in enumerate((0, lag // 2, lag - 1, lag)):
        print(f"row {row}: error RMS um", np.round(1e6 * np.sqrt((err[:, :, i] ** 2).mean(
            axis=(0, 1))), 1))
    for c, name in enumerate(base.rail_names):
        f, pe = welch(err[:, :, 0, c], fs=1 / problem.actuator.sample_time_s, nperseg=4096)
        _, pt = welch(truth[:, 1000:, c], fs=1 / problem.actuator.sample_time_s, nperseg=4096)
        ratio = np.sqrt(pe.mean(0) / pt.mean(0))
        print(name, " ".join(f"{fr:g} Hz {ratio[np.argmin(abs(f - fr))]:.2f}"
                             for fr in (0.3, 1, 2, 4, 8, 16)))


if __name__ == "__main__":
    main()
