"""The discrete-time controller interface, and the passive (no-force) controller.

A controller runs at its own sample time. At each of its samples the closed-loop
simulator hands it the current measurement (plant outputs named by
``measurement_names``, taken just before the new force is applied) and holds the
force it returns until its next sample. The simulator runs many runs (cases x
scenarios) at once, so ``measurement`` has shape (n_runs, n_measurements) and the
force returned (n_runs, n_forces). Every controller (passive, PD + compensation,
sky-hook, LQR, MPC) implements the same members.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Controller", "PassiveController", "ForcePlayback"]


@runtime_checkable
class Controller(Protocol):
    """What the closed-loop simulator needs from a controller.

    Attributes
    ----------
    sample_time_s : float
        Controller period, s; a whole multiple of the simulation step.
    measurement_names : tuple of str
        Plant outputs the controller reads, in the order of ``step``'s argument.
    force_names : tuple of str
        Plant force inputs it drives, in the order of ``step``'s result.
    """

    sample_time_s: float
    measurement_names: tuple[str, ...]
    force_names: tuple[str, ...]

    def reset(self) -> None:
        """Forget all internal state (called once before a simulation)."""

    def step(self, measurement: np.ndarray) -> np.ndarray:
        """Return the force (n_runs, n_forces), N, to hold until the next sample."""


@dataclass
class PassiveController:
    """No controller: the actuators (if any) apply zero force."""

    force_names: tuple[str, ...] = ()
    sample_time_s: float = 1e-3
    measurement_names: tuple[str, ...] = ()

    def reset(self) -> None:
        """Nothing to reset."""

    def step(self, measurement: np.ndarray) -> np.ndarray:
        """Zero force on every actuator of every run."""
        return np.zeros((np.atleast_2d(measurement).shape[0], len(self.force_names)))


@dataclass
class ForcePlayback:
    """Replays a precomputed force trajectory (the same for every run), e.g. an optimum.

    Attributes
    ----------
    force_names : tuple of str
        Forces driven, in the columns' order.
    sample_time_s : float
        Period each row is held for, s.
    forces_N : numpy.ndarray
        (n_samples, n_forces), N; zero after the last row.
    """

    force_names: tuple[str, ...]
    sample_time_s: float
    forces_N: np.ndarray
    measurement_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self._k = 0

    def reset(self) -> None:
        """Start again from the first row."""
        self._k = 0

    def step(self, measurement: np.ndarray) -> np.ndarray:
        """This sample's row, for every run."""
        n_runs = np.atleast_2d(measurement).shape[0]
        row = self.forces_N[self._k] if self._k < len(self.forces_N) else \
            np.zeros(len(self.force_names))
        self._k += 1
        return np.tile(row, (n_runs, 1))
