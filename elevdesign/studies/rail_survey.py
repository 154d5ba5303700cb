"""The rail survey: the maps a comfort MPC with a rail map reads (:mod:`elevdesign.control.rail_map`).

One survey run per ride realisation (each realisation is a hoistway of its own): the passive
car (motors off) at ``[control.rail_map] survey_load_fraction`` of the load envelope rides the
same rails at the ride's speed, with the problem's sensors but their own noise and bias draw
(``survey_seed``); its record is reconstructed into each shoe's rail and the shoes of a rail
averaged into its map.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ..control.estimator import DEFAULT_SENSORS
from ..control.factory import actuator_model, roller_parameters, sensor_model
from ..control.rail_map import RailMap, SurveyRecorder, rail_map_of, reconstruct_rails
from ..errors import ModelError
from ..model.car_model import RAIL_INPUTS
from ..model.plant import Plant, build_plant, build_plants
from ..model.sensors import SensorModel
from ..problem.specs import Problem, RideScenario
from ..sim.closed_loop import simulate_closed_loop
from ..sim.excitation import Excitation
from .robustness import TOLERANCE_CORNERS, corner_parameters

__all__ = ["survey_rail_maps", "survey_sensors", "corner_rail_maps"]


def survey_sensors(problem: Problem) -> SensorModel:
    """The survey run's sensors: the problem's, with the survey's own noise and bias draw.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    """
    spec = problem.control.rail_map
    if spec.survey_seed == problem.sensors.seed:
        raise ModelError(f"control.rail_map.survey_seed ({spec.survey_seed}) equals "
                         f"sensors.seed: the survey and the ride would draw the same sensor "
                         f"noise and bias; choose another survey_seed")
    return replace(sensor_model(problem), seed=spec.survey_seed)


def survey_rail_maps(problem: Problem, scenario: str, excitations: Sequence[Excitation],
                     plant: Plant | None = None) -> list[RailMap]:
    """One survey run per excitation of ride ``scenario`` and its map.

    Parameters
    ----------
    problem : Problem
        The study: ``[control.rail_map]`` (survey load, window, seed), ``[sensors]``, the
        shoes (the reconstruction's nominal model).
    scenario : str
        A ride scenario of the file (its speed).
    excitations : sequence of Excitation
        The hoistways surveyed (e.g. the ride protocol's realisations), each starting at
        ``s = 0`` at ``t = 0`` (:func:`~elevdesign.sim.excitation.ride`).
    plant : Plant, optional
        The car that runs the survey, with the actuator's force inputs (default: the
        problem's at the survey load; another, e.g. a car whose shoes are off their
        nominal values, is still reconstructed with the problem's nominal shoes).

    Returns
    -------
    list of RailMap
        One per excitation, in order.
    """
    sc = problem.scenario(scenario)
    if not isinstance(sc, RideScenario):
        raise ModelError(f"rail survey of scenario {scenario!r}: only a ride runs along rails")
    spec = problem.control.rail_map
    act = actuator_model(problem)
    if plant is None:
        load = problem.load.at_fractions([spec.survey_load_fraction])[0]
        plant = build_plant(problem, float(load), actuators=act.locations)
    T = problem.actuator.sample_time_s
    sensors = survey_sensors(problem)
    recorder = SurveyRecorder(act.force_names, DEFAULT_SENSORS, T)
    simulate_closed_loop([plant], list(excitations), recorder, actuator=act, sensors=sensors,
                         outputs=[])
    record = recorder.recorded()
    rails = reconstruct_rails(record, DEFAULT_SENSORS, RAIL_INPUTS, roller_parameters(problem),
                              T, delay_samples=int(round(sensors.delay_s / T)),
                              highpass_hz=spec.highpass_hz, lowpass_hz=spec.lowpass_hz)
    if not np.all(np.isfinite(rails)):
        raise ModelError(f"rail survey of {scenario!r}: the reconstructed rails are not finite")
    return [rail_map_of(r, RAIL_INPUTS, T, sc.speed_m_s, problem.car.shoe_spacing_m,
                        spec.highpass_hz, spec.lowpass_hz) for r in rails]


def corner_rail_maps(problem: Problem, scenario: str, excitation: Excitation,
                     tolerance: float) -> list[RailMap]:
    """The maps a car at each ke/ce tolerance corner surveys of one hoistway (its own survey
    run, reconstructed with the problem's nominal shoes), in the order of
    :data:`~elevdesign.studies.robustness.TOLERANCE_CORNERS`: what the map MPC reads when
    its shoes are not what the model says.

    Parameters
    ----------
    problem : Problem
        The study.
    scenario : str
        A ride scenario of the file.
    excitation : Excitation
        The hoistway (e.g. :func:`~elevdesign.studies.corner_rides.corner_ride`).
    tolerance : float
        Relative tolerance of every ``ke`` and ``ce``.
    """
    act = actuator_model(problem)
    load = float(problem.load.at_fractions([problem.control.rail_map.survey_load_fraction])[0])
    cars = build_plants([corner_parameters(problem, load, ke, ce, tolerance)
                         for ke, ce in TOLERANCE_CORNERS], act.locations,
                        load_kg=[load] * len(TOLERANCE_CORNERS))
    return [m for car in cars for m in survey_rail_maps(problem, scenario, [excitation], car)]
