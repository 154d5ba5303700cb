"""The discrete-time controller interface the closed-loop simulator drives.

A controller runs at its own sample time. At each of its samples the closed-loop
simulator hands it the current measurement (plant outputs named by
``measurement_names``, taken just before the new force is applied) and holds the
force it returns until its next sample. The simulator runs many runs (cases x
scenarios) at once, so ``measurement`` has shape (n_runs, n_measurements) and the
force returned (n_runs, n_forces). Every controller (passive, PD + compensation,
sky-hook, LQR, MPC) implements the same members.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Controller"]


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
        """Return the force (n_runs, n_forces), N, to hold until the next sample.

        Parameters
        ----------
        measurement : numpy.ndarray
            Measurements of every run, (n_runs, n_measurements), in the order of
            ``measurement_names``.
        """
