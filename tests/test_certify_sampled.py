"""Sampled-data certificates (the loop as simulated): analytic one-mass cases, the truth
route, and the bundled car's PD with its sensor delay at 21 loads."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from elevdesign import build_plant
from elevdesign.certify.sampled import SampledSystem, sampled_certificate, sampled_certificates
from elevdesign.certify.sampled_loop import discrete_hinf_norm
from elevdesign.cli import main

from .conftest import PAPER


def _first_order(c: float, m0: float, m1: float, T: float, kf: float = 0.0,
                 delay: int = 0) -> SampledSystem:
    """m(s) x' = -c x + u + c w, u_k = -kf x_(k-d), z = x (one state, held u and w)."""
    return SampledSystem(E0=np.array([[m0]]), E1=np.array([[m1 - m0]]), A=np.array([[-c]]),
                         B_u=np.array([[1.0]]), B_w=np.array([[c]]), K=np.array([[-kf]]),
                         C=np.array([[1.0]]), sample_time_s=T, delay_samples=delay)


def _closed_form(c: float, m: float, T: float, kf: float, z: np.ndarray) -> np.ndarray:
    """The discrete loop's transfer function, by hand: x+ = phi x + gu u + gw w with
    phi = exp(-c T / m), gu = (1 - phi) / c, gw = 1 - phi; u_k = -kf x_(k-1)."""
    phi = np.exp(-c * T / m)
    gu, gw = (1 - phi) / c, 1 - phi
    return gw * z / (z ** 2 - phi * z + gu * kf)


def test_first_order_sampled_h2_and_hinf_match_their_closed_forms():
    # No feedback: z_k = gw phi^(k-1) after a unit rail sample, so H2^2 = gw^2 / (1 - phi^2)
    # = (1 - phi) / (1 + phi), largest at the lightest mass; H-infinity = the DC gain, 1.
    # The mass varies by 1.5x (the car's own ratio is 1.6): a Lyapunov matrix affine in the
    # load costs 8 % here (measured 1.078 at any sample time; with the mass fixed the bound
    # converges to 1 as the clock pieces grow: 1.0005 with 8).
    c, m0, m1, T = 1.0, 1.0, 1.5, 0.05
    sys = _first_order(c, m0, m1, T)
    phi = np.exp(-c * T / np.linspace(m0, m1, 201))
    h2_true = np.sqrt((1 - phi) / (1 + phi)).max()
    certs = sampled_certificates(sys, ("stability", "hinf", "h2"), pieces=2)
    assert certs["stability"].certified
    assert certs["hinf"].certified
    assert 1.0 * (1 - 1e-9) <= certs["hinf"].bound <= 1.1
    assert certs["h2"].certified
    assert h2_true * (1 - 1e-9) <= certs["h2"].bound <= 1.3 * h2_true
    fixed = sampled_certificate(_first_order(c, m0, m0, 0.5), "hinf", pieces=8)
    assert 1.0 * (1 - 1e-9) <= fixed.bound <= 1.001


def test_delayed_feedback_certificate_bounds_the_closed_form_peak_at_every_mass():
    # u_k = -kf x_(k-1): H(z) = gw z / (z^2 - phi z + gu kf), peaked above its DC gain
    # 1 / (1 + kf) for this gain; its peak over the unit circle and 201 masses is the truth,
    # and the certificate (which never discretises) must bound it. A strong gain per sample
    # (gu kf = 0.4) makes the clock-linear Lyapunov matrix the limit: 1.17x with 4 pieces,
    # 1.08x with 8 (then the load-affine floor above); more pieces can only tighten.
    c, m0, m1, T, kf = 1.0, 1.0, 1.5, 0.02, 20.0
    sys = _first_order(c, m0, m1, T, kf, delay=1)
    z = np.exp(1j * np.linspace(0.0, np.pi, 20001))
    peaks = [np.abs(_closed_form(c, m, T, kf, z)).max() for m in np.linspace(m0, m1, 201)]
    # the loop matrices the pre-check uses give the same transfer function
    Phi, G, Cz = sys.loop_matrices(0.5)
    zz = np.exp(0.7j)
    direct = (Cz @ np.linalg.solve(zz * np.eye(2) - Phi, G))[0, 0]
    assert direct == pytest.approx(_closed_form(c, 1.25, T, kf, np.array([zz]))[0], rel=1e-12)
    four = sampled_certificate(sys, "hinf", pieces=4)
    eight = sampled_certificate(sys, "hinf", pieces=8)
    assert four.certified and eight.certified
    assert max(peaks) > 1.05 / (1 + kf)           # a real peak, not the DC gain
    assert max(peaks) * (1 - 1e-6) <= eight.bound <= four.bound * (1 + 1e-6)
    assert four.bound <= 1.2 * max(peaks) and eight.bound <= 1.1 * max(peaks)


def test_an_unstable_sampled_loop_gets_no_bound():
    # a gain the one-sample delay cannot take at the lightest mass: gu kf = 2.2 > 1
    sys = _first_order(1.0, 1.0, 3.0, 0.2, 12.0, delay=1)
    cert = sampled_certificate(sys, "hinf")
    assert cert.outcome == "not_certified" and "unstable" in cert.status


def test_bilinear_route_equals_python_control_discrete_norm():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 6))
    A *= 0.9 / np.abs(np.linalg.eigvals(A)).max()
    B, C, D = rng.normal(size=(6, 2)), rng.normal(size=(2, 6)), np.zeros((2, 2))
    direct = discrete_hinf_norm(A, B, C, D, 1e-3, route="direct")
    bilinear = discrete_hinf_norm(A, B, C, D, 1e-3, route="bilinear")
    assert bilinear == pytest.approx(direct, rel=1e-8)


def test_bundled_pd_with_sensor_delay_certified_at_21_loads(paper, tmp_path, capsys):
    # Acceptance (issue 13, item 1): the loop as simulated -- ZOH of command and rails at
    # 1 kHz, 2 ms motor lag, the sensors' 1 ms delay -- certified over the whole envelope;
    # the bound is at least the discrete loop's true norm (python-control) at 21 loads and
    # tight; exit 0 with everything certified.
    from elevdesign.control.factory import actuator_model, pd_controller
    from elevdesign.control.linear_map import closed_loop_matrix, linear_controller

    assert main(["certify", str(PAPER), "--controller", "pd", "--out",
                 str(tmp_path / "c")]) == 0
    data = json.loads((tmp_path / "c" / "certificate.json").read_text())
    assert data["loop"] == "sampled" and data["delay_samples"] == 1
    truth = data["truth_check"]
    assert len(truth["loads_kg"]) >= 21
    for kind in ("hinf", "h2"):
        assert data["certificates"][kind]["outcome"] == "certified"
        assert truth[kind]["holds"] is True
    assert truth["hinf"]["tightness"] < 1.05
    # the reported details are the binding block's (the solver's own bound beside the bound)
    hinf = data["certificates"]["hinf"]
    assert hinf["details"]["block_bounds"][hinf["details"]["binding_block"]] == hinf["bound"]
    assert hinf["details"]["solver_bound"] == pytest.approx(hinf["bound"], rel=1e-3)
    # both blocks answered by their lean SDPs, and the report says so
    assert hinf["details"]["lean"] is True and "lean_attempt" not in hinf["details"]
    assert hinf["solver"] == "ipm" and data["solver"] == "ipm"    # the default: the built-in IPM
    assert "Answered by the lean SDP (stability, hinf, h2)" in \
        (tmp_path / "c" / "CERTIFICATE.md").read_text()
    assert data["verdict"]["certified"] is True
    assert "Loop certified: sampled" in (tmp_path / "c" / "CERTIFICATE.md").read_text()
    # the truth's discrete loop is the one the simulator runs: its modes equal the loop map's
    # (tested against the simulator elsewhere) for the same PD, delay and load
    from elevdesign.certify.robust_loop import controller_for
    from elevdesign.certify.sampled_loop import sampled_system
    from elevdesign.model.descriptor import load_descriptor

    act = actuator_model(paper)
    desc = load_descriptor(paper, act)
    law = controller_for(paper, "pd", desc)
    sd = sampled_system(paper, desc, law, act, 1e-3, 1)
    s = 0.5
    load = desc.load_min_kg + s * (desc.load_max_kg - desc.load_min_kg)
    mine = np.linalg.eigvals(sd.loop_matrices(s)[0])
    plant = build_plant(paper, load, actuators=act.locations)
    ref = np.linalg.eigvals(closed_loop_matrix(plant, act, linear_controller(
        pd_controller(paper)), delay_samples=1))
    top = np.sort(np.abs(mine))[-20:]
    assert np.allclose(top, np.sort(np.abs(ref))[-20:], rtol=1e-9)


def _two_state(ke: tuple[float, float], delay: int = 1) -> SampledSystem:
    """m(s) x'' = -kr (x - w) - ke x - c x' + u (the rail through a contact stiffness kr, a
    spring ke within a tolerance band), u_k = -kp x_(k-1) - kd v_(k-1), z = x."""
    kr, c, kp, kd, T = 100.0, 2.0, 20.0, 2.0, 0.005
    A = np.array([[0.0, 1.0], [-(kr + ke[0]), -c]])
    slope = np.array([[0.0, 0.0], [-(ke[1] - ke[0]), 0.0]])
    return SampledSystem(E0=np.diag([1.0, 1.0]), E1=np.diag([0.0, 0.5]), A=A,
                         B_u=np.array([[0.0], [1.0]]), B_w=np.array([[0.0], [kr]]),
                         K=np.array([[-kp, -kd]]), C=np.array([[1.0, 0.0]]), sample_time_s=T,
                         delay_samples=delay, A_tol=(slope,))


def test_spring_tolerance_box_certified_with_a_tolerance_dependent_lyapunov_matrix():
    # Issue 13, item 3: the Lyapunov matrix affine in the load *and* in the spring factor
    # (Bernstein coefficients in both): ke +/-20 % certified, the bound at least the discrete
    # loop's norm on an 11 x 11 grid of loads and spring factors, and tight (1.043 measured).
    sys = _two_state((40.0, 60.0))
    truth = 0.0
    for s in np.linspace(0.0, 1.0, 11):
        for k in np.linspace(0.0, 1.0, 11):
            Phi, G, Cz = sys.loop_matrices(float(s), (float(k),))
            truth = max(truth, discrete_hinf_norm(Phi, G, Cz, np.zeros((1, 1)), 0.005))
    cert = sampled_certificate(sys, "hinf")
    assert cert.certified
    assert truth * (1 - 1e-9) <= cert.bound <= 1.06 * truth
    # a band that reaches a negative net stiffness is refused with the corner named
    bad = _two_state((40.0, 60.0))
    bad = SampledSystem(**{**bad.__dict__, "A_tol": (np.array([[0.0, 0.0], [1e3, 0.0]]),)})
    refused = sampled_certificate(bad, "hinf")
    assert refused.outcome == "not_certified" and "tolerance corner (1,)" in refused.status


@pytest.mark.slow   # ~1 min on 2 cores with the built-in IPM (7.5 min with Clarabel): `pytest -m slow`
def test_bundled_skyhook_with_ke_tolerance_certified(paper):
    # ke +/-10 % on every shoe: not certifiable with a ke-independent Lyapunov matrix
    # (continuous loop: infeasible_inaccurate); with the tolerance-dependent one the
    # sampled loop is certified (27.203 vs true 26.835, 1.014; Clarabel 27.218) on 21 loads x
    # 3 factors.
    from elevdesign.certify.job import run_certify

    r = run_certify(paper, "skyhook", ke_tolerance=0.1, workers=2)
    assert r.certificates["hinf"].certified and r.truth("hinf")["holds"]
    assert r.truth("hinf")["tightness"] < 1.05


@pytest.mark.parametrize("delay", [0, 1])
def test_saturated_first_order_loop_gain_is_the_open_loops(delay):
    # Issue 13, item 2 (one-mass case): u = -sat(kf x) on m x' = -c x + u + c w. The linear
    # loop's L2 gain is its DC gain 1 / (1 + kf / c); with the command saturated, a large
    # enough rail input drives the motor to its limit and the loop tends to the open loop,
    # whose gain is 1 -- and no sector feedback can make it larger. The global sector
    # certificate finds exactly that (to 3e-4), whatever the force limit.
    c, kf = 1.0, 5.0
    sys = _first_order(c, 1.0, 1.0, 0.02, kf, delay=delay)
    linear = sampled_certificate(sys, "hinf", pieces=4)
    sat = sampled_certificate(sys, "saturated", pieces=4)
    assert linear.certified and linear.bound == pytest.approx(1 / (1 + kf / c), rel=1e-3)
    assert sat.certified and 1.0 * (1 - 1e-9) <= sat.bound <= 1.0 + 3e-4
    # the simulated saturated loop (a long constant rail input, limit 0.1) approaches it
    phi = np.exp(-c * 0.02)
    x, u_prev, z2, w2, w = 0.0, 0.0, 0.0, 0.0, 50.0
    for _k in range(20000):
        u = float(np.clip(-kf * x, -0.1, 0.1))
        applied = u if delay == 0 else u_prev
        x = phi * x + (1 - phi) / c * applied + (1 - phi) * w
        u_prev = u
        z2, w2 = z2 + x * x, w2 + w * w
    assert 0.99 < np.sqrt(z2 / w2) <= sat.bound


@pytest.mark.slow   # ~110 s: run with `pytest -m slow`
def test_bundled_saturated_skyhook_certificate_bounds_the_simulator(paper, tmp_path):
    # The saturated sky-hook: certified for any rail input and force limit (28.25 mm/mm on
    # the bundled car), above the simulator's energy gain of the saturated loop under the
    # linear loop's worst sinusoid at 21 loads and amplitudes up to 100 mm (command far
    # above the 300 N limit); the report says so.
    assert main(["certify", str(PAPER), "--controller", "skyhook", "--saturated", "--out",
                 str(tmp_path / "c")]) == 0
    data = json.loads((tmp_path / "c" / "certificate.json").read_text())
    sat = data["certificates"]["saturated"]
    truth = data["saturated_truth"]
    assert sat["outcome"] == "certified"
    assert len(truth["loads_kg"]) >= 21
    assert max(r["peak_command_N"] for r in truth["rows"]) > 10 * 300
    assert truth["worst_gain_mm_per_mm"] <= sat["bound"]
    assert "Saturated loop" in (tmp_path / "c" / "CERTIFICATE.md").read_text()
    # at the regional level (1.2 x the linear bound, above the global bound) the regional
    # certificates are the global one's, for every energy: no SDP, no second simulation
    reg = data["certificates"]["regional"]
    assert reg["outcome"] == "certified" and reg["details"]["implied_by"] == "saturated"
    assert data["regional_truth"] is None


def test_lean_attempt_proves_what_the_full_sdp_proves():
    # The lean SDP (with 2 clock pieces: Pi positive at the first knot only; Clarabel's fast
    # settings) is a relaxation of the full one: its bound is at most the full one's up to
    # solver accuracy and still at least the truth; "certified" means its matrices passed the
    # a-posteriori check, which tests Pi at every knot (three knots, two not asked).
    from elevdesign.certify.sampled import _attempt, _Hybrid
    sys = _two_state((40.0, 60.0))
    h = _Hybrid(sys, "hinf")
    truth = max(discrete_hinf_norm(*sys.loop_matrices(float(s), (float(k),)),
                                   np.zeros((1, 1)), 0.005)
                for s in np.linspace(0.0, 1.0, 11) for k in np.linspace(0.0, 1.0, 11))
    lean = _attempt(h, "clarabel", 1e-6, 2, {}, 1.0, lean=True)
    full = _attempt(h, "clarabel", 1e-6, 2, {}, 1.0, lean=False)
    assert lean.certified and full.certified
    assert lean.details["lean"] and not full.details["lean"]
    assert truth * (1 - 1e-9) <= lean.bound <= full.bound * (1 + 1e-3)
    assert full.bound <= 1.06 * truth


def test_the_lean_sdp_without_positivity_is_checked_for_it():
    # The lean SDP poses no positivity of Pi; its conditions then prove only Pi(T) > L' Pi(T)
    # L for the loop's monodromy L. On an unstable loop (m x' = +x: no feedback) a negative
    # Pi meets them all, and the solver returns one: the a-posteriori check must refuse it,
    # and the full SDP (every knot positive) must find no certificate.
    from elevdesign.certify.sampled import _attempt, _Hybrid
    unstable = _first_order(-1.0, 1.0, 1.5, 0.05)
    stab = replace(unstable, B_w=np.zeros((1, 0)), C=np.zeros((0, 1)))
    h = _Hybrid(stab, "stability")
    lean = _attempt(h, "clarabel", 1e-6, 1, {}, 1.0, lean=True)
    assert not lean.certified and "a-posteriori check failed" in lean.status
    full = _attempt(h, "clarabel", 1e-6, 1, {}, 1.0, lean=False)
    assert full.outcome == "not_certified" and full.status == "infeasible"


def test_a_failed_lean_attempt_falls_back_to_the_full_sdp(monkeypatch):
    # any lean outcome but a certificate or an infeasibility proof: the full SDP decides, and
    # the report says how the lean one ended
    import elevdesign.certify.sampled as sampled
    real = sampled._solve

    def crash_when_fast(prob, solver, fast=False, use_ipm=False, on_step=None):
        if fast:
            return "solver error: made up", 0.25, {}
        return real(prob, solver)
    monkeypatch.setattr(sampled, "_solve", crash_when_fast)
    cert = sampled_certificate(_first_order(1.0, 1.0, 1.5, 0.05), "hinf", pieces=2)
    assert cert.certified and not cert.details["lean"]
    assert cert.details["lean_attempt"] == "solver error: made up"
    assert cert.solve_time_s >= 0.25

    def infeasible_when_fast(prob, solver, fast=False, use_ipm=False, on_step=None):
        return ("infeasible", 0.0, {}) if fast else pytest.fail("full SDP after a proof")
    monkeypatch.setattr(sampled, "_solve", infeasible_when_fast)
    cert = sampled_certificate(_first_order(1.0, 1.0, 1.5, 0.05), "hinf", pieces=2)
    assert cert.outcome == "not_certified" and cert.details["lean"]


def test_two_workers_solve_the_largest_sdps_first_and_return_them_in_order():
    # the paper-sized blocks are ordered by expected cost, the answers by the request
    from elevdesign.certify.sampled import _expected_cost
    small, big = _first_order(1.0, 1.0, 1.5, 0.05), _two_state((40.0, 60.0))
    assert _expected_cost("hinf", big) > _expected_cost("hinf", small)
    assert _expected_cost("h2", small) > _expected_cost("hinf", small)
    one = sampled_certificates(big, ("stability", "hinf", "h2"), workers=1)
    two = sampled_certificates(big, ("stability", "hinf", "h2"), workers=2)
    for kind in ("stability", "hinf", "h2"):
        assert two[kind].kind == kind and two[kind].bound == pytest.approx(one[kind].bound,
                                                                          rel=1e-9)
