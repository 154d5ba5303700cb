"""The perfect-information reference: its rows are the rails a car could know, its state the
simulator's, its cost never below the comfort bound's, and compare runs it when asked."""

from __future__ import annotations

import numpy as np
import pytest

from elevdesign.control.clairvoyant import clairvoyant_bound
from elevdesign.control.factory import (
    actuator_model,
    comfort_cost,
    preview_comfort_mpc,
    sensor_model,
)
from elevdesign.control.perfect_information import KnownRails, perfect_information_mpc
from elevdesign.control.sensed import reads_only_sensors
from elevdesign.errors import ModelError
from elevdesign.model.car_model import RAIL_INPUTS
from elevdesign.model.plant import build_plant
from elevdesign.model.sensors import SensorModel
from elevdesign.problem.loader import load_problem
from elevdesign.sim.closed_loop import simulate_closed_loop
from elevdesign.studies.ride_protocol import RideProtocol

from .conftest import PAPER


def test_known_rails_are_the_bottom_shoes_preview_and_the_walk_elsewhere():
    # 2 runs, 10 samples, rails (top, bottom-of-top, top, bottom-of-top): lag 3, decay 0.5
    rng = np.random.default_rng(0)
    rails = rng.standard_normal((2, 10, 4))
    known = KnownRails(rail_names=("a", "b", "c", "d"), rails_m=rails, lag=3, decay=0.5,
                       source=np.array([-1, 0, -1, 2]))
    state = known.start()
    for k in range(5):
        out = known.rails_ahead(state, np.zeros((2, 7)), np.zeros((2, 2)))
        assert out.shape == (2, 4, 4)
        for j in range(4):                   # top shoes: the rail now, decaying as the walk
            np.testing.assert_allclose(out[:, j, [0, 2]], 0.5 ** j * rails[:, k, [0, 2]])
        for j in range(3):                   # bottom shoes: their own true rail ahead, j < L
            np.testing.assert_allclose(out[:, j, [1, 3]], rails[:, k + j, [1, 3]])
        np.testing.assert_allclose(out[:, 3, [1, 3]], rails[:, k, [0, 2]])   # the top's now
    with pytest.raises(ModelError, match="3 runs"):
        known.rails_ahead(state, np.zeros((3, 7)), np.zeros((3, 2)))


@pytest.fixture(scope="module")
def short_ride():
    problem = load_problem(PAPER)
    act = actuator_model(problem)
    plant = build_plant(problem, 800.0, actuators=act.locations)
    runs = RideProtocol(duration_s=2.0, realisations=2).excitations(problem, "ride_10")
    design = preview_comfort_mpc(problem, plant, "ride_10")
    return problem, act, plant, runs, design


def test_the_reference_reads_the_simulators_state_at_its_own_samples(short_ride):
    # Every measurement it acts on is the plant's state at that sample (recorded by the
    # simulator), and the rails it is handed at count k are the runs' rails at sample k:
    # the reference is aligned with the run, not a sample early (clairvoyant) or late.
    _problem, act, plant, runs, design = short_ride
    ref = perfect_information_mpc(design, plant, act, runs)
    assert not reads_only_sensors(ref)
    seen: list[tuple[int, np.ndarray, np.ndarray]] = []
    rails_ahead = ref.rail_preview.rails_ahead

    def recording(state, y, f_prev):
        k = state["count"]
        out = rails_ahead(state, y, f_prev)
        seen.append((k, np.array(y), out[:, 0].copy()))
        return out

    ref.rail_preview.rails_ahead = recording
    res = simulate_closed_loop([plant], runs, ref, actuator=act, sensors=SensorModel(),
                               store_states=True)
    cols = [RAIL_INPUTS.index(n) for n in ref.rail_preview.rail_names]
    assert len(seen) == runs[0].time_s.size
    for k, y, row0 in seen[::250]:
        states = np.stack([res.states[0, s, k] for s in range(len(runs))])
        np.testing.assert_allclose(y, states[:, :y.shape[1]], rtol=0, atol=1e-15)
        np.testing.assert_array_equal(row0, np.stack([e.rail_m[k, cols] for e in runs]))


def test_the_reference_never_beats_the_comfort_bound_and_beats_the_real_preview(short_ride):
    # A causal controller is a feasible point of the bound's QP, perfect information or
    # not: its comfort cost is at least the bound's on every run. And perfect sensing must
    # be worth something against the same MPC on the car's real sensors.
    problem, act, plant, runs, design = short_ride
    cost = comfort_cost(problem)
    ref = perfect_information_mpc(design, plant, act, runs)
    got = simulate_closed_loop([plant], runs, ref, actuator=act, sensors=SensorModel(),
                               outputs=cost.simulated_outputs)
    real = simulate_closed_loop([plant], runs, design, actuator=act,
                                sensors=sensor_model(problem), outputs=cost.simulated_outputs)
    for s, exc in enumerate(runs):
        bound = clairvoyant_bound(plant, act, exc, cost, problem.actuator.sample_time_s).cost
        mine = cost.evaluate(got, 0, s).total
        assert mine >= bound * (1 - 1e-9)
        assert mine < cost.evaluate(real, 0, s).total


def test_the_reference_steps_a_batch_as_one_run_at_a_time(short_ride):
    # Stepped one run at a time, each run reads its own rails (the state's run index), not the
    # batch's first: the forces of the vectorised batch to 1e-12 (relative).
    _problem, act, plant, runs, design = short_ride
    out = {}
    for vectorised in (False, True):
        ref = perfect_information_mpc(design, plant, act, runs)
        ref.vectorised = vectorised
        out[vectorised] = simulate_closed_loop([plant], runs, ref, actuator=act,
                                               sensors=SensorModel()).outputs
    assert np.abs(out[True] - out[False]).max() <= 1e-12 * np.abs(out[False]).max()
