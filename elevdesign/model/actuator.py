"""The active shock absorber: a linear motor in parallel with ke/ce at a shoe.

:class:`ActuatorModel` says where motors act, their force limit (saturation of the
command) and their current-loop lag (first order, time constant ``lag_s``; 0 for
none). :func:`actuated_plant` returns the plant the closed loop really drives: its
force inputs become force *commands*, the lag adds one state per motor (the force
actually applied, N), and outputs ``motor_force_{axis}{shoe}_N`` report that force.
A first-order lag of a command clipped to +/- limit never exceeds the limit either.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import ModelError
from .plant import Actuator, Plant, actuator_inputs
from .signals import at_shoe, signal

__all__ = ["ActuatorModel", "actuated_plant", "motor_force_names"]


@dataclass(frozen=True)
class ActuatorModel:
    """Motors at ``locations`` ((axis, shoe) pairs).

    Attributes
    ----------
    locations : tuple of (str, int)
        E.g. ``(("x", 1), ("y", 1))``.
    force_limit_N : float
        Largest force magnitude a motor can produce, N (``inf`` for none).
    lag_s : float
        Time constant of the first-order current loop, s (0: force follows the command).
    """

    locations: tuple[Actuator, ...]
    force_limit_N: float = float("inf")
    lag_s: float = 0.0

    def __post_init__(self) -> None:
        actuator_inputs(self.locations)  # validates axes, shoes, repeats
        if not self.force_limit_N > 0:
            raise ModelError(f"force_limit_N = {self.force_limit_N!r}: must be > 0 N")
        if not (np.isfinite(self.lag_s) and self.lag_s >= 0):
            raise ModelError(f"lag_s = {self.lag_s!r}: must be a finite number >= 0 s")

    @property
    def force_names(self) -> tuple[str, ...]:
        """Plant input names of the motor force commands."""
        return actuator_inputs(self.locations)


def motor_force_names(force_names: tuple[str, ...]) -> tuple[str, ...]:
    """``force_x1_N`` -> ``motor_force_x1_N`` (the force applied after the lag).

    Parameters
    ----------
    force_names : tuple of str
        Force input names of the plant.

    Returns
    -------
    tuple of str
        The motor-force signal at each force's shoe and axis.
    """
    return tuple(at_shoe("motor_force", signal(n).axis, signal(n).shoe).name for n in force_names)


def actuated_plant(plant: Plant, actuator: ActuatorModel) -> Plant:
    """The plant seen by a controller driving ``actuator``.

    Parameters
    ----------
    plant : Plant
        Built with force inputs at exactly ``actuator.locations``.
    actuator : ActuatorModel
        Lag and locations (the force limit is applied by the closed-loop simulator).

    Returns
    -------
    Plant
        Inputs unchanged in name (the force inputs are now commands); with a lag, one
        extra state per motor; extra outputs ``motor_force_*_N``.
    """
    f_idx = plant.force_input_indices
    f_names = tuple(plant.input_names[k] for k in f_idx)
    if f_names != actuator.force_names:
        raise ModelError(f"plant force inputs {f_names} do not match the actuator "
                         f"locations {actuator.force_names}")
    nf, n, nu = f_idx.size, plant.n_states, len(plant.input_names)
    out_names = plant.output_names + motor_force_names(f_names)
    if actuator.lag_s == 0.0:
        C = np.vstack([plant.C, np.zeros((nf, n))])
        D = np.vstack([plant.D, np.zeros((nf, nu))])
        D[len(plant.output_names) + np.arange(nf), f_idx] = 1.0
        return replace(plant, C=C, D=D, output_names=out_names)
    tau = actuator.lag_s
    A = np.zeros((n + nf, n + nf))
    A[:n, :n] = plant.A
    A[:n, n:] = plant.B[:, f_idx]
    A[n:, n:] = -np.eye(nf) / tau
    B = np.zeros((n + nf, nu))
    B[:n] = plant.B
    B[:n, f_idx] = 0.0
    B[n + np.arange(nf), f_idx] = 1.0 / tau
    C = np.zeros((len(out_names), n + nf))
    C[:len(plant.output_names), :n] = plant.C
    C[:len(plant.output_names), n:] = plant.D[:, f_idx]
    C[len(plant.output_names):, n:] = np.eye(nf)
    D = np.zeros((len(out_names), nu))
    D[:len(plant.output_names)] = plant.D
    D[:len(plant.output_names), f_idx] = 0.0
    return replace(plant, A=A, B=B, C=C, D=D, output_names=out_names,
                   state_names=plant.state_names + motor_force_names(f_names))
