"""Ride comfort as a control cost: the Wd filter as controller states, the comfort bound, the
comfort LQG and MPC, the robust Riccati solver, and the one ride-evaluation protocol."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from scipy import signal as sps

from elevdesign import build_plant, excitation_for, load_problem
from elevdesign.analysis.ride_quality import ride_quality, wd_filter, wd_filter_sections, wd_gain
from elevdesign.control.clairvoyant import clairvoyant_bound
from elevdesign.control.comfort import wd_discrete_state_space, weighted_model
from elevdesign.control.factory import (
    actuator_model,
    comfort_cost,
    control_cost,
    lqg_controller,
    mpc_controller,
    passive_controller,
    pd_controller,
    sensor_model,
)
from elevdesign.control.linear_map import closed_loop_matrix, linear_controller
from elevdesign.control.riccati import dare_residual, solve_dare
from elevdesign.errors import ModelError, ProblemError
from elevdesign.model.actuator import actuated_plant
from elevdesign.sim.closed_loop import simulate_closed_loop
from elevdesign.studies.ride_protocol import RideProtocol, run_rides

from .conftest import PAPER


@pytest.fixture(scope="module")
def short_ride():
    """The paper problem cut to 3 s, and its 10 m/s ride."""
    problem = load_problem(PAPER, ["simulation.duration_s=3.0"])
    return problem, excitation_for(problem, "ride_10")


def test_controller_wd_filter_is_the_metric_filter():
    # Acceptance: the Wd filter in the controller's model matches the metric's filter to
    # 0.1 dB over 0.5-80 Hz (it is the same discrete filter: 1e-6 dB), and from rest gives
    # the same output sample by sample.
    dt = 1e-3
    A, B, C, D = wd_discrete_state_space(dt)
    f = np.geomspace(0.5, 80.0, 300)
    w = 2 * np.pi * f * dt
    H = np.array([(C @ np.linalg.solve(np.exp(1j * wk) * np.eye(A.shape[0]) - A, B))[0, 0]
                  + D[0, 0] for wk in w])
    _, H_metric = sps.sosfreqz(wd_filter_sections(dt), worN=w)
    gap_db = np.abs(20 * np.log10(np.abs(H) / np.abs(H_metric)))
    assert gap_db.max() < 1e-6
    # against the ISO 2631-1 formula itself: the bilinear transform's frequency warping only
    # (0.3 dB at 80 Hz, 1 kHz sampling; < 0.02 dB up to 20 Hz)
    analog = np.abs(20 * np.log10(np.abs(H) / wd_gain(f)))
    assert analog[f <= 20].max() < 0.02 and analog.max() < 0.35
    u = np.random.default_rng(3).standard_normal(5000)
    x, y = np.zeros(A.shape[0]), np.empty_like(u)
    for k, uk in enumerate(u):
        y[k] = C[0] @ x + D[0, 0] * uk
        x = A @ x + B[:, 0] * uk
    ref = wd_filter(u, dt)
    assert np.abs(y - ref).max() < 1e-9 * np.abs(ref).max()
    # the balanced realisation keeps the states of the output's size (a canonical form's
    # high-pass states run ~1e5 x larger and break the bound's QP)
    assert np.linalg.cond(A) < 100


def test_weighted_output_of_a_simulation_is_the_metric_of_its_acceleration(short_ride, paper):
    problem, exc = short_ride
    act = actuator_model(problem)
    plant = build_plant(problem, 800.0, actuators=act.locations)
    res = simulate_closed_loop(plant, exc, pd_controller(problem), actuator=act)
    model = actuated_plant(plant, act)
    wm = weighted_model(model, 1e-3, ["wd_acc_floor_x_m_s2"])
    Cw, Dw = wm.rows(["wd_acc_floor_x_m_s2"])
    # rebuild the weighted acceleration from the simulated states and inputs of the model
    sim = simulate_closed_loop(plant, exc, pd_controller(problem), actuator=act,
                               store_states=True)
    z = np.zeros(wm.n_states)
    out = np.empty(exc.time_s.size)
    X, U = sim.states[0, 0], sim.inputs[0, 0]
    for k in range(exc.time_s.size):
        z[:wm.n_plant] = X[k]
        out[k] = Cw[0] @ z + Dw[0] @ U[k]
        z[wm.n_plant:] = wm.filter_step(z[wm.n_plant:], X[k], U[k])
    ref = wd_filter(res.signal("acc_floor_x_m_s2"), 1e-3)
    assert np.abs(out - ref).max() < 1e-8 * np.abs(ref).max()
    with pytest.raises(ModelError, match="no Wd filter"):
        wm.rows(["wd_acc_floor_y_m_s2"])


def test_comfort_bound_riccati_equals_the_qp_and_replays_its_cost(short_ride):
    # Two independent methods for the same optimum (the unconstrained optimum keeps every
    # constraint on this ride); the replayed forces give the bound's cost back.
    problem, exc = short_ride
    act = actuator_model(problem)
    plant = build_plant(problem, 0.0, actuators=act.locations)
    cost = comfort_cost(problem)
    ric = clairvoyant_bound(plant, act, exc, cost, 1e-3, method="riccati")
    qp = clairvoyant_bound(plant, act, exc, cost, 1e-3, method="qp")
    assert ric.method == "riccati" and qp.method == "qp"
    assert ric.cost == pytest.approx(qp.cost, rel=1e-7)
    np.testing.assert_allclose(ric.forces_N, qp.forces_N, atol=1e-3 * np.abs(qp.forces_N).max())
    res = simulate_closed_loop(plant, exc, ric.controller(), actuator=act,
                               outputs=list(cost.simulated_outputs))
    assert cost.evaluate(res).total == pytest.approx(ric.cost, rel=1e-8)
    # the displacement cost too (its own weights, the same sweep)
    disp = control_cost(problem)
    assert clairvoyant_bound(plant, act, exc, disp, 1e-3, method="riccati").cost == \
        pytest.approx(clairvoyant_bound(plant, act, exc, disp, 1e-3, method="qp").cost, rel=1e-7)


def test_riccati_bound_refuses_when_a_constraint_binds(paper):
    problem = load_problem(PAPER, ["simulation.duration_s=1.5"])
    act = actuator_model(problem)
    plant = build_plant(problem, 0.0, actuators=act.locations)
    exc = excitation_for(problem, "pulse_xy")                 # 1 cm at shoe 1: force-limited
    cost = comfort_cost(problem)
    with pytest.raises(ModelError, match="breaks a constraint"):
        clairvoyant_bound(plant, act, exc, cost, 1e-3, method="riccati")
    auto = clairvoyant_bound(plant, act, exc, cost, 1e-3)
    assert auto.method == "qp" and np.abs(auto.forces_N).max() <= act.force_limit_N + 1e-9


def test_no_controller_beats_the_comfort_bound(short_ride):
    # Acceptance: on every run, every causal controller's comfort cost >= the comfort bound.
    problem, exc = short_ride
    act = actuator_model(problem)
    plant = build_plant(problem, 800.0, actuators=act.locations)
    model = build_plant(problem, problem.load.nominal_kg, actuators=act.locations)
    cost = comfort_cost(problem)
    bound = clairvoyant_bound(plant, act, exc, cost, 1e-3).cost
    disp_bound = clairvoyant_bound(plant, act, exc, control_cost(problem), 1e-3)
    controllers = {"passive": passive_controller(problem), "pd": pd_controller(problem),
                   "lqg": lqg_controller(problem, model),
                   "mpc": mpc_controller(problem, model, cost="comfort"),
                   "displacement bound": disp_bound.controller()}
    costs = {}
    for name, ctrl in controllers.items():
        res = simulate_closed_loop(plant, exc, ctrl, actuator=act, sensors=sensor_model(problem))
        costs[name] = cost.evaluate(res).total
        assert costs[name] >= bound * (1 - 1e-9), name
    # and the comfort controllers do what they are for: lower comfort cost than passive
    assert costs["lqg"] < costs["passive"] and costs["mpc"] < costs["passive"]


def test_comfort_mpc_first_move_is_the_comfort_lqg_move_when_nothing_binds(paper):
    # With no constraint active, the MPC's terminal cost (the DARE of the same stage cost)
    # makes its first move the infinite-horizon optimum: the comfort LQG's.
    act = actuator_model(paper)
    plant = build_plant(paper, 0.0, actuators=act.locations)
    mpc = mpc_controller(paper, plant, estimator="full_state", cost="comfort")
    lqg = lqg_controller(paper, plant, estimator="full_state")
    rng = np.random.default_rng(0)
    z = rng.standard_normal(mpc._weighted.n_states) * 1e-6
    plan, ok = mpc.solve(z)
    assert ok and mpc.unconstrained_steps == 1            # nothing bound: no solver call
    np.testing.assert_allclose(plan[0], -lqg.design.gain @ z, rtol=1e-6,
                               atol=1e-9 * np.abs(plan[0]).max())


def test_unconstrained_shortcut_is_the_qp_solution(paper):
    # The pre-inverted unconstrained minimiser is taken only when it keeps every constraint;
    # then the QP solver returns the same plan.
    act = actuator_model(paper)
    plant = build_plant(paper, 0.0, actuators=act.locations)
    mpc = mpc_controller(paper, plant, estimator="full_state", cost="displacement")
    rng = np.random.default_rng(1)
    for scale in (1e-5, 1e-3):                           # small: nothing binds; large: limits
        x = rng.standard_normal(mpc._weighted.n_states) * scale
        before = mpc.unconstrained_steps
        plan, ok = mpc.solve(x)
        d = mpc.qp_data(x)
        z = np.asarray(mpc._qp_fn(d["g"], d["uba"], np.zeros(d["g"].size))).ravel()
        assert ok
        np.testing.assert_allclose(plan, mpc.forces_of(z), atol=1e-5 * 300)
        took = mpc.unconstrained_steps - before
        assert took == (1 if scale == 1e-5 else 0)


def test_comfort_lqg_is_stable_over_the_load_envelope(paper):
    # The sampled closed loop (plant at each load, Kalman filter and gain at the nominal
    # load, the controller's Wd filter, one-sample force hold) as one linear map
    # (control.linear_map, checked against the simulator in test_loop_robustness): its
    # spectral radius < 1 at every load. An acceleration-only cost (no stroke weight) is
    # not: it goes unstable once the car is heavier than the design (shown below).
    def radii(problem, loads):
        act = actuator_model(problem)
        lin = linear_controller(lqg_controller(problem, build_plant(problem, 0.0,
                                                                    actuators=act.locations)))
        return [float(np.abs(np.linalg.eigvals(closed_loop_matrix(
            build_plant(problem, load, actuators=act.locations), act, lin))).max())
            for load in loads]

    for load, rho in zip((0.0, 800.0, 1600.0), radii(paper, (0.0, 800.0, 1600.0)), strict=True):
        assert rho < 1.0, load
    soft = load_problem(PAPER, ["control.mpc.comfort_stroke_weight=0"])
    light, heavy = radii(soft, (0.0, 800.0))
    assert light < 1.0 < heavy


def test_robust_dare_solves_where_the_schur_method_fails(paper):
    # scipy's generalised-Schur reordering fails on the Kalman filter of the car at 400 kg;
    # the doubling fallback gives the stabilising solution (residual and stability checked).
    from elevdesign.control.estimator import DisturbanceKalmanFilter

    act = actuator_model(paper)
    kf = DisturbanceKalmanFilter(build_plant(paper, 400.0, actuators=act.locations), act)
    assert kf.error_spectral_radius < 1.0
    rng = np.random.default_rng(2)
    A = rng.standard_normal((6, 6))
    A *= 0.97 / np.abs(np.linalg.eigvals(A)).max()
    B = rng.standard_normal((6, 2))
    Q, R = np.eye(6), np.eye(2)
    X_ref = scipy.linalg.solve_discrete_are(A, B, Q, R)
    from elevdesign.control.riccati import _doubling

    X = _doubling(A, B @ B.T, Q)
    np.testing.assert_allclose(X, X_ref, rtol=1e-9)
    assert dare_residual(A, B, Q, R, solve_dare(A, B, Q, R)) < 1e-12
    with pytest.raises(ModelError, match="no stabilising solution"):
        solve_dare(np.diag([2.0, 0.5]), np.array([[0.0], [1.0]]), np.eye(2), np.eye(1))


def test_ride_protocol_seeds_spreads_and_refusals(paper):
    protocol = RideProtocol(duration_s=2.0, realisations=3)
    assert protocol.seeds(paper, "ride_10") == (1, 2, 3) and not protocol.full_length
    assert "SHORT" in protocol.describe() and RideProtocol.of(paper).full_length
    res, stats = run_rides(paper, passive_controller(paper), "ride_10", label="passive",
                           loads_kg=[0.0, 1600.0], protocol=protocol)
    assert res.scenario_names == ("ride_10@1", "ride_10@2", "ride_10@3")
    assert [s.load_kg for s in stats] == [0.0, 1600.0]
    for c, st in enumerate(stats):
        for j in range(3):
            rq = ride_quality(res.signal("acc_floor_x_m_s2", c, j), 1e-3)
            assert st.a95_x_mg[j] == rq.a95_peak_to_peak_mg
        sp = st.spread("a95_x_mg")
        assert sp.mean == pytest.approx(np.mean(st.a95_x_mg)) and sp.worst == max(st.a95_x_mg)
        assert sp.std == pytest.approx(np.std(st.a95_x_mg, ddof=1))
    assert len(set(stats[0].a95_x_mg)) == 3               # three different rails
    with pytest.raises(ModelError, match="ride scenarios"):
        protocol.seeds(paper, "pulse_xy")
    with pytest.raises(ProblemError, match=r"ride_evaluation\.duration_s"):
        load_problem(PAPER, ["ride_evaluation.duration_s=10"])


def test_reproduce_and_compare_report_the_same_ride_a95(paper):
    # Acceptance: one protocol, the same figure in both commands -- on the car's real sensors
    # (noise and bias drawn per run) and with compare running two loads where reproduce runs
    # one: the ride protocol simulates one load at a time, so the draws are the same.
    from elevdesign.studies.compare import run_comparison
    from elevdesign.studies.reproduce import compare_controllers

    protocol = RideProtocol(duration_s=2.0, realisations=2)
    problem = load_problem(PAPER, ["compare.scenarios=['ride_10']",
                                   "compare.load_fractions=[0.0, 1.0]"])
    assert not problem.sensors.ideal
    _, comps, stats = compare_controllers(problem, ["ride_10"], 0.0, protocol=protocol)
    cmp = run_comparison(problem, ["passive", "pd"], workers=1, protocol=protocol)
    pd_row, passive_row = cmp.row("pd", "ride_10", 0.0), cmp.row("passive", "ride_10", 0.0)
    pd_comp = next(c for c in comps if c.controller == "pd")
    assert pd_row.realisations == 2 and pd_row.run_length_s == pytest.approx(2.0)
    for ax in ("x", "y"):
        mine = pd_comp.extras[f"a95_floor_{ax}_mg"]
        assert mine[1] == pytest.approx(getattr(pd_row, f"a95_pp_floor_acc_{ax}_mg"), rel=1e-9)
        assert mine[0] == pytest.approx(getattr(passive_row, f"a95_pp_floor_acc_{ax}_mg"),
                                        rel=1e-9)
    st = next(s for s in stats if s.controller == "pd")
    assert st.spread("a95_x_mg").mean == pytest.approx(pd_row.a95_pp_floor_acc_x_mg, rel=1e-9)
    # without the displacement MPC in the run, the other statements are still checked
    statements = [c.statement for c in cmp.checks]
    assert "no controller beats the comfort bound (on any run)" in statements
    assert any(st.startswith("every controller's sampled loop is stable") for st in statements)
    assert pd_row.a95_pp_floor_acc_x_worst_mg == pytest.approx(max(st.a95_x_mg), rel=1e-9)


def _pulse_case(seconds: float, load_kg: float, cost_of=comfort_cost):
    """(actuator, car, pulse_xy, cost) of the bundled problem cut to ``seconds``."""
    problem = load_problem(PAPER, [f"simulation.duration_s={seconds}"])
    act = actuator_model(problem)
    plant = build_plant(problem, load_kg, actuators=act.locations)
    return act, plant, excitation_for(problem, "pulse_xy"), cost_of(problem)


def test_relaxed_bound_brackets_the_exact_optimum(paper):
    # Where a limit binds, the unconstrained optimum (relaxed) is below the QP's optimum and
    # the same trajectory limited to the motor is above it.
    act, plant, exc, cost = _pulse_case(1.5, 0.0)
    exact = clairvoyant_bound(plant, act, exc, cost, 1e-3, method="qp")
    relaxed = clairvoyant_bound(plant, act, exc, cost, 1e-3, method="relaxed")
    assert relaxed.relaxed and not exact.relaxed and exact.feasible_cost == exact.cost
    assert relaxed.cost < exact.cost * (1 - 1e-6) < relaxed.feasible_cost
    # 'auto' beyond max_qp_steps takes the relaxed bound instead of the QP
    auto = clairvoyant_bound(plant, act, exc, cost, 1e-3, max_qp_steps=100)
    assert auto.method == "relaxed" and auto.cost == pytest.approx(relaxed.cost, rel=1e-12)


@pytest.mark.parametrize("cost_of", [comfort_cost, control_cost])
def test_windowed_qp_is_the_whole_runs_optimum(cost_of):
    # A pulse binds the force limit only early in the run: 'auto' solves the QP over a window
    # with the unconstrained rest's exact cost to go as terminal cost, checks that the rest
    # keeps every limit, and so has the whole QP's optimum: equal to the whole-run QP (an
    # independent solve) to 1e-8, the forces replayed give its cost, every force within the
    # limit, in fewer variables.
    act, plant, exc, cost = _pulse_case(3.0, 800.0, cost_of)
    whole = clairvoyant_bound(plant, act, exc, cost, 1e-3, method="qp")
    window = clairvoyant_bound(plant, act, exc, cost, 1e-3)
    assert "QP over the first" in window.status and window.method == "qp"
    assert window.n_variables < 0.8 * whole.n_variables
    assert window.cost == pytest.approx(whole.cost, rel=1e-8)
    assert np.abs(window.forces_N).max() <= act.force_limit_N
    assert np.abs(window.forces_N).max() == pytest.approx(act.force_limit_N)   # it binds
    replay = simulate_closed_loop(plant, exc, window.controller(), actuator=act)
    assert cost.evaluate(replay).total == pytest.approx(window.cost, rel=1e-9)
    # a window longer than max_qp_steps: 'auto' falls back to the relaxed bound, as before
    tight = clairvoyant_bound(plant, act, exc, cost, 1e-3, max_qp_steps=10)
    assert tight.method == "relaxed"
