"""Certificates with roller (tyre) damping cr > 0 (issue 13, item 4): the rail's velocity
enters the model, the rate state is shifted (v = q' - H w) and a law that feeds back a stroke
rate reads the rail directly (u = K x + L w). Checked against the centre-of-mass plant, the
simulator running the real PD controller, one-mass closed forms, and the truth at 21 loads."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov

from elevdesign import build_plant, load_problem
from elevdesign.certify.job import run_certify
from elevdesign.certify.robust_loop import controller_for
from elevdesign.certify.sampled import SampledSystem, sampled_certificates
from elevdesign.certify.sampled_loop import discrete_loop, sampled_system
from elevdesign.control.factory import actuator_model, pd_controller
from elevdesign.errors import ModelError
from elevdesign.model.descriptor import check_against_plant, load_descriptor
from elevdesign.model.sensors import SensorModel
from elevdesign.sim.closed_loop import simulate_closed_loop
from elevdesign.sim.excitation import Excitation

from .conftest import PAPER, stepped_under_random_rails

CR = ["shoes.cr_x=2000", "shoes.cr_y=1500"]
_POINTS = [f"car_{ax}{i}_m" for ax in "xy" for i in (1, 2, 3, 4)]


@pytest.fixture(scope="module")
def damped():
    problem = load_problem(PAPER, CR)
    act = actuator_model(problem)
    return problem, act, load_descriptor(problem, act)


def test_descriptor_with_roller_damping_equals_the_plant_off_the_grid(damped):
    # v = q' - H w, H = M^-1 B_wd = cr / m_roller on the rollers only: the descriptor's A and
    # B_w equal the centre-of-mass plant's (whose state is shifted the same way) mapped into
    # body-fixed coordinates, at loads between the 41 checked ones
    problem, act, desc = damped
    assert desc.has_rail_rate and desc.enclosure_error < 1e-10
    m = problem.shoes.value("roller_mass_kg", 1)
    H = desc.rail_rate_shift
    assert np.allclose(np.diag(H[5:]), [2000 / m] * 4 + [1500 / m] * 4, rtol=1e-12)
    assert not np.any(H[:5])
    for load in (37.0, 777.0, 1555.5):
        plant = build_plant(problem, load, actuators=act.locations)
        assert check_against_plant(desc, plant, act) < 1e-12
    # the stroke rates read the roller's true rate v_r + H w: a rail feed-through of -H
    ft = desc.signal_feedthrough
    assert ft["delta_rate_x1_m_s"][0, 0] == pytest.approx(-2000 / m, rel=1e-12)
    assert ft["delta_rate_y3_m_s"][0, 6] == pytest.approx(-1500 / m, rel=1e-12)
    assert not np.any(ft["car_x1_m"]) and not np.any(ft["vel_y2_m_s"])


def test_truth_loop_with_a_rail_feedthrough_is_the_simulators(damped):
    # The PD reads shoe 1's stroke rate, so u = K x + L w. The truth's discrete loop (built
    # from the plant's own output map) must be what the simulator runs with the real PD
    # controller (exact sensors one sample old, no force limit), and the certificate's
    # hybrid system must have the same transfer function.
    problem, act, desc = damped
    act = dataclasses.replace(act, force_limit_N=1e9)
    law = controller_for(problem, "pd", desc)
    assert np.abs(law.rail_feedthrough(desc)).max() > 1e3          # a real feed-through
    T, load = problem.actuator.sample_time_s, 700.0
    A, B, C = discrete_loop(problem, law, desc, load, act, T, 1)
    t, w, z = stepped_under_random_rails(A, B, C, T)
    plant = build_plant(problem, load, actuators=act.locations)
    res = simulate_closed_loop([plant], [Excitation("r", t, w)], pd_controller(problem),
                               actuator=act, sensors=SensorModel(delay_s=T), outputs=_POINTS)
    sim = res.outputs[0, 0, :, :8] * 1e3
    assert np.abs(sim - z).max() <= 1e-10 * np.abs(sim).max()
    # the same law without its rail feed-through (state feedback alone) is another loop
    dropped = dataclasses.replace(law, state_gain=law.state_feedback(desc))
    A0, B0, C0 = discrete_loop(problem, dropped, desc, load, act, T, 1)
    X, z0 = np.zeros(A0.shape[0]), []
    for k in range(t.size):
        z0.append(C0 @ X)
        X = A0 @ X + B0 @ (w[k] * 1e3)
    assert np.abs(sim - np.asarray(z0)).max() > 1e-3 * np.abs(sim).max()
    sd = sampled_system(problem, desc, law, act, T, 1)
    Phi, G, Cz = sd.loop_matrices(desc.fraction(load))
    zz = np.exp(2j * np.pi * 3.0 * T)
    mine = Cz @ np.linalg.solve(zz * np.eye(Phi.shape[0]) - Phi, G)
    ref = C @ np.linalg.solve(zz * np.eye(A.shape[0]) - A, B)
    assert np.abs(mine - ref).max() <= 1e-10 * np.abs(ref).max()


def _fed_through(c: float, m0: float, m1: float, T: float, kf: float, lw: float,
                 delay: int) -> SampledSystem:
    """m(s) x' = -c x + u + c w, u_k = -kf x_(k-d) + lw w_(k-d), z = x."""
    return SampledSystem(E0=np.array([[m0]]), E1=np.array([[m1 - m0]]), A=np.array([[-c]]),
                         B_u=np.array([[1.0]]), B_w=np.array([[c]]), K=np.array([[-kf]]),
                         C=np.array([[1.0]]), sample_time_s=T, delay_samples=delay,
                         L=np.array([[lw]]))


@pytest.mark.parametrize("delay", [0, 1])
def test_one_mass_rail_feedthrough_matches_its_closed_form(delay):
    # x+ = phi x + gu u + gw w (phi = exp(-c T / m), gu = (1 - phi) / c, gw = 1 - phi):
    # delay 0: H(z) = (gw + gu lw) / (z - phi + gu kf); delay 1: H(z) = (gw z + gu lw) /
    # (z^2 - phi z + gu kf). H2 in closed form (delay 0: (gw + gu lw)^2 / (1 - a^2), a = phi
    # - gu kf) or by scipy's discrete Lyapunov solver, H-infinity the peak over the unit
    # circle, both over 201 masses; the certificate must bound both.
    c, m0, m1, T, kf, lw = 1.0, 1.0, 1.5, 0.02, 5.0, 3.0
    z = np.exp(1j * np.linspace(0.0, np.pi, 20001))
    peaks, h2s, without = [], [], []
    loops = {}
    for m in np.linspace(m0, m1, 201):
        phi = np.exp(-c * T / m)
        gu, gw = (1 - phi) / c, 1 - phi
        if delay == 0:
            den = z - phi + gu * kf
            H, H0 = (gw + gu * lw) / den, gw / den
            Phi, G = np.array([[phi - gu * kf]]), np.array([gw + gu * lw])
        else:
            den = z ** 2 - phi * z + gu * kf
            H, H0 = (gw * z + gu * lw) / den, gw * z / den
            Phi, G = np.array([[phi, gu], [-kf, 0.0]]), np.array([gw, lw])
        loops[float(m)] = (Phi, G)
        peaks.append(np.abs(H).max())
        without.append(np.abs(H0).max())
        if delay == 0:
            a = phi - gu * kf
            h2s.append(abs(gw + gu * lw) / np.sqrt(1 - a ** 2))
        else:
            W = solve_discrete_lyapunov(Phi, np.outer(G, G))
            h2s.append(np.sqrt(W[0, 0]))
    sys = _fed_through(c, m0, m1, T, kf, lw, delay)
    for s, m in ((0.0, m0), (1.0, m1)):            # the certificate's loop is the hand one
        ph, ga, _cz = sys.loop_matrices(s)
        assert np.allclose(ph, loops[m][0], rtol=1e-12, atol=1e-15)
        assert np.allclose(ga.ravel(), loops[m][1], rtol=1e-12, atol=1e-15)
    assert max(peaks) > 2 * max(without)           # the feed-through matters here
    certs = sampled_certificates(sys, ("hinf", "h2"), pieces=4)
    assert certs["hinf"].certified and certs["h2"].certified
    assert max(peaks) * (1 - 1e-6) <= certs["hinf"].bound <= 1.2 * max(peaks)
    assert max(h2s) * (1 - 1e-6) <= certs["h2"].bound <= 1.5 * max(h2s)


def test_continuous_pd_certificate_with_roller_damping_bounds_the_truth():
    # cr = 200 N s/m: the plain H-infinity solve ends inaccurate, the margin retry certifies;
    # the bound holds at 21 loads against python-control on the centre-of-mass plant, whose
    # closed loop takes the law's rail feed-through from the plant's own output map; the
    # report says what the damping put in the loop
    from elevdesign.report.certificate import render_certificate

    problem = load_problem(PAPER, ["shoes.cr_x=200", "shoes.cr_y=200"])
    report = run_certify(problem, "pd", loop="continuous")
    cert = report.certificates["hinf"]
    assert cert.certified
    truth = np.asarray(report.true_hinf)
    assert len(truth) >= 21 and np.all(np.isfinite(truth))
    assert truth.max() * (1 - 1e-9) <= cert.bound <= 1.05 * truth.max()
    m = problem.shoes.value("roller_mass_kg", 1)
    assert report.roller_damping["rail_rate_shift_max_1_s"] == pytest.approx(200 / m)
    assert report.roller_damping["law_rail_feedthrough_max_N_per_m"] > 0
    assert "reads the rail directly" in render_certificate(report)
    assert report.to_dict()["roller_damping"] == report.roller_damping


def test_what_roller_damping_does_not_certify_is_refused_with_the_reason(damped):
    problem = damped[0]
    with pytest.raises(ModelError, match="ce tolerance with roller damping"):
        run_certify(problem, "pd", loop="continuous", ce_tolerance=0.1)
    with pytest.raises(ModelError, match="saturated certificates of a law that reads the rail"):
        run_certify(problem, "pd", saturated=True)
