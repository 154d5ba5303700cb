"""Rail map: each guide rail's profile against hoistway height, surveyed on an earlier run.

The comfort bound (:mod:`.clairvoyant`) knows the rail the top shoes are about to meet; a car's
own sensors cannot, and at 18 m/s the bottom shoes' preview from the top ones is 0.26 s, too
short to bring any causal controller within 1.5x of the bound (docs/ACTIVE_SHOE.md,
"perfect-information reference"). But a car rides the *same* rails every trip: a map of them,
surveyed once and read at the car's position, is the preview every shoe lacks.

**Survey** (:func:`~elevdesign.studies.rail_survey.survey_rail_maps`): one run of the ride
with the motors off (the passive car at the survey load, a commissioning run), the car's real
sensors with their own noise and bias draw (``[control.rail_map] survey_seed``), recorded.
Each shoe's rail is reconstructed *offline* (:func:`reconstruct_rails`) from its
accelerometer and gap sensor through the roller's equation: the causal estimate of
:class:`~.kinematic_rails.KinematicRailPreview` (``r = u + (m u'' - ke delta - ce delta' +
f) / (kr + cr s)``, ``u = p - delta``, ``p'' = a``, through the third-order high-pass
``s^3 / (s + w)^3`` and a second-order Butterworth low-pass) run forwards over the record,
then the same window backwards in time (:func:`backward_band`), so the map's phase is zero
and its window the square of the causal one; the sensors' delay undone by reading the
estimate ``d`` samples later. The high-pass (``highpass_hz``, default 0.1 Hz) is where the
double integration's drift (the accelerometers' noise, integrated twice) stops mattering
more than the rail: on the bundled rides 0.1 Hz rides better than 0.3 and 0.5 Hz (ride_18
at 0 kg 4.93 / 7.49 against 5.59 / 8.10 and 7.19 / 9.21 mg), and 0.05 Hz no better (ride_6
at 0 kg 4.92 mg in y and 1.8 mm of stroke against 4.46 and 1.1). Against the true rail
through the same window the reconstruction is within 2 % RMS above 1 Hz with ideal sensors
and 3.5-7.4 % with the car's (tested); below 0.5 Hz the integrated accelerometer noise is
tens of per cent of the rail. The top and bottom shoes on one rail meet the same profile
``a + b`` apart: the map is their mean where both have met a height.

**Ride** (:class:`MappedRails`, the rail-preview interface of
:class:`~.rail_preview.RailPreview`): rows ``0 .. span - 1`` are every shoe's map read at its
height at the next samples, from the car's position ``v t`` plus a constant position error
(``position_error_m``: the hoistway position system's); past the map, zero; past the last row
the MPC's terminal term lets the rails decay as the ride's walk. The MPC also hands row 0 to
its Kalman filter as a known input of the prediction (``known_rails``), so the robust filter's
state is no longer disturbed by rail it cannot see. Measured on ride_18 at 0 kg (5 x 30 s,
the car's sensors; A95 x / y): the comfort MPC without a map 13.68 / 14.31 mg; with a perfect
map (the true rails) read 1.2 s ahead as preview only 8.14 / 9.49, and handed to the filter as
well 4.76 / 7.42 -- as good as the true state (4.74 / 7.43); the comfort bound 4.59 / 6.36.
The map is an exogenous input: the loop's feedback is the robust filter and the LQ gain, the
same as the comfort MPC's without its rail estimate, so its stability at every load and
tolerance corner is that loop's.

Not modelled: the rails changing between survey and ride (building sway, thermal drift,
settlement: slow, and mostly at wavelengths below what the map keeps), a speed profile (the
ride is at constant speed; the map is in height and can be read at any speed), rail wear.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.signal

from ..errors import ModelError
from ..model.signals import BELOW, RAIL_SIDE, at_shoe, signal
from .kinematic_rails import KinematicRailPreview, RollerParameters, window_polynomials

__all__ = ["RailMap", "MappedRails", "reconstruct_rails", "rail_map_of", "mapped_rails",
           "SurveyRecorder", "zero_phase_band", "backward_band"]


def _band_filter(sample_time_s: float, highpass_hz: float, lowpass_hz: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The kinematic estimate's window (:func:`~.kinematic_rails.window_polynomials`) as one
    discrete filter, by the same bilinear map."""
    b, a = scipy.signal.bilinear(*window_polynomials(highpass_hz, lowpass_hz),
                                 fs=1.0 / sample_time_s)
    return b, a


def backward_band(x: np.ndarray, sample_time_s: float, highpass_hz: float,
                  lowpass_hz: float) -> np.ndarray:
    """``x`` (n_runs, n_samples, n_rails) through the window backwards in time, started in
    the steady state of its last sample: after the causal kinematic estimate, the map's phase
    is zero (magnitude the window's squared).

    Parameters
    ----------
    x : numpy.ndarray
        Signals over time (axis 1), m.
    sample_time_s : float
        Sample time, s.
    highpass_hz, lowpass_hz : float
        Corners of the window, Hz.
    """
    b, a = _band_filter(sample_time_s, highpass_hz, lowpass_hz)
    return _steady_filter(b, a, np.asarray(x, float)[:, ::-1])[:, ::-1]


def _steady_filter(b: np.ndarray, a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``x`` (n_runs, n_samples, n) through ``b / a`` along axis 1, started in the steady
    state of its first sample."""
    zi = scipy.signal.lfilter_zi(b, a)
    return scipy.signal.lfilter(b, a, x, axis=1, zi=zi[None, :, None] * x[:, :1, :])[0]


def zero_phase_band(x: np.ndarray, sample_time_s: float, highpass_hz: float,
                    lowpass_hz: float) -> np.ndarray:
    """``x`` (n_runs, n_samples, n_rails) through the map's window forwards then backwards
    (each started in the steady state of its first sample): what a perfect reconstruction of
    the rail ``x`` gives.

    Parameters
    ----------
    x : numpy.ndarray
        Signals over time (axis 1), m.
    sample_time_s : float
        Sample time, s.
    highpass_hz, lowpass_hz : float
        Corners of the window, Hz.
    """
    b, a = _band_filter(sample_time_s, highpass_hz, lowpass_hz)
    forward = _steady_filter(b, a, np.asarray(x, float))
    return backward_band(forward, sample_time_s, highpass_hz, lowpass_hz)


def reconstruct_rails(measurements: np.ndarray, sensors: Sequence[str],
                      rail_names: Sequence[str], rollers: Mapping[str, RollerParameters],
                      sample_time_s: float, *, delay_samples: int = 0,
                      forces_N: np.ndarray | None = None, force_names: Sequence[str] = (),
                      highpass_hz: float = 0.1, lowpass_hz: float = 20.0) -> np.ndarray:
    """Each shoe's rail from a recorded run of the car's sensors, offline: the causal
    kinematic estimate (:meth:`~.kinematic_rails.KinematicRailPreview.rails_now`) forwards,
    the same window backwards (:func:`backward_band`: zero phase), the sensor delay undone.

    Parameters
    ----------
    measurements : numpy.ndarray
        Every sensor at every controller sample of each run, (n_runs, n_samples, n_sensors),
        in the order of ``sensors``.
    sensors : sequence of str
        The sensors (every rail's shoe's accelerometer and gap sensor among them).
    rail_names : sequence of str
        The rails wanted, in order.
    rollers : mapping of str to RollerParameters
        Per axis, the nominal shoe and roller.
    sample_time_s : float
        Controller period, s.
    delay_samples : int
        The sensors' delay, samples: the estimate of sample ``k`` is read ``k + d``.
    forces_N : numpy.ndarray, optional
        The force each motor puts on its roller at every sample (n_runs, n_samples,
        n_forces), N: the motor's output, after its lag (not the command), on the plant's
        clock (not delayed); default: motors off.
    force_names : sequence of str
        ``forces_N``'s columns.
    highpass_hz, lowpass_hz : float
        Corners of the kinematic estimate's window, Hz.

    Returns
    -------
    numpy.ndarray
        The rails (n_runs, n_samples, n_rails), m.
    """
    y = np.asarray(measurements, float)
    if y.ndim != 3 or y.shape[2] != len(sensors):
        raise ModelError(f"rail reconstruction: measurements of shape {y.shape}, "
                         f"{len(sensors)} sensors")
    if not np.all(np.isfinite(y)):
        raise ModelError("rail reconstruction: the record is not finite")
    if delay_samples < 0:
        raise ModelError(f"rail reconstruction: delay of {delay_samples!r} samples")
    n_runs, n = y.shape[:2]
    est = KinematicRailPreview(rail_names, rollers, delay_s=max(1.0, 2 * sample_time_s),
                               rail_time_constant_s=1.0, sample_time_s=sample_time_s,
                               force_names=force_names, highpass_hz=highpass_hz,
                               lowpass_hz=lowpass_hz, sensors=tuple(sensors))
    f = np.zeros((n_runs, n, len(force_names))) if forces_N is None else \
        np.asarray(forces_N, float)
    state = est.start()
    # the measurement at sample k is of sample k - d: the motors' force then goes with it
    d = delay_samples
    rails = np.stack([est.rails_now(state, y[:, k], f[:, k - d] if k >= d else None)
                      for k in range(n)], axis=1)
    rails = backward_band(rails, sample_time_s, highpass_hz, lowpass_hz)
    if delay_samples:
        rails = np.concatenate([rails[:, delay_samples:],
                                np.repeat(rails[:, -1:], delay_samples, axis=1)], axis=1)
    return rails


@dataclass(frozen=True)
class RailMap:
    """The four rail profiles (left/right rail, x/y) against the rail coordinate.

    Attributes
    ----------
    position_m : numpy.ndarray
        Uniform grid of the rail coordinate ``s`` (the top shoes are at ``s = v t`` on the
        ride, the bottom ones at ``s - shoe_spacing_m``), m.
    profiles_m : mapping of str to numpy.ndarray
        ``"left_x"``, ``"left_y"``, ``"right_x"``, ``"right_y"``: the profile on the grid, m.
    shoe_spacing_m : float
        Height between top and bottom shoes ``a + b``, m.
    highpass_hz, lowpass_hz : float
        The survey's window, at the survey speed (the map keeps wavelengths from
        ``speed / lowpass_hz`` to ``speed / highpass_hz``).
    survey_speed_m_s : float
        Speed of the survey run, m/s.
    """

    position_m: np.ndarray
    profiles_m: Mapping[str, np.ndarray]
    shoe_spacing_m: float
    highpass_hz: float
    lowpass_hz: float
    survey_speed_m_s: float

    def at(self, rail_name: str, top_position_m: np.ndarray) -> np.ndarray:
        """The map of rail input ``rail_name`` (``rail_<axis><shoe>_m``) with the top shoes at
        ``top_position_m``, m (zero outside the surveyed stretch).

        Parameters
        ----------
        rail_name : str
            A rail input of the car.
        top_position_m : numpy.ndarray
            The top shoes' rail coordinate, m.
        """
        sig = signal(rail_name)
        if sig.kind != "rail":
            raise ModelError(f"rail map: {rail_name!r} is not a rail input")
        s = np.asarray(top_position_m, float)
        if sig.shoe not in BELOW:
            s = s - self.shoe_spacing_m
        return np.interp(s, self.position_m, self.profiles_m[f"{RAIL_SIDE[sig.shoe]}_"
                                                            f"{sig.axis}"],
                         left=0.0, right=0.0)


def rail_map_of(rails_m: np.ndarray, rail_names: Sequence[str], sample_time_s: float,
                speed_m_s: float, shoe_spacing_m: float, highpass_hz: float,
                lowpass_hz: float) -> RailMap:
    """The map from each shoe's reconstructed rail over a survey run at constant speed: the
    top and bottom shoes of a rail averaged where both have met a height.

    Parameters
    ----------
    rails_m : numpy.ndarray
        Each shoe's rail over the run (n_samples, n_rails), m (sample 0 at ``s = 0``).
    rail_names : sequence of str
        The columns' rail inputs (every shoe of both axes).
    sample_time_s : float
        Sample time, s.
    speed_m_s : float
        Survey speed, m/s.
    shoe_spacing_m : float
        ``a + b``, m.
    highpass_hz, lowpass_hz : float
        The window the rails were reconstructed with, Hz.
    """
    rails = np.asarray(rails_m, float)
    n = rails.shape[0]
    if speed_m_s <= 0 or not np.isfinite(speed_m_s):
        raise ModelError(f"rail map: survey speed {speed_m_s!r} m/s must be positive")
    step = speed_m_s * sample_time_s
    s_top = step * np.arange(n)
    # the grid on the top shoes' samples, extended down past the bottom shoes' first
    grid = step * np.arange(-int(np.ceil(shoe_spacing_m / step - 1e-9)), n)
    profiles = {}
    for side in ("left", "right"):
        for axis in ("x", "y"):
            shoes = [k for k, v in RAIL_SIDE.items() if v == side]
            total, count = np.zeros_like(grid), np.zeros_like(grid)
            nearest, distance = np.zeros_like(grid), np.full_like(grid, np.inf)
            for shoe in shoes:
                name = at_shoe("rail", axis, shoe).name
                if name not in rail_names:
                    raise ModelError(f"rail map: the survey has no {name!r}")
                s = s_top if shoe in BELOW else s_top - shoe_spacing_m
                record = rails[:, list(rail_names).index(name)]
                inside = (grid >= s[0] - 1e-9) & (grid <= s[-1] + 1e-9)
                total[inside] += np.interp(grid[inside], s, record)
                count[inside] += 1
                # a grid point no shoe met (within a step of the records' ends): the end of
                # the nearest record
                off = np.maximum(np.maximum(s[0] - grid, grid - s[-1]), 0.0)
                closer = off < distance
                nearest[closer], distance[closer] = np.interp(grid[closer], s, record), \
                    off[closer]
            met = count > 0
            prof = np.where(met, total / np.maximum(count, 1), nearest)
            profiles[f"{side}_{axis}"] = prof
    return RailMap(position_m=grid, profiles_m=profiles, shoe_spacing_m=shoe_spacing_m,
                   highpass_hz=highpass_hz, lowpass_hz=lowpass_hz, survey_speed_m_s=speed_m_s)


def mapped_rails(maps: Sequence[RailMap], rail_names: Sequence[str], sample_time_s: float,
                 speed_m_s: float, n_samples: int, position_error_m: float = 0.0) -> np.ndarray:
    """What each map says every shoe meets at every controller sample of a ride at constant
    speed from ``s = 0`` (the car's position read with ``position_error_m``),
    (n_maps, n_samples, n_rails), m.

    Parameters
    ----------
    maps : sequence of RailMap
        One per run.
    rail_names : sequence of str
        The rails, in the controller's order.
    sample_time_s : float
        Controller period, s.
    speed_m_s : float
        Ride speed, m/s.
    n_samples : int
        Samples wanted.
    position_error_m : float
        Constant error of the car's position reading, m (the map is read at ``v t + e``).
    """
    s = speed_m_s * sample_time_s * np.arange(n_samples) + position_error_m
    return np.stack([np.stack([m.at(name, s) for name in rail_names], axis=1) for m in maps])


@dataclass
class MappedRails:
    """The rails ahead from a rail map: the interface of
    :class:`~elevdesign.control.rail_preview.RailPreview` (``rail_names``, ``span``,
    ``decay``, ``start``, ``rails_ahead``), plus ``known_rails``: the MPC gives row 0 to its
    Kalman filter as a known input, and :meth:`through`: the rows through a linear map at
    every sample of the trip at once (the MPC's unconstrained feedforward of the map,
    precomputed instead of a product per step).

    Parameters
    ----------
    rail_names : sequence of str
        The MPC's rail inputs, in its order.
    rails_m : numpy.ndarray
        What the map says each shoe meets at every controller sample of each run,
        (n_runs, n_samples, n_rails), m (:func:`mapped_rails`), in the simulator's order.
    span : int
        Rows of :meth:`rails_ahead` (samples of preview, the present included).
    decay : float
        Past the last row the rails decay by ``decay`` per sample (the MPC's terminal term).
    """

    rail_names: Sequence[str]
    rails_m: np.ndarray
    span: int
    decay: float
    known_rails: bool = field(default=True, init=False)

    def __post_init__(self) -> None:
        if self.span < 2:
            raise ModelError(f"rail map preview of {self.span!r} samples: need >= 2")
        self.rail_names = tuple(self.rail_names)
        self.rails_m = np.asarray(self.rails_m, float)
        if self.rails_m.ndim != 3 or self.rails_m.shape[2] != len(self.rail_names):
            raise ModelError(f"rail map preview: rails of shape {self.rails_m.shape}, "
                             f"{len(self.rail_names)} rail names")
        if not np.all(np.isfinite(self.rails_m)):
            raise ModelError("rail map preview: the mapped rails are not finite")
        pad = np.zeros((self.rails_m.shape[0], self.span, self.rails_m.shape[2]))
        self._padded = np.concatenate([self.rails_m, pad], axis=1)

    def start(self) -> dict[str, Any]:
        """A new batch of runs (sample 0 next)."""
        return {"count": 0}

    def through(self, gains: np.ndarray) -> np.ndarray:
        """``gains`` (n_out, span * n_rails) applied to the rails ahead of every sample of every
        run at once, (n_runs, n_samples, n_out): ``out[r, k] = gains @ rails_ahead(k).ravel()``
        (the map is known before the trip, so a controller's feedforward of it is one
        correlation per rail, by FFT, instead of a product per step).

        Parameters
        ----------
        gains : numpy.ndarray
            A linear map of the flattened rows (row ``j``, rail ``c`` at ``j * n_rails + c``).
        """
        n_runs, n, nw = self.rails_m.shape
        g = np.asarray(gains, float)
        if g.ndim != 2 or g.shape[1] != self.span * nw:
            raise ModelError(f"rail map feedforward: gains of shape {g.shape}, rows of "
                             f"{self.span} x {nw} rails")
        kernel = g.reshape(g.shape[0], self.span, nw)
        out = np.zeros((n_runs, n, g.shape[0]))
        for c in range(nw):
            # out[r, k, i] += sum_j kernel[i, j, c] padded[r, k + j, c]: a correlation
            out += scipy.signal.fftconvolve(self._padded[:, :n + self.span - 1, c, None],
                                            kernel[None, :, ::-1, c].transpose(0, 2, 1),
                                            mode="valid", axes=1)
        return out

    def rails_ahead(self, state: dict[str, Any], y: np.ndarray, f_prev: np.ndarray | None
                    ) -> np.ndarray:
        """The map at every shoe for samples ``0 .. span - 1`` from now, (n_runs, span,
        n_rails), m (zero past the surveyed stretch): of runs ``0 ..`` of the batch, or from run
        ``state["run"]`` when the MPC steps one run at a time."""
        n_runs = np.atleast_2d(y).shape[0]
        if state.get("run", 0) + n_runs > self.rails_m.shape[0]:
            raise ModelError(f"rail map preview: {n_runs} runs from run "
                             f"{state.get('run', 0)}, maps of {self.rails_m.shape[0]} given")
        k = state["count"]
        state["count"] = k + 1
        first = state.get("run", 0)      # stepped one run at a time: that run's map
        if k >= self.rails_m.shape[1]:
            return np.zeros((n_runs, self.span, self.rails_m.shape[2]))
        return self._padded[first:first + n_runs, k:k + self.span]


@dataclass
class SurveyRecorder:
    """The survey run's controller: motors off, every measurement recorded.

    Parameters
    ----------
    force_names : sequence of str
        The car's motor forces (commanded zero).
    measurement_names : sequence of str
        Sensors recorded.
    sample_time_s : float
        Controller period, s.
    """

    force_names: Sequence[str]
    measurement_names: Sequence[str]
    sample_time_s: float
    records: list[np.ndarray] = field(default_factory=list, init=False, repr=False)

    def reset(self) -> None:
        """Forget what was recorded."""
        self.records = []

    def step(self, measurement: np.ndarray) -> np.ndarray:
        """Record ``measurement`` (n_runs, n_sensors); zero force."""
        m = np.atleast_2d(np.asarray(measurement, float))
        self.records.append(m.copy())
        return np.zeros((m.shape[0], len(self.force_names)))

    def recorded(self) -> np.ndarray:
        """Every measurement, (n_runs, n_samples, n_sensors)."""
        if not self.records:
            raise ModelError("survey recorder: nothing recorded")
        return np.stack(self.records, axis=1)

