"""Controllers that ignore their measurement: passive (no force) and a force playback, behind the
:class:`~elevdesign.sim.controller.Controller` interface the closed-loop simulator drives."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PassiveController", "ForcePlayback"]


@dataclass
class PassiveController:
    """No controller: the actuators (if any) apply zero force."""

    force_names: tuple[str, ...] = ()
    sample_time_s: float = 1e-3
    measurement_names: tuple[str, ...] = ()

    def reset(self) -> None:
        """Nothing to reset."""

    def step(self, measurement: np.ndarray) -> np.ndarray:
        """Zero force on every actuator of every run.

        Parameters
        ----------
        measurement : numpy.ndarray
            Measurements of every run, (n_runs, n_measurements), in the order of
            ``measurement_names``.
        """
        return np.zeros((np.atleast_2d(measurement).shape[0], len(self.force_names)))


@dataclass
class ForcePlayback:
    """Replays a precomputed force trajectory, e.g. an optimum: the same for every run, or
    one per run.

    Attributes
    ----------
    force_names : tuple of str
        Forces driven, in the columns' order.
    sample_time_s : float
        Period each row is held for, s.
    forces_N : numpy.ndarray
        (n_samples, n_forces): every run the same; or (n_runs, n_samples, n_forces): run
        ``r`` plays ``forces_N[r]`` (the batch must have that many runs); N, zero after the
        last row.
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
        """This sample's row, for every run.

        Parameters
        ----------
        measurement : numpy.ndarray
            Measurements of every run, (n_runs, n_measurements), in the order of
            ``measurement_names``.
        """
        n_runs = np.atleast_2d(measurement).shape[0]
        forces = np.asarray(self.forces_N)
        k = self._k
        self._k += 1
        if forces.ndim == 3:
            if forces.shape[0] != n_runs:
                raise ValueError(f"ForcePlayback: {forces.shape[0]} trajectories for "
                                 f"{n_runs} runs")
            return forces[:, k].copy() if k < forces.shape[1] else \
                np.zeros((n_runs, len(self.force_names)))
        row = forces[k] if k < len(forces) else np.zeros(len(self.force_names))
        return np.tile(row, (n_runs, 1))
