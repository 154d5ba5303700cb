"""Controllers as linear maps, checked against the closed-loop simulator, and the robustness
table of the sampled loop over loads and spring/damper tolerance corners."""

from __future__ import annotations

import numpy as np
import pytest

from elevdesign import build_plant, excitation_for, load_problem
from elevdesign.control.factory import (
    actuator_model,
    lqg_controller,
    lqr_controller,
    mpc_controller,
    passive_controller,
    pd_controller,
    skyhook_controller,
)
from elevdesign.control.linear_map import closed_loop_matrix, linear_controller, loop_modes
from elevdesign.errors import ModelError
from elevdesign.sim.closed_loop import simulate_closed_loop
from elevdesign.studies.robustness import loop_robustness

from .conftest import PAPER


@pytest.fixture(scope="module")
def built():
    problem = load_problem(PAPER, ["simulation.duration_s=1.5"])
    act = actuator_model(problem)
    model = build_plant(problem, 0.0, actuators=act.locations)
    ctrls = {"passive": passive_controller(problem), "pd": pd_controller(problem),
             "skyhook": skyhook_controller(problem), "lqr": lqr_controller(problem, model),
             "lqg_comfort": lqg_controller(problem, model),
             "mpc_full_state": mpc_controller(problem, model, estimator="full_state",
                                              cost="displacement"),
             "mpc_kf": mpc_controller(problem, model, cost="displacement"),
             "mpc_comfort": mpc_controller(problem, model, cost="comfort")}
    return problem, act, ctrls


def test_linear_map_reproduces_the_simulated_loop(built):
    # Free response from a small initial state (rails at rest until the pulse at 1 s): the
    # loop matrix iterated equals the closed-loop simulator's states to 1e-12 relative for
    # every controller (the MPCs: no constraint binds at this size).
    problem, act, ctrls = built
    plant = build_plant(problem, 800.0, actuators=act.locations)
    exc = excitation_for(problem, "pulse_xy")
    x0 = np.random.default_rng(0).standard_normal(plant.n_states) * 1e-5
    steps = 900                                           # 0.9 s, before the pulse
    for name, ctrl in ctrls.items():
        res = simulate_closed_loop(plant, exc, ctrl, actuator=act, initial_states=x0,
                                   store_states=True)
        X = res.states[0, 0, :steps]
        T = closed_loop_matrix(plant, act, linear_controller(ctrl))
        z = np.zeros(T.shape[0])
        z[:plant.n_states] = x0
        err = 0.0
        for k in range(steps):
            err = max(err, float(np.abs(z[:X.shape[1]] - X[k]).max()))
            z = T @ z
        assert err < 1e-12 * np.abs(X).max(), name


def test_loop_modes_of_a_known_matrix():
    # a 2x2 rotation-contraction: lambda = r e^{+-i w T}, s = ln(r)/T +- i w
    T, w, r = 1e-3, 2 * np.pi * 5.0, 0.999
    R = r * np.array([[np.cos(w * T), -np.sin(w * T)], [np.sin(w * T), np.cos(w * T)]])
    m = loop_modes(R, T)
    sigma = np.log(r) / T
    assert m.spectral_radius == pytest.approx(r)
    assert m.min_damping_ratio == pytest.approx(-sigma / np.hypot(sigma, w), rel=1e-9)
    assert m.at_frequency_hz == pytest.approx(np.hypot(sigma, w) / (2 * np.pi), rel=1e-9)


def test_robustness_names_where_a_loop_is_unstable(built):
    # The observation, measured: the paper's PD + compensation cancels the shoe-1
    # spring, so with softer, less damped shoes its roller mode (~7 Hz) goes unstable; the
    # full-state laws stay stable at every load and corner.
    problem, _, ctrls = built
    rows = {r.controller: r for r in loop_robustness(problem, ctrls, loads=3, tolerance=0.25)}
    assert all(r.cases == 15 for r in rows.values())
    for key in ("passive", "skyhook", "lqr", "mpc_full_state"):
        assert rows[key].stable, key
    pd = rows["pd"]
    assert not pd.stable and pd.worst_spectral_radius > 1.0
    assert "ke -25 %, ce -25 %" in pd.worst_at and 5.0 < pd.min_damping_hz < 9.0
    # at the nominal shoes every controller is stable at every load
    nominal = loop_robustness(problem, ctrls, loads=3, tolerance=0.0)
    assert all(r.stable for r in nominal), [r.controller for r in nominal if not r.stable]


def test_controllers_without_a_linear_form_are_named(built):
    problem = built[0]
    act = actuator_model(problem)
    preview = mpc_controller(problem, build_plant(problem, 0.0, actuators=act.locations),
                             cost="displacement", preview_delay_s=0.46)
    with pytest.raises(ModelError, match="preview"):
        linear_controller(preview)
    rows = loop_robustness(problem, {"mpc_kf_preview": preview, "robust_lmi": "per-car gains"},
                           loads=2)
    assert [r.cases for r in rows] == [0, 0] and all(r.note for r in rows)
    assert rows[1].note == "not analysed: per-car gains"
