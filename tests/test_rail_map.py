"""The rail map: the survey's reconstruction against the true rails, the map read at the
shoes, the known-rail input of the Kalman filter, the map MPC's feedback (the loop the
robustness table analyses), what a map is worth, and compare's statements."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from elevdesign.control.clairvoyant import clairvoyant_bound
from elevdesign.control.estimator import DEFAULT_SENSORS
from elevdesign.control.factory import (
    actuator_model,
    comfort_cost,
    map_comfort_mpc,
    mpc_controller,
    roller_parameters,
    sensor_model,
)
from elevdesign.control.rail_map import (
    MappedRails,
    SurveyRecorder,
    mapped_rails,
    rail_map_of,
    reconstruct_rails,
    zero_phase_band,
)
from elevdesign.errors import ModelError, ProblemError
from elevdesign.model.actuator import actuated_plant
from elevdesign.model.car_model import RAIL_INPUTS
from elevdesign.model.discretize import discretize_zoh
from elevdesign.model.plant import build_plant
from elevdesign.model.sensors import SensorModel
from elevdesign.model.signals import BELOW, RAIL_SIDE, signal
from elevdesign.problem.loader import load_problem
from elevdesign.sim.closed_loop import simulate_closed_loop
from elevdesign.studies.rail_survey import survey_rail_maps
from elevdesign.studies.ride_protocol import RideProtocol

from .conftest import PAPER

RIDE = "ride_18"


@pytest.fixture(scope="module")
def setting():
    problem = load_problem(PAPER)
    act = actuator_model(problem)
    runs = RideProtocol(duration_s=8.0, realisations=2).excitations(problem, RIDE)
    return problem, act, runs


def _record(problem, act, runs, sensors, load=0.0):
    plant = build_plant(problem, load, actuators=act.locations)
    rec = SurveyRecorder(act.force_names, DEFAULT_SENSORS, problem.actuator.sample_time_s)
    simulate_closed_loop([plant], runs, rec, actuator=act, sensors=sensors, outputs=[])
    return rec.recorded()


@pytest.mark.parametrize("ideal, tolerance", [(True, 0.025), (False, 0.10)])
def test_the_survey_reconstructs_every_shoes_rail(setting, ideal, tolerance):
    # The passive car's accelerometers and gap sensors through the roller's equation give
    # the rail the simulator drove it with, through the same window (forwards and
    # backwards). Above 1 Hz (what the floor feels), measured on 8 s of ride_18: 1.9-2.0 %
    # RMS with ideal sensors (the rail's hold: half a sample), 3.5-7.4 % with the car's real
    # sensors (noise, bias, resolution, one sample of delay undone). The whole window with
    # ideal sensors: 0.7-0.9 %; with real ones the accelerometers' noise, integrated twice,
    # dominates below 0.5 Hz (tens of per cent of an 8 s record's rail there).
    problem, act, runs = setting
    spec = problem.control.rail_map
    sensors = SensorModel() if ideal else replace(sensor_model(problem), seed=7)
    T = problem.actuator.sample_time_s
    est = reconstruct_rails(_record(problem, act, runs, sensors), DEFAULT_SENSORS, RAIL_INPUTS,
                            roller_parameters(problem), T,
                            delay_samples=int(round(sensors.delay_s / T)),
                            highpass_hz=spec.highpass_hz, lowpass_hz=spec.lowpass_hz)
    true = zero_phase_band(np.stack([e.rail_m for e in runs]), T, spec.highpass_hz,
                           spec.lowpass_hz)

    def rms(x):
        return np.sqrt((x ** 2).mean(axis=1))

    above = rms(zero_phase_band(est - true, T, 1.0, 100.0)) / \
        rms(zero_phase_band(true, T, 1.0, 100.0))
    assert above.max() < tolerance, above
    assert above.min() > 1e-3                   # not the truth copied
    if ideal:
        assert (rms(est - true) / rms(true)).max() < 0.012


def test_a_map_of_the_rails_gives_back_every_shoes_rail(setting):
    # Four smooth profiles (sums of sines in the rail coordinate), sampled at the shoes of a
    # run at 18 m/s (the bottom shoes a + b behind the top ones), mapped and read at the
    # shoes of a ride along the same stretch: the rails again, to the linear interpolation
    # between the survey's samples (18 mm apart; the shortest wave here 2 m: 1e-3 of it);
    # with one shoe's record disturbed the map there is the mean of the rail's two shoes.
    problem, _act, _runs = setting
    v, T, gap = problem.scenario(RIDE).speed_m_s, problem.actuator.sample_time_s, \
        problem.car.shoe_spacing_m
    rng = np.random.default_rng(3)
    waves = {key: (rng.uniform(2, 60, 6), rng.uniform(0, 2 * np.pi, 6))
             for key in ("left_x", "left_y", "right_x", "right_y")}

    def profile(key, s):
        lam, phase = waves[key]
        return 1e-4 * np.sin(2 * np.pi * s[:, None] / lam + phase).sum(axis=1)

    n = 3000
    t = T * np.arange(n)
    rails = np.empty((n, len(RAIL_INPUTS)))
    for j, name in enumerate(RAIL_INPUTS):
        sig = signal(name)
        s = v * t if sig.shoe in BELOW else v * t - gap
        rails[:, j] = profile(f"{RAIL_SIDE[sig.shoe]}_{sig.axis}", s)
    the_map = rail_map_of(rails, RAIL_INPUTS, T, v, gap, 0.1, 20.0)
    got = mapped_rails([the_map], RAIL_INPUTS, T, v, n)[0]
    # the bottom shoes past the top shoes' record and the top shoes' first a + b are read
    # where one shoe met the rail: still the profile (the bottom shoes' very first sample,
    # below the grid's first met point, to within one step's change)
    np.testing.assert_allclose(got[1:], rails[1:], rtol=0, atol=1e-3 * np.abs(rails).max())
    np.testing.assert_allclose(got[0], rails[0], rtol=0, atol=1e-2 * np.abs(rails).max())
    # a disturbed top shoe 1: where shoe 2 met the same rail the map is the mean of both
    bad = rails.copy()
    col1, col2 = RAIL_INPUTS.index("rail_x1_m"), RAIL_INPUTS.index("rail_x2_m")
    bad[:, col1] += 1e-4
    mean = rail_map_of(bad, RAIL_INPUTS, T, v, gap, 0.1, 20.0)
    both = (the_map.position_m >= 0) & (the_map.position_m <= v * t[-1] - gap)
    np.testing.assert_allclose(mean.profiles_m["left_x"][both] - the_map.profiles_m["left_x"][
        both], 0.5e-4, rtol=1e-9)
    # and shoe 2 reads that mean (away from the ends of the stretch both shoes met, where
    # its read straddles a point one shoe met)
    inner = slice(300, n - 2)
    np.testing.assert_allclose(mapped_rails([mean], RAIL_INPUTS, T, v, n)[0][inner, col2],
                               got[inner, col2] + 0.5e-4, rtol=0, atol=1e-12)
    # read 10 cm off, the map is another stretch of rail
    off = mapped_rails([the_map], RAIL_INPUTS, T, v, n, position_error_m=0.1)[0]
    assert np.abs(off - rails).max() > 0.01 * np.abs(rails).max()


def test_mapped_rails_rows_are_the_map_ahead_and_zero_past_it():
    rng = np.random.default_rng(1)
    rails = rng.standard_normal((2, 6, 3))
    mapped = MappedRails(("a", "b", "c"), rails, span=4, decay=0.9)
    assert mapped.known_rails
    state = mapped.start()
    for k in range(7):
        out = mapped.rails_ahead(state, np.zeros((2, 5)), None)
        assert out.shape == (2, 4, 3)
        for j in range(4):
            want = rails[:, k + j] if k + j < 6 else np.zeros((2, 3))
            np.testing.assert_array_equal(out[:, j], want)
    with pytest.raises(ModelError, match="3 runs"):
        mapped.rails_ahead(mapped.start(), np.zeros((3, 5)), None)
    # through: a linear map of the rows at every sample at once (FFT) equals the rows, one
    # sample at a time, through the map (1e-12)
    gains = rng.standard_normal((5, 4 * 3))
    every = mapped.through(gains)
    state = mapped.start()
    for k in range(6):
        rows = mapped.rails_ahead(state, np.zeros((2, 5)), None)
        np.testing.assert_allclose(every[:, k], rows.reshape(2, -1) @ gains.T, rtol=0,
                                   atol=1e-12)
    with pytest.raises(ModelError, match="gains of shape"):
        mapped.through(gains[:, :-1])
    with pytest.raises(ModelError, match="not finite"):
        MappedRails(("a",), np.full((1, 3, 1), np.nan), span=2, decay=0.9)


def test_the_filters_known_rail_is_an_input_of_its_prediction(setting):
    # z = predicted + L (y - C predicted - D f), predicted = A z + B f + [Bd_rail; 0] r:
    # written out here from the filter's matrices, against next_estimate's products.
    problem, act, _runs = setting
    plant = build_plant(problem, 400.0, actuators=act.locations)
    kf = mpc_controller(problem, plant, estimator="kalman", cost="comfort").estimator
    rng = np.random.default_rng(2)
    n_runs = 3
    z = rng.standard_normal((n_runs, kf.A.shape[0])) * 1e-3
    y = rng.standard_normal((n_runs, kf.C.shape[0])) * 1e-3
    f = rng.standard_normal((n_runs, kf.B.shape[1])) * 10
    r = rng.standard_normal((n_runs, kf.n_rail)) * 1e-3
    model = actuated_plant(plant, act)
    d = discretize_zoh(model.A, model.B, model.C, model.D, kf.sample_time_s)
    Bw = np.zeros((kf.A.shape[0], kf.n_rail))
    Bw[:kf.n_plant] = d.Bd[:, model.rail_input_indices]
    pred = z @ kf.A.T + f @ kf.B.T + r @ Bw.T
    want = pred + (y - pred @ kf.C.T - f @ kf.D.T) @ kf.L.T
    np.testing.assert_allclose(kf.next_estimate(z, y, f, r), want, rtol=1e-10, atol=1e-15)
    np.testing.assert_array_equal(kf.next_estimate(z, y, f, np.zeros_like(r)),
                                  kf.next_estimate(z, y, f) + 0.0)


def test_the_map_mpc_feedback_is_the_comfort_mpc_without_a_rail_estimate(setting):
    # With a map of zeros the map MPC's forces are those of the comfort MPC that uses no
    # rail estimate (the filter, the LQ gain, the constraints): the loop compare's
    # robustness table analyses for it. Every force equal to 1e-9 N, with a 20 N motor so
    # that the force limit binds (the QP path as well as the unconstrained one).
    problem, _act, runs = setting
    act = actuator_model(problem, force_limit_N=20.0)
    plant = build_plant(problem, 0.0, actuators=act.locations)
    maps = [rail_map_of(np.zeros_like(e.rail_m), RAIL_INPUTS, problem.actuator.sample_time_s,
                        problem.scenario(RIDE).speed_m_s, problem.car.shoe_spacing_m, 0.3,
                        20.0) for e in runs]
    mapped = map_comfort_mpc(problem, plant, RIDE, maps, actuator=act)
    plain = mpc_controller(problem, plant, estimator="kalman", disturbance_model=False,
                           cost="comfort", actuator=act)
    sensors = sensor_model(problem)
    short = [replace(e, time_s=e.time_s[:2000], rail_m=e.rail_m[:2000]) for e in runs]
    a = simulate_closed_loop([plant], short, mapped, actuator=act, sensors=sensors)
    b = simulate_closed_loop([plant], short, plain, actuator=act, sensors=sensors)
    force = [i for i, nm in enumerate(a.output_names) if nm.startswith("motor_force")]
    assert np.abs(b.outputs[..., force]).max() > 19.9
    np.testing.assert_allclose(a.outputs[..., force], b.outputs[..., force], rtol=0, atol=1e-9)


def test_a_surveyed_map_brings_the_comfort_mpc_near_the_bound(setting):
    # On the car's real sensors, with a map from a survey run (its own noise draw), the
    # comfort MPC's comfort cost on ride_18 (8 s, 2 realisations, 0 kg) falls well below the
    # comfort MPC's without it and stays above the clairvoyant bound's. Measured: 0.43 and
    # 0.62x the plain MPC's cost, 1.09 and 1.12x the bound's.
    problem, act, runs = setting
    plant = build_plant(problem, 0.0, actuators=act.locations)
    cost = comfort_cost(problem)
    maps = survey_rail_maps(problem, RIDE, runs)
    mapped = map_comfort_mpc(problem, plant, RIDE, maps)
    plain = mpc_controller(problem, plant, estimator="kalman", disturbance_model=True,
                           cost="comfort")
    sensors = sensor_model(problem)
    a = simulate_closed_loop([plant], runs, mapped, actuator=act, sensors=sensors,
                             outputs=cost.simulated_outputs)
    b = simulate_closed_loop([plant], runs, plain, actuator=act, sensors=sensors,
                             outputs=cost.simulated_outputs)
    for s, exc in enumerate(runs):
        bound = clairvoyant_bound(plant, act, exc, cost, problem.actuator.sample_time_s).cost
        mine, theirs = cost.evaluate(a, 0, s).total, cost.evaluate(b, 0, s).total
        assert bound * (1 - 1e-9) <= mine < 0.7 * theirs, (bound, mine, theirs)


def test_the_survey_refuses_the_rides_own_sensor_draw(setting):
    problem, _act, runs = setting
    same = load_problem(PAPER, [f"control.rail_map.survey_seed={problem.sensors.seed}"])
    with pytest.raises(ModelError, match="survey_seed"):
        survey_rail_maps(same, RIDE, runs)
    with pytest.raises(ProblemError, match="preview_s"):
        load_problem(PAPER, ["control.rail_map.preview_s=0"])
    with pytest.raises(ModelError, match="only a ride"):
        survey_rail_maps(problem, "pulse_x", runs)


def test_compare_runs_the_map_mpc_when_asked(tmp_path):
    # opt-in; asked for, it rides the protocol on its survey's maps, its loop is analysed for
    # robustness (the comfort MPC without a rail estimate: the map is an exogenous input),
    # its 1.5x and "no worse than passive" statements are in the checks and report
    from elevdesign.problem.choices import OPT_IN_CONTROLLERS
    from elevdesign.report.compare import write_comparison
    from elevdesign.studies.compare import run_comparison

    assert "mpc_comfort_map" in OPT_IN_CONTROLLERS
    problem = load_problem(PAPER, ["compare.scenarios=['ride_18']",
                                   "compare.load_fractions=[0.0]",
                                   "compare.robustness_loads=2"])
    cmp = run_comparison(problem, ["passive", "mpc_comfort", "mpc_comfort_map"], workers=1,
                         protocol=RideProtocol(duration_s=2.0, realisations=2))
    row = cmp.row("mpc_comfort_map", RIDE, 0.0)
    assert row.realisations == 2
    assert row.comfort_cost >= cmp.row("clairvoyant_comfort", RIDE, 0.0).comfort_cost
    assert row.comfort_cost < cmp.row("mpc_comfort", RIDE, 0.0).comfort_cost
    assert cmp.timing[f"mpc_comfort_map:{RIDE}"]["failures"] == 0
    (loop,) = [r for r in cmp.robustness if r.controller == "mpc_comfort_map"]
    assert loop.cases > 0 and loop.stable_cases == loop.cases
    statements = [c.statement for c in cmp.checks]
    assert sum("comfort MPC with a rail map (surveyed" in s for s in statements) == 1
    assert sum("rail map no worse than passive" in s for s in statements) == 1
    # its ke/ce corners ridden on the maps the mis-built cars survey themselves
    (corner,) = cmp.corner_robustness
    assert corner.controller == "mpc_comfort_map" and len(corner.rides) == 5
    assert sum("(simulated: the map each mis-built car surveys itself" in s
               for s in statements) == 1
    write_comparison(cmp, tmp_path)
    text = (tmp_path / "REPORT.md").read_text()
    assert "comfort MPC + rail map" in text
    assert "- A rail map for the comfort MPC (surveyed on an earlier run" in text
    assert "Simulated (the map each mis-built car surveys itself" in text


def test_the_map_mpc_steps_a_batch_as_one_run_at_a_time(setting):
    # The map's row 0 handed to the filter is carried per run in both step paths: the
    # vectorised batch gives the forces of stepping one run at a time (1e-12 relative),
    # with a 20 N motor so that some steps take the QP.
    problem, _act, runs = setting
    act = actuator_model(problem, force_limit_N=20.0)
    plant = build_plant(problem, 0.0, actuators=act.locations)
    short = [replace(e, time_s=e.time_s[:1500], rail_m=e.rail_m[:1500]) for e in runs]
    maps = survey_rail_maps(problem, RIDE, runs)
    out = {}
    for vectorised in (False, True):
        mpc = map_comfort_mpc(problem, plant, RIDE, maps, actuator=act)
        mpc.vectorised = vectorised
        out[vectorised] = simulate_closed_loop([plant], short, mpc, actuator=act,
                                               sensors=sensor_model(problem)).outputs
        assert mpc.unconstrained_steps < len(short) * 1500
    assert np.abs(out[True] - out[False]).max() <= 1e-12 * np.abs(out[False]).max()


def test_a_design_per_load_is_analysed_at_its_own_loads_corners():
    # loop_robustness with a function of the car: each load's loop is the design for that
    # load's nominal car. A PD whose spring compensation is sized for the car it is given is
    # the same at every load (its gains do not depend on the load), so the table equals the
    # single design's; the map MPC's feedback designed per load is stable everywhere.
    from elevdesign.control.factory import pd_controller, with_sensors
    from elevdesign.studies.compare import _map_feedback
    from elevdesign.studies.robustness import loop_robustness

    problem = load_problem(PAPER)
    model = build_plant(problem, 0.0, actuators=actuator_model(problem).locations)
    pd = with_sensors(problem, pd_controller(problem), model)
    once, per_load, mapped = loop_robustness(
        problem, {"once": pd, "per_load": lambda _car: pd, "map": _map_feedback(problem)},
        loads=3, tolerance=0.25)
    assert once.cases == per_load.cases == 15
    assert per_load.stable_cases == once.stable_cases
    assert per_load.worst_spectral_radius == once.worst_spectral_radius
    assert per_load.min_damping_ratio == once.min_damping_ratio
    assert mapped.cases == 15 and mapped.stable_cases == 15


def test_the_reconstruction_takes_the_motors_force_on_the_plants_clock(setting):
    # With the motors pushing (random forces of ~100 N RMS below ~5 Hz, as a controller's,
    # commanded per sample) and the sensors one sample late, the reconstruction given the
    # motors' force (their output, after the 2 ms lag) finds the rail at the active shoe as
    # well as with the motors off (ideal sensors otherwise: 0.7-0.9 %); without it, not.
    import scipy.signal

    problem, act, runs = setting
    spec = problem.control.rail_map
    T = problem.actuator.sample_time_s
    plant = build_plant(problem, 0.0, actuators=act.locations)
    white = np.random.default_rng(5).standard_normal((runs[0].time_s.size, 2))
    b, a = scipy.signal.butter(2, 5.0, fs=1 / T)
    forces = scipy.signal.lfilter(b, a, white, axis=0)
    forces *= 100.0 / forces.std()

    class Pushing(SurveyRecorder):
        def step(self, measurement):
            super().step(measurement)
            k = len(self.records) - 1
            return np.repeat(forces[k:k + 1], np.atleast_2d(measurement).shape[0], axis=0)

    rec = Pushing(act.force_names, DEFAULT_SENSORS, T)
    motor = [f"motor_{name}" for name in act.force_names]
    res = simulate_closed_loop([plant], runs, rec, actuator=act, sensors=SensorModel(delay_s=T),
                               outputs=motor)
    pushed_N = res.outputs[0][..., [res.output_names.index(m) for m in motor]]
    true = zero_phase_band(np.stack([e.rail_m for e in runs]), T, spec.highpass_hz,
                           spec.lowpass_hz)

    def error(with_forces):
        est = reconstruct_rails(rec.recorded(), DEFAULT_SENSORS, RAIL_INPUTS,
                                roller_parameters(problem), T, delay_samples=1,
                                forces_N=pushed_N if with_forces else None,
                                force_names=act.force_names,
                                highpass_hz=spec.highpass_hz, lowpass_hz=spec.lowpass_hz)
        pushed = [RAIL_INPUTS.index(f"rail_{ax}1_m") for ax in "xy"]     # the active shoe
        e = est[..., pushed] - true[..., pushed]
        return float(np.sqrt((e ** 2).mean() / (true[..., pushed] ** 2).mean()))

    assert error(True) < 0.012
    assert error(False) > 5 * error(True)
