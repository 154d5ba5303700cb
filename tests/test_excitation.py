"""Excitations: pulses, steps and the running ride."""

from __future__ import annotations

import numpy as np
import pytest

from elevdesign import RAIL_INPUTS, excitation_for, pulse, step, time_grid
from elevdesign.sim.excitation import ride
from elevdesign.sim.rail_profile import PowerLawPSD, synthesize_profile

from .conftest import short_problem


def test_rectangular_pulse_edges_and_columns(paper):
    t = time_grid(paper.simulation)
    e = pulse(t, [1, 3], "xy", 0.01, 1.0, 0.2)
    x1 = e.rail("rail_x1_m")
    assert x1[999] == 0 and x1[1000] == 0.01 and x1[1199] == 0.01 and x1[1200] == 0
    for name in RAIL_INPUTS:
        excited = name in ("rail_x1_m", "rail_x3_m", "rail_y1_m", "rail_y3_m")
        assert (np.abs(e.rail(name)).max() > 0) == excited


def test_half_sine_and_step(paper):
    t = time_grid(paper.simulation)
    e = pulse(t, [2], "y", 0.01, 1.0, 0.2, shape="half_sine")
    y2 = e.rail("rail_y2_m")
    assert y2.max() == pytest.approx(0.01, rel=1e-4)
    assert y2[1100] == pytest.approx(0.01)
    assert y2[999] == 0 and y2[1200] == 0
    s = step(t, [4], "x", -0.01, 2.0)
    assert s.rail("rail_x4_m")[1999] == 0 and np.all(s.rail("rail_x4_m")[2000:] == -0.01)


def test_ride_is_seeded_and_bottom_shoes_trail_top_shoes():
    problem = short_problem(10.0)
    a = excitation_for(problem, "ride_10")
    b = excitation_for(problem, "ride_10")
    np.testing.assert_array_equal(a.rail_m, b.rail_m)
    c = excitation_for(short_problem(10.0, ("scenarios.ride_10.seed=2",)), "ride_10")
    assert not np.allclose(a.rail_m, c.rail_m)
    # bottom shoes see the top shoes' rail (a + b) / v later: 4.6 m at 10 m/s = 0.46 s
    lag = int(round((problem.car.a_m + problem.car.b_m) / 10.0 / a.dt_s))
    for top, bottom in (("rail_x1_m", "rail_x2_m"), ("rail_y3_m", "rail_y4_m")):
        np.testing.assert_allclose(a.rail(bottom)[lag:], a.rail(top)[:-lag], atol=1e-12)
    # left and right rails are independent draws
    corr = np.corrcoef(a.rail("rail_x1_m"), a.rail("rail_x3_m"))[0, 1]
    assert abs(corr) < 0.5
    assert a.start_at_equilibrium


def test_profile_variance_matches_psd_integral():
    psd = PowerLawPSD(2e-9, 1.0, 2.0, 1 / 50.0, 1 / 0.5)
    rng = np.random.default_rng(7)
    variances = [np.var(synthesize_profile(0.0, 5000.0, 0.02, psd, 5.0, 0.0, rng).smooth_m)
                 for _ in range(20)]
    assert np.mean(variances) == pytest.approx(psd.variance_m2(), rel=0.05)


def test_joint_steps_at_section_boundaries():
    problem = short_problem(10.0, ("scenarios.ride_10.psd_level_m3=0",))
    e = excitation_for(problem, "ride_10")
    x1 = e.rail("rail_x1_m")
    jumps = np.flatnonzero(np.diff(x1)) + 1
    # top shoe at s = v t starts 4.6 m into the profile; joints every 5 m of profile
    s_at_jump = 10.0 * e.time_s[jumps] + problem.car.a_m + problem.car.b_m
    np.testing.assert_allclose(np.mod(s_at_jump + 1e-9, 5.0), 0.0, atol=0.011)
    assert jumps.size == pytest.approx(100 / 5, abs=1)


def test_ride_rms_is_sensible():
    problem = short_problem(30.0)
    sc = problem.scenario("ride_10")
    e = ride(time_grid(problem.simulation), sc, 4.6)
    rms = np.std(e.rail("rail_x1_m"))
    assert 5e-5 < rms < 2e-3
