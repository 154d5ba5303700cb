"""Experiment (not part of the tool): what rail preview could buy the comfort controller.

Run: ``python docs/experiments/preview_comfort.py [RIDE] [--scheduled]`` (about 30 s per ride).

2026-12-20: the comfort MPC with rail preview is now built (``mpc_comfort_preview``,
:mod:`elevdesign.control.rail_preview`); ``preview_diagnosis.py`` takes it apart, and
docs/ACTIVE_SHOE.md has what it rides and why it is not robust. This script's LQG + preview is
kept as the independent second method (the same preview law by another route).

The comfort bound of ``elevdesign compare`` is clairvoyant: it knows the whole rail. A causal
controller cannot, but on a car the bottom shoes (2, 4) meet the rail the top shoes (1, 3) met
``(a + b) / v`` earlier (0.46 s at 10 m/s). This script measures, on the ride protocol
(5 x 30 s, realistic sensors), the comfort LQG plus the exact LQ preview feedforward of the
bottom shoes' rail (``u = -K z - sum_j M^-1 B' (A - B K)'^j P G w_bottom(k + j)``, j < lag;
Tomizuka's preview law, the infinite-horizon optimum for a rail known ``lag`` steps ahead),
the preview taken from a second Kalman filter that believes in persistent rail offsets
(2e-4 m per sample, 1 s) and is used only for the top shoes' rail history, never for the
feedback (the robust filter's job, see docs/ACTIVE_SHOE.md "Robust filter").
``--scheduled`` designs the law at each load (an elevator weighs its load) instead of 0 kg.

Measured 2026-12-18 (ride_10, A95 x / y in mg at 0 / 800 / 1600 kg; comfort bound 3.27 /
3.21, 2.47 / 4.52, 2.13 / 3.24; comfort MPC without preview 5.17 / 4.31, 4.20 / 4.81,
3.79 / 4.24): nominal design 4.47 / 2.56, 4.38 / 3.00, 4.29 / 14.87; scheduled 4.47 / 2.56,
3.71 / 3.58, 3.05 / 5.24 (x within 1.37-1.50x of the bound; y at 1600 kg worse than without
preview: not understood yet). With ideal knowledge instead (true state, true rails of the
bottom shoes 0.46 s ahead): 3.68 / 4.10 at 0 kg (1.13 / 1.28x); with every rail known 2 s
ahead: 3.33 / 3.35, the bound to within the force limit's clipping -- the check that the
preview law and the clairvoyant bound agree. With the true state and every rail known up to
now only (no preview): 5.2-5.3 / 5.1 at 0 kg -- no causal controller without preview reaches
1.5x of this bound in x on this ride. The same preview law designed at each load with the
true bottom rails 0.46 s ahead: 3.68 / 4.10, 3.34 / 4.81, 3.05 / 3.79 (x 1.13 / 1.35 / 1.43x,
y 1.28 / 1.06 / 1.17x): the preview is enough, the estimate is what is missing.

The preview filter's tuning moves the result a lot and not monotonically (scheduled design;
A95 x / y mg, the comfort cost, the peak stroke; the bound's cost is about 0.10-0.14):
1600 kg: 2e-4 m -> 3.05 / 5.24; 5e-5 -> 1.92 / 2.33 (cost 0.48, stroke 2.4 mm);
2e-5 -> 3.51 / 3.85 (0.21, 1.3 mm); 1e-5 -> 3.42 / 3.93 (0.18); 1e-3 -> 7.10 / 7.51;
0 kg: 5e-5 -> 2.88 / 4.31 (0.37); 1e-4 -> 2.81 / 2.30 (1.08, 3.7 mm); 800 kg: 5e-5 ->
2.31 / 4.90 (0.39); 1e-4 -> 2.24 / 2.70 (1.05, 3.6 mm). Where the A95 falls below the
bound's, the comfort cost is 3-10x the bound's: the feedforward of a mis-estimated rail moves
the car against the rail (more stroke, well within the 10 mm limit), which the comfort cost's
stroke weight prices and the A95 does not. Not shown: that these loops are robust (the
preview path feeds the estimate back through the car; no linear-form analysis done).

Scheduled design, preview filter 1e-4 m: ride_10 2.81 / 2.30, 2.24 / 2.70, 1.90 / 2.27 mg
(every A95 below the bound's; comfort cost 1.05-1.24, 10x the bound's). ride_18 (0.26 s of
preview; comfort MPC without preview 13.68 / 14.31, 9.46 / 12.51, 7.48 / 10.05 mg; its bound
about 4.6 / 6.4, 3.75 / 10.9, 3.38 / 6.84): 2e-5 m -> 7.63 / 9.12, 4.99 / 7.88, 3.90 / 5.14
(x 1.66 / 1.33 / 1.15x); 5e-5 -> 9.01 / 8.99, 4.93 / 6.90, 3.81 / 4.97; 2e-4 -> 19.03 /
14.53, 12.05 / 11.76, 7.52 / 9.34 (worse than without preview). The best filter tuning
depends on the ride: a preview filter is not yet a default anyone should ship.
"""

from __future__ import annotations

import sys

import numpy as np

from elevdesign.analysis.ride_quality import ride_quality
from elevdesign.control.estimator import DisturbanceKalmanFilter
from elevdesign.control.factory import actuator_model, comfort_cost, lqg_controller
from elevdesign.model.plant import build_plant
from elevdesign.problem.bundled import bundled_problem_path
from elevdesign.problem.loader import load_problem
from elevdesign.studies.ride_protocol import RideProtocol, run_rides


class PreviewComfortLQG:
    """Comfort LQG on the robust filter's estimate plus the LQ preview feedforward of the
    bottom shoes' rail, from a persistent-rail filter's top-shoe estimates."""

    def __init__(self, problem, model, lag: int, rail_step_m: float = 2e-4,
                 rail_time_constant_s: float = 1.0) -> None:
        act = actuator_model(problem)
        self.base = lqg_controller(problem, model, cost="comfort")
        d = self.base.design
        wm = d.model
        B, A, P, K = wm.B[:, d.force_columns], wm.A, d.riccati, d.gain
        cost = comfort_cost(problem)
        _, _, R = wm.quadratic_cost(cost.output_weights, cost.force_weight)
        rails = [wm.plant.input_names[k] for k in wm.plant.rail_input_indices]
        self.bottom = [i for i, n in enumerate(rails) if n[-3] in "24"]
        self.top_of = [rails.index(f"{rails[i][:-3]}{int(rails[i][-3]) - 1}_m")
                       for i in self.bottom]
        G = wm.B[:, wm.plant.rail_input_indices][:, self.bottom]
        acl, M = A - B @ K, R + B.T @ P @ B
        self.F = np.empty((lag, B.shape[1], len(self.bottom)))
        v = P @ G
        for j in range(lag):
            self.F[j] = np.linalg.solve(M, B.T @ v)
            v = acl.T @ v
        self.lag = lag
        self.rail_filter = DisturbanceKalmanFilter(model, act,
                                                   sample_time_s=problem.actuator.sample_time_s,
                                                   rail_step_m=rail_step_m,
                                                   rail_time_constant_s=rail_time_constant_s)
        self.limit = act.force_limit_N
        self.sample_time_s = problem.actuator.sample_time_s
        self.force_names = self.base.force_names
        self.measurement_names = self.base.measurement_names

    def reset(self) -> None:
        self.z = self.zr = self.ring = self.f = self.xw = None
        self.k = 0

    def step(self, m: np.ndarray) -> np.ndarray:
        m = np.atleast_2d(m)
        d = self.base.design
        wm, n, lag = d.model, d.model.n_plant, self.lag
        if self.f is None:
            self.f = np.zeros((m.shape[0], len(self.force_names)))
            self.xw = np.zeros((m.shape[0], wm.n_states - n))
        self.z = self.base.estimator.next_estimate(self.z, m, self.f)
        x = self.z[:, :self.base.estimator.n_plant]
        self.zr = self.rail_filter.next_estimate(self.zr, m, self.f)
        w = self.zr[:, self.rail_filter.n_plant:]
        if self.ring is None:
            self.ring = np.zeros((m.shape[0], lag + 1, w.shape[1]))
        now = self.k
        self.ring[:, now % (lag + 1)] = w
        # the bottom rail at k + j: its estimate now plus the change the top shoe has met
        src = np.maximum(now - lag + np.arange(lag), 0) % (lag + 1)
        base = self.ring[:, max(now - lag, 0) % (lag + 1)][:, None, self.top_of]
        seq = w[:, None, self.bottom] + self.ring[:, src][:, :, self.top_of] - base
        u = -np.hstack([x, self.xw]) @ d.gain.T - np.einsum("jfb,rjb->rf", self.F, seq)
        u = np.clip(u, -self.limit, self.limit)
        inputs = np.zeros((m.shape[0], wm.B.shape[1]))
        inputs[:, d.force_columns] = u
        self.xw = self.xw @ wm.A[n:, n:].T + x @ wm.A[n:, :n].T + inputs @ wm.B[n:].T
        self.f, self.k = u, self.k + 1
        return u


def main() -> None:
    ride = next((a for a in sys.argv[1:] if not a.startswith("--")), "ride_10")
    scheduled = "--scheduled" in sys.argv
    problem = load_problem(bundled_problem_path())
    act = actuator_model(problem)
    lag = int(round(problem.preview_delay_s(ride) / problem.actuator.sample_time_s))
    protocol = RideProtocol.of(problem)
    nominal = build_plant(problem, problem.load.nominal_kg, actuators=act.locations)
    for load in (0.0, 800.0, 1600.0):
        plant = build_plant(problem, load, actuators=act.locations)
        ctrl = PreviewComfortLQG(problem, plant if scheduled else nominal, lag)
        res, _ = run_rides(problem, ctrl, ride, label="preview", loads_kg=[load],
                           protocol=protocol, plants=[plant], actuator=act)
        dt = float(res.time_s[1] - res.time_s[0])
        a95 = np.mean([[ride_quality(res.signal(f"acc_floor_{ax}_m_s2", 0, s), dt)
                        .a95_peak_to_peak_mg for ax in "xy"]
                       for s in range(protocol.realisations)], axis=0)
        print(f"{ride} at {load:g} kg ({'scheduled' if scheduled else 'nominal'} design): "
              f"A95 x {a95[0]:.2f} mg, y {a95[1]:.2f} mg", flush=True)


if __name__ == "__main__":
    main()
