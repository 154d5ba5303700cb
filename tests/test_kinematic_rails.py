"""The kinematic rail preview: each shoe's rail from its accelerometer, gap sensor and the
roller's equation -- against the true rail on a ride with the car's real sensors, its rows
against the ride's geometry, and its inputs refused when they cannot work."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from elevdesign.control.estimator import DEFAULT_SENSORS
from elevdesign.control.factory import (
    actuator_model,
    passive_controller,
    rail_preview,
    sensor_model,
)
from elevdesign.control.kinematic_rails import KinematicRailPreview, RollerParameters
from elevdesign.errors import ModelError
from elevdesign.model.car_model import RAIL_INPUTS
from elevdesign.model.plant import build_plant
from elevdesign.problem.loader import load_problem
from elevdesign.sim.closed_loop import simulate_closed_loop
from elevdesign.studies.ride_protocol import RideProtocol

from .conftest import PAPER


def _band_error(estimate: np.ndarray, truth: np.ndarray, lo: float, hi: float) -> float:
    f, pe = scipy.signal.welch(estimate - truth, fs=1000.0, nperseg=4096)
    _, pr = scipy.signal.welch(truth, fs=1000.0, nperseg=4096)
    band = (f >= lo) & (f < hi)
    return float(np.sqrt(pe[band].sum() / pr[band].sum()))


@pytest.mark.parametrize("overrides", [[], ["shoes.cr_x=300", "shoes.cr_y=300"]])
def test_the_estimate_is_the_true_rail_on_a_ride_with_real_sensors(overrides):
    # Passive car, 20 s of the 6 m/s ride, the car's real sensors (noise, bias, resolution,
    # one sample of delay): every rail now against the true rail through the same high-pass
    # and low-pass (the truth filtered independently, scipy's bilinear transfer function),
    # one sample late (the sensor delay). Measured (no tyre damping): 0.2-0.4 % at 0.3-1 Hz,
    # 0.6-1.0 % at 1-3 Hz, 1.5-2.6 % at 3-8 Hz; with tyre damping the same relation holds.
    problem = load_problem(PAPER, overrides)
    act = actuator_model(problem)
    plant = build_plant(problem, 0.0, actuators=act.locations)
    exc = RideProtocol(duration_s=20.0, realisations=1).excitations(problem, "ride_6")
    res = simulate_closed_loop([plant], exc, passive_controller(problem), actuator=act,
                               sensors=sensor_model(problem), outputs=list(DEFAULT_SENSORS))
    prev = rail_preview(problem, plant, "ride_6")
    assert isinstance(prev, KinematicRailPreview)
    meas = np.stack([res.signal(n, 0, 0) for n in DEFAULT_SENSORS], axis=1)
    state = prev.start()
    est = np.stack([prev.rails_now(state, m[None], None)[0] for m in meas])
    w, wl = 2 * np.pi * prev.highpass_hz, 2 * np.pi * prev.lowpass_hz
    b, a = scipy.signal.bilinear(np.polymul([1, 0, 0, 0], [wl ** 2]),
                                 np.polymul(np.poly([-w] * 3), [1, np.sqrt(2) * wl, wl ** 2]),
                                 fs=1000.0)
    cols = [RAIL_INPUTS.index(n) for n in prev.rail_names]
    truth = scipy.signal.lfilter(b, a, exc[0].rail_m[:, cols], axis=0)
    truth = np.vstack([np.zeros((1, truth.shape[1])), truth[:-1]])     # one sample of delay
    skip = 3000                                                         # the filters' start
    for j in range(len(cols)):
        assert _band_error(est[skip:, j], truth[skip:, j], 0.3, 1.0) < 0.01
        assert _band_error(est[skip:, j], truth[skip:, j], 1.0, 3.0) < 0.02
        assert _band_error(est[skip:, j], truth[skip:, j], 3.0, 8.0) < 0.04


def _preview(**kw):
    rollers = {ax: RollerParameters(4e4, 400.0, 1e5, 0.0, 45.0) for ax in "xy"}
    rails = ("rail_x1_m", "rail_x2_m", "rail_x3_m", "rail_x4_m")
    sensors = tuple(f"acc_x{i}_m_s2" for i in (1, 2, 3, 4)) + \
        tuple(f"delta_x{i}_m" for i in (1, 2, 3, 4))
    return KinematicRailPreview(rails, rollers, **({"delay_s": 3e-3,
                                                    "rail_time_constant_s": 0.5,
                                                    "sensors": sensors} | kw))


def test_rows_take_the_bottom_shoes_rail_from_the_top_shoes_history():
    # Rows j < L at the bottom shoes (2, 4) are the top shoe's (1, 3) estimate of L - j
    # samples ago (zero before it has met it), row L the top's now; every other row the
    # rail now decaying as the walk.
    prev = _preview()
    assert prev.lag == 3 and prev.span == 4 and list(prev.source) == [-1, 0, -1, 2]
    rng = np.random.default_rng(1)
    state, ahead, nows = prev.start(), [], []
    probe = prev.start()
    for _ in range(8):
        y = rng.standard_normal((2, 8))
        nows.append(prev.rails_now(probe, y, None))
        ahead.append(prev.rails_ahead(state, y, None))
    decay = prev.decay ** np.arange(4)
    for k, out in enumerate(ahead):
        np.testing.assert_allclose(out[:, :, [0, 2]], decay[None, :, None] * nows[k][:, None, [0, 2]])
        for j in range(3):
            want = nows[k - 3 + j][:, [0, 2]] if k - 3 + j >= 0 else 0.0
            np.testing.assert_allclose(out[:, j, [1, 3]], want)
        np.testing.assert_allclose(out[:, 3, [1, 3]], nows[k][:, [0, 2]])


def test_bad_corners_and_missing_sensors_are_refused():
    with pytest.raises(ModelError, match="highpass_hz"):
        _preview(highpass_hz=30.0)
    with pytest.raises(ModelError, match="under one sample"):
        _preview(delay_s=1e-4)
    with pytest.raises(ModelError, match="accelerometer and gap"):
        _preview(sensors=("acc_x1_m_s2",))


def test_the_filters_start_in_the_steady_state_of_the_first_measurement():
    # A car at rated speed has had its filters running since it left the landing: a constant
    # accelerometer bias and a static stroke (an eccentric load) give no false rail from the
    # first sample on (started from zero, 0.02 m/s^2 through the 0.3 Hz high-pass gave a
    # false rail of ~1.5 mm: 1.52 mm analytic, b (2 / w)^2 e^-2 / 2); before any
    # measurement has arrived (a sensor channel's zeros) the filters wait at rest.
    prev = _preview()
    n = len(prev.sensors)
    y = np.zeros((1, n))
    y[0, :4] = 0.02 * np.array([1.0, -0.5, 0.3, 1.2])           # accelerometer bias, m/s^2
    y[0, 4:] = 1e-3 * np.array([1.0, 1.0, -1.0, -1.0])          # static strokes, m
    state = prev.start()
    assert np.all(prev.rails_now(state, np.zeros((1, n)), None) == 0) and state["x"] is None
    steady = np.array([prev.rails_now(state, y, None)[0] for _ in range(5000)])
    assert np.abs(steady).max() < 1e-12
    # the same input from rest: the double integration's transient, millimetres
    cold = prev.start()
    cold["x"] = np.zeros((1, prev._A.shape[0]))
    transient = np.array([prev.rails_now(cold, y, None)[0] for _ in range(5000)])
    assert np.abs(transient[:, 0]).max() > 1e-3
