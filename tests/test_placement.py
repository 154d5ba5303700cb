"""The actuator placement study: exact relations between placements, the bound against the
controller, and one protocol with ``compare``'s comfort MPC."""

from __future__ import annotations

import json

import numpy as np
import pytest

from elevdesign import build_plant, load_problem
from elevdesign.control.factory import actuator_model, comfort_cost, mpc_controller
from elevdesign.errors import ProblemError
from elevdesign.report.html import write_html_report
from elevdesign.report.placement import write_placement
from elevdesign.studies.placement import placement_actuator, run_placement
from elevdesign.studies.ride_protocol import RideProtocol, run_rides

from .browser import check_report_page
from .conftest import PAPER

SHORT = RideProtocol(duration_s=2.0, realisations=2)


@pytest.fixture(scope="module")
def study():
    problem = load_problem(PAPER)
    return problem, run_placement(problem, configurations=("shoe1", "top", "all"),
                                  force_limits_N=(300.0,), protocol=SHORT, workers=1)


def test_more_motors_never_raise_the_comfort_bound(study):
    # shoe1 is a subset of top (1, 3), which is a subset of all: each bound is the exact
    # unconstrained optimum, so on every rail and load it can only go down (1e-9 relative).
    _, st = study
    for k in range(len(st.loads_kg)):
        costs = [np.array(st.bound(c).statistics[k].costs["comfort"])
                 for c in ("shoe1", "top", "all")]
        assert np.all(costs[1] <= costs[0] * (1 + 1e-9))
        assert np.all(costs[2] <= costs[1] * (1 + 1e-9))
        assert costs[2].mean() < 0.5 * costs[0].mean()       # and four motors do buy a lot
    assert max(b.replay_mismatch for b in st.bounds) < 1e-8


def test_no_controller_run_beats_its_placements_bound(study):
    _, st = study
    for run in st.runs:
        for k, s in enumerate(run.statistics):
            bound = np.array(st.bound(run.configuration).statistics[k].costs["comfort"])
            assert np.all(np.array(s.costs["comfort"]) >= bound * (1 - 1e-9)), run.configuration


def test_the_problems_own_shoe_is_compares_comfort_mpc(study):
    # One protocol: the placement at the problem's shoe and limit is the same controller on
    # the same rails as compare's comfort MPC: the same A95, to the last digit.
    problem, st = study
    act = actuator_model(problem)
    assert placement_actuator(problem, "shoe1", act.force_limit_N) == act
    plants = [build_plant(problem, m, actuators=act.locations) for m in st.loads_kg]
    model = build_plant(problem, problem.load.nominal_kg, actuators=act.locations)
    ctrl = mpc_controller(problem, model, estimator="kalman", cost="comfort")
    _, stats = run_rides(problem, ctrl, st.scenario, label="mpc_comfort", loads_kg=st.loads_kg,
                         protocol=SHORT, plants=plants, costs={"comfort": comfort_cost(problem)})
    for mine, theirs in zip(st.run("shoe1", 300.0).statistics, stats, strict=True):
        assert mine.a95_x_mg == theirs.a95_x_mg and mine.a95_y_mg == theirs.a95_y_mg


def test_a_limit_that_never_binds_reuses_the_larger_limits_run(study):
    # Every step of the shoe-1 comfort MPC at 600 N is unconstrained and no plan asks for
    # 300 N: its run *is* the 300 N run (the fixture ran 300 N directly: equal to round-off).
    problem, st = study
    two = run_placement(problem, configurations=("shoe1",), force_limits_N=(300.0, 600.0),
                        protocol=SHORT, workers=1)
    run = two.run("shoe1", 300.0)
    assert run.run_at_limit_N == 600.0 and run.unconstrained_share == 1.0
    assert run.max_plan_force_N < 300.0
    direct = st.run("shoe1", 300.0)
    assert direct.run_at_limit_N == 300.0
    for a, b in zip(run.statistics, direct.statistics, strict=True):
        np.testing.assert_allclose(a.a95_x_mg, b.a95_x_mg, rtol=1e-9)
        np.testing.assert_allclose(a.costs["comfort"], b.costs["comfort"], rtol=1e-9)
    assert any("Not re-run" in n for n in two.notes)


def test_placement_files_and_a_short_protocol_is_labelled(study, tmp_path):
    _, st = study
    paths = write_placement(st, tmp_path)
    assert {p.name for p in paths} == {"placement.csv", "placement.json", "placement_a95.png",
                                       "REPORT.md"}
    assert (tmp_path / "placement_a95.png").read_bytes()[:4] == b"\x89PNG"
    header = (tmp_path / "placement.csv").read_text().splitlines()[0]
    assert "a95_x_mean_mg" in header and "force_limit_N" in header
    data = json.loads((tmp_path / "placement.json").read_text())
    assert data["full_length"] is False and len(data["runs"]) == 3
    text = (tmp_path / "REPORT.md").read_text()
    assert "SHORT PROTOCOL" in text and "| top | 1, 3 | 0 |" in text
    write_html_report(tmp_path)
    check_report_page(tmp_path, expect_live={"placement_a95.png"})


def test_an_unknown_placement_is_refused_with_the_field():
    with pytest.raises(ProblemError, match=r"placement\.configurations\[1\].*'shoe9'"):
        load_problem(PAPER, ['placement.configurations=["shoe1", "shoe9"]'])
    with pytest.raises(ProblemError, match=r"placement\.scenario.*not a ride"):
        load_problem(PAPER, ['placement.scenario="pulse_xy"'])


def test_the_placement_study_runs_the_map_mpc_when_asked(tmp_path):
    # [placement] controller = "comfort_mpc_map": every placement's runs are the comfort MPC
    # with a rail map (one survey, designed at each load): never below its placement's bound,
    # better than the plain comfort MPC of the same placement, and the report says which ran.
    from elevdesign.control.factory import map_comfort_mpc
    from elevdesign.studies.rail_survey import survey_rail_maps

    problem = load_problem(PAPER, ["placement.controller=comfort_mpc_map",
                                   "placement.scenario=ride_18"])
    mapped = run_placement(problem, configurations=("shoe1", "all"), force_limits_N=(300.0,),
                           protocol=SHORT, workers=1)
    plain = run_placement(load_problem(PAPER, ["placement.scenario=ride_18"]),
                          configurations=("shoe1", "all"), force_limits_N=(300.0,),
                          protocol=SHORT, workers=1)
    assert mapped.controller == "comfort_mpc_map" and plain.controller == "comfort_mpc"
    for c in ("shoe1", "all"):
        for k in range(len(mapped.loads_kg)):
            mine = np.array(mapped.run(c, 300.0).statistics[k].costs["comfort"])
            bound = np.array(mapped.bound(c).statistics[k].costs["comfort"])
            theirs = np.array(plain.run(c, 300.0).statistics[k].costs["comfort"])
            assert np.all(mine >= bound * (1 - 1e-9)) and mine.mean() < theirs.mean()
    # shoe 1 at the problem's limit is the map MPC compare runs, on the same survey
    act = actuator_model(problem)
    runs = SHORT.excitations(problem, "ride_18")
    maps = survey_rail_maps(problem, "ride_18", runs)
    load = mapped.loads_kg[-1]
    plant = build_plant(problem, load, actuators=act.locations)
    _, (st,) = run_rides(problem, map_comfort_mpc(problem, plant, "ride_18", maps), "ride_18",
                         label="map", loads_kg=[load], protocol=SHORT, plants=[plant])
    assert st.a95_x_mg == mapped.run("shoe1", 300.0).statistics[-1].a95_x_mg
    write_placement(mapped, tmp_path)
    text = (tmp_path / "REPORT.md").read_text()
    assert "Controller: the comfort MPC with a rail map" in text
    assert "## Comfort MPC + rail map: mean A95" in text
    assert json.loads((tmp_path / "placement.json").read_text())["controller"] == \
        "comfort_mpc_map"
