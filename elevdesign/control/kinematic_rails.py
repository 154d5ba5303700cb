"""Rail preview from each shoe's own sensors and the roller's equation: no filter state.

The persistent-rail Kalman filter of :mod:`.rail_preview` explains a spring-rate error as
rail at low frequency, so its preview had to be washed out below 2 Hz -- which at 6 m/s
discards most of what the preview is for (docs/ACTIVE_SHOE.md). This estimate has no state
that can absorb a model error. At every shoe and axis the roller is the car point minus the
stroke, the car point is its accelerometer integrated twice, and the roller's own equation
(``m_r u_r'' = kr (r - u_r) + cr (r' - u_r') + ke delta + ce delta' - f``; the tyre is soft,
``kr = 1e5`` N/m against ``ke = 4e4`` on the bundled car, so the roller is not the rail)
gives the rail:

    r = u_r + (m_r u_r'' - ke delta - ce delta' + f) / (kr + cr s),   u_r = p - delta,  p'' = a,

taken through ``HP(s) = s^3 / (s + w)^3`` (the drift of the double integration: a stable
filter of the acceleration, whose bias gives no offset; ``w = 2 pi highpass_hz``) and a
second-order Butterworth low-pass at ``lowpass_hz`` (which makes the filter proper; the rail
above it does not reach the floor), each path discretised by the bilinear map. A spring-rate
error enters as an instantaneous term of the stroke (``d ke delta / kr``), not through a
filter's persistent state. On the bundled 6 m/s ride with the car's real sensors (noise,
bias, resolution, one sample of delay) it reproduces the rail, through the same two filters,
to 0.2-0.4 % RMS at 0.3-1 Hz, 0.6-1.0 % at 1-3 Hz and 1.5-2.6 % at 3-8 Hz (tested).

Rows of :meth:`KinematicRailPreview.rails_ahead` as in :class:`~.rail_preview.RailPreview`:
the bottom shoe at ``j < L`` samples from now meets what its top shoe met ``L - j`` samples
ago (nothing before the top shoe has met it), at ``j = L`` the top shoe's now; every shoe's
rail now decaying as the walk elsewhere.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
import scipy.signal

from ..errors import ModelError
from ..model.signals import at_shoe, signal
from .estimator import DEFAULT_SENSORS
from .rail_preview import rows_ahead, top_rail_sources

__all__ = ["KinematicRailPreview", "RollerParameters", "window_polynomials"]


@dataclass(frozen=True)
class RollerParameters:
    """The shoe and roller of one axis, as the model has them (nominal).

    Attributes
    ----------
    ke_N_m, ce_N_s_m : float
        Shoe spring and damper.
    kr_N_m, cr_N_s_m : float
        Roller tyre stiffness and damping.
    roller_mass_kg : float
        Roller mass.
    """

    ke_N_m: float
    ce_N_s_m: float
    kr_N_m: float
    cr_N_s_m: float
    roller_mass_kg: float


def window_polynomials(highpass_hz: float, lowpass_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """The estimate's window ``HP(s) LP(s)``: the third-order high-pass ``s^3 / (s + w)^3``
    times the second-order Butterworth low-pass, as (numerator, denominator) in ``s``.

    Parameters
    ----------
    highpass_hz, lowpass_hz : float
        Corners, Hz.
    """
    w, wl = 2 * np.pi * highpass_hz, 2 * np.pi * lowpass_hz
    return (wl ** 2 * np.array([1.0, 0, 0, 0]),
            np.polymul(np.poly([-w] * 3), [1, np.sqrt(2) * wl, wl ** 2]))


def _bilinear_ss(num: np.ndarray, den: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
    a, b, c, d, _ = scipy.signal.cont2discrete(scipy.signal.tf2ss(num, den), dt,
                                               method="bilinear")
    return a, b.ravel(), c.ravel(), float(np.squeeze(d))


@dataclass
class KinematicRailPreview:
    """The rail every shoe will meet over the next samples, from its accelerometer and gap
    sensor (the interface of :class:`~.rail_preview.RailPreview`).

    Parameters
    ----------
    rail_names : sequence of str
        The plant's rail inputs (``rail_<axis><shoe>_m``), the MPC's order.
    rollers : mapping of str to RollerParameters
        Per axis (``"x"``, ``"y"``).
    delay_s : float
        Top-to-bottom-shoe delay ``(a + b) / v``, s.
    rail_time_constant_s : float
        The ride's rail walk leak (:func:`~.rail_preview.rail_walk`): the rows beyond what is
        known decay by ``exp(-T / tau)`` per sample.
    sample_time_s : float
        Controller period, s.
    force_names : sequence of str
        The controller's forces (the motor pushes the roller of its shoe), in ``f_prev``'s
        order.
    highpass_hz, lowpass_hz : float
        Corners of the third-order high-pass and second-order low-pass, Hz.
    sensors : sequence of str
        The measurement vector's names (must hold ``acc_<axis><shoe>_m_s2`` and
        ``delta_<axis><shoe>_m`` of every rail's shoe).
    """

    rail_names: Sequence[str]
    rollers: Mapping[str, RollerParameters]
    delay_s: float
    rail_time_constant_s: float
    sample_time_s: float = 1e-3
    force_names: Sequence[str] = ()
    highpass_hz: float = 0.3
    lowpass_hz: float = 20.0
    sensors: Sequence[str] = DEFAULT_SENSORS

    def __post_init__(self) -> None:
        dt = self.sample_time_s
        nyquist = 0.5 / dt
        if not (np.isfinite(self.highpass_hz) and 0 < self.highpass_hz < self.lowpass_hz
                and np.isfinite(self.lowpass_hz) and self.lowpass_hz < nyquist):
            raise ModelError(f"kinematic rail preview: need 0 < highpass_hz "
                             f"({self.highpass_hz!r}) < lowpass_hz ({self.lowpass_hz!r}) < "
                             f"{nyquist:g} Hz (half the sample rate)")
        lag = int(round(self.delay_s / dt))
        if lag < 1:
            raise ModelError(f"preview delay {self.delay_s!r} s is under one sample "
                             f"({dt!r} s): no preview")
        self.rail_names = tuple(self.rail_names)
        self.sensors = tuple(self.sensors)
        self.lag, self.decay = lag, float(np.exp(-dt / self.rail_time_constant_s))
        wl = 2 * np.pi * self.lowpass_hz
        on_force, den = window_polynomials(self.highpass_hz, self.lowpass_hz)
        paths = []                                   # (rail, input kind, (a, b, c, d))
        for j, name in enumerate(self.rail_names):
            r = self.rollers[signal(name).axis]
            m, kr, cr = r.roller_mass_kg, r.kr_N_m, r.cr_N_s_m
            # r = u + (m u'' - ke delta - ce delta' + f) / (kr + cr s), u = a / s^2 - delta,
            # through HP LP: every path over (s + w)^3 LP_den (kr + cr s)
            tyre = np.trim_zeros(np.array([cr, kr], float), "f")
            full = np.polymul(den, tyre)
            on_acc = wl ** 2 * np.array([m, cr, kr, 0.0])
            on_gap = -wl ** 2 * np.polymul([m, cr + r.ce_N_s_m, kr + r.ke_N_m], [1, 0, 0, 0])
            paths += [(j, i, _bilinear_ss(num, full, dt))
                      for i, num in enumerate((on_acc, on_gap, on_force))]
        # every path in one discrete system: x' = x A' + u B', rails = x C' + u D', with
        # u = [accelerations, strokes, forces] (one column of each per rail)
        nr = len(self.rail_names)
        self._A = scipy.linalg.block_diag(*(ss[0] for _, _, ss in paths))
        self._B = np.zeros((self._A.shape[0], 3 * nr))
        self._C = np.zeros((nr, self._A.shape[0]))
        self._D = np.zeros((nr, 3 * nr))
        row = 0
        for j, i, (a, b, c, d) in paths:
            block = slice(row, row + a.shape[0])
            self._B[block, i * nr + j] = b
            self._C[j, block] = c
            self._D[j, i * nr + j] = d
            row += a.shape[0]
        try:
            self._acc = np.array([self.sensors.index(
                at_shoe("acc", signal(n).axis, signal(n).shoe).name) for n in self.rail_names])
            self._gap = np.array([self.sensors.index(
                at_shoe("delta", signal(n).axis, signal(n).shoe).name) for n in self.rail_names])
        except ValueError as exc:
            raise ModelError(f"kinematic rail preview needs every shoe's accelerometer and gap "
                             f"sensor; sensors are {self.sensors}") from exc
        forces = {(signal(f).axis, signal(f).shoe): k for k, f in enumerate(self.force_names)}
        self._force = np.array([forces.get((signal(n).axis, signal(n).shoe), -1)
                                for n in self.rail_names])
        self.source = top_rail_sources(self.rail_names)
        # the steady state of a constant input u: x = u B' (I - A')^-1 (every path's DC gain is
        # zero, so the rails it gives are zero)
        self._X0 = np.linalg.solve(np.eye(self._A.shape[0]) - self._A, self._B).T

    @property
    def span(self) -> int:
        """Rows of :meth:`rails_ahead`: samples ``0 .. L`` from now."""
        return self.lag + 1

    def start(self) -> dict[str, Any]:
        """The state of a new batch of runs. The filters start at the first measurement that
        has arrived in the steady state of it (as if it had been held since long ago): a car at
        rated speed has had its filters running since it left the landing, so neither the
        accelerometers' bias nor a static stroke (an eccentric load) starts a transient of the
        double integration; started from zero, a bias of 0.02 m/s^2 through the 0.3 Hz
        high-pass gave a false rail of about 1.5 mm over the first seconds."""
        return {"x": None, "ring": None, "count": 0}

    def rails_now(self, state: dict[str, Any], y: np.ndarray, f_prev: np.ndarray | None
                  ) -> np.ndarray:
        """Advance the filters with the measurements ``y`` (n_runs, n_sensors) and the forces
        ``f_prev`` held over the last sample; every rail now, (n_runs, n_rails), m."""
        y = np.atleast_2d(np.asarray(y, float))
        n_runs = y.shape[0]
        f = np.zeros((n_runs, len(self.rail_names)))
        if f_prev is not None and np.size(f_prev):
            fp = np.atleast_2d(np.asarray(f_prev, float))
            has = self._force >= 0
            f[:, has] = fp[:, self._force[has]]
        u = np.hstack([y[:, self._acc], y[:, self._gap], f])
        if state["x"] is None:
            if not np.any(u[:, :self._acc.size + self._gap.size]):
                # nothing has arrived yet (a sensor channel's zeros before its delay): the
                # filters wait at rest
                return np.zeros((n_runs, len(self.rail_names)))
            state["x"] = u @ self._X0
        x = state["x"]
        state["x"] = x @ self._A.T + u @ self._B.T
        return x @ self._C.T + u @ self._D.T

    def rails_ahead(self, state: dict[str, Any], y: np.ndarray, f_prev: np.ndarray | None
                    ) -> np.ndarray:
        """:meth:`rails_now` (``state`` from :meth:`start`, updated in place), then the rail
        every shoe is expected to meet at samples ``0 .. L`` from now, (n_runs, L + 1,
        n_rails), m: the rows of :meth:`~.rail_preview.RailPreview.rails_ahead`."""
        now = self.rails_now(state, y, f_prev)
        if state["ring"] is None:
            state["ring"] = np.zeros((now.shape[0], self.lag + 1, now.shape[1]))
        ring, k, lag = state["ring"], state["count"], self.lag
        ring[:, k % (lag + 1)] = now
        state["count"] = k + 1
        # the bottom shoe at k + j meets what its top shoe met at k + j - L (j < L); a slot
        # not yet written (before the top shoe met it) is still the ring's zero
        past = (k - lag + np.arange(lag)) % (lag + 1)
        bottom = self.source[self.source >= 0]
        return rows_ahead(now, ring[:, past][:, :, bottom], self.source, self.decay)
