"""Quasi-static (massless) rollers: the limit of the inertial model as the roller mass goes to
zero, its statics, its frequency response, the outputs it cannot define, and where it is
refused."""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest

from elevdesign import load_problem
from elevdesign.cli import main
from elevdesign.errors import ModelError
from elevdesign.model.car_model import (
    OUTPUT_NAMES,
    PARAMETER_NAMES,
    QUASI_STATIC_STATE_NAMES,
    build_car_model,
)
from elevdesign.model.plant import build_plant, build_plants, car_parameters
from elevdesign.sim.excitation import excitation_for
from elevdesign.sim.simulator import simulate

from .conftest import PAPER

QS = ["shoes.roller_model=quasi_static"]


def _with(params, **values):
    out = dict(params)
    for stem, v in values.items():
        for name in PARAMETER_NAMES:
            if name.startswith(stem):
                out[name] = v
    return out


def _short(*sets):
    return load_problem(PAPER, ["simulation.duration_s=3", *sets])


def test_quasi_static_plant_has_18_states_and_stable_modes():
    p = _short(*QS)
    plant = build_plant(p, 800.0, quasi_static_ok=True)
    assert plant.rollers == "quasi_static"
    assert plant.state_names == QUASI_STATIC_STATE_NAMES and plant.n_states == 18
    assert plant.output_names == OUTPUT_NAMES                  # cr = 0: every output defined
    assert np.linalg.eigvals(plant.A).real.max() < 0


@pytest.mark.parametrize("scenario", ["half_sine_x", "pulse_xy"])
def test_inertial_model_converges_to_quasi_static_as_the_roller_mass_vanishes(scenario):
    # Independent of the reduction: the inertial model (26 states, mass in the rollers) with
    # ever lighter rollers (10 g, 1 g). The displacement traces converge linearly in the mass; so does
    # the peak floor acceleration of a smooth pulse. (Its trace differs by a sample at each
    # step of the sampled rail: the massless roller passes a rail step to the car's
    # acceleration at once, y[k] = C x[k] + D w[k], a light roller a few microseconds later.)
    p = _short()
    params = car_parameters(p, 400.0)
    qs = build_plants([params], rollers="quasi_static")[0]
    exc = excitation_for(p, scenario)
    ref = simulate(qs, exc)
    names = ["x_m", "delta_x1_m", "car_x2_m"] + (["y_m", "delta_y1_m"] if "y" in scenario
                                                 else [])
    devs, peak_devs = [], []
    for mass in (0.01, 0.001):      # the light roller's boundary layer at a rail step: m / (ce dt)
        res = simulate(build_plants([_with(params, roller_mass=mass)])[0], exc)
        devs.append(max(np.abs(res.signal(n) - ref.signal(n)).max()
                        / np.abs(ref.signal(n)).max() for n in names))
        peaks = [np.abs(r.signal("acc_floor_x_m_s2")).max() for r in (res, ref)]
        peak_devs.append(abs(peaks[0] / peaks[1] - 1))
    assert devs[1] < 1e-3
    assert devs[0] / devs[1] == pytest.approx(10.0, rel=0.2)   # first order in the mass
    if scenario == "half_sine_x":
        assert peak_devs[1] < 1e-4


def test_static_equilibrium_is_the_stiffness_solution():
    # K q = B_w w from the model's static function (another CasADi path) for a rail offset.
    p = _short(*QS)
    params = _with(car_parameters(p, 1200.0, quasi_static_ok=True), cr_=3e3)
    plant = build_plants([params], rollers="quasi_static",
                         outputs=["x_m", "delta_x1_m"])[0]
    w = np.linspace(1.0, 8.0, 8) * 1e-3
    x = plant.steady_state(w)
    K, Bw, _, _ = (np.asarray(ca.DM(m)) for m in
                   build_car_model().static_function(ca.DM([params[n] for n in PARAMETER_NAMES])))
    q = np.linalg.solve(K, Bw @ w)
    assert np.abs(x[:5] - q[:5]).max() <= 1e-12 * np.abs(q).max()
    # the outputs (through the shifted roller states and their rail feed-through) equal the
    # inertial model's output map applied to the static solution
    inertial = build_plants([params], outputs=["x_m", "delta_x1_m"])[0]
    y = plant.C @ x + plant.D @ w
    y_ref = inertial.C[:, :13] @ q + inertial.D @ w
    assert np.allclose(y, y_ref, rtol=1e-12, atol=1e-12 * np.abs(y_ref).max())


def test_damped_tyres_frequency_response_matches_the_light_inertial_roller():
    # With tyre damping the massless roller needs the rail-velocity shift; its transfer
    # functions (rail -> displacements, car velocities) equal the inertial model's with a
    # 1 g roller to O(m) over 0.1-100 Hz.
    p = _short()
    params = _with(car_parameters(p, 800.0), cr_=2e4)
    qs = build_plants([params], rollers="quasi_static")[0]
    assert "acc_floor_x_m_s2" not in qs.output_names and "x_m" in qs.output_names
    ine = build_plants([_with(params, roller_mass=1e-3)], outputs=qs.output_names)[0]
    worst = 0.0
    for f in np.logspace(-1, 2, 25):
        s = 2j * np.pi * f
        H = [pl.C @ np.linalg.solve(s * np.eye(pl.n_states) - pl.A, pl.B) + pl.D
             for pl in (qs, ine)]
        worst = max(worst, np.abs(H[0] - H[1]).max() / np.abs(H[1]).max())
    assert worst < 1e-4


def test_outputs_that_need_the_rail_velocity_are_refused_by_name():
    params = _with(car_parameters(_short(), 800.0), cr_=2e4)
    with pytest.raises(ModelError, match=r"acc_floor_x_m_s2.*rail's velocity"):
        build_plants([params], rollers="quasi_static", outputs=["x_m", "acc_floor_x_m_s2"])


def test_a_massless_roller_without_damping_across_it_is_refused():
    params = _with(car_parameters(_short(), 0.0), ce_=0.0)
    with pytest.raises(ModelError, match="no damping across it"):
        build_plants([params], rollers="quasi_static")


def test_stiff_roller_case_gives_the_peak_of_the_quasi_static_reference(tmp_path, capsys):
    # The case: a 10 g roller on a 1e7 N s/m tyre has a 1e-9 s mode: the inertial
    # simulation is refused; with massless rollers it runs. Its peak equals the inertial
    # model's where that one can still be resolved (a 10 g roller on a 1e4 N s/m tyre: the
    # same quasi-static limit) within 1 %.
    stiff = ["shoes.roller_mass_kg=0.01", "shoes.cr_x=1e7", "simulation.duration_s=3"]
    argv = ["simulate", str(PAPER), "--scenario", "pulse_x", "--set", *stiff[:1], "--set",
            stiff[1], "--set", stiff[2]]
    assert main([*argv, "--out", str(tmp_path / "inertial")]) == 2
    assert "roller_model = 'quasi_static'" in capsys.readouterr().err
    assert main([*argv, "--set", QS[0], "--out", str(tmp_path / "qs")]) == 0
    err = capsys.readouterr().err
    assert "follow the rail's velocity directly" in err
    metrics = json.loads((tmp_path / "qs" / "metrics.json").read_text())
    assert metrics["roller_model"] == "quasi_static"
    peak_qs = metrics["signals"]["x_m"]["max_abs_m"]
    assert "acc_floor_x_m_s2" not in metrics["signals"]
    assert 2e-3 < peak_qs < 4e-3                      # the issue: "about 3 mm is right"
    # the inertial model at a resolvable light roller and the quasi-static one, same tyre
    p = load_problem(PAPER, ["shoes.roller_mass_kg=0.01", "shoes.cr_x=1e4",
                             "simulation.duration_s=3"])
    exc = excitation_for(p, "pulse_x")
    peak_inertial = np.abs(simulate(build_plant(p, None), exc).signal("x_m")).max()
    qs = build_plant(load_problem(PAPER, ["shoes.cr_x=1e4", "simulation.duration_s=3", *QS]),
                     None, quasi_static_ok=True)
    peak_quasi_static = np.abs(simulate(qs, exc).signal("x_m")).max()
    assert peak_inertial == pytest.approx(peak_quasi_static, rel=1e-2)


def test_modes_command_reports_first_order_rollers(capsys):
    assert main(["modes", str(PAPER), "--set", QS[0], "--json"]) == 0
    modes = json.loads(capsys.readouterr().out)["modes"]
    assert len(modes) == 5 + 8                  # 5 car pairs, 8 real roller poles
    rollers = [m for m in modes if m["dominant"].startswith("roller")]
    assert len(rollers) == 8 and all(m["damping_ratio"] == 1.0 for m in rollers)
    # the car's modes move little when the 45 kg rollers lose their mass
    inertial = build_plant(load_problem(PAPER), None)
    assert main(["modes", str(PAPER), "--json"]) == 0
    car = sorted(m["frequency_hz"] for m in json.loads(capsys.readouterr().out)["modes"]
                 if not m["dominant"].startswith("roller"))
    car_qs = sorted(m["frequency_hz"] for m in modes if not m["dominant"].startswith("roller"))
    assert inertial.n_states == 26
    assert np.allclose(car_qs, car, rtol=0.1)


def test_commands_built_on_inertial_rollers_refuse_quasi_static(tmp_path, capsys):
    problem = load_problem(PAPER, QS)
    with pytest.raises(ModelError, match="supported by simulate, modes, static only"):
        car_parameters(problem, 0.0)
    with pytest.raises(ModelError, match="roller_model"):
        build_plant(problem, 0.0)
    assert main(["static", str(PAPER), "--set", QS[0], "--out", str(tmp_path / "st")]) == 0
    capsys.readouterr()
    assert main(["compare", str(PAPER), "--set", QS[0], "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert "roller_model" in err and "Traceback" not in err
    assert not (tmp_path / "c").exists()
