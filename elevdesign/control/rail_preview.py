"""Rail preview: what the top shoes have met tells the controller what the bottom shoes will.

On a run at speed ``v`` the bottom shoes (2, 4) meet the rail the top shoes (1, 3) on the same
rail met ``(a + b) / v`` earlier (0.46 s at 10 m/s; :func:`~elevdesign.sim.excitation.ride`).
This module estimates the top shoes' rail from the car's sensors and hands the controller the
rail it expects at every shoe over the next samples:

- a Kalman filter that believes in *persistent* rails, with the rail a leaky random walk whose
  spectrum is the ride's (:func:`rail_walk`: the ``1/n^2`` level of the rail PSD and the joint
  steps at the running speed, the leak at the PSD's longest wavelength). It is used for the
  preview only, never for the feedback (a persistent-rail filter on the feedback path makes
  the loop fragile to spring-rate errors; docs/ACTIVE_SHOE.md "Robust filter");
- a steady-state **fixed-lag smoother** of the top shoes' rail states over the whole delay:
  the rail the bottom shoe meets ``j`` samples from now was met by the top shoe ``L - j``
  samples ago, and is estimated from every measurement since (lag ``L - j``), not only from
  those up to then. With ``e_k`` the prediction error, ``P`` its covariance, ``F = A (I - L
  C)`` its dynamics and ``nu_k`` the innovation (covariance ``S``), ``x(k-i|k) = x(k-i|k-1) +
  P (F')^i C' S^-1 nu_k`` (Anderson and Moore, *Optimal Filtering*, 1979, ch. 7): one gain
  per lag, a ring buffer per run; the same estimates as the Kalman filter of the model
  augmented with the delay line (tested).

The expected rails (:meth:`RailPreview.rails_ahead`, one row per sample from now): bottom
shoes, the smoothed top-shoe rail for ``j < L``; beyond what the top shoes have met, and at the
top shoes, the filter's estimate now decaying as the walk's leak ``a^j``. Past the last row
every rail keeps decaying by ``a`` per sample (what a controller's terminal term assumes).
With ``washout_hz``, every row less its one-pole low-pass over time (see the field).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ModelError
from ..model.actuator import ActuatorModel
from ..model.plant import Plant
from ..model.signals import BELOW, at_shoe, signal
from ..problem.specs import RideScenario
from .estimator import DEFAULT_SENSORS, DisturbanceKalmanFilter

__all__ = ["RailPreview", "rail_walk", "top_rail_sources", "rows_ahead"]


def top_rail_sources(rail_names: Sequence[str]) -> np.ndarray:
    """For each rail input, the index in ``rail_names`` of the top shoe's rail on the same
    rail and axis, which that rail meets ``(a + b) / v`` later; -1 for a top shoe's rail (or
    one whose top shoe's rail is not among the names).

    Parameters
    ----------
    rail_names : sequence of str
        Rail inputs (``rail_<axis><shoe>_m``).
    """
    names = list(rail_names)
    top_of = {below: top for top, below in BELOW.items()}
    index = []
    for name in names:
        sig = signal(name)
        src = at_shoe("rail", sig.axis, top_of[sig.shoe]).name if sig.shoe in top_of else None
        index.append(names.index(src) if src in names else -1)
    return np.array(index, dtype=int)


def rows_ahead(now: np.ndarray, bottom_ahead: np.ndarray, source: np.ndarray,
               decay: float) -> np.ndarray:
    """The rows ``0 .. L`` of a rail preview, (n_runs, L + 1, n_rails): every rail ``now``
    (n_runs, n_rails) decaying by ``decay`` per sample, except at the rails with a top rail
    (``source >= 0``, :func:`top_rail_sources`): rows ``j < L`` are ``bottom_ahead`` (n_runs,
    L, n_bottom) and row ``L`` is their top rail now.

    Parameters
    ----------
    now : numpy.ndarray
        Every rail at this sample, m.
    bottom_ahead : numpy.ndarray
        The bottom rails at the next ``L`` samples (what their top shoes have met), m.
    source : numpy.ndarray
        :func:`top_rail_sources` of the rails.
    decay : float
        The walk's leak per sample.
    """
    lag = bottom_ahead.shape[1]
    out = (decay ** np.arange(lag + 1))[None, :, None] * now[:, None, :]
    bottom = np.flatnonzero(source >= 0)
    out[:, :lag, bottom] = bottom_ahead
    out[:, lag, bottom] = now[:, source[bottom]]
    return out


def rail_walk(scenario: RideScenario, sample_time_s: float) -> tuple[float, float]:
    """The leaky random walk per sample whose spectrum is the ride's rail in time.

    A walk ``w[k+1] = a w[k] + xi[k]``, ``a = exp(-T / tau)``, has the one-sided spectrum
    ``2 sigma^2 / (tau^-2 + (2 pi f)^2)`` with ``sigma^2 = var(xi) / T``; the rail profile's
    ``S(n) = level (n / n_ref)^-p`` seen at speed ``v`` is ``S(f / v) / v``. For ``p = 2`` (the
    bundled rides) they agree above the corner when ``sigma^2 = 2 pi^2 level n_ref^2 v``; the
    joint steps (independent section offsets of RMS ``s_j`` every ``l`` metres: increments of
    variance ``2 s_j^2`` at ``v / l`` per second) add ``2 s_j^2 v / l``. The corner is the
    PSD's longest wavelength: ``tau = lambda_max / (2 pi v)``. For ``p != 2`` the walk matches
    the PSD at ``n_ref`` only (a fit, not the spectrum).

    Parameters
    ----------
    scenario : RideScenario
        The ride (PSD, joints, speed).
    sample_time_s : float
        The filter's sample time, s.

    Returns
    -------
    tuple of float
        ``(rail_step_m, rail_time_constant_s)``: the standard deviation of ``xi`` per sample,
        m, and ``tau``, s.
    """
    v = scenario.speed_m_s
    n_ref = scenario.psd_reference_cycles_per_m
    smooth = 2 * np.pi ** 2 * scenario.psd_level_m3 * n_ref ** 2 * v
    joints = 2 * scenario.joint_offset_rms_m ** 2 * v / scenario.section_length_m
    step = float(np.sqrt((smooth + joints) * sample_time_s))
    tau = scenario.max_wavelength_m / (2 * np.pi * v)
    if not (np.isfinite(step) and step > 0 and np.isfinite(tau) and tau > 0):
        raise ModelError(f"rail walk of the ride: step {step!r} m, time constant {tau!r} s; "
                         "the ride needs a positive PSD level or joint offsets and speed")
    return step, float(tau)


@dataclass
class RailPreview:
    """The rail each shoe will meet over the next samples, from the car's sensors.

    Parameters
    ----------
    plant : Plant
        The car (at the weighed load) with the actuator's force inputs.
    actuator : ActuatorModel
        The motors (their lag is in the filter's model).
    delay_s : float
        Top-to-bottom-shoe delay ``(a + b) / v``, s.
    rail_step_m, rail_time_constant_s : float
        The rail walk (:func:`rail_walk` of the ride).
    sample_time_s : float
        Controller period, s.
    acceleration_noise_m_s2, displacement_noise_m : float
        Sensor noise standard deviations the gains assume.
    sensors : sequence of str
        Measured outputs (default: accelerometers and gap sensors at every shoe).
    washout_hz : float
        Corner of a first-order high-pass (washout) applied over time to every row of
        :meth:`rails_ahead`, Hz (0: none). The preview filter explains a spring-rate error as
        rail, mostly at low frequency; fed forward, that drives the car off a mis-built shoe
        (docs/ACTIVE_SHOE.md, "Rail preview"). Since the controller is linear in the rails,
        washing out every row is washing out the preview's feedforward.
    """

    plant: Plant
    actuator: ActuatorModel
    delay_s: float
    rail_step_m: float
    rail_time_constant_s: float
    sample_time_s: float = 1e-3
    acceleration_noise_m_s2: float = 0.01
    displacement_noise_m: float = 1e-5
    sensors: tuple[str, ...] = DEFAULT_SENSORS
    washout_hz: float = 0.0
    filter: DisturbanceKalmanFilter = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.washout_hz) and self.washout_hz >= 0):
            raise ModelError(f"rail preview washout_hz {self.washout_hz!r}: must be >= 0 Hz")
        #: the washout's low-pass step (0: no washout)
        self._washout = float(1 - np.exp(-2 * np.pi * self.washout_hz * self.sample_time_s))
        lag = int(round(self.delay_s / self.sample_time_s))
        if lag < 1:
            raise ModelError(f"preview delay {self.delay_s!r} s is under one sample "
                             f"({self.sample_time_s!r} s): no preview")
        kf = DisturbanceKalmanFilter(self.plant, self.actuator, sample_time_s=self.sample_time_s,
                                     sensors=self.sensors, rail_step_m=self.rail_step_m,
                                     rail_time_constant_s=self.rail_time_constant_s,
                                     acceleration_noise_m_s2=self.acceleration_noise_m_s2,
                                     displacement_noise_m=self.displacement_noise_m)
        self.filter = kf
        names = [n for n in kf.plant.input_names if signal(n).kind == "rail"]
        self.rail_names = tuple(names)
        self.top = np.array([i for i, n in enumerate(names) if signal(n).shoe in BELOW])
        self.source = top_rail_sources(names)    # the top rail each bottom rail copies (-1)
        self.lag, self.decay = lag, float(np.exp(-self.sample_time_s / self.rail_time_constant_s))
        # fixed-lag smoother gains of the top rail states, lags 0..L: P (F')^i C' S^-1
        n = kf.n_plant
        rows = n + self.top
        F = kf.A @ (np.eye(kf.A.shape[0]) - kf.L @ kf.C)
        s_inv_c = np.linalg.solve(kf.innovation_covariance, kf.C).T      # C' S^-1
        Y = kf.prediction_covariance[rows]
        gains = np.empty((lag + 1, self.top.size, kf.C.shape[0]))
        for i in range(lag + 1):
            gains[i] = Y @ s_inv_c
            Y = Y @ F.T
        self.smoother_gains = gains
        # where each row of rails_ahead takes the bottom rails from (lags L - j, j < L)
        self._bottom = np.flatnonzero(self.source >= 0)
        self._bottom_top = np.searchsorted(self.top, self.source[self._bottom])

    @property
    def span(self) -> int:
        """Rows of :meth:`rails_ahead`: samples ``0 .. L`` from now."""
        return self.lag + 1

    def start(self) -> dict[str, Any]:
        """The state of a new batch of runs (from zero: rails and car at rest)."""
        return {"z": None, "ring": None, "count": 0, "low": None}

    def rails_ahead(self, state: dict[str, Any], y: np.ndarray, f_prev: np.ndarray
                    ) -> np.ndarray:
        """Update ``state`` with the measurements ``y`` (n_runs, n_sensors) taken after the
        forces ``f_prev`` (n_runs, n_forces) were held over the last sample; the rail every
        shoe is expected to meet at samples ``0 .. L`` from now, (n_runs, L + 1, n_rails), m.

        Parameters
        ----------
        state : dict
            From :meth:`start`, updated in place.
        y : numpy.ndarray
            Sensor readings, in the order of ``sensors``.
        f_prev : numpy.ndarray
            Force applied over the last sample, N.
        """
        kf, lag = self.filter, self.lag
        y, f_prev = np.atleast_2d(y), np.atleast_2d(f_prev)
        z_prev = state["z"]
        z_pred = np.zeros((y.shape[0], kf.A.shape[0])) if z_prev is None else \
            z_prev @ kf.A.T + f_prev @ kf.B.T
        nu = y - z_pred @ kf.C.T - f_prev @ kf.D.T
        z = z_pred + nu @ kf.L.T
        state["z"] = z
        if state["ring"] is None:
            state["ring"] = np.zeros((y.shape[0], lag + 1, self.top.size))
        ring, now = state["ring"], state["count"]
        # every stored top-rail estimate of time now - i gains its lag-i correction
        back = (now - np.arange(1, lag + 1)) % (lag + 1)
        ring[:, back] += np.einsum("itm,rm->rit", self.smoother_gains[1:], nu)
        ring[:, now % (lag + 1)] = z[:, kf.n_plant + self.top]
        state["count"] = now + 1
        # the bottom shoe at now + j meets what the top shoe met at now + j - L (j < L)
        past = (now - lag + np.arange(lag)) % (lag + 1)
        out = rows_ahead(z[:, kf.n_plant:], ring[:, past][:, :, self._bottom_top],
                         self.source, self.decay)
        if self._washout > 0:                # out - its one-pole low-pass, from the first row
            low = state["low"]
            low = out.copy() if low is None else low + self._washout * (out - low)
            state["low"] = low
            return out - low
        return out
