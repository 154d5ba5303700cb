"""The dynamic law's discrete loop certified one load interval at a time (issue 13, item 4):
a Taylor model of the loop in the load with a certified remainder, a Lyapunov matrix affine in
the load over the interval, Bernstein coefficients. Checked on the one-mass car against the
loop's own matrices and the discrete truth at every load of a fine grid."""

from __future__ import annotations

import dataclasses
import itertools
import json

import numpy as np
import pytest

from elevdesign.certify.law_envelope import law_envelope_certificates
from elevdesign.certify.law_intervals import interval_certificate, loop_taylor_model
from elevdesign.certify.sampled_loop import discrete_hinf_norm
from elevdesign.errors import ModelError

from .conftest import PAPER
from .test_certify_dynamic import T, _one_mass, _two_masses


def _scaled_loop(sys, s: float, scale: np.ndarray) -> np.ndarray:
    Phi, G, _ = sys.loop_matrices(s)
    return np.hstack([Phi / scale[:, None] * scale[None, :], G / scale[:, None]])


def _truth(sys, lo: float, hi: float, points: int = 41) -> float:
    return max(discrete_hinf_norm(*sys.loop_matrices(float(s)), np.zeros((1, 1)), T)
               for s in np.linspace(lo, hi, points))


@pytest.mark.parametrize(("lo", "hi", "degree"),
                         [(0.0, 1.0, 12), (0.0, 0.25, 3), (0.4, 0.6, 1), (0.9, 1.0, 6)])
def test_taylor_model_remainder_covers_the_loop_at_every_load(lo, hi, degree):
    # the certified remainder is never below the polynomial's true deviation from the loop
    # (101 loads, the ends included), and not vacuous: within 2x of it (plus round-off)
    sys = _one_mass(delay=1)
    tm = loop_taylor_model(sys, lo, hi, degree)
    dev = max(np.linalg.norm(_scaled_loop(sys, float(s), tm.scale) - tm.polynomial(float(s)), 2)
              for s in np.linspace(lo, hi, 101))
    assert dev <= tm.remainder
    assert tm.remainder <= 2.0 * dev + 1e-10
    # the Bernstein form is the same polynomial
    theta = 0.3
    q = tm.degree
    from math import comb
    bern = sum(comb(q, i) * theta ** i * (1 - theta) ** (q - i) * b
               for i, b in enumerate(tm.bernstein()))
    assert np.allclose(bern, tm.polynomial(lo + theta * (hi - lo)), atol=1e-12, rtol=0)


@pytest.mark.slow   # the SDP tests of this file: ~50 s together (run with `pytest -m slow`)
@pytest.mark.parametrize(("delay", "m1"), [(0, 1.2), (1, 2.0)])
def test_interval_certificate_bounds_the_truth_tightly_over_the_envelope(delay, m1):
    # the hybrid certificate of the same loop is 1.024x / 1.111x the truth
    # (test_certify_dynamic); one interval with a Lyapunov matrix affine in the load over it:
    # measured 1.0001x / 1.0016x
    sys = _one_mass(delay=delay, m1=m1)
    cert = interval_certificate(sys, 0.0, 1.0, "hinf", degree=12)
    truth = _truth(sys, 0.0, 1.0)
    assert cert.certified, cert.status
    assert cert.bound >= truth * (1 - 1e-9)
    assert cert.bound <= 1.005 * truth


@pytest.mark.slow
def test_interval_certificates_cover_the_envelope_piece_by_piece():
    # each interval's bound covers that interval's truth; the pieces' largest is the
    # envelope's bound, tighter than one piece's with a constant Lyapunov matrix
    sys = _one_mass(delay=1)
    edges = [0.0, 0.25, 0.5, 1.0]
    bounds = []
    for lo, hi in itertools.pairwise(edges):
        cert = interval_certificate(sys, lo, hi, "hinf", degree=8)
        truth = _truth(sys, lo, hi, 21)
        assert cert.certified and truth * (1 - 1e-9) <= cert.bound <= 1.005 * truth
        bounds.append(cert.bound)
    assert bounds[0] < bounds[1] < bounds[2]          # the norm grows with the mass here
    # one Lyapunov matrix for the whole of [0, 0.25]: the mode moves, the bound loosens
    # (measured 1.48x)
    const = interval_certificate(sys, 0.0, 0.25, "hinf", degree=8, affine_in_load=False)
    assert const.bound > 1.2 * bounds[0]


def test_unstable_law_is_not_certified_on_any_interval():
    sys = _one_mass(sky=-400.0)
    cert = interval_certificate(sys, 0.0, 0.5, "hinf", degree=6)
    assert not cert.certified and cert.bound == float("inf")
    env = law_envelope_certificates(sys, ("hinf", "h2"))
    assert all(c.outcome == "not_certified" and "unstable" in c.status for c in env.values())


def test_interval_certificate_refusals():
    sys = _one_mass()
    with pytest.raises(ModelError, match="dynamic law"):
        loop_taylor_model(dataclasses.replace(sys, law=None), 0.0, 1.0)
    with pytest.raises(ModelError, match="lo < hi"):
        loop_taylor_model(sys, 0.6, 0.4)
    # a mass range so wide that the mass matrix's inverse has a pole near the interval
    wide = _one_mass(m0=1.0, m1=40.0)
    with pytest.raises(ModelError, match="narrower"):
        loop_taylor_model(wide, 0.0, 1.0)


@pytest.fixture(scope="module")
def tiny_pair():
    """Two one-mass cars whose laws are coupled by 1e-8 (relative), and their interval
    certificates (2 intervals, degree 8)."""
    tiny = _two_masses(1e-8)
    return tiny, law_envelope_certificates(tiny, ("hinf", "h2"), intervals=2, degree=8)


@pytest.mark.slow
def test_split_loop_is_checked_on_the_whole_loop_interval_by_interval(tiny_pair):
    # the law's round-off coupling between two blocks: certified apart, checked on the whole
    # loop with the coupling in (H-infinity and H2 at 1e-8); at 5e-7 H-infinity still
    # holds and the H2 check refuses (as the hybrid's does: a margin of 1e-7 in H2's
    # Lyapunov inequality cannot absorb it) -- a failure, never an assumed-away coupling
    tiny, certs = tiny_pair
    truth = max(discrete_hinf_norm(*tiny.loop_matrices(float(s)), np.zeros((2, 2)), T)
                for s in np.linspace(0.0, 1.0, 41))
    for kind in ("hinf", "h2"):
        cert = certs[kind]
        assert cert.certified, cert.status
        assert cert.details["whole_loop_check"]["max_eigenvalue"] < 0
        assert len(cert.details["intervals"]) == 2
    assert truth * (1 - 1e-9) <= certs["hinf"].bound <= 1.002 * truth
    loose = law_envelope_certificates(_two_masses(5e-7), ("h2",), intervals=2, degree=8)["h2"]
    assert loose.outcome == "solver_failure" and "whole loop" in loose.status


@pytest.mark.slow
def test_dynamic_law_report_shows_the_interval_certificates(tmp_path, tiny_pair):
    from elevdesign.certify.job import CertifyReport, not_requested
    from elevdesign.report.certificate import write_certificate

    tiny, found = tiny_pair
    certs = {k: found.get(k, not_requested(k, "ipm")) for k in ("stability", "hinf", "h2")}
    loads = np.linspace(0.0, 1.0, 21)
    truth = [discrete_hinf_norm(*tiny.loop_matrices(float(s)), np.zeros((2, 2)), T)
             for s in loads]
    report = CertifyReport(
        problem="two masses", source="test", controller="lqg_comfort", output="displacement",
        solver="ipm", lyapunov="test", ke_tolerance=0.0, ce_tolerance=0.0, load_min_kg=400.0,
        load_max_kg=1000.0, enclosure_error=0.0, enclosure_loads=2, certificates=certs,
        truth_loads_kg=list(400.0 + 600.0 * loads), true_hinf=truth, true_h2=[0.09] * 21,
        loop="sampled",
        sample_time_s=T, delay_samples=1, clock_pieces=1,
        law={"meaning": "a test law", "states": 2, "sensors": ["acc_a", "acc_b"],
             "commands": ["f_a", "f_b"], "spectral_radius": 0.995})
    assert report.verdict()[0]
    write_certificate(report, tmp_path)
    text = (tmp_path / "CERTIFICATE.md").read_text()
    assert "## Interval certificates of the law's loop" in text
    assert "| 400 - 700 |" in text and "| 700 - 1000 |" in text
    assert text.count("| H-infinity: load interval") == 1 and "| H2: load interval" in text
    assert "stability | not_requested" in text
    rows = json.loads((tmp_path / "certificate.json").read_text())[
        "certificates"]["hinf"]["details"]["intervals"]
    assert [r["lo"] for r in rows] == [0.0, 0.5] and all(r["bound"] > 0 for r in rows)
    assert "checked on the whole loop" in text
    assert (tmp_path / "certificate.png").stat().st_size > 10_000


def test_run_certify_refuses_what_the_interval_certificate_does_not_cover():
    from elevdesign import load_problem
    from elevdesign.certify.job import run_certify

    problem = load_problem(PAPER)
    with pytest.raises(ModelError, match="tolerances with a dynamic law"):
        run_certify(problem, "lqg_comfort", "comfort", ke_tolerance=0.1)
    with pytest.raises(ModelError, match="for the dynamic laws' interval"):
        run_certify(problem, "pd", load_intervals=4)
    with pytest.raises(ModelError, match="a degree from 1 to 20"):
        run_certify(problem, "lqg_comfort", "comfort", taylor_degree=0)
    with pytest.raises(ModelError, match="interval SDPs are solved by ipm or clarabel"):
        run_certify(problem, "lqg_comfort", "comfort", solver="scs")
    with pytest.raises(ModelError, match="choose one of ipm, clarabel"):
        law_envelope_certificates(_one_mass(), ("hinf",), solver="scs")


def test_a_running_interval_sdp_reports_progress(monkeypatch):
    from elevdesign.certify import law_envelope

    monkeypatch.setattr(law_envelope, "HEARTBEAT_S", 0.01)
    lines: list[str] = []
    law_envelope_certificates(_one_mass(), ("hinf",), intervals=1, degree=6,
                              progress=lines.append)
    beats = [ln for ln in lines if ln.startswith("interval certificate: hinf SDP on")]
    assert beats and "hinf SDP on 6 states, load interval [0, 1]: " in beats[0]
    assert beats[0].endswith(" s") and ("IPM step" in beats[-1] or "running" in beats[-1])
    assert lines[-1] == "interval certificate: 1 of 1 SDPs solved"


def test_interval_sdps_that_do_not_fit_in_memory_are_refused_or_run_one_at_a_time(monkeypatch):
    # the estimate is calibrated on the bundled car: the x block at degree 3 measured 1.5 GB
    # (IPM) and 3.2 GB (Clarabel), the y block at degree 8 2.9 GB (IPM) and 9.3 GB (Clarabel);
    # the estimate covers each, with a margin of at most 60 %
    from elevdesign.certify import law_envelope

    for (n, q), measured in {(49, 3): {"ipm": 1.5e9, "clarabel": 3.2e9},
                             (53, 8): {"ipm": 2.9e9, "clarabel": 9.3e9}}.items():
        for solver, peak in measured.items():
            est = law_envelope.interval_sdp_memory_bytes(n, 4, q, "hinf", solver)
            assert peak <= est <= 1.6 * peak, (n, solver, est / peak)
    need = law_envelope.interval_sdp_memory_bytes(6, 1, 6, "hinf", "ipm")
    monkeypatch.setattr(law_envelope, "available_memory_bytes", lambda: 0.5 * need)
    with pytest.raises(ModelError, match="lower --taylor-degree"):
        law_envelope_certificates(_one_mass(), ("hinf",), intervals=2, degree=6)
    monkeypatch.setattr(law_envelope, "available_memory_bytes", lambda: 1.5 * need)
    lines: list[str] = []
    cert = law_envelope_certificates(_one_mass(), ("hinf",), intervals=2, degree=6, workers=2,
                                     progress=lines.append)["hinf"]
    assert cert.certified and any("one SDP at a time" in ln for ln in lines)


@pytest.mark.parametrize("kind", ["hinf", "h2"])
@pytest.mark.parametrize("affine", [True, False])
def test_interval_cone_program_is_the_bernstein_conditions(kind, affine):
    # the directly built SDP against the a-posteriori check's own matrices
    # (law_intervals._hinf_matrices / _h2_matrices, built another way): at a random point
    # every cone block's slack is svec(-margin I - condition), to round-off
    from elevdesign.certify import law_intervals as li
    from elevdesign.certify.interval_sdp import interval_cone_program, svec

    tm = loop_taylor_model(_one_mass(delay=1), 0.1, 0.6, 4)
    margin, young = 1e-7, li._young(tm)
    sdp = interval_cone_program(tm, kind, margin, li.DECAY_MARGIN, young, affine)
    prog = sdp.program
    x = np.random.default_rng(7).normal(size=prog.c.size)
    Ps, level, pbar = sdp.unpack(x)
    s = prog.h - prog.G @ x
    n = sdp.n
    expected = [np.array([level])] if kind == "hinf" else []
    expected.append(np.array([pbar]))
    for P in Ps:
        expected += [svec(P - margin * np.eye(n)), svec(pbar * np.eye(n) - P)]
    K = 2 * tm.degree + 1
    Pk = [(1 - k / K) * Ps[0] + (k / K) * Ps[1] for k in range(K + 1)]
    if kind == "hinf":
        for M, P in zip(li._hinf_matrices(tm, Ps, level, pbar), Pk, strict=True):
            M = M.copy()
            M[:n, :n] += li.DECAY_MARGIN * P
            expected.append(svec(-M - margin * np.eye(M.shape[0])))
    else:
        lyap, gram = li._h2_matrices(tm, Ps, level, pbar)
        for M, P in zip(lyap, Pk, strict=True):
            expected.append(svec(-(M + li.DECAY_MARGIN * P) - margin * np.eye(n)))
        expected += [svec(-M - margin * np.eye(M.shape[0])) for M in gram]
    want = np.concatenate(expected)
    assert s.shape == want.shape
    assert np.abs(s - want).max() <= 1e-11 * max(1.0, np.abs(want).max())
    # the objective: mu, or trace W
    obj = level if kind == "hinf" else np.trace(level)
    assert prog.c @ x == pytest.approx(obj, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("kind", ["hinf", "h2"])
def test_the_ipm_and_clarabel_prove_the_same_interval_bound(kind):
    # two solvers on the same cone program; the a-posteriori check decides both
    # (one-mass, [0, 0.5], degree 6: measured within 2e-6 of each other)
    sys = _one_mass(delay=1)
    tm = loop_taylor_model(sys, 0.0, 0.5, 6)
    ipm = interval_certificate(sys, 0.0, 0.5, kind, 6, model=tm, solver="ipm", fallback=False)
    cla = interval_certificate(sys, 0.0, 0.5, kind, 6, model=tm, solver="clarabel")
    assert ipm.certified and cla.certified
    assert ipm.details["solver"] == "ipm" and cla.details["solver"] == "clarabel"
    assert ipm.bound == pytest.approx(cla.bound, rel=1e-4)
    if kind == "hinf":
        truth = _truth(sys, 0.0, 0.5)
    else:
        from elevdesign.certify.dynamic_loop import discrete_h2_norm

        truth = max(discrete_h2_norm(*sys.loop_matrices(float(s))) for s in np.linspace(0, .5, 21))
    assert truth * (1 - 1e-9) <= min(ipm.bound, cla.bound)
