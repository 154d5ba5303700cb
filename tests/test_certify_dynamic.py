"""Certificates of a dynamic law on the car's sensors (issue 13, item 4: the comfort LQG and the
comfort MPC's unconstrained law). The law's accelerometers read M(s)^-1 (...), carried as jump
variables with Finsler's lemma; checked on a one-mass car against a step-by-step simulation and
the discrete truth, and on the bundled car against the simulator and python-control."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm

from elevdesign import build_plant, load_problem
from elevdesign.certify.dynamic_loop import (
    _check_sensor_rows,
    dynamic_discrete_loop,
    dynamic_law,
    dynamic_sampled_system,
    dynamic_true_norms,
    sensor_rows,
)
from elevdesign.certify.job import run_certify
from elevdesign.certify.sampled import (
    LAW_COUPLING_DUST,
    SampledLaw,
    SampledSystem,
    sampled_certificates,
    split_sampled,
)
from elevdesign.certify.sampled_loop import discrete_hinf_norm
from elevdesign.control.factory import actuator_model, lqg_controller
from elevdesign.control.linear_map import closed_loop_matrix
from elevdesign.errors import ModelError
from elevdesign.model.descriptor import load_descriptor
from elevdesign.model.sensors import SensorModel
from elevdesign.sim.closed_loop import simulate_closed_loop
from elevdesign.sim.excitation import Excitation

from .conftest import PAPER, stepped_under_random_rails

T = 1e-3
_POINTS = [f"car_{ax}{i}_m" for ax in "xy" for i in (1, 2, 3, 4)]


def _one_mass(m0: float = 1.0, m1: float = 2.0, k: float = 100.0, c: float = 2.0,
              sky: float = 30.0, leak: float = 0.995, delay: int = 1) -> SampledSystem:
    """m(s) v' = -k q - c v + u + k w, q' = v, z = q; the law integrates the accelerometer
    (a leaky velocity estimate xi) and commands -sky xi: a sky-hook on the acceleration. In
    energy coordinates (q by sqrt(k), v by the middle mass's sqrt), as the car's."""
    Sq, Sv = 1.0 / np.sqrt(k), 1.0 / np.sqrt(0.5 * (m0 + m1))
    S, R = np.diag([Sq, Sv]), np.diag([1.0 / Sq, Sv])
    law = SampledLaw(Ac=np.array([[leak]]), Bc=np.array([[T]]), Cc=np.array([[-sky]]),
                     Dc=np.zeros((1, 1)), Cy=np.zeros((1, 2)), Ya=np.array([[Sv]]),
                     rate_rows=(1,))
    return SampledSystem(E0=R @ np.diag([1.0, m0]) @ S, E1=R @ np.diag([0.0, m1 - m0]) @ S,
                         A=R @ np.array([[0.0, 1.0], [-k, -c]]) @ S,
                         B_u=R @ np.array([[0.0], [1.0]]), B_w=R @ np.array([[0.0], [k]]),
                         K=np.zeros((1, 2)), C=np.array([[1.0, 0.0]]) @ S, sample_time_s=T,
                         delay_samples=delay, law=law)


def _stepped(sys: SampledSystem, s: float, w: np.ndarray) -> np.ndarray:
    """The one-mass loop sample by sample: the accelerometer read from the car's equation
    with the held command and rail, the law, then the flow over one period (expm)."""
    E, A = sys.E(s), sys.A_at(s)
    Ac = np.linalg.solve(E, A)
    Bc = np.linalg.solve(E, np.hstack([sys.B_u, sys.B_w]))
    blk = np.zeros((4, 4))
    blk[:2, :2], blk[:2, 2:] = Ac, Bc
    ph = expm(blk * T)
    x, xi, u_h, w_h = np.zeros(2), np.zeros(1), 0.0, 0.0
    buf = [0.0] * sys.delay_samples
    law = sys.law
    z = []
    for wk in w:
        z.append(float((sys.C @ x)[0]))
        acc = np.linalg.solve(E, A @ x + sys.B_u[:, 0] * u_h + sys.B_w[:, 0] * w_h)[1]
        f = float((law.Cc @ xi + law.Dc @ (law.Ya @ [acc]))[0])
        xi = law.Ac @ xi + law.Bc @ (law.Ya @ [acc])
        buf.append(f)
        u_h, w_h = buf.pop(0), wk
        x = ph[:2, :2] @ x + ph[:2, 2] * u_h + ph[:2, 3] * w_h
    return np.asarray(z)


@pytest.mark.parametrize("delay", [0, 1])
def test_one_mass_dynamic_law_loop_is_the_stepped_loop(delay):
    sys = _one_mass(delay=delay)
    w = np.random.default_rng(3).normal(size=400)
    for s in (0.0, 0.37, 1.0):
        Phi, G, Cz = sys.loop_matrices(s)
        X, z = np.zeros(Phi.shape[0]), []
        for wk in w:
            z.append(float((Cz @ X)[0]))
            X = Phi @ X + G[:, 0] * wk
        ref = _stepped(sys, s, w)
        assert np.abs(np.asarray(z) - ref).max() <= 1e-12 * np.abs(ref).max()


@pytest.mark.parametrize(("delay", "m1", "tightness"), [(0, 1.2, 1.03), (1, 2.0, 1.12)])
def test_one_mass_dynamic_law_certificate_bounds_the_truth_at_every_load(delay, m1, tightness):
    # the accelerometer's M(s)^-1 is not affine in s: without the Finsler multiplier the law
    # would read a wrong acceleration between the ends; the bound must cover the discrete
    # truth at every load of a fine grid, and be tight -- the more so the narrower the mass
    # range (measured: 1.022 at m1/m0 = 1.05, 1.024 at 1.2, 1.111 at 2; a multiplier
    # quadratic in s gives the same, so the Lyapunov matrix's affinity in s is what costs)
    sys = _one_mass(delay=delay, m1=m1)
    certs = sampled_certificates(sys, ("stability", "hinf", "h2"), "ipm")
    assert all(c.certified for c in certs.values()), {k: c.status for k, c in certs.items()}
    hinf = [discrete_hinf_norm(*sys.loop_matrices(float(s)), np.zeros((1, 1)), T)
            for s in np.linspace(0.0, 1.0, 41)]
    h2 = []
    for s in np.linspace(0.0, 1.0, 41):
        Phi, G, Cz = sys.loop_matrices(float(s))
        from scipy.linalg import solve_discrete_lyapunov
        P = solve_discrete_lyapunov(Phi, G @ G.T)
        h2.append(float(np.sqrt(np.trace(Cz @ P @ Cz.T))))
    assert certs["hinf"].bound >= max(hinf) * (1 - 1e-9)
    assert certs["hinf"].bound <= tightness * max(hinf)
    assert certs["h2"].bound >= max(h2) * (1 - 1e-9)
    # the sampled H2's held-rail looseness (docs/CERTIFICATES.md): 6.1x here, 3.9x with three
    # clock pieces, at a fixed load too
    assert certs["h2"].bound <= 8.0 * max(h2)


def test_one_mass_unstable_dynamic_law_is_not_certified():
    sys = _one_mass(sky=-400.0)            # negative sky-hook: positive feedback of velocity
    assert np.abs(np.linalg.eigvals(sys.loop_matrices(0.0)[0])).max() > 1.0
    cert = sampled_certificates(sys, ("hinf",), "ipm")["hinf"]
    assert cert.outcome == "not_certified" and "unstable" in cert.status


def _two_masses(coupling: float) -> SampledSystem:
    """Two one-mass cars side by side whose laws are coupled by ``coupling`` (relative)."""
    a, b = _one_mass(), _one_mass(m0=1.5, k=150.0)

    def bd(x, y):
        return np.block([[x, np.zeros((x.shape[0], y.shape[1]))],
                         [np.zeros((y.shape[0], x.shape[1])), y]])
    la, lb = a.law, b.law
    Ac = bd(la.Ac, lb.Ac)
    Ac[0, 1] = Ac[1, 0] = coupling * la.Ac[0, 0]
    law = SampledLaw(Ac=Ac, Bc=bd(la.Bc, lb.Bc), Cc=bd(la.Cc, lb.Cc), Dc=bd(la.Dc, lb.Dc),
                     Cy=bd(la.Cy, lb.Cy), Ya=bd(la.Ya, lb.Ya), rate_rows=(1, 3))
    return SampledSystem(E0=bd(a.E0, b.E0), E1=bd(a.E1, b.E1), A=bd(a.A, b.A),
                         B_u=bd(a.B_u, b.B_u), B_w=bd(a.B_w, b.B_w), K=np.zeros((2, 4)),
                         C=bd(a.C, b.C), sample_time_s=T, delay_samples=1, law=law)


def test_law_round_off_coupling_is_split_and_checked_on_the_whole_loop():
    tiny, real = _two_masses(1e-8), _two_masses(1e-2)
    assert len(split_sampled(tiny)) == 2 and len(split_sampled(real)) == 1
    truth = max(discrete_hinf_norm(*tiny.loop_matrices(float(s)), np.zeros((2, 2)), T)
                for s in np.linspace(0.0, 1.0, 21))
    for kind in ("hinf", "h2"):
        cert = sampled_certificates(tiny, (kind,), "ipm")[kind]
        assert cert.certified, cert.status
        check = cert.details["whole_loop_check"]
        assert check["max_eigenvalue"] < 0
        assert check["law_coupling_dropped_relative"] == pytest.approx(1e-8, rel=1e-6)
    assert truth * (1 - 1e-9) <= sampled_certificates(tiny, ("hinf",), "ipm")["hinf"].bound \
        <= 1.12 * truth
    # a coupling below the dust threshold but not below what the blocks' margin absorbs: the
    # whole-loop check refuses the blocks' H2 certificate rather than assume it away
    loose = _two_masses(0.5 * LAW_COUPLING_DUST)
    assert len(split_sampled(loose)) == 2
    h2 = sampled_certificates(loose, ("h2",), "ipm")["h2"]
    assert h2.outcome == "solver_failure" and "whole loop" in h2.status


@pytest.fixture(scope="module")
def paper_lqg():
    problem = load_problem(PAPER)
    act = actuator_model(problem)
    desc = load_descriptor(problem, act)
    return problem, act, desc, dynamic_law(problem, "lqg_comfort")


def test_sensor_rows_are_the_plants_accelerometers_and_gaps(paper_lqg):
    problem, act, desc, lin = paper_lqg
    Cy, Ya = sensor_rows(desc, tuple(lin.measurement_names))
    assert np.count_nonzero(np.abs(Ya).sum(axis=1)) == 8     # the 8 accelerometers
    assert np.count_nonzero(np.abs(Cy).sum(axis=1)) == 8     # the 8 gap sensors
    assert _check_sensor_rows(problem, desc, lin, act, Cy, Ya) < 1e-10


def test_lqg_truth_loop_is_the_simulators(paper_lqg):
    # the comfort LQG as the simulator runs it (its Kalman filter and Wd filter, sensors one
    # sample old and noise-free, no force limit reached) against the truth's discrete loop
    problem, act, _desc, lin = paper_lqg
    big = dataclasses.replace(act, force_limit_N=1e9)
    load = 1100.0
    A, B, C = dynamic_discrete_loop(problem, lin, load, act, T, 1, output="displacement")
    t, w, z = stepped_under_random_rails(A, B, C, T)
    nominal = build_plant(problem, problem.load.nominal_kg, actuators=act.locations)
    ctrl = lqg_controller(problem, nominal, cost="comfort", actuator=big)
    plant = build_plant(problem, load, actuators=act.locations)
    res = simulate_closed_loop([plant], [Excitation("r", t, w)], ctrl, actuator=big,
                               sensors=SensorModel(delay_s=T), outputs=_POINTS)
    sim = res.outputs[0, 0, :, :8] * 1e3
    assert np.abs(sim).max() > 1e-3
    assert np.abs(sim - z).max() <= 1e-9 * np.abs(sim).max()


@pytest.mark.parametrize("output", ["comfort", "displacement"])
def test_lqg_certificate_system_is_the_truths_loop(paper_lqg, output):
    # three constructions of one loop: the certificate's hybrid system (descriptor, delay on
    # the command, accelerations from the car's equations), the truth (centre-of-mass plant,
    # delay on the measurements) and python-control-free closed_loop_matrix (modes only)
    problem, act, desc, lin = paper_lqg
    sd = dynamic_sampled_system(problem, desc, lin, act, T, 1, output)
    for load in (desc.load_min_kg, 555.0, desc.load_max_kg):
        Phi, G, Cz = sd.loop_matrices(desc.fraction(load))
        A, B, C = dynamic_discrete_loop(problem, lin, load, act, T, 1, output=output)
        for f_hz in (0.5, 3.0, 40.0):
            zz = np.exp(2j * np.pi * f_hz * T)
            mine = Cz @ np.linalg.solve(zz * np.eye(Phi.shape[0]) - Phi, G)
            ref = C @ np.linalg.solve(zz * np.eye(A.shape[0]) - A, B)
            assert np.abs(mine - ref).max() <= 1e-8 * np.abs(ref).max()
    plant = build_plant(problem, 900.0, actuators=act.locations)
    modes = np.abs(np.linalg.eigvals(closed_loop_matrix(plant, act, lin, 1)))
    A, _B, _C = dynamic_discrete_loop(problem, lin, 900.0, act, T, 1, output="displacement")
    assert np.abs(np.linalg.eigvals(A)).max() == pytest.approx(modes.max(), rel=1e-10)


def test_dynamic_law_refusals(paper_lqg):
    problem = paper_lqg[0]
    with pytest.raises(ModelError, match="no continuous-time form"):
        run_certify(problem, "lqg_comfort", "comfort", loop="continuous")
    with pytest.raises(ModelError, match="dynamic law"):
        run_certify(problem, "lqg_comfort", "displacement", saturated=True)
    with pytest.raises(ModelError, match="dynamic laws are"):
        dynamic_law(problem, "pd")
    # stability alone: a dynamic law's choice only (a static law's truth check builds on hinf)
    with pytest.raises(ModelError, match="except for the dynamic laws"):
        run_certify(problem, "pd", "displacement", certificates=("stability",))


@pytest.mark.slow   # ~3-4 min on 2 cores (two 45/49-state SDPs): run with `pytest -m slow`
def test_comfort_lqg_sampled_loop_is_certified_stable_over_the_envelope(paper_lqg):
    # what does solve on the bundled car: robust stability of the comfort LQG's sampled loop
    # at every load (x and y blocks, then the whole-loop check with the law's round-off
    # coupling in); the truth agrees (finite norms at 21 loads)
    problem = paper_lqg[0]
    report = run_certify(problem, "lqg_comfort", "comfort", certificates=("stability",),
                         workers=2)
    stab = report.certificates["stability"]
    assert stab.certified, stab.status
    assert stab.details["whole_loop_check"]["max_eigenvalue"] < 0
    assert report.verdict()[0] and report.certificates["hinf"].outcome == "not_requested"
    assert np.all(np.isfinite(report.true_hinf))


def test_lqg_truth_h2_is_finite_where_python_control_says_inf(paper_lqg):
    problem, act, _desc, lin = paper_lqg
    hinf, h2 = dynamic_true_norms(problem, lin, np.array([0.0, 1600.0]), act, T, 1)
    assert np.all(np.isfinite(hinf)) and np.all(np.isfinite(h2)) and np.all(h2 > 0)



def test_certificate_report_describes_the_law_and_the_whole_loop_check():
    # the report of a dynamic law (as run_certify writes it), from the one-mass pair's real
    # certificates: what the law is, how the accelerometers are carried, the whole-loop check
    from elevdesign.certify.job import CertifyReport, not_requested
    from elevdesign.report.certificate import render_certificate

    tiny = _two_masses(1e-8)
    certs = sampled_certificates(tiny, ("hinf",), "ipm")
    certs = {k: certs.get(k, not_requested(k, "ipm")) for k in ("stability", "hinf", "h2")}
    truth = [discrete_hinf_norm(*tiny.loop_matrices(float(s)), np.zeros((2, 2)), T)
             for s in np.linspace(0.0, 1.0, 21)]
    report = CertifyReport(
        problem="two masses", source="test", controller="lqg_comfort", output="displacement",
        solver="ipm", lyapunov="clock-dependent (1 piece(s) per sample), affine in the load",
        ke_tolerance=0.0, ce_tolerance=0.0, load_min_kg=0.0, load_max_kg=1.0,
        enclosure_error=0.0, enclosure_loads=2, certificates=certs,
        truth_loads_kg=list(np.linspace(0.0, 1.0, 21)), true_hinf=truth,
        true_h2=[0.0] * 21, loop="sampled", sample_time_s=T, delay_samples=1,
        clock_pieces=1,
        law={"meaning": "a test law", "states": 2, "sensors": ["acc_a", "acc_b"],
             "commands": ["f_a", "f_b"], "spectral_radius": 0.995})
    assert report.verdict()[0]
    text = render_certificate(report)
    assert "## The law" in text and "Finsler" in text and "the law's states" in text
    assert "checked on the whole loop" in text
    assert "law's states" in report.truth_method or "2 states" in report.truth_method
    assert report.to_dict()["dynamic_law"]["states"] == 2


def test_long_sdps_report_their_ipm_steps_and_a_dynamic_law_skips_clarabel(monkeypatch):
    # progress of a long SDP: the built-in IPM's steps reach the job's progress callable, at
    # most one line per STEP_REPORT_EVERY_S, none for a block that ends sooner
    from elevdesign.certify import sampled as sampled_mod
    from elevdesign.cli import _progress

    lines: list[str] = []
    cert = sampled_certificates(_one_mass(), ("hinf",), "ipm", progress=lines.append)["hinf"]
    assert cert.certified and not [m for m in lines if "IPM step" in m]
    monkeypatch.setattr(sampled_mod, "STEP_REPORT_EVERY_S", 0.0)
    lines.clear()
    again = sampled_certificates(_one_mass(), ("hinf",), "ipm", progress=lines.append)["hinf"]
    steps = [m for m in lines if "IPM step" in m]
    numbers = [int(m.split("IPM step ")[1].split()[0]) for m in steps]
    assert again.bound == cert.bound and numbers == list(range(1, len(steps) + 1))
    assert len(steps) >= again.details["iterations"] - 1
    assert steps[0].startswith("hinf SDP on 6 states: IPM step 1 (")   # (N s into the block)
    assert " s into the block), primal residual " in steps[0]
    # the CLI's progress reaches worker processes (it pickles); a lambda does not

    class Args:
        command, quiet = "certify", False
    assert sampled_mod._picklable(_progress(Args())) and not sampled_mod._picklable(lambda m: m)
    # a dynamic law's block whose IPM attempts fail does not go on to Clarabel (measured to
    # fail every dynamic-law SDP); a static law's block does
    calls: list[str] = []

    def failing(block, kind, solver, margin, pieces, on_step=None):
        calls.append(solver)
        return sampled_mod.Certificate(kind, "solver_failure", None, solver,
                                       "ipm: NumericalError", 0.0, margin)
    monkeypatch.setattr(sampled_mod, "_one", failing)
    law_block = _one_mass()
    out = sampled_mod._solve_job(("hinf", law_block, "ipm", 1e-6, 1, None))
    assert set(calls) == {"ipm"} and "Clarabel not tried" in out.details["clarabel"]
    calls.clear()
    sampled_mod._solve_job(("hinf", dataclasses.replace(law_block, law=None), "ipm", 1e-6, 1,
                            None))
    assert "clarabel" in calls
