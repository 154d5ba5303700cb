"""Robustness by simulation at the ke/ce tolerance corners (elevdesign.studies.corner_rides)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from elevdesign.control.factory import actuator_model, passive_controller
from elevdesign.control.open_loop import ForcePlayback
from elevdesign.errors import ModelError
from elevdesign.model.car_model import AXES, SHOES, per_shoe_parameter
from elevdesign.model.plant import car_parameters
from elevdesign.studies.corner_rides import corner_ride_robustness
from elevdesign.studies.robustness import TOLERANCE_CORNERS, corner_label, corner_parameters


def test_corner_parameters_scale_every_shoe_and_nothing_else(paper):
    base = car_parameters(paper, 800.0)
    p = corner_parameters(paper, 800.0, 1, -1, 0.25)
    scaled = set()
    for i in SHOES:
        for ax in AXES:
            ke, ce = per_shoe_parameter("ke_N_m", i, ax), per_shoe_parameter("ce_N_s_m", i, ax)
            assert p[ke] == pytest.approx(1.25 * base[ke], rel=1e-15)
            assert p[ce] == pytest.approx(0.75 * base[ce], rel=1e-15)
            scaled |= {ke, ce}
    assert all(p[k] == v for k, v in base.items() if k not in scaled)
    assert corner_label(0, 0, 0.25) == "nominal shoes"
    assert corner_label(-1, 1, 0.25) == "ke -25 %, ce +25 %"


def test_passive_against_itself_is_one_at_every_corner(paper):
    # the reference is the passive car at the same corner on the same rail: the passive
    # "controller" must come out exactly 1x, within the stroke limit, passed
    rec = corner_ride_robustness(paper, "passive", lambda _p: passive_controller(paper),
                                 "ride_10", [0.0, 1600.0], tolerance=0.25, duration_s=1.0)
    assert len(rec.rides) == 2 * len(TOLERANCE_CORNERS)
    for r in rec.rides:
        assert r.a95_x_mg == r.passive_a95_x_mg and r.a95_y_mg == r.passive_a95_y_mg
        assert r.ratio_to_passive == 1.0 and r.peak_force_N == 0.0
    assert rec.passed and rec.summary().startswith("passed")
    # the corners differ from each other (the cars are not the same)
    a95 = {r.corner: r.passive_a95_x_mg for r in rec.rides if r.load_kg == 0.0}
    assert len(set(np.round(list(a95.values()), 9))) == len(TOLERANCE_CORNERS)
    data = json.loads(json.dumps(rec.to_dict()))
    assert data["passed"] and len(data["rides"]) == 10 and data["duration_s"] == 1.0


def test_a_controller_worse_than_passive_fails(paper):
    # an open-loop 2 Hz shaker on shoe 1 at the force limit: worse than passive everywhere
    act = actuator_model(paper)
    t = np.arange(1001) * paper.actuator.sample_time_s
    shake = act.force_limit_N * np.sin(2 * np.pi * 2.0 * t)
    forces = np.zeros((t.size, len(act.force_names)))
    forces[:, :] = shake[:, None]

    def design(_plant):
        return ForcePlayback(act.force_names, paper.actuator.sample_time_s, forces)

    rec = corner_ride_robustness(paper, "shaker", design, "ride_10", [800.0],
                                 tolerance=0.1, duration_s=1.0)
    assert not rec.passed and rec.summary().startswith("FAILED")
    assert min(r.ratio_to_passive for r in rec.rides) > 1.5


def test_refuses_a_tolerance_outside_0_1(paper):
    with pytest.raises(ModelError, match="tolerance"):
        corner_ride_robustness(paper, "passive", lambda _p: passive_controller(paper),
                               "ride_10", [0.0], tolerance=0.0)
