"""The comfort channel of the certificates (issue 13, item 4): Wd-weighted floor acceleration,
the A95 signals, per mm of rail. The continuous Wd filter is appended to the load-affine
descriptor as descriptor rows (no E^-1, no Finsler multiplier); checked against the ISO
formula, against the centre-of-mass plant in series with the filter (python-control), and
the certified bound against the truth at 21 loads."""

from __future__ import annotations

import json

import numpy as np
import pytest

from elevdesign import load_problem
from elevdesign.analysis.ride_quality import wd_gain, wd_state_space
from elevdesign.certify.job import run_certify
from elevdesign.certify.robust_loop import (
    affine_system,
    closed_loop_state_space,
    controller_for,
    peak_gain,
    true_norms,
)
from elevdesign.certify.sampled_loop import discrete_loop, sampled_system
from elevdesign.cli import main
from elevdesign.control.factory import actuator_model
from elevdesign.errors import ModelError
from elevdesign.model.descriptor import load_descriptor

from .conftest import PAPER


def test_continuous_wd_state_space_is_the_iso_formula():
    A, B, C = wd_state_space()
    assert A.shape == (6, 6) and np.all(np.linalg.eigvals(A).real < 0)
    f = np.geomspace(0.01, 1000.0, 400)
    H = np.array([(C @ np.linalg.solve(2j * np.pi * fr * np.eye(6) - A, B))[0, 0] for fr in f])
    assert np.abs(np.abs(H) - wd_gain(f)).max() <= 1e-12 * wd_gain(f).max()
    assert max(np.abs(B).max(), np.abs(C).max()) < 100          # balanced: no huge entries


def test_comfort_system_equals_the_plant_through_the_filter(paper):
    # the certificate's augmented descriptor [E, 0; -Bf Sacc Jv, I] and the truth's series
    # (centre-of-mass closed loop -> floor accelerations -> Wd) are independent constructions
    # of the same loop: their frequency responses agree at loads between the vertices, and
    # the truth's H-infinity value is at its peak (python-control alone sat 5e-5 below it)
    act = actuator_model(paper)
    desc = load_descriptor(paper, act)
    law = controller_for(paper, "skyhook", desc)
    sys = affine_system(desc, law.closed_loop_A(desc), "comfort", (), law.closed_loop_B(desc))

    def response(A, B, C, D, f_hz):
        return C @ np.linalg.solve(2j * np.pi * f_hz * np.eye(A.shape[0]) - A, B) + D
    for load in (313.0, 1111.0):
        mine = sys.state_space(desc.fraction(load))
        ref = closed_loop_state_space(paper, law, desc, "comfort", load, act)
        assert not np.any(mine[3]) and not np.any(ref[3])          # Wd: strictly proper
        for f_hz in (0.05, 0.5, 0.99, 3.0, 30.0, 300.0):
            a, b = response(*mine, f_hz), response(*ref, f_hz)
            assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max()
    truth = true_norms(paper, law, desc, "comfort", np.array([313.0]), act)[0][0]
    fine = np.geomspace(0.9, 1.1, 4001)
    at = sys.state_space(desc.fraction(313.0))
    sweep = max(np.linalg.svd(response(*at, f), compute_uv=False)[0] for f in fine)
    assert sweep * (1 - 1e-9) <= truth <= sweep * (1 + 1e-6)
    assert peak_gain(*closed_loop_state_space(paper, law, desc, "comfort", 313.0, act)) \
        == pytest.approx(truth, rel=1e-9)


def test_skyhook_comfort_certificate_bounds_the_truth_at_21_loads(paper, tmp_path):
    # H2 with gravity is a solver failure on this channel, so it is left out: the verdict
    # (exit 0) is over the certificates asked for, the JSON says H2 was not requested
    out = tmp_path / "c"
    assert main(["certify", str(PAPER), "--controller", "skyhook", "--output", "comfort",
                 "--certificates", "stability,hinf", "--out", str(out)]) == 0
    data = json.loads((out / "certificate.json").read_text())
    assert data["loop"] == "continuous"
    assert data["certificates"]["h2"]["outcome"] == "not_requested"
    assert data["certificates"]["hinf"]["outcome"] == "certified"
    truth = np.asarray(data["truth_check"]["true_hinf"])
    bound = data["certificates"]["hinf"]["bound"]
    assert len(truth) >= 21 and np.all(np.isfinite(truth))
    assert truth.max() * (1 - 1e-9) <= bound <= 1.05 * truth.max()
    assert data["verdict"]["certified"] is True
    assert "H2: NOT REQUESTED" in (out / "CERTIFICATE.md").read_text()
    assert main(["certify", str(PAPER), "--controller", "pd", "--certificates", "h2",
                 "--out", str(tmp_path / "bad")]) == 2
    # ||Wd G|| <= max|Wd| ||G|| load by load, G the raw floor acceleration: a filter with
    # the wrong gain fails it (Wd peaks near 1 where the car's modes are, so the two are close)
    act = actuator_model(paper)
    desc = load_descriptor(paper, act)
    loads = paper.load.envelope(5)
    raw = true_norms(paper, controller_for(paper, "skyhook", desc), desc, "acceleration",
                     loads, act)[0]
    weighted = true_norms(paper, controller_for(paper, "skyhook", desc), desc, "comfort",
                          loads, act)[0]
    top = wd_gain(np.geomspace(0.01, 1000.0, 20001)).max()
    assert np.all(weighted <= top * raw * (1 + 1e-6))
    assert np.all(weighted >= 0.5 * raw)


@pytest.mark.slow   # ~45 s: run with `pytest -m slow`
@pytest.mark.parametrize("law,tightness", [("pd", 1.076), ("skyhook", 1.060)])
def test_sampled_comfort_hinf_certificate_bounds_the_discrete_truth(law, tightness, tmp_path):
    # The comfort channel of the loop as simulated (1 kHz, the sensors' delay), built-in
    # IPM: certified above the discrete loop's true norm at 21 loads, within 15 % of it
    # (measured tightness 1.076 for the PD -- a solver failure before FeasiblePoint -- and
    # 1.060 for the sky-hook)
    out = tmp_path / law
    assert main(["certify", str(PAPER), "--controller", law, "--output", "comfort", "--loop",
                 "sampled", "--certificates", "stability,hinf", "--out", str(out)]) == 0
    data = json.loads((out / "certificate.json").read_text())
    assert data["loop"] == "sampled" and data["certificates"]["hinf"]["outcome"] == "certified"
    truth = np.asarray(data["truth_check"]["true_hinf"])
    bound = data["certificates"]["hinf"]["bound"]
    assert len(truth) >= 21 and np.all(np.isfinite(truth))
    assert truth.max() * (1 - 1e-9) <= bound <= 1.15 * truth.max()
    assert bound / truth.max() == pytest.approx(tightness, abs=0.01)
    # the report names the SDPs the IPM answered, not the H2 left out
    assert "It answered stability, hinf." in (out / "CERTIFICATE.md").read_text()


@pytest.mark.parametrize("sets", [[], ["shoes.cr_x=2000", "shoes.cr_y=1500"]])
def test_sampled_comfort_system_is_the_truths_discrete_loop(sets):
    # the hybrid system with the Wd rows in its flow and the truth's loop (the plant and the
    # continuous filter discretised together, ZOH of command and rails, one sample of delay)
    # are independent constructions: the same transfer function, with and without the
    # rail feed-through of roller damping
    problem = load_problem(PAPER, sets)
    act = actuator_model(problem)
    desc = load_descriptor(problem, act)
    law = controller_for(problem, "pd", desc)
    sd = sampled_system(problem, desc, law, act, 1e-3, 1, output="comfort")
    for load in (0.0, 555.0, 1600.0):
        Phi, G, Cz = sd.loop_matrices(desc.fraction(load))
        A, B, C = discrete_loop(problem, law, desc, load, act, 1e-3, 1, output="comfort")
        for f_hz in (0.1, 1.0, 7.0, 60.0):
            z = np.exp(2j * np.pi * f_hz * 1e-3)
            mine = Cz @ np.linalg.solve(z * np.eye(Phi.shape[0]) - Phi, G)
            ref = C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B)
            assert np.abs(mine - ref).max() <= 1e-9 * np.abs(ref).max()


def test_channels_a_loop_does_not_have_are_refused(paper):
    with pytest.raises(ModelError, match="use loop 'continuous' for the acceleration"):
        run_certify(paper, "pd", output="acceleration", loop="sampled")
    with pytest.raises(ModelError, match="saturated certificates are for the displacement"):
        run_certify(paper, "pd", output="comfort", loop="sampled", saturated=True)
