"""Closed loop: the loop mechanics, saturation, lag, sensors, and the control laws."""

from __future__ import annotations

import numpy as np
import pytest

from elevdesign import (
    ActuatorModel,
    Excitation,
    PassiveController,
    PDCompensationController,
    SensorModel,
    SkyhookController,
    actuated_plant,
    build_plant,
    discretize_zoh,
    excitation_for,
    simulate,
    simulate_closed_loop,
    step,
    time_grid,
)
from elevdesign.errors import ModelError

from .conftest import short_problem

XY1 = (("x", 1), ("y", 1))


class _Gain:
    """u = K y, a static output feedback, for testing the loop."""

    def __init__(self, gain, meas, forces, ts):
        self.gain, self.measurement_names, self.force_names, self.sample_time_s = gain, meas, forces, ts
        self.calls = 0

    def reset(self):
        self.calls = 0

    def step(self, measurement):
        self.calls += 1
        return measurement @ self.gain.T


def test_passive_closed_loop_equals_open_loop():
    problem = short_problem(2.0)
    plant = build_plant(problem, 400.0, actuators=XY1)
    exc = excitation_for(problem, "pulse_xy")
    ctrl = PassiveController(force_names=("force_x1_N", "force_y1_N"), sample_time_s=2e-3)
    closed = simulate_closed_loop(plant, exc, ctrl)
    open_ = simulate(plant, exc)
    n = len(plant.output_names)
    assert closed.output_names[:n] == plant.output_names
    np.testing.assert_allclose(closed.outputs[..., :n], open_.outputs, rtol=0,
                               atol=1e-12 * np.abs(open_.outputs).max())


def test_sample_and_hold_equals_discrete_closed_loop():
    # Sample-and-hold feedback every 5 steps: the trajectory equals the hand-written
    # discrete recursion with the force recomputed every 5th sample.
    problem = short_problem(2.0)
    plant = build_plant(problem, 0.0, actuators=[("x", 1)])
    meas = ("delta_rate_x1_m_s", "vel_x1_m_s")
    ctrl = _Gain(np.array([[-300.0, -1500.0]]), meas, ("force_x1_N",), 5e-3)
    t = time_grid(problem.simulation)
    exc = step(t, [1], "x", 0.005, 0.1)
    res = simulate_closed_loop(plant, exc, ctrl, store_states=True)
    f = res.signal("force_x1_N")
    changes = np.flatnonzero(np.diff(f)) + 1
    assert changes.size > 10 and np.all(changes % 5 == 0)
    assert ctrl.calls == int(np.ceil(t.size / 5))
    sysd = discretize_zoh(plant.A, plant.B, plant.C, plant.D, exc.dt_s)
    Cm = plant.C[[plant.output_index(m) for m in meas]]
    x, xs, fk = np.zeros(plant.n_states), [], np.zeros(1)
    for k in range(t.size):
        if k % 5 == 0:
            fk = ctrl.gain @ (Cm @ x)
        xs.append(x)
        x = sysd.Ad @ x + sysd.Bd @ np.r_[exc.rail_m[k], fk]
    # round-off level: 1e-13 of the largest state (the states reach ~0.1; the simulator
    # sums the same products in another order)
    xs = np.array(xs)
    np.testing.assert_allclose(res.states[0, 0], xs, rtol=0, atol=1e-13 * np.abs(xs).max())


def test_batched_closed_loop_equals_single_runs():
    problem = short_problem(2.0)
    plants = [build_plant(problem, m, actuators=XY1) for m in (0.0, 1600.0)]
    excs = [excitation_for(problem, "pulse_xy"), excitation_for(problem, "step_xy")]
    ctrl = SkyhookController(1, ("x", "y"), 2000.0)
    act = ActuatorModel(XY1, force_limit_N=150.0, lag_s=0.002)
    batch = simulate_closed_loop(plants, excs, ctrl, actuator=act)
    for c, p in enumerate(plants):
        for s, e in enumerate(excs):
            single = simulate_closed_loop(p, e, ctrl, actuator=act)
            ref = single.outputs[0, 0]
            scale = np.abs(ref).max(axis=0)  # per signal: round-off relative to its size
            assert np.all(np.abs(batch.outputs[c, s] - ref) <= 1e-11 * scale)
    # single runs stacked back into the grid are the batch, names and labels included
    from elevdesign.sim.results import stack_results

    grid = [[simulate_closed_loop(p, e, ctrl, actuator=act) for e in excs] for p in plants]
    stacked = stack_results(grid)
    assert stacked.outputs.shape == batch.outputs.shape
    assert stacked.case_labels == batch.case_labels
    assert stacked.scenario_names == batch.scenario_names
    np.testing.assert_array_equal(stacked.inputs[1, 0], grid[1][0].inputs[0, 0])
    np.testing.assert_array_equal(stacked.outputs[0, 1], grid[0][1].outputs[0, 0])
    with pytest.raises(ModelError, match="one case"):
        stack_results([[batch]])


def test_saturation_never_exceeds_limit_and_binds():
    problem = short_problem(4.0)
    plant = build_plant(problem, 0.0, actuators=XY1)
    exc = excitation_for(problem, "pulse_xy")
    ctrl = PDCompensationController(1, ("x", "y"), kp_N_m=4e4, kd_N_s_m=8000.0, ke_N_m=4e4,
                                    ce_N_s_m=400.0)
    for lag in (0.0, 0.002):
        act = ActuatorModel(XY1, force_limit_N=100.0, lag_s=lag)
        res = simulate_closed_loop(plant, exc, ctrl, actuator=act)
        for ax in "xy":
            applied = res.signal(f"motor_force_{ax}1_N")
            commanded = res.signal(f"command_{ax}1_N")
            assert np.abs(applied).max() <= 100.0 + 1e-9
            assert np.abs(res.signal(f"force_{ax}1_N")).max() <= 100.0
            assert np.abs(commanded).max() > 150.0   # the test really saturates
            assert np.count_nonzero(np.abs(commanded) > 100.0) > 10


def test_lag_is_first_order():
    # A constant command through the lag: motor force = F (1 - exp(-t / tau)).
    problem = short_problem(2.0)
    plant = build_plant(problem, 0.0, actuators=[("x", 1)])
    tau = 0.01
    aug = actuated_plant(plant, ActuatorModel((("x", 1),), lag_s=tau))
    t = time_grid(problem.simulation)
    res = simulate(aug, Excitation("none", t, np.zeros((t.size, 8))),
                   forces_N=np.full((t.size, 1), 50.0))
    np.testing.assert_allclose(res.signal("motor_force_x1_N"), 50.0 * (1 - np.exp(-t / tau)),
                               atol=1e-10)


def test_sensor_delay_and_noise():
    problem = short_problem(2.0)
    plant = build_plant(problem, 0.0, actuators=[("x", 1)])
    exc = excitation_for(problem, "pulse_x")
    ideal = simulate_closed_loop(plant, exc, SkyhookController(1, ("x",), 3000.0))
    delayed = simulate_closed_loop(plant, exc, SkyhookController(1, ("x",), 3000.0),
                                   sensors=SensorModel(delay_s=0.003))
    f0, f3 = ideal.signal("command_x1_N"), delayed.signal("command_x1_N")
    assert np.abs(f3 - f0).max() > 1.0 and np.all(f3[:3] == 0)
    noisy = [simulate_closed_loop(plant, exc, SkyhookController(1, ("x",), 3000.0),
                                  sensors=SensorModel(velocity_noise_m_s=1e-3, seed=s))
             for s in (1, 1, 2)]
    np.testing.assert_array_equal(noisy[0].outputs, noisy[1].outputs)   # seeded
    assert not np.array_equal(noisy[0].outputs, noisy[2].outputs)
    noise = noisy[0].signal("command_x1_N") - f0
    assert 0.5 * 3.0 < np.std(noise) < 2 * 3.0   # 3000 N s/m x 1 mm/s, plus its feedback


def test_mismatched_controller_is_refused():
    problem = short_problem(2.0)
    plant = build_plant(problem, 0.0, actuators=[("x", 1)])
    exc = excitation_for(problem, "pulse_x")
    with pytest.raises(ModelError, match="force inputs"):
        simulate_closed_loop(plant, exc, PassiveController(("force_y1_N",)))
    with pytest.raises(ModelError, match="whole"):
        simulate_closed_loop(plant, exc, PassiveController(("force_x1_N",), sample_time_s=1.5e-3))


def test_force_playback_with_one_trajectory_per_run_equals_single_playbacks():
    # The batched replay of compare: run r of one batch plays trajectory r; the batch equals
    # replaying each trajectory alone (to round-off), and a trajectory count that is not the
    # batch's run count is refused.
    from elevdesign.control.open_loop import ForcePlayback

    problem = short_problem(1.5)
    act = ActuatorModel((("x", 1), ("y", 1)), force_limit_N=300.0, lag_s=0.002)
    plant = build_plant(problem, 0.0, actuators=act.locations)
    runs = [excitation_for(problem, n) for n in ("pulse_xy", "pulse_xy_shoe4")]
    rng = np.random.default_rng(3)
    forces = rng.uniform(-200.0, 200.0, (2, runs[0].time_s.size - 10, 2))
    names = ("force_x1_N", "force_y1_N")
    batch = simulate_closed_loop(plant, runs, ForcePlayback(names, 1e-3, forces), actuator=act)
    for r, exc in enumerate(runs):
        alone = simulate_closed_loop(plant, exc, ForcePlayback(names, 1e-3, forces[r]),
                                     actuator=act)
        np.testing.assert_allclose(batch.outputs[0, r], alone.outputs[0, 0], rtol=0,
                                   atol=1e-12 * np.abs(alone.outputs).max())
    with pytest.raises(ValueError, match="2 trajectories for 1 runs"):
        simulate_closed_loop(plant, runs[0], ForcePlayback(names, 1e-3, forces), actuator=act)
