"""Realistic sensing: the sensor model (noise, bias, resolution, delay), and no controller of
``compare`` or ``reproduce`` reads a signal that no sensor on a car measures."""

from __future__ import annotations

import numpy as np
import pytest

from elevdesign import build_plant, load_problem
from elevdesign.control.factory import (
    actuator_model,
    map_comfort_mpc,
    pd_controller,
    sensor_model,
    with_sensors,
)
from elevdesign.control.sensed import SENSED_SIGNALS, EstimatedController, reads_only_sensors
from elevdesign.model.sensors import SensorModel
from elevdesign.studies.compare import CONTROLLERS, REFERENCE_CONTROLLERS, _build_controller, _preview_design
from elevdesign.studies.rail_survey import survey_rail_maps
from elevdesign.studies.ride_protocol import RideProtocol

from .conftest import PAPER, loop_map_error


def test_sensor_model_noise_bias_and_resolution():
    # resolution q as quantisation noise q/sqrt(12) in quadrature; the bias is constant in
    # time, one draw per run and accelerometer channel, with the stated RMS (2000 runs: 5 %)
    m = SensorModel(displacement_noise_m=3e-6, displacement_resolution_m=12e-6,
                    acceleration_noise_m_s2=0.0, acceleration_bias_m_s2=0.02, seed=3)
    names = ("delta_x1_m", "acc_x1_m_s2")
    np.testing.assert_allclose(m.noise_std(names), [np.hypot(3e-6, 12e-6 / np.sqrt(12)), 0.0])
    ch = m.channel(names, 1e-3)
    zero = np.zeros((2000, 2))
    first = ch.measure(zero)
    second = ch.measure(zero)
    np.testing.assert_array_equal(first[:, 1], second[:, 1])           # constant bias
    assert np.std(first[:, 1]) == pytest.approx(0.02, rel=0.05)
    assert not np.array_equal(first[:, 0], second[:, 0])               # white noise
    assert not m.ideal and SensorModel().ideal


def test_the_problem_defaults_are_realistic_and_ideal_says_so():
    real, ideal = load_problem(PAPER), load_problem(PAPER, ["sensors.ideal=true"])
    assert not real.sensors.ideal and sensor_model(real).delay_s == pytest.approx(1e-3)
    assert sensor_model(real).acceleration_bias_m_s2 > 0
    assert sensor_model(ideal).ideal


@pytest.mark.parametrize("ideal", [False, True])
def test_no_compared_controller_reads_an_unmeasured_signal(ideal):
    # On the default (realistic) sensors every controller of compare reads only the car's
    # accelerometers and gap sensors; the paper's PD needs the car's absolute displacement,
    # which it gets from the filter. Asking for ideal sensors gives the PD its own signals.
    problem = load_problem(PAPER, [f"sensors.ideal={'true' if ideal else 'false'}"])
    act = actuator_model(problem)
    model = build_plant(problem, 0.0, actuators=act.locations)
    for key in CONTROLLERS:
        if key.startswith("clairvoyant") or key == "robust_lmi":
            continue
        if key in REFERENCE_CONTROLLERS:     # a reference reads the true state, by design
            continue
        if key == "mpc_comfort_preview":
            ctrl = _preview_design(problem, key, "ride_10", model, lambda _m: None)(model)
        elif key == "mpc_comfort_map":       # its map from a survey of the car's sensors
            runs = RideProtocol(duration_s=1.0, realisations=2).excitations(problem, "ride_10")
            ctrl = map_comfort_mpc(problem, model, "ride_10",
                                   survey_rail_maps(problem, "ride_10", runs))
        else:
            ctrl = _build_controller(problem, key, model, [model], 1, 0.46, lambda _m: None)
        assert reads_only_sensors(ctrl) or ideal, key
    pd = _build_controller(problem, "pd", model, [model], 1, None, lambda _m: None)
    assert isinstance(pd, EstimatedController) != ideal
    assert ("car_x1_m" in pd.measurement_names) == ideal
    assert set(pd.measurement_names) <= SENSED_SIGNALS or ideal


def test_a_law_on_the_filters_estimate_as_a_linear_map_reproduces_the_simulator():
    # The PD + compensation on the Kalman filter's estimate, 1 ms sensor delay, no noise:
    # the loop matrix iterated equals the simulator's states to 1e-12 (relative).
    problem = load_problem(PAPER, ["simulation.duration_s=1.5"])
    act = actuator_model(problem)
    model = build_plant(problem, 0.0, actuators=act.locations)
    plant = build_plant(problem, 800.0, actuators=act.locations)
    ctrl = with_sensors(problem, pd_controller(problem, filtered=True), model)
    assert isinstance(ctrl, EstimatedController)
    x0 = np.random.default_rng(2).standard_normal(plant.n_states) * 1e-5
    err = loop_map_error(plant, act, ctrl, x0, 900, sensors=SensorModel(delay_s=1e-3),
                         delay_samples=1)
    assert err < 1e-12
