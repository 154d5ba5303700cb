"""The active shoe of a problem: actuator, sensors and controllers built from its settings."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from ..errors import ModelError
from ..model.actuator import ActuatorModel, actuated_plant
from ..model.car_model import AXES
from ..model.plant import Plant
from ..model.sensors import SensorModel
from ..model.signals import signal
from ..problem.choices import COST_PRESETS, MPC_ESTIMATORS
from ..problem.specs import PDSpec, Problem, RideScenario
from .comfort import COMFORT_OUTPUTS
from .cost import STROKE_SIGNALS, ControlCost
from .estimator import DisturbanceKalmanFilter
from .kinematic_rails import KinematicRailPreview, RollerParameters
from .laws import PDCompensationController, SkyhookController, StateFeedbackController
from .lqg import LQDesign, ShapedLQGController, lq_design
from .mpc import MPCController
from .open_loop import PassiveController
from .rail_map import MappedRails, RailMap, mapped_rails
from .rail_preview import RailPreview, rail_walk
from .sensed import EstimatedController, reads_only_sensors

__all__ = ["actuator_model", "sensor_model", "pd_controller", "skyhook_controller",
           "passive_controller", "active_axes", "control_cost", "mpc_controller",
           "lqr_controller", "lqg_controller", "comfort_cost", "preset_cost", "with_sensors",
           "sensing_label", "rail_preview", "preview_comfort_mpc", "roller_parameters", "map_comfort_mpc"]


def active_axes(problem: Problem) -> tuple[str, ...]:
    """Axes the active shoe acts in, e.g. ``("x", "y")``."""
    return tuple(ax for ax, _ in problem.actuator.locations)


def actuator_model(problem: Problem, force_limit_N: float | None = None,
                   lag_s: float | None = None) -> ActuatorModel:
    """The problem's actuator (optionally with another force limit or lag).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    force_limit_N : float, optional
        Another force limit, N (default: the problem's).
    lag_s : float, optional
        Another current-loop time constant, s (default: the problem's).
    """
    act = problem.actuator
    return ActuatorModel(locations=act.locations,
                         force_limit_N=act.force_limit_N if force_limit_N is None else force_limit_N,
                         lag_s=act.lag_s if lag_s is None else lag_s)


def sensor_model(problem: Problem) -> SensorModel:
    """The problem's sensors.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    """
    s = problem.sensors
    if s.ideal:
        return SensorModel(seed=s.seed)
    return SensorModel(displacement_noise_m=s.displacement_noise_m,
                       velocity_noise_m_s=s.velocity_noise_m_s,
                       acceleration_noise_m_s2=s.acceleration_noise_m_s2,
                       delay_s=s.delay_s, seed=s.seed,
                       acceleration_bias_m_s2=s.acceleration_bias_m_s2,
                       displacement_resolution_m=s.displacement_resolution_m)


def sensing_label(problem: Problem) -> str:
    """One line for reports: which sensors the controllers read.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    """
    s = problem.sensors
    if s.ideal:
        return "IDEAL SENSORS ([sensors] ideal = true): every law reads any signal exactly " \
               "and at once"
    return (f"the car's sensors: accelerometers ({s.acceleration_noise_m_s2:g} m/s^2 RMS noise, "
            f"{s.acceleration_bias_m_s2:g} m/s^2 RMS bias) and gap sensors "
            f"({s.displacement_noise_m * 1e6:g} um RMS noise, "
            f"{s.displacement_resolution_m * 1e6:g} um resolution) at every shoe, "
            f"{s.delay_s * 1e3:g} ms delay; laws that read other signals get them from the "
            "Kalman filter's estimate")


def with_sensors(problem: Problem, controller: Any, plant: Plant,
                 actuator: ActuatorModel | None = None) -> Any:
    """``controller`` as it runs on the problem's sensors: unchanged with ideal sensors or
    when it reads only real sensors, else fed from the Kalman filter's estimate
    (:class:`~elevdesign.control.sensed.EstimatedController`).

    Parameters
    ----------
    problem : Problem
        The study (``[sensors]``, the filter's ``[control.mpc]`` rail model).
    controller : Controller
        Any controller of the problem's actuator.
    plant : Plant
        The filter's model: the car with force inputs at the actuator (nominal load).
    actuator : ActuatorModel, optional
        Default: the problem's.
    """
    if problem.sensors.ideal or reads_only_sensors(controller):
        return controller
    act = actuator or actuator_model(problem)
    return EstimatedController(inner=controller, estimator=_kalman_filter(problem, plant, act),
                               force_limit_N=act.force_limit_N)


def pd_controller(problem: Problem, ke_N_m: np.ndarray | None = None,
                  ce_N_s_m: np.ndarray | None = None, gains: PDSpec | None = None,
                  filtered: bool = False) -> PDCompensationController:
    """The paper's PD + compensation law at the problem's active shoe (``filtered``: with
    ``[control.pd]``'s washout and compensation low-pass).

    Parameters
    ----------
    problem : Problem
        Actuator (shoe, axes, sample time), sensors and, by default, gains and shoe values.
    ke_N_m, ce_N_s_m : array_like, optional
        Passive spring/damper the compensation assumes, per axis or (n_runs, n_axes) for
        sweeps where each run has its own spring. Default: the problem's at the active shoe.
    gains : PDSpec, optional
        PD gains and compensation gain (default: the problem's ``[control.pd]``).
    filtered : bool
        The filtered variant: ``washout_hz`` and ``compensation_lowpass_hz`` of ``gains``
        (False: the paper's law, no filter).

    Returns
    -------
    PDCompensationController
    """
    axes = active_axes(problem)
    shoe = problem.actuator.shoe
    pd = problem.control.pd if gains is None else gains
    ke = [problem.shoes.value(f"ke_{ax}", shoe) for ax in axes] if ke_N_m is None else ke_N_m
    ce = [problem.shoes.value(f"ce_{ax}", shoe) for ax in axes] if ce_N_s_m is None else ce_N_s_m
    return PDCompensationController(
        shoe=shoe, axes=axes, kp_N_m=[getattr(pd, f"kp_{ax}_N_m") for ax in axes],
        kd_N_s_m=[getattr(pd, f"kd_{ax}_N_s_m") for ax in axes], ke_N_m=ke, ce_N_s_m=ce,
        compensation_gain=pd.compensation_gain, sample_time_s=problem.actuator.sample_time_s,
        derive_velocity=problem.sensors.derive_velocity,
        washout_hz=pd.washout_hz if filtered else 0.0,
        compensation_lowpass_hz=pd.compensation_lowpass_hz if filtered else 0.0)


def skyhook_controller(problem: Problem) -> SkyhookController:
    """Sky-hook damping with the problem's gains.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    """
    axes = active_axes(problem)
    sky = problem.control.skyhook
    return SkyhookController(shoe=problem.actuator.shoe, axes=axes,
                             c_N_s_m=[getattr(sky, f"c_{ax}_N_s_m") for ax in axes],
                             sample_time_s=problem.actuator.sample_time_s)


def passive_controller(problem: Problem, names: Sequence[str] | None = None) -> PassiveController:
    """No force, at the problem's actuator locations and rate.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    names : sequence of str, optional
        Force names to drive (default: the problem's actuator).
    """
    force_names = ActuatorModel(problem.actuator.locations).force_names if names is None else names
    return PassiveController(force_names=tuple(force_names),
                             sample_time_s=problem.actuator.sample_time_s)


def control_cost(problem: Problem) -> ControlCost:
    """The MPC's cost (``[control.mpc]`` weights, the actuator's stroke limit) on floor
    accelerations and car displacements in x and y: the cost every controller is judged by.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    """
    m = problem.control.mpc
    weights = {"acc_floor_x_m_s2": m.floor_acceleration_weight,
               "acc_floor_y_m_s2": m.floor_acceleration_weight,
               "x_m": m.displacement_weight, "y_m": m.displacement_weight}
    return ControlCost(output_weights=weights, force_weight=m.force_weight,
                       stroke_limit_m=problem.actuator.stroke_limit_m,
                       stroke_penalty=m.stroke_penalty)


def comfort_cost(problem: Problem) -> ControlCost:
    """The comfort cost: Wd-weighted floor acceleration (x, y; the A95 signals), every shoe's
    stroke at ``[control.mpc] comfort_stroke_weight`` (the suspension stays a spring), the
    motor force at ``[control.mpc] comfort_force_scale_N`` (that force costs as much as
    1 m/s^2 of weighted acceleration), with the actuator's soft stroke limit at
    ``comfort_stroke_penalty``.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    """
    m = problem.control.mpc
    weights = dict.fromkeys(COMFORT_OUTPUTS, 1.0)
    if m.comfort_stroke_weight > 0:
        weights |= dict.fromkeys(STROKE_SIGNALS, m.comfort_stroke_weight)
    return ControlCost(output_weights=weights,
                       force_weight=1.0 / m.comfort_force_scale_N ** 2,
                       stroke_limit_m=problem.actuator.stroke_limit_m,
                       stroke_penalty=m.comfort_stroke_penalty)


def preset_cost(problem: Problem, preset: str | None = None) -> ControlCost:
    """The cost of a preset: ``"displacement"`` (:func:`control_cost`) or ``"comfort"``
    (:func:`comfort_cost`); default ``[control.mpc] cost``.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    preset : str, optional
        ``"displacement"`` or ``"comfort"``.
    """
    preset = problem.control.mpc.cost if preset is None else preset
    if preset not in COST_PRESETS:
        raise ModelError(f"cost preset {preset!r}: choose one of {COST_PRESETS}")
    return comfort_cost(problem) if preset == "comfort" else control_cost(problem)


def roller_parameters(problem: Problem) -> dict[str, RollerParameters]:
    """Each axis's nominal shoe and roller (the rail estimates' model).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    """
    sh = problem.shoes
    return {ax: RollerParameters(getattr(sh, f"ke_{ax}"), getattr(sh, f"ce_{ax}"),
                                 getattr(sh, f"kr_{ax}"), getattr(sh, f"cr_{ax}"),
                                 sh.roller_mass_kg) for ax in AXES}


def rail_preview(problem: Problem, plant: Plant, scenario: str,
                 actuator: ActuatorModel | None = None
                 ) -> RailPreview | KinematicRailPreview:
    """The rail preview of a ride, by ``[control.mpc] preview_source``: ``"kinematic"``
    (:mod:`elevdesign.control.kinematic_rails`: each shoe's accelerometer and gap sensor and
    the roller's equation with the nominal shoes, high-passed at ``preview_highpass_hz``) or
    ``"filter"`` (:mod:`elevdesign.control.rail_preview`: its filter's rail walk from the
    ride's PSD, joints and speed, the gains for the problem's sensor noise (gap-sensor noise
    and resolution combined), the washout ``preview_washout_hz``). Both: the delay ``(a + b)
    / v``, the rows beyond what is known decaying as the ride's walk (:func:`rail_walk`).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    plant : Plant
        The car at the load the controller is designed for (elevators weigh their load), with
        the actuator's force inputs.
    scenario : str
        A ride scenario of the file.
    actuator : ActuatorModel, optional
        Default: the problem's ``[actuator]``.
    """
    sc = problem.scenarios.get(scenario)
    if not isinstance(sc, RideScenario):
        rides = [k for k, v in problem.scenarios.items() if isinstance(v, RideScenario)]
        raise ModelError(f"rail preview of scenario {scenario!r}: only a ride has rails ahead "
                         f"(the file's rides: {rides})")
    dt = problem.actuator.sample_time_s
    step, tau = rail_walk(sc, dt)
    act = actuator or actuator_model(problem)
    mpc = problem.control.mpc
    if mpc.preview_source == "kinematic":
        rollers = roller_parameters(problem)
        rails = [n for n in plant.input_names if signal(n).kind == "rail"]
        return KinematicRailPreview(rails, rollers, delay_s=problem.preview_delay_s(scenario),
                                    rail_time_constant_s=tau, sample_time_s=dt,
                                    force_names=act.force_names,
                                    highpass_hz=mpc.preview_highpass_hz)
    s = problem.sensors
    gap = float(np.hypot(max(s.displacement_noise_m, 1e-7), s.displacement_resolution_m
                         / np.sqrt(12)))
    return RailPreview(plant, act, delay_s=problem.preview_delay_s(scenario),
                       rail_step_m=step, rail_time_constant_s=tau, sample_time_s=dt,
                       acceleration_noise_m_s2=max(s.acceleration_noise_m_s2, 1e-4),
                       displacement_noise_m=gap,
                       washout_hz=problem.control.mpc.preview_washout_hz)


def mpc_controller(problem: Problem, plant: Plant, *, estimator: str | None = None,
                   disturbance_model: bool | None = None, preview_delay_s: float | None = None,
                   solver: str | None = None, cost: str | None = None,
                   actuator: ActuatorModel | None = None,
                   preview: RailPreview | KinematicRailPreview | MappedRails | None = None
                   ) -> MPCController:
    """The problem's MPC on prediction model ``plant`` (built with the actuator's forces).

    Keyword arguments override ``[control.mpc]`` (``estimator``: ``"kalman"`` or
    ``"full_state"``); ``preview_delay_s`` (the top-to-bottom-shoe delay ``(a + b) / v``)
    turns preview on.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    plant : Plant
        The car as a numeric plant, with force inputs at the actuator's locations (the
        prediction model).
    estimator : str, optional
        ``"kalman"`` or ``"full_state"`` (default: ``[control.mpc] estimator``).
    disturbance_model : bool, optional
        Predict with the estimated rail offsets (default: ``[control.mpc]``).
    preview_delay_s : float, optional
        Top-to-bottom-shoe delay ``(a + b) / v``, s: turns preview on.
    solver : str, optional
        QP solver (default: ``[control.mpc] solver``).
    cost : str, optional
        Cost preset, ``"displacement"`` or ``"comfort"`` (default: ``[control.mpc] cost``).
    actuator : ActuatorModel, optional
        Motors the MPC drives (default: the problem's ``[actuator]``; e.g. other shoes or
        another force limit for a placement study). ``plant`` has its force inputs.
    preview : RailPreview or KinematicRailPreview, optional
        The rails ahead from the top shoes (:func:`rail_preview`; needs the Kalman filter).
    """
    m = problem.control.mpc
    act = actuator_model(problem) if actuator is None else actuator
    kind = m.estimator if estimator is None else estimator
    dist = m.disturbance_model if disturbance_model is None else disturbance_model
    kf = None
    if kind == "kalman":
        kf = _kalman_filter(problem, plant, act)
    weights = preset_cost(problem, cost)
    settings = m if solver is None else replace(m, solver=solver)
    settings = replace(settings, force_weight=weights.force_weight,
                       stroke_penalty=weights.stroke_penalty)
    return MPCController(
        plant, act, weights.output_weights, settings,
        sample_time_s=problem.actuator.sample_time_s, stroke_limit_m=weights.stroke_limit_m,
        estimator=kf,
        use_disturbance=dist if kf is not None else False, preview_delay_s=preview_delay_s,
        rail_preview=preview)


def preview_comfort_mpc(problem: Problem, plant: Plant, scenario: str,
                        actuator: ActuatorModel | None = None) -> MPCController:
    """The comfort MPC with rail preview on ride ``scenario``, designed for the car ``plant``
    (the weighed load): the problem's Kalman filter for the feedback, :func:`rail_preview`
    for the rails ahead.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    plant : Plant
        The car at the load of the runs, with the actuator's force inputs.
    scenario : str
        A ride scenario of the file (its speed sets the preview delay, its rail the filter's
        rail walk).
    actuator : ActuatorModel, optional
        Default: the problem's ``[actuator]``.
    """
    return mpc_controller(problem, plant, estimator="kalman", disturbance_model=True,
                          cost="comfort", actuator=actuator,
                          preview=rail_preview(problem, plant, scenario, actuator))


def map_comfort_mpc(problem: Problem, plant: Plant, scenario: str, maps: Sequence[RailMap],
                    actuator: ActuatorModel | None = None) -> MPCController:
    """The comfort MPC with a rail map on ride ``scenario`` (:mod:`.rail_map`), designed for
    the car ``plant`` (the weighed load), for a batch of runs each on the hoistway of one map.

    The problem's Kalman filter for the feedback, fed the map's rail now as a known input;
    every shoe's map over the next ``[control.rail_map] preview_s`` as the rails ahead (read
    at the car's position with ``position_error_m``); past them the rails decay as the ride's
    walk (:func:`~.rail_preview.rail_walk`).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    plant : Plant
        The car at the load of the runs, with the actuator's force inputs.
    scenario : str
        A ride scenario of the file (its speed).
    maps : sequence of RailMap
        One per run, in the simulator's order
        (:func:`~elevdesign.studies.rail_survey.survey_rail_maps`); a run longer than its
        map's stretch reads zero rails past it.
    actuator : ActuatorModel, optional
        Default: the problem's ``[actuator]``.
    """
    sc = problem.scenarios.get(scenario)
    if not isinstance(sc, RideScenario):
        raise ModelError(f"rail map of scenario {scenario!r}: only a ride runs along rails")
    spec = problem.control.rail_map
    dt = problem.actuator.sample_time_s
    rails = [n for n in plant.input_names if signal(n).kind == "rail"]
    # the samples the maps cover at this speed (past them every map reads zero)
    n_samples = int(np.floor(max(m.position_m[-1] for m in maps) / (sc.speed_m_s * dt)
                             + 1e-6)) + 1
    mapped = MappedRails(rails, mapped_rails(maps, rails, dt, sc.speed_m_s, n_samples,
                                             spec.position_error_m),
                         span=max(2, int(round(spec.preview_s / dt))),
                         decay=float(np.exp(-dt / rail_walk(sc, dt)[1])))
    return mpc_controller(problem, plant, estimator="kalman", disturbance_model=True,
                          cost="comfort", actuator=actuator, preview=mapped)


def lqr_controller(problem: Problem, plant: Plant) -> StateFeedbackController:
    """Full-state LQR of the MPC's cost (the ``displacement`` preset) at the controller's
    sample time (infinite horizon, no constraints; saturated by the actuator's limit in the
    loop).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    plant : Plant
        The car with force inputs at the actuator's locations (the design model).
    """
    design = _lq_of_preset(problem, plant, "displacement")
    model, dt = design.model.plant, design.model.step_s
    return StateFeedbackController(gain=design.gain, state_names=model.state_names,
                                   force_names=tuple(model.input_names[k]
                                                     for k in design.force_columns),
                                   sample_time_s=dt)


def lqg_controller(problem: Problem, plant: Plant, *, cost: str = "comfort",
                   estimator: str = "kalman", actuator: ActuatorModel | None = None
                   ) -> ShapedLQGController:
    """Frequency-shaped LQG of a cost preset: the infinite-horizon optimum of the comfort
    cost (Wd-weighted floor acceleration, :func:`comfort_cost`) on the Kalman filter's
    estimate (``estimator="kalman"``) or the full state; saturated at the force limit.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    plant : Plant
        The car with force inputs at the actuator's locations (the design model).
    cost : str
        Cost preset, ``"comfort"`` (default) or ``"displacement"``.
    estimator : str
        ``"kalman"`` (default) or ``"full_state"``.
    actuator : ActuatorModel, optional
        Motors it drives (default: the problem's ``[actuator]``).
    """
    if estimator not in MPC_ESTIMATORS:
        raise ModelError(f"estimator {estimator!r}: choose one of {MPC_ESTIMATORS}")
    act = actuator_model(problem) if actuator is None else actuator
    design = _lq_of_preset(problem, plant, cost, act)
    dt = design.model.step_s
    kf = _kalman_filter(problem, plant, act) if estimator == "kalman" else None
    return ShapedLQGController(design=design, sample_time_s=dt, force_limit_N=act.force_limit_N,
                               estimator=kf)


def _lq_of_preset(problem: Problem, plant: Plant, preset: str,
                  actuator: ActuatorModel | None = None) -> LQDesign:
    """The LQ design of a cost preset on the plant with ``actuator`` (default: the
    problem's)."""
    weights = preset_cost(problem, preset)
    return lq_design(actuated_plant(plant, actuator or actuator_model(problem)),
                     problem.actuator.sample_time_s, weights.output_weights,
                     weights.force_weight)


def _kalman_filter(problem: Problem, plant: Plant, act: ActuatorModel) -> DisturbanceKalmanFilter:
    """The problem's Kalman filter (``[control.mpc]`` rail model) on the design plant."""
    m = problem.control.mpc
    return DisturbanceKalmanFilter(plant, act, sample_time_s=problem.actuator.sample_time_s,
                                   rail_step_m=m.rail_step_m,
                                   rail_time_constant_s=m.rail_time_constant_s)

