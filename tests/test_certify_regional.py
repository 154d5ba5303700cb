"""Regional certificates of the saturated sampled loop (issue 13, item 2): an unstable
one-mass plant whose region of attraction is known in closed form, the least-energy
saturating input, and the bundled PD end to end (slow)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from elevdesign.certify.regional import regional_certificate
from elevdesign.certify.sampled import SampledSystem, sampled_certificate

from .conftest import PAPER

A_OPEN, KF, U0, T_S = 1.0, 5.0, 0.1, 0.02


def _unstable(delay: int) -> SampledSystem:
    """x' = a x + u + w (a > 0: unstable without the motor), u_k = -sat(kf x_(k-d)), z = x."""
    return SampledSystem(E0=np.array([[1.0]]), E1=np.array([[0.0]]), A=np.array([[A_OPEN]]),
                         B_u=np.array([[1.0]]), B_w=np.array([[1.0]]), K=np.array([[-KF]]),
                         C=np.array([[1.0]]), sample_time_s=T_S, delay_samples=delay)


def _escape_energy(delay: int) -> float:
    """Least energy of a constant rail input (over its length) that makes the saturated
    loop diverge, by bisection on the amplitude for each length: an upper bound on the
    smallest energy any input needs to leave the region of attraction."""
    phi = np.exp(A_OPEN * T_S)
    gu = (phi - 1) / A_OPEN

    def diverges(w: float, n: int) -> bool:
        x, prev = 0.0, 0.0
        for k in range(n + 2000):
            u = float(np.clip(-KF * x, -U0, U0))
            applied = u if delay == 0 else prev
            x = phi * x + gu * applied + gu * (w if k < n else 0.0)
            prev = u
            if abs(x) > 10 * U0 / A_OPEN:
                return True
        return False

    best = np.inf
    for n in (5, 10, 20, 40, 80, 160, 320):
        lo, hi = 0.0, 100.0
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if diverges(mid, n) else (mid, hi)
        best = min(best, hi ** 2 * n)
    return best


@pytest.fixture(scope="module")
def one_sample_delay():
    """The one-mass loop with one sample of delay, its linear H-infinity certificate and its
    regional stability certificate (Clarabel), shared by the tests below."""
    sys = _unstable(1)
    return (sys, sampled_certificate(sys, "hinf", pieces=4),
            regional_certificate(sys, None, U0, pieces=4))


@pytest.mark.parametrize("delay", [pytest.param(0, marks=pytest.mark.slow), 1])  # ~18 s each
def test_regional_certificate_of_an_unstable_plant_respects_its_region_of_attraction(
        delay, request):
    # The motor limit u0 holds the plant only while a |x| < u0: the held saturated command
    # -u0 makes x* = u0 / a an equilibrium (x+ - x* = phi (x - x*)), so no region certified
    # to return to rest may contain the state (x*, u_h = -u0, w_h = 0, buffer -u0). The global
    # sector certificate must fail (it includes the motor switched off); the regional one
    # must exclude that point, reach well towards it, and need less energy than any constant
    # rail input that makes the loop diverge.
    if delay == 1:
        sys, _linear, stab = request.getfixturevalue("one_sample_delay")
    else:
        sys = _unstable(delay)
        stab = regional_certificate(sys, None, U0, pieces=4)
    assert not sampled_certificate(sys, "saturated", pieces=4).certified
    assert stab.kind == "regional_stability" and stab.certified
    energy = stab.details["energy_bound"]
    Pi = stab.matrices["lyapunov_end"][0]         # W(T, zeta) = zeta' Pi zeta, E = 1
    chi_star = np.r_[U0 / A_OPEN, -U0, 0.0, [-U0] * delay]
    reach = np.sqrt(energy / (chi_star @ Pi @ chi_star))
    assert 0.5 < reach < 1.0                      # measured 0.62 (delay 0), 0.59 (delay 1)
    # the generalised sector condition buys energy beyond the linear region (G = 0, the
    # first solve): measured +56 % / +53 %
    linear_region = stab.details["iterations"][0]["energy"]
    assert energy > 1.3 * linear_region
    escape = _escape_energy(delay)                # measured 0.97 / 0.95 (certified 0.23 / 0.22)
    assert energy < escape
    # with an L2 level: certified at the level asked (a posteriori), beyond the linear
    # region too, and (being also a stability certificate) short of the divergence
    gain = regional_certificate(sys, 3.0, U0, pieces=4)
    assert gain.certified and gain.bound <= 3.0 * (1 + 1e-6)
    assert linear_region < gain.details["energy_bound"] < escape


def test_regional_energy_at_a_very_high_level_approaches_the_stability_energy(
        one_sample_delay):
    # At level gamma the supply rate is |w|^2 - |z / gamma|^2 (the output scaled by the
    # level): as gamma grows the SDP tends to the stability one, so the energy must too.
    # Posed with mu = gamma^2 instead, Clarabel stopped "optimal" far from the optimum
    # (measured at 1000 x the linear bound: 0.0144 against 0.214).
    sys, linear, stab = one_sample_delay
    high = regional_certificate(sys, 1000.0 * linear.bound, U0, pieces=4)
    assert high.certified and high.bound <= 1000.0 * linear.bound * (1 + 1e-6)
    assert high.details["energy_bound"] >= 0.95 * stab.details["energy_bound"]  # 1.004


def test_regional_search_with_the_builtin_interior_point_method(one_sample_delay):
    # The same search with the normal-equations IPM: its points pass the same a-posteriori
    # check; its energy near Clarabel's (measured 0.2265 against 0.2141: its alternation
    # goes one decade further), the held equilibrium (x*, -u0, 0, -u0) still outside
    sys, _linear, ref = one_sample_delay
    ipm = regional_certificate(sys, None, U0, pieces=4, solver="ipm")
    assert ipm.certified and ipm.solver == "ipm"
    assert all(step["solver"] == "ipm" for step in ipm.details["iterations"])
    energy = ipm.details["energy_bound"]
    assert 0.9 * ref.details["energy_bound"] <= energy <= 1.2 * ref.details["energy_bound"]
    Pi = ipm.matrices["lyapunov_end"][0]
    chi_star = np.r_[U0 / A_OPEN, -U0, 0.0, -U0]
    assert np.sqrt(energy / (chi_star @ Pi @ chi_star)) < 1.0


def test_regional_level_below_the_linear_bound_is_not_certified():
    sys = _unstable(0)
    linear = sampled_certificate(sys, "hinf", pieces=4)
    out = regional_certificate(sys, 0.9 * linear.bound, U0, pieces=4)
    assert out.outcome == "not_certified" and out.bound is None
    with pytest.raises(ValueError, match="level"):
        regional_certificate(sys, -1.0, U0)
    with pytest.raises(ValueError, match="force_limit"):
        regional_certificate(sys, 1.0, float("nan"))


def test_least_energy_saturating_input_reaches_the_limit_at_the_saturation_energy(paper):
    # Scaled to energy E_sat the time-reversed impulse response drives the *linear* loop's
    # command exactly to the force limit at its last sample; random inputs of that energy
    # stay below (Cauchy-Schwarz: it is the most efficient one).
    from elevdesign.certify import job
    from elevdesign.certify.regional_truth import least_energy_saturating_input
    from elevdesign.certify.sampled_loop import discrete_loop, plant_and_gain

    act = job.actuator_model(paper)
    desc = job.load_descriptor(paper, act)
    law = job.controller_for(paper, "pd", desc)
    loads = np.array([0.0, 800.0, 1600.0])
    shape, e_sat, load, motor = least_energy_saturating_input(paper, law, desc, loads, act, 1)
    assert np.sum(shape ** 2) == pytest.approx(1.0, rel=1e-12)
    A, B, _C = discrete_loop(paper, law, desc, load, act, 1e-3, 1)
    Kx = plant_and_gain(paper, law, desc, load, act)[1]

    def peak_command(w: np.ndarray) -> float:
        X, peak = np.zeros(A.shape[0]), 0.0
        for wk in w:
            X = A @ X + B @ wk
            peak = max(peak, abs(float(Kx[motor] @ X[:Kx.shape[1]])))
        return peak

    w = shape * np.sqrt(e_sat)
    assert peak_command(w) == pytest.approx(act.force_limit_N, rel=1e-6)
    rng = np.random.default_rng(7)
    for _ in range(3):
        r = rng.standard_normal(shape.shape)
        assert peak_command(r * np.sqrt(e_sat / np.sum(r ** 2))) < act.force_limit_N


@pytest.mark.slow   # ~5-6 min: run with `pytest -m slow`
def test_bundled_pd_saturated_regional_certificate_holds_in_the_simulator(tmp_path):
    # The paper's PD: the global sector certificate fails (its compensation is positive
    # feedback of the spring); the regional ones hold at the 300 N limit, and every
    # simulated run at or below the certified energy at 21 loads stays within the level
    # and returns to rest.
    from elevdesign.cli import main

    rc = main(["certify", str(PAPER), "--controller", "pd", "--saturated", "--out",
               str(tmp_path / "c")])
    data = json.loads((tmp_path / "c" / "certificate.json").read_text())
    reg, stab = data["certificates"]["regional"], data["certificates"]["regional_stability"]
    assert data["certificates"]["saturated"]["outcome"] != "certified"
    assert reg["outcome"] == "certified" and stab["outcome"] == "certified"
    rt = data["regional_truth"]
    assert len(rt["loads_kg"]) >= 21 and not rt["contradicted"]
    at_cert = [r for r in rt["rows"] if r["energy_multiple"] == 1.0]
    assert len(at_cert) == 3
    for r in at_cert:
        assert all(g is not None and g <= reg["bound"] for g in r["gain_mm_per_mm"])
        assert all(r["settled"])
    assert rc == 0 and data["verdict"]["certified"]
    assert (tmp_path / "c" / "certificate_regional.png").stat().st_size > 10_000
    assert "regional" in (tmp_path / "c" / "CERTIFICATE.md").read_text()


@pytest.mark.parametrize("factor", ["0.5", "1", "nan"])
def test_a_regional_level_factor_not_above_one_is_refused(factor, capsys):
    from elevdesign.cli import main

    assert main(["certify", str(PAPER), "--controller", "pd", "--saturated",
                 "--regional-level-factor", factor]) == 2
    assert "regional level factor" in capsys.readouterr().err
