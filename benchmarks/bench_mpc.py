"""Benchmark: per-step solve time of the active shoe's MPC, against do-mpc in the same run.

Run: ``python benchmarks/bench_mpc.py`` (do-mpc: ``pip install -e '.[bench]'``)

For horizons 20 and 40 at the default 1 ms sample time, our condensed QP (CasADi conic
interface) with every offered solver drives the paper car (nominal load, 28 states with the
motor lag) through the far-shoe pulse in closed loop; the solve time of every step is
recorded. The peer: the same linear MPC (same model, stage and terminal cost, force bounds,
soft stroke limits) in do-mpc with its default solver (IPOPT), timed on states taken from
our closed loop, with its first move compared against ours. Target: p99 under 0.2 ms at
horizon 20, and at least 100x faster than do-mpc, median to median.
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import numpy as np

from elevdesign import build_plant, excitation_for, load_problem, simulate_closed_loop
from elevdesign.control.factory import actuator_model, control_cost
from elevdesign.control.mpc import MPCController
from elevdesign.problem.bundled import bundled_problem_path
from elevdesign.problem.choices import QP_SOLVERS

N_PEER_STATES = 60


def _ours(problem, plant, act, cost, horizon, solver):
    settings = dataclasses.replace(problem.control.mpc, horizon=horizon, solver=solver)
    mpc = MPCController(plant, act, cost.output_weights, settings,
                        sample_time_s=problem.actuator.sample_time_s,
                        stroke_limit_m=cost.stroke_limit_m)
    exc = excitation_for(problem, "pulse_xy_shoe4")
    res = simulate_closed_loop(plant, exc, mpc, actuator=act, outputs=["x_m"], store_states=True)
    return mpc, res.states[0, 0]


def _do_mpc(mpc: MPCController, horizon: int, force_limit: float):
    """The same MPC in do-mpc (IPOPT). Returns a function state -> first move."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import do_mpc
    import casadi as ca

    A, B = mpc._A, mpc._B
    n, nu = B.shape
    model = do_mpc.model.Model("discrete")
    x = model.set_variable("_x", "x", shape=(n, 1))
    u = model.set_variable("_u", "u", shape=(nu, 1))
    model.set_rhs("x", ca.DM(A) @ x + ca.DM(B) @ u)
    model.setup()
    ctrl = do_mpc.controller.MPC(model)
    ctrl.settings.n_horizon = horizon
    ctrl.settings.t_step = mpc.sample_time_s
    ctrl.settings.store_full_solution = False
    ctrl.settings.supress_ipopt_output()
    Q, S, R, P = mpc._Q, mpc._S, mpc._R, mpc._P
    lterm = x.T @ ca.DM(Q) @ x + 2 * x.T @ ca.DM(S) @ u + u.T @ ca.DM(R) @ u
    ctrl.set_objective(lterm=lterm, mterm=x.T @ ca.DM(P) @ x)
    ctrl.set_rterm(u=0.0)
    ctrl.bounds["lower", "_u", "u"] = -force_limit * np.ones(nu)
    ctrl.bounds["upper", "_u", "u"] = force_limit * np.ones(nu)
    ctrl.scaling["_u", "u"] = force_limit
    Cd = ca.DM(mpc._Cd)
    ctrl.set_nl_cons("stroke_pos", Cd @ x, ub=mpc.stroke_limit_m, soft_constraint=True,
                     penalty_term_cons=mpc.stroke_penalty)
    ctrl.set_nl_cons("stroke_neg", -Cd @ x, ub=mpc.stroke_limit_m, soft_constraint=True,
                     penalty_term_cons=mpc.stroke_penalty)
    ctrl.setup()

    def first_move(state: np.ndarray) -> np.ndarray:
        ctrl.x0 = state.reshape(-1, 1)
        ctrl.set_initial_guess()
        return np.asarray(ctrl.make_step(state.reshape(-1, 1))).ravel()

    return first_move


def _stats(t: np.ndarray) -> str:
    return (f"median {np.median(t) * 1e3:.3f} ms, p99 {np.percentile(t, 99) * 1e3:.3f} ms, "
            f"max {t.max() * 1e3:.3f} ms")


def main() -> None:
    problem = load_problem(bundled_problem_path(), ["simulation.duration_s=2.0",
                                                    "scenarios.pulse_xy_shoe4.start_s=0.2"])
    act = actuator_model(problem)
    cost = control_cost(problem)
    plant = build_plant(problem, problem.load.nominal_kg, actuators=act.locations)
    try:
        import do_mpc  # noqa: F401
        have_peer = True
    except ImportError:
        have_peer = False
        print("do-mpc is not installed (pip install -e '.[bench]'): no peer ratio")
    for horizon in (20, 40):
        medians = {}
        for solver in QP_SOLVERS:
            mpc, states = _ours(problem, plant, act, cost, horizon, solver)
            t = np.asarray(mpc.solve_times_s)
            medians[solver] = float(np.median(t))
            print(f"horizon {horizon}, {solver:8s}: {t.size} closed-loop steps, {_stats(t)}, "
                  f"setup {mpc.setup_time_s * 1e3:.1f} ms, failures {mpc.failures}")
        if not have_peer:
            continue
        mpc, states = _ours(problem, plant, act, cost, horizon, "daqp")
        peer = _do_mpc(mpc, horizon, act.force_limit_N)
        picks = np.linspace(150, states.shape[0] - 1, N_PEER_STATES).astype(int)
        t_peer, diff, free = [], [], []
        for k in picks:
            t0 = time.perf_counter()
            f_peer = peer(states[k])
            t_peer.append(time.perf_counter() - t0)
            f_ours = mpc.solve(states[k])[0][0]
            diff.append(np.abs(f_peer - f_ours).max())
            free.append(np.abs(mpc._Cd @ states[k]).max() < 0.8 * mpc.stroke_limit_m)
        t_peer, diff, free = np.asarray(t_peer), np.asarray(diff), np.asarray(free)
        best = min(medians, key=medians.get)
        print(f"horizon {horizon}, do-mpc (IPOPT), {t_peer.size} states from our loop: "
              f"{_stats(t_peer)}")
        print(f"  first move vs ours: max difference {diff[free].max():.2g} N at the "
              f"{free.sum()} states whose stroke is below 80 % of the limit; "
              f"{diff[~free].max() if (~free).any() else 0:.2g} N at the {(~free).sum()} near or "
              "past it (do-mpc softens a constraint with one slack for the whole horizon, "
              "ours with one per check step)")
        print(f"horizon {horizon}: ratio do-mpc / ours ({best}) median to median = "
              f"{np.median(t_peer) / medians[best]:.0f}x (target >= 100x)")
    print("target: p99 < 0.2 ms at horizon 20")


if __name__ == "__main__":
    main()
