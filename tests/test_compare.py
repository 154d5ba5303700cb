"""The clairvoyant bound, the saturated LQR, preview, failure handling and the comparison."""

from __future__ import annotations

import json

import numpy as np
import pytest

from elevdesign import ActuatorModel, build_plant, excitation_for, load_problem
from elevdesign.control.clairvoyant import clairvoyant_bound
from elevdesign.control.cost import STROKE_SIGNALS, ControlCost
from elevdesign.control.factory import control_cost, lqr_controller
from elevdesign.control.mpc import MPCController, default_weights
from elevdesign.errors import ProblemError
from elevdesign.model.actuator import actuated_plant
from elevdesign.model.discretize import discretize_zoh
from elevdesign.problem.choices import OPT_IN_CONTROLLERS
from elevdesign.problem.specs import MPCSpec
from elevdesign.sim.closed_loop import simulate_closed_loop
from elevdesign.sim.simulator import input_array
from elevdesign.studies.compare import CONTROLLERS, run_comparison
from elevdesign.studies.ride_protocol import RideProtocol

from .browser import check_report_page, table_row
from .conftest import PAPER

PAPER_PROBLEM = load_problem(PAPER)

XY1 = (("x", 1), ("y", 1))


def make_mpc(plant, act, *, stroke_limit_m=0.01, sample_time_s=1e-3, estimator=None,
             preview_delay_s=None, **settings):
    """The MPC on the default weights, [control.mpc] defaults except ``settings``."""
    return MPCController(plant, act, default_weights(), MPCSpec(**settings),
                         sample_time_s=sample_time_s, stroke_limit_m=stroke_limit_m,
                         estimator=estimator, preview_delay_s=preview_delay_s)


def _lq_tracking_cost(plant, act, exc, cost: ControlCost) -> float:
    """Optimal cost of the unconstrained problem by the backward Riccati recursion with the
    known disturbance as an affine term: an independent method for the clairvoyant QP."""
    model = actuated_plant(plant, act)
    dt = float(exc.time_s[1] - exc.time_s[0])
    d = discretize_zoh(model.A, model.B, model.C, model.D, dt)
    f, r = model.force_input_indices, model.rail_input_indices
    A, B = d.Ad, d.Bd[:, f]
    w = input_array(plant, [exc], None)[0][:, r]
    dist = w @ d.Bd[:, r].T                                     # d_k = Bw w_k
    Cy, Dy = model.signal_matrices(list(cost.output_names))
    assert not np.any(Dy)                                      # the lag removes feedthrough
    W = np.diag([cost.output_weights[n] for n in cost.output_names])
    Q = dt * Cy.T @ W @ Cy
    R = dt * cost.force_weight * np.eye(f.size)
    K = exc.time_s.size
    P, p, c = Q.copy(), np.zeros(A.shape[0]), 0.0              # stage K-1: no move helps
    for k in range(K - 2, -1, -1):
        G = R + B.T @ P @ B
        h = P @ dist[k] + p
        BtP = B.T @ P
        c = c + dist[k] @ P @ dist[k] + 2 * p @ dist[k] - (B.T @ h) @ np.linalg.solve(G, B.T @ h)
        p = (A - B @ np.linalg.solve(G, BtP @ A)).T @ h
        P = Q + A.T @ P @ A - A.T @ P @ B @ np.linalg.solve(G, BtP @ A)
    return float(c)            # the car starts at rest: x0 = 0


def test_clairvoyant_qp_equals_the_riccati_recursion_without_constraints():
    # No force limit and an unreachable stroke limit: the QP is an LQ problem with a known
    # disturbance, whose optimum the backward recursion gives independently.
    problem = load_problem(PAPER, ["simulation.duration_s=1.5", "scenarios.pulse_xy_shoe4.start_s=0.3"])
    plant = build_plant(problem, 0.0, actuators=XY1)
    act = ActuatorModel(XY1, force_limit_N=float("inf"), lag_s=0.002)
    exc = excitation_for(problem, "pulse_xy_shoe4")
    cost = ControlCost(default_weights(), force_weight=1e-4, stroke_limit_m=1.0,
                       stroke_penalty=1e6)
    bound = clairvoyant_bound(plant, act, exc, cost, 1e-3, method="qp")
    reference = _lq_tracking_cost(plant, act, exc, cost)
    assert bound.cost == pytest.approx(reference, rel=1e-6)
    # replaying the forces through the closed-loop simulator gives the same cost
    res = simulate_closed_loop(plant, exc, bound.controller(), actuator=act,
                               outputs=list(cost.output_names) + list(STROKE_SIGNALS))
    assert cost.evaluate(res).total == pytest.approx(bound.cost, rel=1e-8)


@pytest.fixture(scope="module")
def short_comparison():
    problem = load_problem(PAPER, [
        "scenarios.pulse_xy_shoe4.start_s=0.2", "scenarios.pulse_xy.start_s=0.2",
        "compare.duration_s=1.0", "compare.load_fractions=[0.5]",
        "compare.scenarios=['pulse_xy', 'pulse_xy_shoe4', 'ride_10']"])
    # a short ride protocol (the file asks for >= 30 s; the report says SHORT)
    return run_comparison(problem, protocol=RideProtocol(duration_s=1.0, realisations=2))


def test_no_controller_beats_the_clairvoyant_bound(short_comparison):
    # Acceptance: the bound is no larger than any controller's cost in any scenario.
    cmp = short_comparison
    assert cmp.replay_mismatch < 1e-7
    ran = {r.controller for r in cmp.rows}
    assert ran == set(CONTROLLERS) - set(OPT_IN_CONTROLLERS)   # preview ran on the ride
    for r in cmp.rows:
        runs = [f"{r.scenario}@{s}" for s in cmp.protocol.seeds(PAPER_PROBLEM, r.scenario)] \
            if r.scenario in cmp.rides else [r.scenario]
        for name in runs:           # every run against its own bound, both costs
            assert r.min_cost_ratio_to_bound >= 1 - 1e-7, (r.controller, name)
            assert r.min_comfort_cost_ratio_to_bound >= 1 - 1e-7, (r.controller, name)
            assert (name, r.load_kg) in cmp.bounds and (name, r.load_kg) in cmp.comfort_bounds
        if r.realisations == 1:
            assert r.cost >= cmp.bounds[(r.scenario, r.load_kg)].cost * (1 - 1e-7)
            assert r.comfort_cost >= cmp.comfort_bounds[(r.scenario, r.load_kg)].cost \
                * (1 - 1e-7)
    assert all(c.passed for c in cmp.checks if "beats" in c.statement)
    assert sum("beats" in c.statement for c in cmp.checks) == 2
    ride = cmp.row("pd", "ride_10", cmp.loads_kg[0])
    assert ride.realisations == 2 and ride.run_length_s == 1.0


def test_comparison_reports_timing_force_and_files(short_comparison, tmp_path):
    from elevdesign.report.compare import write_comparison

    cmp = short_comparison
    for key in ("mpc_full_state", "mpc_kf", "mpc_kf_no_disturbance", "mpc_kf_preview:ride_10",
                "mpc_comfort", "mpc_comfort:ride_10"):
        t = cmp.timing[key]
        assert t["failures"] == 0 and 0 < t["median_s"] <= t["p99_s"] <= t["max_s"]
        assert t["steps"] > 0 and t["setup_s"] > 0
    assert max(r.peak_force_N for r in cmp.rows) <= cmp.force_limit_N + 1e-9
    paths = write_comparison(cmp, tmp_path)
    names = {p.name for p in paths}
    assert {"REPORT.md", "comparison.csv", "comparison.json", "cost_ratio.png",
            "traces_pulse_xy_shoe4.png", "floor_acc_ride_10.png", "ride_a95_ride_10.png"} <= names
    text = (tmp_path / "REPORT.md").read_text()
    assert "Per-step solve time" in text and "clairvoyant" in text
    assert "Comfort cost / comfort bound" in text and "SHORT: not a ride statistic" in text
    assert "Robustness of the sampled loop" in text
    # on the car's real sensors the report says which laws run on the filter's estimate
    assert "**Sensing:** the car's sensors" in text
    assert "| PD + compensation (paper), on the filter's estimate |" in text
    # the page (a library call writes it from the folder, as the command does)
    from elevdesign.report.html import write_html_report

    write_html_report(tmp_path)
    reading = check_report_page(tmp_path, expect_live={"traces_pulse_xy_shoe4.png",
                                                       "floor_acc_ride_10.png"})
    data = json.loads((tmp_path / "comparison.json").read_text())
    for r in data["robustness"]:
        if r["cases"]:
            row = table_row(reading, cmp.labels.get(r["controller"], r["controller"]),
                            header="worst spectral radius")
            assert row[1].startswith(f"{r['stable_cases']} of {r['cases']}")
            assert row[2] == f"{r['worst_spectral_radius']:.6f}"
    assert cmp.labels["mpc_kf"] == CONTROLLERS["mpc_kf"]          # reads the sensors itself
    rob = {r.controller: r for r in cmp.robustness}
    assert rob["lqr"].stable and rob["lqr"].cases == 21 * 5
    assert rob["mpc_kf_preview"].cases == 0 and rob["mpc_kf_preview"].note
    # ... so its robustness is simulated at the corners (mpc_comfort_preview is opt-in)
    corner = {c.controller: c for c in cmp.corner_robustness}
    assert set(corner) == {"mpc_kf_preview"}
    assert "mpc_comfort_preview" not in {r.controller for r in cmp.rows}
    assert len(corner["mpc_kf_preview"].rides) == 5 and corner["mpc_kf_preview"].duration_s == 1
    assert corner["mpc_kf_preview"].summary() in rob["mpc_kf_preview"].note
    assert sum("corner (simulated: no linear form)" in c.statement for c in cmp.checks) == 1
    assert "robustness by simulation" in text
    assert data["corner_robustness"][0]["summary"] == corner["mpc_kf_preview"].summary()
    assert any("sampled loop is stable" in c.statement for c in cmp.checks)
    header = (tmp_path / "comparison.csv").read_text().splitlines()[0]
    assert "cost_ratio_to_bound" in header and "peak_force_N" in header


def test_lqr_gain_is_a_fixed_point_of_policy_iteration(paper):
    # Independent of the DARE solver that built it: the cost-to-go matrix of the policy
    # u = -K x (a discrete Lyapunov equation, scipy's solve_discrete_lyapunov) must give K
    # back as its greedy policy (Bellman), and the loop must be stable -- which holds only
    # for the optimal gain of the cost Q, S, R.
    import scipy.linalg

    plant = build_plant(paper, 0.0, actuators=XY1)
    lqr = lqr_controller(paper, plant)
    cost = control_cost(paper)
    model = actuated_plant(plant, ActuatorModel(XY1, lag_s=paper.actuator.lag_s))
    f = model.force_input_indices
    d = discretize_zoh(model.A, model.B, model.C, model.D, paper.actuator.sample_time_s)
    A, B = d.Ad, d.Bd[:, f]
    Cy, Dy = model.signal_matrices(list(cost.output_weights))
    W = np.diag(list(cost.output_weights.values()))
    Dy = Dy[:, f]
    Q, S = Cy.T @ W @ Cy, Cy.T @ W @ Dy
    R = Dy.T @ W @ Dy + cost.force_weight * np.eye(f.size)
    K = lqr.gain
    assert np.abs(np.linalg.eigvals(A - B @ K)).max() < 1.0
    stage = Q - S @ K - K.T @ S.T + K.T @ R @ K
    P = scipy.linalg.solve_discrete_lyapunov((A - B @ K).T, stage)
    greedy = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + S.T)
    np.testing.assert_allclose(greedy, K, rtol=1e-6, atol=1e-6 * np.abs(K).max())
    # the check has teeth: a gain 2 % off is not a fixed point
    K2 = 1.02 * K
    P2 = scipy.linalg.solve_discrete_lyapunov(
        (A - B @ K2).T, Q - S @ K2 - K2.T @ S.T + K2.T @ R @ K2)
    assert np.abs(np.linalg.solve(R + B.T @ P2 @ B, B.T @ P2 @ A + S.T) - K2).max() \
        > 1e-3 * np.abs(K).max()
    x = np.zeros((1, len(lqr.state_names)))
    x[0, 0] = 1e-4
    np.testing.assert_allclose(lqr.step(x), -x @ K.T)


class _KnownRails:
    """A stand-in estimator: the state is zero and the rails are known ramps."""

    sensors = ("acc_x1_m_s2",)

    def __init__(self, n_states, rail_names):
        self.n, self.rails, self.k = n_states, rail_names, 0

    def reset(self):
        self.k = 0

    def rail(self, k):
        w = np.zeros(len(self.rails))
        for i, name in enumerate(self.rails):
            shoe = int(name[6])
            w[i] = 1e-4 * k * (1 if shoe in (1, 3) else 0.5) + shoe * 1e-3
        return w

    def update(self, run, y, f):
        w = self.rail(self.k)
        self.k += 1
        return np.zeros(self.n), w


def test_preview_takes_the_bottom_shoes_rail_from_the_top_shoes_history(paper):
    plant = build_plant(paper, 0.0, actuators=XY1)
    act = ActuatorModel(XY1, 300.0, 0.002)
    n = actuated_plant(plant, act).n_states
    rails = tuple(plant.input_names[k] for k in plant.rail_input_indices)
    est = _KnownRails(n, rails)
    mpc = make_mpc(plant, act, horizon=10, estimator=est,
                        preview_delay_s=0.005, prediction_step_s=0.001)
    mpc.reset()
    for _ in range(20):
        _state, seq = mpc._state_of(0, np.zeros(1))
    now = 19
    for j in range(10):
        for i, name in enumerate(rails):
            shoe = int(name[6])
            if shoe in (1, 3):
                expected = est.rail(now)[i]                      # top shoes: held
            else:
                top = rails.index(name[:6] + str(shoe - 1) + name[7:])
                back = max(5 - j, 0)                             # 5 ms delay, 1 ms steps
                expected = est.rail(now)[i] + est.rail(now - back)[top] - est.rail(now - 5)[top]
            assert seq[j, i] == pytest.approx(expected, abs=1e-15)


def test_solver_failure_falls_back_to_the_previous_plan(paper):
    # A failed QP never crashes the loop: the step uses the previous plan's next move
    # (zero without a plan) and is counted.
    plant = build_plant(paper, 0.0, actuators=XY1)
    act = ActuatorModel(XY1, 300.0, 0.002)
    mpc = make_mpc(plant, act, horizon=5)
    calls = {"n": 0}
    real = mpc.solve

    def flaky(*args, **kw):
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("solver crashed")
        plan, ok = real(*args, **kw)
        return plan, ok and calls["n"] != 4

    mpc.solve = flaky
    mpc.reset()
    x = np.zeros((1, len(mpc.measurement_names)))
    x[0, 0] = 2e-3
    f1 = mpc.step(x)
    f2 = mpc.step(x)
    plan2 = mpc._plans[0].copy()
    f3 = mpc.step(x)                       # raised: previous plan's next move
    np.testing.assert_allclose(f3[0], plan2[1])
    plan3 = mpc._plans[0].copy()
    f4 = mpc.step(x)                       # reported failure: again the next move
    np.testing.assert_allclose(f4[0], plan3[1])
    assert mpc.failures == 2 and mpc.timing()["failures"] == 2
    assert np.all(np.isfinite(np.r_[f1, f2]))


def test_compare_and_mpc_settings_are_validated():
    with pytest.raises(ProblemError, match=r"compare\.scenarios\[1\].*not a scenario"):
        load_problem(PAPER, ["compare.scenarios=['pulse_xy', 'nope']"])
    with pytest.raises(ProblemError, match=r"compare\.duration_s.*before scenario"):
        load_problem(PAPER, ["compare.duration_s=1.0"])
    with pytest.raises(ProblemError, match=r"stroke_check_steps.*exceeds control\.mpc\.horizon"):
        load_problem(PAPER, ["control.mpc.horizon=3"])
    with pytest.raises(ProblemError, match=r"load_fractions\[0\].*out of range"):
        load_problem(PAPER, ["compare.load_fractions=[1.5]"])
    with pytest.raises(ProblemError, match=r"prediction_step_s.*shorter"):
        load_problem(PAPER, ["control.mpc.prediction_step_s=0.0005"])


def test_control_cost_matches_a_hand_sum(paper):
    plant = build_plant(paper, 0.0, actuators=XY1)
    act = ActuatorModel(XY1, 300.0, 0.002)
    problem = load_problem(PAPER, ["simulation.duration_s=2"])
    exc = excitation_for(problem, "pulse_xy")
    cost = control_cost(paper)
    res = simulate_closed_loop(plant, exc, lqr_controller(paper, plant), actuator=act,
                               outputs=list(cost.output_names) + list(STROKE_SIGNALS))
    dt = 1e-3
    total = 0.0
    for k in range(exc.time_s.size):
        y = sum(w * res.signal(n)[k] ** 2 for n, w in cost.output_weights.items())
        f = res.signal("force_x1_N")[k] ** 2 + res.signal("force_y1_N")[k] ** 2
        s = max(max(abs(res.signal(n)[k]) for n in STROKE_SIGNALS) - cost.stroke_limit_m, 0)
        total += dt * (y + cost.force_weight * f + cost.stroke_penalty * s)
    assert cost.evaluate(res).total == pytest.approx(total, rel=1e-12)


def test_a_file_without_the_default_scenarios_loads_and_compare_names_the_field():
    # [compare] and [design] default to scenario names of the bundled file; a file that has
    # neither table nor those names still loads (compare takes its own pulse by kind), and
    # the comparison refuses it by field: it has no ride for the design's ride model.
    import pathlib
    import tomllib

    from elevdesign.problem.loader import parse_problem

    doc = tomllib.loads(pathlib.Path(PAPER).read_text())
    doc["scenarios"] = {"bump": doc["scenarios"]["pulse_x"]}
    for key in ("compare", "design"):
        doc.pop(key, None)
    problem = parse_problem(doc, "mine.toml")
    assert problem.compare.scenarios == ("bump",)
    with pytest.raises(ProblemError, match=r"mine\.toml: field 'design\.ride_scenario'.*"
                                           r"its ride scenarios: none"):
        run_comparison(problem)


def test_the_robust_lmi_gain_runs_the_ride_protocol_one_load_at_a_time(paper, monkeypatch):
    # The ride protocol runs each load on its own (the sensors' noise streams per load), so a
    # law holding one gain per run must be mapped for each load's runs: compare's ride job
    # used to hand the gains of every load x realisation to a one-load batch and stop with
    # "15 per-run gains for 5 runs". The law here is the PD written as the same body-fixed
    # state feedback (the synthesis, a minute of SDPs, is not the point).
    from elevdesign.certify.robust_loop import controller_for
    from elevdesign.control.factory import actuator_model
    from elevdesign.studies import compare as cmp_mod

    def pd_law(problem, act, say):
        from elevdesign.model.descriptor import load_descriptor
        desc = load_descriptor(problem, act)
        return controller_for(problem, "pd", desc), desc

    monkeypatch.setattr(cmp_mod, "_robust_lmi_law", pd_law)
    protocol = RideProtocol(duration_s=1.0, realisations=2)
    _, _, both, _ = cmp_mod._ride_job((paper, "robust_lmi", "ride_10", protocol, [0.0, 1600.0],
                                       None))
    law = pd_law(paper, actuator_model(paper), None)     # as run_comparison passes it
    _, _, alone, _ = cmp_mod._ride_job((paper, "robust_lmi", "ride_10", protocol, [1600.0], law))
    assert both.outputs.shape[:2] == (2, 2) and np.all(np.isfinite(both.outputs))
    # the full car's runs are the same whether or not the empty car ran first
    np.testing.assert_allclose(both.outputs[1], alone.outputs[0], rtol=0, atol=1e-12)


def test_a_relaxed_bound_says_so_in_the_trace_legend(short_comparison):
    # a ride bound too long for the QP is the Riccati sweep without limits (a lower bound):
    # its replayed forces may pass the motor's limit, so the figure's legend says so
    import dataclasses

    from elevdesign.report.compare import _traces

    cmp = short_comparison
    load = cmp.loads_kg[0]
    first = cmp.ride_results[("clairvoyant_comfort", "ride_10")].scenario_names[0]
    plain = _traces(cmp, "ride_10", load, ("clairvoyant_comfort",))[0].label
    assert "relaxed" not in plain
    relaxed = dict(cmp.comfort_bounds)
    relaxed[(first, load)] = dataclasses.replace(relaxed[(first, load)], method="relaxed")
    label = _traces(dataclasses.replace(cmp, comfort_bounds=relaxed), "ride_10", load,
                    ("clairvoyant_comfort",))[0].label
    assert label == plain + ", relaxed: no force limit (a lower bound)"


@pytest.mark.parametrize("scenario, idle", [("pulse_x", "y"), ("pulse_y", "x")])
def test_the_bound_of_a_one_axis_pulse_solves(scenario, idle):
    # A pulse on one axis moves no state of the other: the QP's scale of those states came
    # from the passive response alone (1e-3 of the largest state) and Clarabel ended
    # NumericalError / AlmostSolved; scaled by the motors' own response too, it solves, both
    # costs, and the idle axis's motor does nothing (the axes are decoupled: 1e-6 N).
    from elevdesign.control.factory import actuator_model, comfort_cost
    from elevdesign.studies.compare import _comparison_problem

    problem = load_problem(PAPER, ["compare.duration_s=1.5"])
    act = actuator_model(problem)
    plant = build_plant(problem, 0.0, actuators=act.locations)
    exc = excitation_for(_comparison_problem(problem), scenario)
    for cost in (control_cost(problem), comfort_cost(problem)):
        b = clairvoyant_bound(plant, act, exc, cost, problem.actuator.sample_time_s)
        assert np.isfinite(b.cost) and b.cost > 0
        col = [i for i, n in enumerate(b.force_names) if n == f"force_{idle}1_N"]
        assert np.abs(b.forces_N[:, col]).max() < 1e-6
        assert np.abs(b.forces_N).max() > 1.0
