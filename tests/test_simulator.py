"""The simulators against independent references: solve_ivp, closed forms, energy."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.special import roots_legendre

from elevdesign import (
    PARAMETER_NAMES,
    Plant,
    build_car_model,
    build_plant,
    build_plants,
    car_parameters,
    discretize_zoh,
    excitation_for,
    pulse,
    simulate,
    step,
    time_grid,
)
from elevdesign.model.lagrange import EnergySystem, second_order_matrices, symbolic_state_space
from elevdesign.sim.reference import simulate_solve_ivp
from elevdesign.sim.simulator import _run_direct

from .conftest import short_problem


def test_simulator_matches_solve_ivp_on_paper_model():
    # Acceptance: max deviation < 1e-7 m against solve_ivp (rtol 1e-10), pulse in x and y.
    problem = short_problem(4.0)
    plant = build_plant(problem, 800.0)
    exc = excitation_for(problem, "pulse_xy")
    res = simulate(plant, exc)
    ref = simulate_solve_ivp(plant, exc, rtol=1e-10, atol=1e-14)
    disp = [k for k, n in enumerate(plant.output_names) if n.endswith("_m")]
    dev = np.abs(res.outputs[0, 0][:, disp] - ref.outputs[0, 0][:, disp]).max()
    assert dev < 1e-7
    assert np.abs(res.states[0, 0] - ref.states[0, 0]).max() < 1e-7
    # and on a running ride (input changes every sample, started in equilibrium), 1 s
    ride = excitation_for(short_problem(2.0), "ride_10")
    ride = type(ride)(ride.name, ride.time_s[:1001], ride.rail_m[:1001], True)
    dev = np.abs(simulate(plant, ride).outputs[0, 0][:, disp]
                 - simulate_solve_ivp(plant, ride).outputs[0, 0][:, disp]).max()
    assert dev < 1e-7


def test_modal_and_direct_recursions_agree():
    # Two discretisations: the modal recursion and the real e^{A dt} recursion.
    problem = short_problem(3.0, ("load.offset_x_m=0.3", "load.offset_y_m=0.2"))
    plant = build_plant(problem, 1600.0, actuators=[("x", 1)])
    exc = excitation_for(problem, "ride_10")
    forces = np.sin(np.arange(exc.time_s.size) * 0.01)[:, None] * 100.0
    res = simulate(plant, exc, forces_N=forces)
    out = np.empty_like(res.outputs)
    st = np.empty_like(res.states)
    x0 = res.states[:, :, 0]
    _run_direct(plant, exc.dt_s, res.inputs[0], x0[0], out, st, 0)
    scale = np.abs(out).max(axis=(0, 1, 2))
    assert np.all(np.abs(out - res.outputs).max(axis=(0, 1, 2)) <= 1e-10 * scale + 1e-300)


def test_batch_equals_individual_runs():
    problem = short_problem(2.0)
    loads = [0.0, 800.0, 1600.0]
    plants = build_plants([car_parameters(problem, m) for m in loads], load_kg=loads)
    excs = [excitation_for(problem, "pulse_x"), excitation_for(problem, "step_xy")]
    batch = simulate(plants, excs)
    for c, plant in enumerate(plants):
        for s, exc in enumerate(excs):
            single = simulate(plant, exc)
            np.testing.assert_allclose(batch.outputs[c, s], single.outputs[0, 0], rtol=0,
                                       atol=1e-15)
    assert batch.case_labels == ("load=0kg", "load=800kg", "load=1600kg")


def test_build_plants_matches_build_plant():
    problem = short_problem(2.0)
    a = build_plants([car_parameters(problem, 500.0)])[0]
    b = build_plant(problem, 500.0)
    np.testing.assert_array_equal(a.A, b.A)
    np.testing.assert_array_equal(a.D, b.D)


def test_ride_starts_in_equilibrium():
    # A constant rail offset from t = 0 with start_at_equilibrium must leave the car still.
    problem = short_problem(2.0)
    plant = build_plant(problem, 0.0)
    t = time_grid(problem.simulation)
    exc = step(t, [1, 4], "xy", 0.003, 0.0)
    exc = type(exc)(name="const", time_s=t, rail_m=exc.rail_m, start_at_equilibrium=True)
    res = simulate(plant, exc)
    # still to round-off: 2,000 steps of the exact discretisation move states of ~1.5e-3 by
    # a few 1e-15 (3.7e-15 measured on an AMD EPYC's BLAS, < 1e-15 on others); a drift of
    # the equilibrium would show at the 1e-6 level
    states = res.states[0, 0]
    assert np.ptp(states, axis=0).max() < 1e-11 * np.abs(states).max()
    assert abs(res.signal("x_m")[0]) > 1e-4


def _one_dof(m: float, k: float, c: float) -> Plant:
    """A mass on a spring to a moving base and a damper to ground, through the same
    energy -> Lagrange -> state space -> Plant path as the car."""
    q, qd, qdd = ca.SX.sym("q", 1), ca.SX.sym("qd", 1), ca.SX.sym("qdd", 1)
    w, wd, f = ca.SX.sym("w", 1), ca.SX.sym("wd", 1), ca.SX.sym("f", 0)
    p = ca.SX.sym("p", 3)
    system = EnergySystem(q=q, qd=qd, w=w, wd=wd, f=f, params=p,
                          kinetic=0.5 * p[0] * qd[0] ** 2,
                          potential=0.5 * p[1] * (q[0] - w[0]) ** 2,
                          dissipation=0.5 * p[2] * qd[0] ** 2, virtual_work=ca.SX(0))
    mats = second_order_matrices(system)
    ss = symbolic_state_space(system, mats, qdd, ca.vertcat(q, qdd))
    A, B, C, D = (np.asarray(v) for v in ca.Function("f", [p], [ss.A, ss.B, ss.C, ss.D])([m, k, c]))
    return Plant(A=A, B=B, C=C, D=D, state_names=("x_m", "x_dot_m_s"),
                 input_names=("rail_x1_m",), output_names=("x_m", "acc_m_s2"))


def test_one_dof_free_and_step_response_match_closed_form():
    m, k, c = 10.0, 4000.0, 12.0
    wn = np.sqrt(k / m)
    zeta = c / (2 * np.sqrt(k * m))
    wd = wn * np.sqrt(1 - zeta ** 2)
    plant = _one_dof(m, k, c)
    t = np.arange(0, 5.0 + 1e-12, 1e-3)
    from elevdesign import Excitation

    # Free response from x0 = 2 mm at rest.
    still = Excitation(name="free", time_s=t, rail_m=np.zeros((t.size, 8)))
    plant_free = Plant(A=plant.A, B=np.zeros((2, 0)), C=plant.C, D=np.zeros((2, 0)),
                       state_names=plant.state_names, input_names=(),
                       output_names=plant.output_names)
    res = simulate(plant_free, still, initial_states=np.array([2e-3, 0.0]))
    x0 = 2e-3
    exact = np.exp(-zeta * wn * t) * (x0 * np.cos(wd * t) + zeta * wn * x0 / wd * np.sin(wd * t))
    np.testing.assert_allclose(res.signal("x_m"), exact, rtol=0, atol=1e-14)
    # Step of the base by W at t = 0.
    W = 5e-3
    base = Excitation(name="step", time_s=t, rail_m=np.full((t.size, 8), W))
    res = simulate(plant, base)
    exact = W * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))
    np.testing.assert_allclose(res.signal("x_m"), exact, rtol=0, atol=1e-14)
    # x'' = W wn^2 e^{-zeta wn t} (cos wd t - zeta wn / wd sin wd t), second derivative of
    # the step response; x''(0) = k W / m.
    acc_exact = W * wn ** 2 * np.exp(-zeta * wn * t) * (np.cos(wd * t)
                                                         - zeta * wn / wd * np.sin(wd * t))
    np.testing.assert_allclose(res.signal("acc_m_s2"), acc_exact, rtol=0,
                               atol=1e-9 * np.abs(acc_exact).max())


def test_energy_balance_half_sine_pulse():
    # Acceptance: kinetic + potential energy + energy dissipated in the dampers equals the
    # work done by the rail, to 1e-6 relative. Energies come from the energy expressions
    # themselves (not from the derived matrices); the dissipated power is integrated over
    # each sample interval by 6-point Gauss-Legendre on the exact intra-sample motion; the
    # rail (held between samples) does work only when it jumps, W = V(q, w+) - V(q, w-).
    problem = short_problem(6.0, ("load.offset_x_m=0.2", "load.offset_y_m=0.3"))
    params = car_parameters(problem, 900.0)
    plant = build_plant(problem, 900.0)
    exc = excitation_for(problem, "half_sine_x")
    exc = pulse(exc.time_s, [1, 4], "xy", 0.01, 1.0, 0.2, "half_sine")
    res = simulate(plant, exc)
    x, u = res.states[0, 0], res.inputs[0, 0]
    model = build_car_model()
    energy = model.energy_function.map(x.shape[0])
    p = ca.repmat(ca.DM([params[n] for n in PARAMETER_NAMES]), 1, x.shape[0])
    zeros8 = ca.DM.zeros(8, x.shape[0])
    n = 13
    T, V, _ = (np.asarray(v).ravel() for v in energy(x[:, :n].T, x[:, n:].T, u.T, zeros8, p))
    energy_after = model.energy_function.map(x.shape[0] - 1)
    V_before_jump = np.asarray(energy_after(x[1:, :n].T, x[1:, n:].T, u[:-1].T, zeros8[:, 1:],
                                            p[:, 1:])[1]).ravel()
    work_rail = np.sum(V[1:] - V_before_jump)
    # dissipated energy per interval, Gauss-Legendre in time on exact states
    dt = exc.dt_s
    nodes, weights = roots_legendre(6)
    tau = 0.5 * dt * (nodes + 1)
    dissipated = 0.0
    for tj, wj in zip(tau, weights, strict=True):
        sysd = discretize_zoh(plant.A, plant.B, plant.C, plant.D, tj)
        xs = x[:-1] @ sysd.Ad.T + u[:-1] @ sysd.Bd.T
        m_nodes = xs.shape[0]
        emap = model.energy_function.map(m_nodes)
        power = np.asarray(emap(xs[:, :n].T, xs[:, n:].T, u[:-1].T, ca.DM.zeros(8, m_nodes),
                                p[:, :-1])[2]).ravel()
        dissipated += 0.5 * dt * wj * power.sum()
    stored = T[-1] + V[-1] - (T[0] + V[0])
    assert work_rail > 0
    assert stored + dissipated == pytest.approx(work_rail, rel=1e-6)
