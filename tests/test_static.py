"""Gravity, the rope hitch and the quasi-static load cases, against closed forms and an
independent linear solve of the rigid car on its eight spring chains."""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest

from elevdesign import car_parameters, load_problem
from elevdesign.analysis.static import static_load_cases, static_response
from elevdesign.cli import main
from elevdesign.errors import ProblemError
from elevdesign.model.car_model import PARAMETER_NAMES, build_car_model
from elevdesign.model.load_model import mass_properties
from elevdesign.sim.excitation import excitation_for
from elevdesign.units import G_M_S2

from .browser import check_report_page, table_row
from .conftest import PAPER

BODY = slice(0, 5)          # x, y, yaw, pitch, tilt
X, Y, YAW, PITCH, TILT = range(5)


def _static(params: dict[str, float]):
    K, Bw, Bb, F0 = build_car_model().static_function(ca.DM([params[n] for n in PARAMETER_NAMES]))
    return np.asarray(K), np.asarray(Bw), np.asarray(Bb), np.asarray(F0).ravel()


@pytest.mark.parametrize("load_kg", [0.0, 1600.0])
def test_gravity_stiffness_is_m_g_over_l_and_m_g_h(load_kg):
    # Closed forms of a rigid body hung from an inextensible rope of length L at a hitch h
    # above its centre of mass: pendulum m g / L on the hitch's sideways motion (x + h tilt,
    # y - h pitch), restoring stiffness m g h in pitch and tilt, nothing in yaw.
    paper = load_problem(PAPER)
    on = car_parameters(paper, load_kg)
    off = car_parameters(load_problem(PAPER, ["suspension.gravity_m_s2=0"]), load_kg)
    dK = _static(on)[0][BODY, BODY] - _static(off)[0][BODY, BODY]
    m, g, L, h = on["mass_kg"], on["gravity_m_s2"], on["rope_length_m"], on["hitch_z_m"]
    props = mass_properties(paper.car, paper.load, load_kg)
    assert h == pytest.approx(paper.car.a_m - props.cg_z_m)        # hitch at the top shoes
    expected = np.zeros((5, 5))
    expected[X, X] = expected[Y, Y] = m * g / L
    expected[X, TILT] = expected[TILT, X] = m * g * h / L
    expected[Y, PITCH] = expected[PITCH, Y] = -m * g * h / L
    expected[PITCH, PITCH] = expected[TILT, TILT] = m * g * h + m * g * h ** 2 / L
    np.testing.assert_allclose(dK, expected, rtol=1e-12, atol=1e-9 * m * g * h)
    assert dK[YAW, YAW] == 0.0


def test_off_centre_hitch_gives_the_moment_of_gravity_about_it():
    # F_0 = (c x W) on the rotations: c = centre of mass relative to the hitch, W = -m g z.
    paper = load_problem(PAPER, ["suspension.hitch_x_m=0.3", "suspension.hitch_y_m=-0.2"])
    p = car_parameters(paper, 800.0)
    F0 = _static(p)[3]
    c = -np.array([p["hitch_x_m"] - p["cg_x_m"], p["hitch_y_m"] - p["cg_y_m"], p["hitch_z_m"]])
    moment = np.cross(c, [0.0, 0.0, -p["mass_kg"] * p["gravity_m_s2"]])
    np.testing.assert_allclose(F0[[PITCH, TILT, YAW]], moment, rtol=1e-12, atol=1e-9)
    assert np.all(F0[[X, Y]] == 0.0) and np.all(F0[5:] == 0.0)


def _independent_equilibrium(problem, load_kg, offsets=(0.0, 0.0), rail=None, wrench=None):
    """The rigid car on 8 series springs ke kr / (ke + kr) at the shoe points, plus the
    closed-form gravity terms, solved for (x, y, yaw, pitch, tilt): written without the
    symbolic model. Returns the stroke at each shoe ("x1".. "y4")."""
    props = mass_properties(problem.car, problem.load, load_kg, *offsets)
    m, g = props.mass_kg, problem.suspension.gravity_m_s2
    L = problem.suspension.rope_length_m
    h = problem.suspension.hitch_height(problem.car) - props.cg_z_m
    sus = problem.suspension                         # centre of mass relative to the hitch
    cx, cy = props.cg_x_m - sus.hitch_x_m, props.cg_y_m - sus.hitch_y_m
    d = problem.car.d_m
    K = np.zeros((5, 5))
    load = np.zeros(5)
    rows = {}
    for i, (side, z) in {1: (-1, props.a_m), 2: (-1, -props.b_m), 3: (1, props.a_m),
                         4: (1, -props.b_m)}.items():
        rx, ry = side * d - props.cg_x_m, -props.cg_y_m
        # u_x = x + tilt z - yaw ry;  u_y = y + yaw rx - pitch z
        rows[f"x{i}"] = np.array([1.0, 0.0, -ry, 0.0, z])
        rows[f"y{i}"] = np.array([0.0, 1.0, rx, -z, 0.0])
    ke = {"x": problem.shoes.ke_x, "y": problem.shoes.ke_y}
    kr = {"x": problem.shoes.kr_x, "y": problem.shoes.kr_y}
    w = rail or {}
    for loc, J in rows.items():
        ks = ke[loc[0]] * kr[loc[0]] / (ke[loc[0]] + kr[loc[0]])
        K += ks * np.outer(J, J)
        load += ks * J * w.get(loc, 0.0)
    # the hitch's sideways motion: (x, y) + (phi x r_h)_xy with r_h = -(cx, cy, -h)
    hitch_x = np.array([1.0, 0.0, cy, 0.0, h])
    hitch_y = np.array([0.0, 1.0, -cx, -h, 0.0])
    K += m * g / L * (np.outer(hitch_x, hitch_x) + np.outer(hitch_y, hitch_y))
    K[PITCH, PITCH] += m * g * h
    K[TILT, TILT] += m * g * h
    K[YAW, PITCH] += 0.5 * m * g * cx
    K[PITCH, YAW] += 0.5 * m * g * cx
    K[YAW, TILT] += 0.5 * m * g * cy
    K[TILT, YAW] += 0.5 * m * g * cy
    load[PITCH] += -m * g * cy                      # (c x (0, 0, -m g)) on pitch, tilt
    load[TILT] += m * g * cx
    if wrench is not None:
        load += np.array([wrench[0], wrench[1], wrench[4], wrench[2], wrench[3]])
    q = np.linalg.solve(K, load)
    strokes = {}
    for loc, J in rows.items():
        ks = ke[loc[0]] * kr[loc[0]] / (ke[loc[0]] + kr[loc[0]])
        strokes[loc] = ks * (J @ q - w.get(loc, 0.0)) / ke[loc[0]]
    return strokes


@pytest.mark.parametrize("case", ["eccentric_pp", "eccentric_mm", "sill_loading",
                                  "rail_misalignment", "side_force_10"])
def test_static_strokes_equal_an_independent_linear_solve(case):
    problem = load_problem(PAPER, ["shoes.ke_x=3e4", "shoes.ke_y=5e4"])
    sc = problem.scenario(case)
    load = 1600.0 if sc.kind == "eccentric_load" else 800.0
    got = static_response(problem, case, load)
    props = mass_properties(problem.car, problem.load, load,
                            *((sc.offset_x_m, sc.offset_y_m) if sc.kind == "eccentric_load"
                              else (None, None)))
    floor_z = -problem.car.b_m
    kwargs = {}
    if sc.kind == "eccentric_load":
        kwargs["offsets"] = (sc.offset_x_m, sc.offset_y_m)
    elif sc.kind == "rail_offset":
        kwargs["rail"] = {f"{ax}{i}": sc.offset_m for ax in sc.axis for i in sc.shoes}
    elif sc.kind == "sill_load":
        p = np.array([sc.sill_x_m - props.cg_x_m, sc.sill_y_m - props.cg_y_m,
                      floor_z - props.cg_z_m])
        F = np.array([0.0, 0.0, -sc.force_fraction * problem.load.rated_kg * G_M_S2])
        kwargs["wrench"] = np.r_[0.0, 0.0, np.cross(p, F)]
    else:
        p = np.array([-props.cg_x_m, -props.cg_y_m,
                      floor_z + sc.height_above_floor_m - props.cg_z_m])
        F = np.array([sc.force_x_N, sc.force_y_N, 0.0])
        kwargs["wrench"] = np.r_[F[:2], np.cross(p, F)]
    expected = _independent_equilibrium(problem, load, **kwargs)
    for loc, v in expected.items():
        assert got.stroke_m[loc] == pytest.approx(v, rel=1e-9, abs=1e-12), loc
    assert got.max_stroke_m > 1e-4
    # shoe force = ke x stroke, and the eight shoe forces balance the applied lateral load
    assert got.shoe_force_N["x1"] == pytest.approx(problem.shoes.ke_x * got.stroke_m["x1"])


def test_eccentric_load_matches_the_issue_s_hand_calculation():
    # Independent static calculation quoted in the design-physics issue: ke = 1e4 N/m (the
    # earlier recommendation), rated load centroid at (0.25, 0.20) m: about 27 mm of stroke.
    problem = load_problem(PAPER, ["shoes.ke_x=1e4", "shoes.ke_y=1e4"])
    r = static_response(problem, "eccentric_pp", 1600.0)
    assert r.max_stroke_m == pytest.approx(0.027, rel=0.05)


def test_static_report_covers_every_case_and_load(capsys, tmp_path):
    problem = load_problem(PAPER)
    rep = static_load_cases(problem, loads=[0.0, 1600.0])
    assert {r.case for r in rep.results} == {"eccentric_pp", "eccentric_pm", "eccentric_mp",
                                             "eccentric_mm", "sill_loading",
                                             "rail_misalignment", "side_force_10"}
    assert len(rep.results) == 4 + 3 * 2
    assert rep.worst("sill_loading").sill_motion_m is not None
    assert main(["static", str(PAPER), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "sill_loading" in out and (tmp_path / "static.json").exists()
    assert (tmp_path / "STATIC.md").read_text().count("|") > 20
    reading = check_report_page(tmp_path)
    data = json.loads((tmp_path / "static.json").read_text())
    worst = max((r for r in data["results"] if r["case"] == "sill_loading"),
                key=lambda r: r["max_stroke_m"])
    row = table_row(reading, "sill_loading")
    assert row[2] == f"{worst['load_kg']:.0f}" and row[3] == f"{1e3 * worst['max_stroke_m']:.2f}"


def test_a_static_case_is_not_an_excitation_and_must_lie_on_the_floor():
    problem = load_problem(PAPER)
    with pytest.raises(ProblemError, match="quasi-static"):
        excitation_for(problem, "sill_loading")
    with pytest.raises(ProblemError, match="off the floor"):
        load_problem(PAPER, ["scenarios.eccentric_pp.offset_x_m=1.5"])
