"""Body loads on the car as inputs (the counterweight-passing aerodynamic pulse): the
dynamic input against the static wrench of the same energies, the pulse against its closed
form, and the design's stroke budget with it."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from elevdesign import car_parameters, load_problem
from elevdesign.errors import ModelError, ProblemError
from elevdesign.model.car_model import BODY_INPUTS, PARAMETER_NAMES, build_car_model
from elevdesign.model.load_model import mass_properties
from elevdesign.model.plant import build_plant
from elevdesign.sim.excitation import excitation_for
from elevdesign.sim.simulator import simulate

from .conftest import PAPER

N_Q = 13


@pytest.mark.parametrize("load_kg", [0.0, 1600.0])
def test_body_input_at_the_reference_point_equals_the_static_wrench_at_the_centre_of_mass(
        load_kg):
    # A steady force F at height z above the car's reference point (centre line, bottom-shoe
    # level) as the state space's body input, and as the static wrench at the centre of mass
    # (force F, moment r x F with r from the centre of mass, off-centre load): the same
    # deflection of every coordinate.
    problem = load_problem(PAPER, ["load.offset_x_m=0.3", "load.offset_y_m=-0.2"])
    params = car_parameters(problem, load_kg)
    props = mass_properties(problem.car, problem.load, load_kg)
    F = np.array([120.0, -80.0, 0.0])
    z = 1.7
    plant = build_plant(problem, load_kg, body_loads=True)
    u = np.zeros(len(plant.input_names))
    b_ref = np.r_[F[:2], np.cross([0.0, 0.0, z], F)]
    u[plant.body_input_indices] = b_ref
    q_dyn = plant.steady_state(u)[:N_Q]
    K, _, Bb, _ = (np.asarray(m) for m in
                   build_car_model().static_function(ca.DM([params[n] for n in PARAMETER_NAMES])))
    r = np.array([-props.cg_x_m, -props.cg_y_m, -props.b_m + z])     # point of action - cg
    b_cg = np.r_[F[:2], np.cross(r, F)]
    q_static = np.linalg.solve(K, Bb @ b_cg)
    np.testing.assert_allclose(q_dyn, q_static, rtol=1e-9, atol=1e-12)
    assert np.abs(q_dyn).max() > 1e-6


def test_counterweight_pulse_matches_its_closed_form():
    # Trapezoid: peak Cp 1/2 rho (2v)^2 w min(H, L), duration (H + L) / (2v), impulse
    # Cp 1/2 rho (2v)^2 w H L / (2v); moment about the reference point = force x height of
    # the overlap's centre (at the plateau: the whole wall, its centre H / 2 above the floor).
    problem = load_problem(PAPER)
    sc = problem.scenario("counterweight_pass_10")
    e = excitation_for(problem, "counterweight_pass_10")
    fy = e.body_N[:, BODY_INPUTS.index("body_force_y_N")]
    mx = e.body_N[:, BODY_INPUTS.index("body_moment_x_N_m")]
    dp = sc.pressure_coefficient * 0.5 * sc.air_density_kg_m3 * (2 * sc.speed_m_s) ** 2
    H, L, w = sc.car_face_height_m, sc.counterweight_length_m, sc.face_width_m
    assert -fy.min() == pytest.approx(dp * w * min(H, L), rel=1e-12)       # -y: towards it
    assert fy.max() == 0.0
    assert -fy.sum() * e.dt_s == pytest.approx(dp * w * H * L / (2 * sc.speed_m_s), rel=1e-9)
    on = np.flatnonzero(fy != 0)
    assert (on[-1] - on[0] + 1) * e.dt_s == pytest.approx(sc.duration_s, abs=e.dt_s)
    assert e.time_s[on[0]] == pytest.approx(sc.start_s, abs=e.dt_s)
    plateau = fy == fy.min()
    z_mid = problem.load.floor_height_above_bottom_shoes_m + H / 2
    np.testing.assert_allclose(mx[plateau], -z_mid * fy[plateau], rtol=1e-12)


def test_counterweight_pulse_moves_the_car_towards_the_counterweight_and_pitches_it():
    # Linearity and direction: the car moves to -y (the counterweight's side) first, the
    # response scales with the pressure coefficient, and a plant without body inputs is
    # refused rather than simulated as if the force were absent.
    problem = load_problem(PAPER, ["simulation.duration_s=4"])
    double = load_problem(PAPER, ["simulation.duration_s=4",
                                  "scenarios.counterweight_pass_10.pressure_coefficient=0.6"])
    r1 = simulate(build_plant(problem, 800.0, body_loads=True),
                  excitation_for(problem, "counterweight_pass_10"))
    r2 = simulate(build_plant(double, 800.0, body_loads=True),
                  excitation_for(double, "counterweight_pass_10"))
    y = r1.signal("y_m")
    first = np.flatnonzero(np.abs(y) > 1e-3 * np.abs(y).max())[0]
    assert y[first] < 0
    np.testing.assert_allclose(r2.signal("y_m"), 2 * y, rtol=1e-9, atol=1e-15)
    assert np.abs(r1.signal("pitch_rad")).max() > 0
    assert np.abs(r1.signal("x_m")).max() < 1e-12
    with pytest.raises(ModelError, match="body_loads=True"):
        simulate(build_plant(problem, 800.0), excitation_for(problem, "counterweight_pass_10"))


def test_compare_refuses_a_counterweight_scenario_with_the_reason():
    with pytest.raises(ProblemError, match="rail excitations only"):
        load_problem(PAPER, ['compare.scenarios=["counterweight_pass_10"]'])


def test_design_aero_scenario_must_name_a_counterweight_pass():
    with pytest.raises(ProblemError, match=r"design\.aero_scenario"):
        load_problem(PAPER, ["design.aero_scenario=pulse_x"])


def test_design_stroke_budget_includes_the_counterweight_pulse():
    # The optimiser's smoothed stroke under the pulse lies above the exact 1 ms peak of a
    # direct simulation (log-sum-exp and 20 ms sampling: within 10 %), at both ends of the
    # envelope.
    from elevdesign.design.model import design_function, parameter_vector, variable_values

    problem = load_problem(PAPER, ["simulation.duration_s=8",
                                   "design.aero_scenario=counterweight_pass_10"])
    F, _, cons_names = design_function(problem, False)
    x0 = variable_values(problem)
    exc = excitation_for(problem, "counterweight_pass_10")
    n_samples = int(round(problem.simulation.duration_s / problem.design.dt_s)) + 1
    floor = 0.01 * (1e-3 + np.log(n_samples) / problem.design.smooth_max_sharpness)
    for load in (0.0, 1600.0):
        cons = dict(zip(cons_names, np.asarray(F(x0, parameter_vector(problem, load))[1]).ravel(),
                        strict=True))
        res = simulate(build_plant(problem, load, body_loads=True), exc)
        for i in (1, 2, 3, 4):
            exact = np.abs(res.signal(f"delta_y{i}_m")).max()
            assert exact <= cons[f"aero_stroke_y{i}_m"] <= 1.1 * exact
            assert cons[f"aero_stroke_x{i}_m"] <= floor * (1 + 1e-9)  # x: nothing moves
