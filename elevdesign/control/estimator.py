"""Steady-state Kalman filter of the car with the rail displacements as disturbance states.

Augmented discrete model at the controller's sample time (ZOH; the rail held over a sample):

    x[k+1] = A x[k] + B_f f[k] + B_w w[k]
    w[k+1] = a w[k] + xi[k]                       (8 rail offsets, one per shoe and axis)
    y[k]   = C x[k] + D_f f[k] + v[k]             (the car's sensors)

``a = exp(-T / tau)`` makes each rail offset a *leaky* random walk: a uniform shift of all
rails moves car and rollers together and no relative sensor or accelerometer can see it, so a
pure random walk would not be detectable (no steady-state filter exists). The gain comes from
the discrete Riccati equation of the dual problem.

How persistent a rail offset the filter may believe in decides whether the loop survives a
wrong spring: with ``tau = 1 s`` and ``2e-4 m`` per sample the filter explains a stroke that a
softer spring makes as a rail offset and puts the car on the wrong side of it; every
controller on that estimate goes unstable with ``ke`` 1 % below the model (a slow real mode of
the motor force; measured in :mod:`elevdesign.studies.robustness`). The defaults (``tau =
10 ms``, ``1e-6 m``: a rail offset of ~2 um stationary RMS, nearly white) keep every
filter-based controller stable at every load with ``ke`` and ``ce`` +/-25 % off the model, and
lose little comfort (they trust the gap sensors and the model for the car's motion).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import ModelError
from ..model.actuator import ActuatorModel, actuated_plant
from ..model.car_model import AXES, SHOES
from ..model.discretize import discretize_zoh
from ..model.plant import Plant
from ..model.signals import signal
from .riccati import solve_dare

__all__ = ["DisturbanceKalmanFilter", "DEFAULT_SENSORS"]

#: the sensors a real car has: accelerometers and gap sensors at every shoe
DEFAULT_SENSORS = tuple(f"acc_{ax}{i}_m_s2" for ax in AXES for i in SHOES) + \
    tuple(f"delta_{ax}{i}_m" for ax in AXES for i in SHOES)


@dataclass
class DisturbanceKalmanFilter:
    """Estimates the plant state and the rail offsets from the car's sensors.

    Parameters
    ----------
    plant : Plant
        Passive plant with the actuator's force inputs.
    actuator : ActuatorModel
        Its lag is part of the model.
    sample_time_s : float
        Filter period (the controller's), s.
    sensors : sequence of str
        Measured outputs (default :data:`DEFAULT_SENSORS`).
    rail_step_m : float
        Standard deviation of the rail offset change per sample (process noise), m.
    rail_time_constant_s : float
        ``tau`` of the leaky random walk, s.
    acceleration_noise_m_s2, displacement_noise_m : float
        Sensor noise standard deviations used for the gain (not added to anything).
    """

    plant: Plant
    actuator: ActuatorModel
    sample_time_s: float = 1e-3
    sensors: Sequence[str] = DEFAULT_SENSORS
    rail_step_m: float = 1e-6
    rail_time_constant_s: float = 0.01
    acceleration_noise_m_s2: float = 0.01
    displacement_noise_m: float = 1e-5
    state_noise: float = 1e-9
    _z: dict[int, np.ndarray] = field(default_factory=dict, init=False, repr=False)
    _step_maps: tuple = field(default=(), init=False, repr=False)

    def __post_init__(self) -> None:
        model = actuated_plant(self.plant, self.actuator)
        rail = model.rail_input_indices
        f_idx = model.force_input_indices
        d = discretize_zoh(model.A, model.B, model.C, model.D, self.sample_time_s)
        n, nw = model.n_states, rail.size
        a = np.exp(-self.sample_time_s / self.rail_time_constant_s)
        self.A = np.block([[d.Ad, d.Bd[:, rail]], [np.zeros((nw, n)), a * np.eye(nw)]])
        self.B = np.vstack([d.Bd[:, f_idx], np.zeros((nw, f_idx.size))])
        C, D = model.signal_matrices(list(self.sensors))
        if np.any(D[:, rail]):
            raise ModelError("a sensor sees the rail directly; not supported by this filter")
        self.C = np.hstack([C, np.zeros((C.shape[0], nw))])
        self.D = D[:, f_idx]
        self.n_plant, self.n_rail = n, nw
        self.state_names = model.state_names
        q = np.r_[np.full(n, self.state_noise ** 2), np.full(nw, self.rail_step_m ** 2)]
        r = np.array([self.acceleration_noise_m_s2 ** 2 if signal(s).unit == "m_s2"
                      else self.displacement_noise_m ** 2 for s in self.sensors])
        #: process and measurement noise covariances the gain assumes
        self.process_covariance, self.measurement_covariance = np.diag(q), np.diag(r)
        P = solve_dare(self.A.T, self.C.T, np.diag(q), np.diag(r),
                       what="the Kalman filter's gain")
        S = self.C @ P @ self.C.T + np.diag(r)
        self.L = P @ self.C.T @ np.linalg.inv(S)          # filtered (current) estimate gain
        #: steady-state covariance of the one-step prediction's error, and of the innovation
        self.prediction_covariance, self.innovation_covariance = P, S
        self._step_maps = self.update_map()               # the step as three products
        #: the known rails' map (a rail map read at the car's position, :mod:`.rail_map`):
        #: ``z += rail_prev Mr'`` for the rail held over the last sample; the filter's rail
        #: states are then what the known rails miss
        self.known_rail_map = (np.eye(self.A.shape[0]) - self.L @ self.C) @ np.vstack(
            [d.Bd[:, rail], np.zeros((nw, nw))])
        err = (np.eye(self.A.shape[0]) - self.L @ self.C) @ self.A
        self.error_spectral_radius = float(np.abs(np.linalg.eigvals(err)).max())

    def reset(self) -> None:
        """Start every run from zero state and zero rail offsets."""
        self._z = {}

    def update_map(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`update` as matrices: ``z = Mz z_prev + Mf f_prev + L y`` (``z`` the plant
        state then the rail offsets), ``(Mz, Mf, L)``."""
        ia = np.eye(self.A.shape[0]) - self.L @ self.C
        return ia @ self.A, ia @ self.B - self.L @ self.D, self.L

    def update(self, run: int, y: np.ndarray, f_prev: np.ndarray,
               rail_prev: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Estimate after measuring ``y`` with ``f_prev`` held since the last sample:
        (plant state, rail offsets).

        Parameters
        ----------
        run : int
            Index of the parallel run.
        y : numpy.ndarray
            Sensor readings of this run, in the order of ``sensors``.
        f_prev : numpy.ndarray
            Force applied over the last sample, N.
        rail_prev : numpy.ndarray, optional
            The rails known to have acted over the last sample, m (see :meth:`next_estimate`).
        """
        z = self.next_estimate(self._z.get(run), y, f_prev, rail_prev)
        self._z[run] = z
        return z[:self.n_plant], z[self.n_plant:]

    def next_estimate(self, z_prev: np.ndarray | None, y: np.ndarray, f_prev: np.ndarray,
                      rail_prev: np.ndarray | None = None) -> np.ndarray:
        """The filter's step without its memory: the estimate after measuring ``y`` with
        ``f_prev`` held since the last estimate ``z_prev`` (None: the first sample, from
        zero); one run (vectors) or many at once (a leading run axis on every argument).

        Parameters
        ----------
        z_prev : numpy.ndarray or None
            Last estimate (plant state then rail offsets).
        y : numpy.ndarray
            Sensor readings, in the order of ``sensors``.
        f_prev : numpy.ndarray
            Force applied over the last sample, N.
        rail_prev : numpy.ndarray, optional
            Rails known to have been held over the last sample (a rail map's, m; the plant's
            rail inputs in order): a known input of the prediction, so that the filter's rail
            states carry only what it misses. Default: none known.
        """
        f_prev = np.asarray(f_prev, float)
        if z_prev is None:                 # from zero: the measurement's correction only
            return (y - f_prev @ self.D.T) @ self.L.T
        Mz, Mf, L = self._step_maps        # = z_pred + (y - C z_pred - D f) L' (update_map)
        z = z_prev @ Mz.T + f_prev @ Mf.T + y @ L.T
        if rail_prev is not None:
            z = z + np.asarray(rail_prev, float) @ self.known_rail_map.T
        return z
