"""LMI certificates over the load envelope: enclosure, known cases, truth checks, synthesis."""

from __future__ import annotations

import json

import numpy as np
import pytest

from elevdesign import build_plant, load_problem
from elevdesign.certify.job import run_certify
from elevdesign.certify.lmi import AffineSystem, h2_certificate, hinf_certificate, stability_certificate
from elevdesign.certify.robust_loop import LinearController, affine_system, controller_for, true_norms
from elevdesign.cli import main
from elevdesign.control.factory import actuator_model
from elevdesign.model.descriptor import check_against_plant, load_descriptor

from .browser import check_report_page, table_row
from .conftest import PAPER


@pytest.fixture(scope="module")
def descriptor(paper):
    return load_descriptor(paper, actuator_model(paper))


def test_load_enters_affinely_in_body_fixed_coordinates(paper, descriptor):
    # The enclosure is exact: checked at 41 loads, and the descriptor's state space equals the
    # centre-of-mass plant (mapped into body-fixed coordinates) at loads off that grid.
    assert descriptor.enclosure_error < 1e-10
    act = actuator_model(paper)
    for load in (0.0, 333.3, 1234.5, 1600.0):
        plant = build_plant(paper, load, actuators=act.locations)
        assert check_against_plant(descriptor, plant, act) < 1e-12


def _one_mass(k: float, c: float, m0: float, m1: float) -> AffineSystem:
    """m x'' + c x' + k x = k w (base excitation through the spring), z = x."""
    E0, E1 = np.diag([1.0, m0]), np.diag([0.0, m1 - m0])
    A = np.array([[0.0, 1.0], [-k, -c]])
    return AffineSystem(E0, E1, A, np.array([[0.0], [k]]), np.array([[1.0, 0.0]]))


def test_one_mass_with_a_load_interval_matches_the_analytic_worst_case():
    # |G| peaks at 1 / (2 zeta sqrt(1 - zeta^2)), zeta = c / (2 sqrt(k m)): worst at the
    # heaviest mass. H2 = sqrt(k / (2 c)) whatever the mass.
    k, c, m0, m1 = 1.0, 0.4, 1.0, 4.0
    sys = _one_mass(k, c, m0, m1)
    zeta = c / (2 * np.sqrt(k * m1))
    analytic = 1 / (2 * zeta * np.sqrt(1 - zeta ** 2))
    hinf = hinf_certificate(sys)
    assert hinf.certified
    assert hinf.bound == pytest.approx(analytic, rel=1e-4)
    h2 = h2_certificate(sys)
    assert h2.certified
    assert h2.bound == pytest.approx(np.sqrt(k / (2 * c)), rel=1e-4)
    assert stability_certificate(sys).certified
    # a common (load-independent) Lyapunov matrix is at best as good
    common = hinf_certificate(sys, lyapunov="common")
    assert not common.certified or common.bound >= hinf.bound * (1 - 1e-6)


def test_an_unstable_closed_loop_is_never_given_a_bound(paper, descriptor):
    # positive feedback of the car's displacement at shoe 1, far stronger than the springs
    bad = LinearController("destabilising", ("car_x1_m", "car_y1_m"), np.diag([4e5, 4e5]))
    sys = affine_system(descriptor, bad.closed_loop_A(descriptor), "displacement")
    for cert in (stability_certificate(sys), hinf_certificate(sys), h2_certificate(sys)):
        assert cert.outcome == "not_certified" and cert.bound is None
        assert "unstable" in cert.status


def test_inaccurate_solver_status_is_a_failure_not_a_certificate(monkeypatch):
    import elevdesign.certify.lmi as lmi

    real = lmi._solve

    def inaccurate(prob, solver):
        _status, t, info = real(prob, solver)
        return "optimal_inaccurate", t, info

    monkeypatch.setattr(lmi, "_solve", inaccurate)
    cert = lmi.hinf_certificate(_one_mass(1.0, 0.4, 1.0, 4.0))
    assert cert.outcome == "solver_failure" and cert.bound is None


@pytest.mark.parametrize("kind", ["passive", "pd", "skyhook"])
def test_certified_hinf_bound_holds_at_21_loads(paper, descriptor, kind):
    # Acceptance: the certified bound is at least the true norm python-control computes at
    # 21 loads (vertices and between), and it is tight. With gravity the stiffness grows with
    # the load too (A affine in s: a cubic condition, Bernstein coefficients).
    assert np.any(descriptor.A1)
    law = controller_for(paper, kind, descriptor)
    sys = affine_system(descriptor, law.closed_loop_A(descriptor), "displacement")
    cert = hinf_certificate(sys)
    assert cert.certified
    true_inf, true_2 = true_norms(paper, law, descriptor, "displacement",
                                  np.linspace(0.0, 1600.0, 21))
    assert cert.bound >= true_inf.max() * (1 - 1e-9)
    assert cert.bound <= 1.1 * true_inf.max()
    h2 = h2_certificate(sys)    # with gravity the cubic H2 condition ends inaccurate: reported
    if h2.certified:            # as a failure, never as a bound
        assert h2.bound >= true_2.max() * (1 - 1e-9)
    else:
        assert h2.outcome == "solver_failure" and h2.bound is None


@pytest.mark.parametrize("kind", ["passive", "pd", "skyhook"])
def test_certified_h2_bound_holds_at_21_loads_without_gravity(kind):
    # The paper's model (no gravity: A constant, degree-2 conditions): H-infinity and H2
    # certified and tight.
    paper = load_problem(PAPER, ["suspension.gravity_m_s2=0"])
    descriptor = load_descriptor(paper, actuator_model(paper))
    assert not np.any(descriptor.A1)
    law = controller_for(paper, kind, descriptor)
    sys = affine_system(descriptor, law.closed_loop_A(descriptor), "displacement")
    true_inf, true_2 = true_norms(paper, law, descriptor, "displacement",
                                  np.linspace(0.0, 1600.0, 21))
    cert = hinf_certificate(sys)
    assert cert.certified and true_inf.max() * (1 - 1e-9) <= cert.bound <= 1.1 * true_inf.max()
    h2 = h2_certificate(sys)            # PD / sky-hook need the output regularisation
    assert h2.certified
    assert true_2.max() * (1 - 1e-9) <= h2.bound <= 1.3 * true_2.max()


@pytest.mark.slow  # ~35 s (P-K synthesis): run with `pytest -m slow`
def test_robust_gain_no_worse_than_pd_and_cli(paper, tmp_path, capsys):
    report = run_certify(paper, "robust", loop="continuous")
    s = report.synthesis
    assert report.certificates["hinf"].certified
    assert s["robust_true_worst_hinf"] <= s["pd_true_worst_hinf"] * (1 + 1e-9)
    assert s["bound_history"][-1] <= s["bound_history"][0]
    assert report.truth("hinf")["holds"]
    # the command: PD certificate written, JSON names the worst vertex and the truth check;
    # exit 1 because the continuous H2 certificate with gravity ends as a solver failure
    # (the sampled loop's, the default, is certified: tests/test_certify_sampled.py)
    assert main(["certify", "problems/paper.toml", "--controller", "pd", "--loop",
                 "continuous", "--out", str(tmp_path)]) == 1
    data = json.loads((tmp_path / "certificate.json").read_text())
    assert data["verdict"]["reason"].startswith("h2:")
    assert data["certificates"]["hinf"]["outcome"] == "certified"
    assert data["truth_check"]["hinf"]["holds"] is True
    assert len(data["truth_check"]["loads_kg"]) >= 21
    assert (tmp_path / "certificate.png").stat().st_size > 10_000
    text = (tmp_path / "CERTIFICATE.md").read_text()
    assert "Worst vertex" in text and "tightness" in text
    assert "CERTIFIED" in capsys.readouterr().out
    reading = check_report_page(tmp_path, expect_live={"certificate.png"})
    truth = data["truth_check"]["hinf"]
    row = table_row(reading, "H-infinity [mm/mm]")
    assert row[1] == f"{truth['bound']:.5g}" and row[2] == f"{truth['worst_true']:.5g}"


def test_body_fixed_state_feedback_reproduces_the_pd_in_the_simulator(paper, descriptor):
    # The PD law written as a body-fixed state feedback and mapped into each run's
    # centre-of-mass coordinates (per-run gains) drives the simulator exactly like the PD
    # controller itself, at two loads: the coordinate maps and per-run gains are right.
    from elevdesign import excitation_for, load_problem, simulate_closed_loop
    from elevdesign.certify.robust_loop import simulator_controller
    from elevdesign.control.factory import pd_controller



    problem = load_problem(PAPER, ["simulation.duration_s=1.5", "scenarios.pulse_xy.start_s=0.2"])
    act = actuator_model(problem)
    plants = [build_plant(problem, load, actuators=act.locations) for load in (0.0, 1200.0)]
    exc = excitation_for(problem, "pulse_xy")
    law = controller_for(problem, "pd", descriptor)
    sf = simulator_controller(law, descriptor, plants, act, 1, problem.actuator.sample_time_s)
    a = simulate_closed_loop(plants, exc, sf, actuator=act, outputs=["x_m", "y_m"])
    b = simulate_closed_loop(plants, exc, pd_controller(problem), actuator=act,
                             outputs=["x_m", "y_m"])
    scale = np.abs(b.outputs).max()
    assert np.abs(a.outputs - b.outputs).max() < 1e-9 * scale


def test_spring_damper_tolerances_widen_the_certificate_or_expose_instability(paper):
    # ce within +/-10 % at every shoe: the sky-hook certificate covers the whole box and bounds
    # the truth on a 21 x 3 grid of loads and ce factors. With ce -20 % the paper's full
    # compensation over-cancels the shoe-1 damper: the roller's damping turns negative and the
    # loop is unstable at that corner -- not certified (the truth check agrees: infinite norm).
    sky = run_certify(paper, "skyhook", ce_tolerance=0.1, loop="continuous")
    nominal = run_certify(paper, "skyhook", loop="continuous")
    assert sky.certificates["hinf"].certified
    assert sky.truth("hinf")["holds"]
    assert sky.certificates["hinf"].bound >= nominal.certificates["hinf"].bound * (1 - 1e-6)
    assert max(sky.true_hinf) > max(nominal.true_hinf)
    pd = run_certify(paper, "pd", ce_tolerance=0.2, loop="continuous")
    for cert in pd.certificates.values():
        assert cert.outcome == "not_certified" and "tolerance corner" in cert.status
    assert not np.all(np.isfinite(pd.true_hinf))


def _report_with(bound_hinf, true_hinf):
    from elevdesign.certify.job import CertifyReport
    from elevdesign.certify.lmi import Certificate

    def cert(kind, bound):
        return Certificate(kind=kind, outcome="certified", bound=bound, solver="CLARABEL",
                           status="optimal", solve_time_s=0.1, margin=1e-6)

    return CertifyReport(problem="t", source="t", controller="pd", output="displacement",
                         solver="clarabel", lyapunov="affine", ke_tolerance=0.0,
                         ce_tolerance=0.0, load_min_kg=0.0, load_max_kg=1600.0,
                         enclosure_error=0.0, enclosure_loads=41,
                         certificates={"stability": cert("stability", None),
                                       "hinf": cert("hinf", bound_hinf),
                                       "h2": cert("h2", 10.0)},
                         truth_loads_kg=[0.0, 800.0, 1600.0], true_hinf=true_hinf,
                         true_h2=[1.0, 2.0, 3.0])


def test_a_bound_the_truth_contradicts_is_never_called_certified():
    import json

    ok = _report_with(30.0, [20.0, 25.0, 24.0])
    assert ok.verdict()[0] and ok.label("hinf") == "CERTIFIED"
    bad = _report_with(22.0, [20.0, 25.0, 24.0])
    assert bad.label("hinf") == "CONTRADICTED"
    certified, reason = bad.verdict()
    assert not certified and "25 at 800 kg, above the bound 22" in reason
    # a finite H2 bound beside an infinite true H2 norm is a contradiction too
    unstable = _report_with(30.0, [20.0, float("inf"), 24.0])
    assert unstable.label("stability") == "CONTRADICTED"
    assert "infinite H-infinity norm at 800 kg" in unstable.verdict()[1]
    text = json.dumps(unstable.to_dict(), allow_nan=False)       # no inf in the JSON
    assert '"true_hinf": [20.0, null, 24.0]' in text


def test_certify_exits_1_when_not_certified_and_still_writes_json(tmp_path, capsys):
    # The sky-hook with c = 1e7: every outcome reported, the JSON written (no inf), exit 1
    # with the reason in one line.
    import json

    status = main(["certify", str(PAPER), "--controller", "skyhook", "--set",
                   "control.skyhook.c_x_N_s_m=1e7", "--set", "control.skyhook.c_y_N_s_m=1e7",
                   "--out", str(tmp_path / "c")])
    out, err = capsys.readouterr()
    assert status == 1
    assert "elevdesign certify: NOT CERTIFIED:" in err
    spec = json.loads((tmp_path / "c" / "certificate.json").read_text())
    assert spec["verdict"]["certified"] is False
    for line in out.splitlines():                 # never CERTIFIED beside a failed truth check
        assert not ("CERTIFIED" in line and "holds: False" in line)
