"""The active shoe of a problem: actuator, sensors and controllers built from its settings."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ..model.actuator import ActuatorModel, actuated_plant
from ..model.discretize import discretize_zoh
from ..model.plant import Plant
from ..model.sensors import SensorModel
from ..problem.specs import PDSpec, Problem
from .cost import ControlCost
from .estimator import DisturbanceKalmanFilter
from .laws import PDCompensationController, SkyhookController, StateFeedbackController
from .mpc import MPCController, lqr_gain
from .open_loop import PassiveController

__all__ = ["actuator_model", "sensor_model", "pd_controller", "skyhook_controller",
           "passive_controller", "active_axes", "control_cost", "mpc_controller",
           "lqr_controller"]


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
    return SensorModel(displacement_noise_m=s.displacement_noise_m,
                       velocity_noise_m_s=s.velocity_noise_m_s,
                       acceleration_noise_m_s2=s.acceleration_noise_m_s2,
                       delay_s=s.delay_s, seed=s.seed)


def pd_controller(problem: Problem, ke_N_m: np.ndarray | None = None,
                  ce_N_s_m: np.ndarray | None = None, gains: PDSpec | None = None
                  ) -> PDCompensationController:
    """The paper's PD + compensation law at the problem's active shoe.

    Parameters
    ----------
    problem : Problem
        Actuator (shoe, axes, sample time), sensors and, by default, gains and shoe values.
    ke_N_m, ce_N_s_m : array_like, optional
        Passive spring/damper the compensation assumes, per axis or (n_runs, n_axes) for
        sweeps where each run has its own spring. Default: the problem's at the active shoe.
    gains : PDSpec, optional
        PD gains and compensation gain (default: the problem's ``[control.pd]``).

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
        derive_velocity=problem.sensors.derive_velocity)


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


def mpc_controller(problem: Problem, plant: Plant, *, estimator: str | None = None,
                   disturbance_model: bool | None = None, preview_delay_s: float | None = None,
                   solver: str | None = None) -> MPCController:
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
    """
    m = problem.control.mpc
    act = actuator_model(problem)
    kind = m.estimator if estimator is None else estimator
    dist = m.disturbance_model if disturbance_model is None else disturbance_model
    kf = None
    if kind == "kalman":
        kf = DisturbanceKalmanFilter(plant, act, sample_time_s=problem.actuator.sample_time_s,
                                     rail_step_m=m.rail_step_m,
                                     rail_time_constant_s=m.rail_time_constant_s)
    cost = control_cost(problem)
    settings = m if solver is None else replace(m, solver=solver)
    return MPCController(
        plant, act, cost.output_weights, settings, sample_time_s=problem.actuator.sample_time_s,
        stroke_limit_m=cost.stroke_limit_m, estimator=kf,
        use_disturbance=dist if kf is not None else False, preview_delay_s=preview_delay_s)


def lqr_controller(problem: Problem, plant: Plant) -> StateFeedbackController:
    """Full-state LQR of the MPC's cost at the controller's sample time (infinite horizon,
    no constraints; saturated by the actuator's limit in the loop).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    plant : Plant
        The car with force inputs at the actuator's locations (the design model).
    """
    act = actuator_model(problem)
    cost = control_cost(problem)
    dt = problem.actuator.sample_time_s
    model = actuated_plant(plant, act)
    f_idx = model.force_input_indices
    sysd = discretize_zoh(model.A, model.B, model.C, model.D, dt)
    Cy, Dy = model.signal_matrices(list(cost.output_weights))
    W = np.diag(list(cost.output_weights.values()))
    Dy = Dy[:, f_idx]
    Q, S = Cy.T @ W @ Cy, Cy.T @ W @ Dy
    R = Dy.T @ W @ Dy + cost.force_weight * np.eye(f_idx.size)
    K, _ = lqr_gain(sysd.Ad, sysd.Bd[:, f_idx], Q, R, S)
    return StateFeedbackController(gain=K, state_names=model.state_names,
                                   force_names=tuple(model.input_names[k] for k in f_idx),
                                   sample_time_s=dt)
