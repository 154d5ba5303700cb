"""Signal metrics against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from elevdesign import excitation_for, run_metrics, signal_metrics, simulate

from .conftest import short_problem


def test_metrics_of_decaying_exponential():
    t = np.linspace(0, 20, 200001)
    tau = 2.0
    y = -3e-3 * np.exp(-t / tau)
    m = signal_metrics(t, y, "x_m")
    assert m.max_abs == pytest.approx(3e-3)
    assert m.time_of_max_s == 0.0
    assert m.iae == pytest.approx(3e-3 * tau * (1 - np.exp(-10)), rel=1e-8)
    assert m.rms == pytest.approx(np.sqrt(9e-6 * tau / 2 * (1 - np.exp(-20)) / 20), rel=1e-8)
    # last time |y| > 5 % of the peak: t = tau ln 20
    assert m.settling_time_s == pytest.approx(tau * np.log(20), abs=1e-4)
    d = m.to_dict()
    assert set(d) == {"max_abs_m", "time_of_max_s", "iae_m_s", "rms_m", "settling_time_s"}


def test_metrics_of_sine():
    t = np.linspace(0, 10, 100001)
    m = signal_metrics(t, 0.5 * np.sin(2 * np.pi * t), "acc_floor_x_m_s2")
    assert m.rms == pytest.approx(0.5 / np.sqrt(2), rel=1e-8)
    assert m.iae == pytest.approx(0.5 * 2 / np.pi * 10, rel=1e-7)
    assert m.unit == "m_s2"


def test_zero_signal_settles_at_zero():
    t = np.linspace(0, 1, 11)
    m = signal_metrics(t, np.zeros(11), "y_m")
    assert m.max_abs == 0 and m.settling_time_s == 0 and m.iae == 0


def test_run_metrics_of_paper_pulse():
    problem = short_problem(30.0)
    from elevdesign import build_plant

    r = simulate(build_plant(problem, 0.0), excitation_for(problem, "pulse_x"))
    m = run_metrics(r)
    assert m.signals["y_m"].max_abs == 0.0
    assert 1e-3 < m.signals["x_m"].max_abs < 1e-2
    # the paper's "about 20 s" decay: settles to 5 % well inside the 30 s window
    assert 5.0 < m.signals["x_m"].settling_time_s < 25.0
    assert "acc_floor_x_m_s2" in m.ride
    assert m.ride["acc_floor_x_m_s2"].a95_peak_to_peak_mg > 0
