"""MPC of the active shoe: the law it claims, its constraints, its solvers."""

from __future__ import annotations

import numpy as np
import pytest

from elevdesign import ActuatorModel, build_plant, excitation_for, simulate_closed_loop
from elevdesign.control.mpc import MPCController, default_weights
from elevdesign.problem.choices import QP_SOLVERS
from elevdesign.problem.specs import MPCSpec

from .conftest import short_problem

XY1 = (("x", 1), ("y", 1))


def make_mpc(plant, act, *, stroke_limit_m=0.01, sample_time_s=1e-3, estimator=None,
             preview_delay_s=None, **settings):
    """The MPC on the default weights, [control.mpc] defaults except ``settings``."""
    return MPCController(plant, act, default_weights(), MPCSpec(**settings),
                         sample_time_s=sample_time_s, stroke_limit_m=stroke_limit_m,
                         estimator=estimator, preview_delay_s=preview_delay_s)


@pytest.fixture(scope="module")
def plant():
    return build_plant(short_problem(3.0), 0.0, actuators=XY1)


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_unconstrained_first_move_equals_lqr(plant, solver):
    # Acceptance: constraints inactive, long horizon: the first move equals the
    # infinite-horizon LQR (DARE) feedback to 1e-6 relative.
    act = ActuatorModel(XY1, force_limit_N=1e9, lag_s=0.002)
    mpc = make_mpc(plant, act, horizon=40, stroke_limit_m=1.0,
                        solver=solver)
    rng = np.random.default_rng(5)
    for _ in range(3):
        x0 = rng.standard_normal(mpc._A.shape[0]) * 1e-4
        plan, ok = mpc.solve(x0)
        assert ok
        lqr = -mpc.lqr_K @ x0
        np.testing.assert_allclose(plan[0], lqr, rtol=1e-6, atol=1e-9 * np.abs(lqr).max())


def _qp_reference(mpc: MPCController, x0: np.ndarray, **kw) -> np.ndarray:
    """The same QP solved independently with cvxpy + Clarabel."""
    import cvxpy as cp

    d = mpc.qp_data(x0, **kw)
    z = cp.Variable(d["h"].shape[0])
    prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(z, cp.psd_wrap(d["h"])) + d["g"] @ z),
                      [d["a"] @ z <= d["uba"], z >= d["lbx"], z <= d["ubx"]])
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert prob.status == "optimal"
    return mpc.forces_of(z.value)


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_every_solver_matches_a_reference_with_active_constraints(plant, solver):
    act = ActuatorModel(XY1, force_limit_N=300.0, lag_s=0.002)
    mpc = make_mpc(plant, act, horizon=20, stroke_limit_m=0.002,
                        solver=solver)
    x0 = np.zeros(mpc._A.shape[0])
    x0[:13] = 4 * np.r_[3e-3, -2e-3, 1e-3, 5e-4, -8e-4, 6e-3, 0, 0, 2e-3, -5e-3, 0, 0, 0]
    plan, ok = mpc.solve(x0)
    ref = _qp_reference(mpc, x0)
    assert ok
    assert np.abs(ref).max() >= 299.0          # the force limit is active
    np.testing.assert_allclose(plan, ref, atol=1e-3 * 300.0)   # 0.3 N on 300 N


def test_force_limit_holds_and_soft_stroke_limit_binds(plant):
    # Acceptance: the motor force never exceeds the limit; with a stroke limit the pulse
    # must violate (2 mm), the QP stays feasible (no failures) and the overshoot is known.
    problem = short_problem(3.0)
    exc = excitation_for(problem, "pulse_xy")
    act = ActuatorModel(XY1, force_limit_N=300.0, lag_s=0.002)
    mpc = make_mpc(plant, act, horizon=20, stroke_limit_m=0.002)
    res = simulate_closed_loop(plant, exc, mpc, actuator=act)
    for ax in "xy":
        assert np.abs(res.signal(f"motor_force_{ax}1_N")).max() <= 300.0 + 1e-9
        assert np.abs(res.signal(f"command_{ax}1_N")).max() <= 300.0 + 1e-9
    assert mpc.failures == 0
    stroke = max(np.abs(res.signal(f"delta_{ax}{i}_m")).max() for ax in "xy" for i in (1, 2, 3, 4))
    assert stroke > 0.002          # the limit binds: the rail alone pushes shoe 1 further
    timing = mpc.timing()
    assert timing["p99_s"] > 0 and timing["failures"] == 0
    assert len(mpc.solve_times_s) == exc.time_s.size


def test_kalman_filter_estimates_a_rail_offset_at_the_far_shoe(plant):
    # The car's sensors (accelerometers, gap sensors) through the steady-state filter: a
    # 5 mm rail step at shoe 4 is estimated within 15 % half a second later, on the right
    # rail; the leaky disturbance model then bleeds it slowly into the unobservable common
    # offset of all rails (time constant 1 s), so the estimate decays, as designed. This is
    # the persistent-rail tuning (not the default: with it the loop is not robust to the
    # spring rate, see test_loop_robustness); the default hardly believes in a rail offset.
    from elevdesign import simulate, step, time_grid
    from elevdesign.control.estimator import DisturbanceKalmanFilter
    from elevdesign.model.actuator import actuated_plant

    problem = short_problem(3.0)
    act = ActuatorModel(XY1, lag_s=0.002)
    kf = DisturbanceKalmanFilter(plant, act, rail_step_m=2e-4, rail_time_constant_s=1.0)
    assert kf.error_spectral_radius < 1.0
    t = time_grid(problem.simulation)
    exc = step(t, [4], "x", 0.005, 0.5)
    aug = actuated_plant(plant, act).select_outputs(list(kf.sensors))
    y = simulate(aug, exc, store_states=False).outputs[0, 0]
    kf.reset()
    est = np.array([kf.update(0, y[k], np.zeros(2))[1] for k in range(t.size)])
    i = list(plant.input_names).index("rail_x4_m")
    at_1s = est[999]
    assert at_1s[i] == pytest.approx(0.005, rel=0.15)
    assert np.abs(np.delete(at_1s, i)).max() < 0.2 * 0.005
    assert est[-1, i] < at_1s[i]        # the designed slow leak


def test_prediction_step_option(plant):
    # Move blocking: the horizon in time grows with the prediction step; a step shorter
    # than the controller's sample time is refused.
    from elevdesign.errors import ModelError

    act = ActuatorModel(XY1, force_limit_N=300.0, lag_s=0.002)
    mpc = make_mpc(plant, act, horizon=10, prediction_step_s=0.02)
    x0 = np.zeros(mpc._A.shape[0])
    x0[0] = 1e-3
    plan, ok = mpc.solve(x0)
    assert ok and plan.shape == (10, 2)
    with pytest.raises(ModelError, match="shorter than the sample time"):
        make_mpc(plant, act, prediction_step_s=1e-4)


def test_hpipm_sparse_form_drives_the_loop_like_the_condensed_qp(plant):
    # The sparse (multiple-shooting) QP for HPIPM is the same problem: in closed loop with the
    # stroke limit binding, its forces follow DAQP's within 1 N (solver tolerances), with no
    # failures; the force-rate limit (which couples stages) is refused there.
    from elevdesign.errors import ModelError

    problem = short_problem(1.2, ("scenarios.pulse_xy.start_s=0.2",))
    exc = excitation_for(problem, "pulse_xy")
    act = ActuatorModel(XY1, force_limit_N=300.0, lag_s=0.002)
    runs = {}
    for solver in ("daqp", "hpipm"):
        mpc = make_mpc(plant, act, horizon=20, stroke_limit_m=0.002,
                            solver=solver)
        runs[solver] = simulate_closed_loop(plant, exc, mpc, actuator=act, outputs=["x_m"])
        assert mpc.failures == 0
    f_d, f_h = (runs[s].signal("force_x1_N") for s in ("daqp", "hpipm"))
    assert np.abs(f_d).max() >= 299.0
    assert np.abs(f_d - f_h).max() < 1.0
    with pytest.raises(ModelError, match="force-rate limit"):
        make_mpc(plant, act, solver="hpipm", force_rate_limit_N_s=1e5)


@pytest.mark.parametrize("config", ["full_state", "kalman", "comfort", "preview"])
def test_vectorised_step_gives_the_forces_of_one_run_at_a_time(config):
    # A batch of runs where the force limit binds on some (pulses at shoe 1 and at the far
    # shoe) and not on others (a ride): the vectorised step (every run's unconstrained plan
    # at once, QPs only where a constraint binds) gives the forces, outputs and counts of
    # stepping one run at a time, to round-off (1e-12 relative).
    from elevdesign.control.factory import actuator_model, mpc_controller, sensor_model

    problem = short_problem(1.5)
    act = actuator_model(problem)
    model = build_plant(problem, 0.0, actuators=act.locations)
    car = build_plant(problem, 800.0, actuators=act.locations)
    runs = [excitation_for(problem, n) for n in ("pulse_xy", "ride_10", "pulse_xy_shoe4")]
    kw = {"full_state": {"estimator": "full_state", "cost": "displacement"},
          "kalman": {"estimator": "kalman", "cost": "displacement"},
          "comfort": {"estimator": "kalman", "cost": "comfort"},
          "preview": {"estimator": "kalman", "cost": "displacement",
                      "preview_delay_s": 0.1}}[config]
    out = {}
    for vectorised in (False, True):
        mpc = mpc_controller(problem, model, **kw)
        mpc.vectorised = vectorised
        res = simulate_closed_loop([car], runs, mpc, actuator=act,     # full state: ideal
                                   sensors=None if mpc.estimator is None
                                   else sensor_model(problem))
        out[vectorised] = (res.outputs, mpc.unconstrained_steps, mpc.failures,
                           mpc.max_unconstrained_force_N, len(mpc.solve_times_s))
        assert mpc.timing()["steps"] == mpc.run_steps == 3 * runs[0].time_s.size
    (a, free_a, fail_a, peak_a, n_a), (b, free_b, fail_b, peak_b, n_b) = out[False], out[True]
    assert np.abs(a - b).max() <= 1e-12 * np.abs(a).max()
    assert (free_a, fail_a) == (free_b, fail_b) and peak_b == pytest.approx(peak_a, rel=1e-12)
    steps = runs[0].time_s.size
    assert free_a < 3 * steps            # some steps of the batch needed the QP
    # the timed solves: every step of the first run, plus each QP of the others
    assert steps <= n_b < n_a == 3 * steps


def test_solve_statistics_cover_every_load_of_a_ride_protocol():
    # run_rides runs one batch per load, and the simulator resets the controller before each:
    # the statistics must still cover every load (placement decides from them whether a run
    # at a lower force limit would be the same run).
    from elevdesign.control.factory import actuator_model, mpc_controller
    from elevdesign.studies.ride_protocol import RideProtocol, run_rides

    problem = short_problem(2.0)
    act = actuator_model(problem)
    model = build_plant(problem, 0.0, actuators=act.locations)
    mpc = mpc_controller(problem, model, estimator="kalman", cost="comfort")
    protocol = RideProtocol(duration_s=2.0, realisations=2)
    result, _ = run_rides(problem, mpc, "ride_10", label="mpc", loads_kg=[0.0, 1600.0],
                          protocol=protocol)
    steps = result.time_s.size
    t = mpc.timing()
    assert t["steps"] == mpc.run_steps == 2 * 2 * steps
    assert t["timed_steps"] >= 2 * steps              # each load's batch: its first run
    mpc.reset()
    assert mpc.timing()["steps"] == 2 * 2 * steps     # a reset starts runs, not statistics
    mpc.reset_statistics()
    assert mpc.timing()["steps"] == 0
