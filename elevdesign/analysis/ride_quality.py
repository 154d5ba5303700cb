"""Ride quality of horizontal car vibration (DEFAULTS.md).

- ISO 2631-1 **Wd** frequency weighting (horizontal, seated/standing):
  ``Wd = Hh Hl Ht`` with band-limiting high-pass f1 = 0.4 Hz and low-pass f2 = 100 Hz
  (Butterworth, Q = 1/sqrt 2), and acceleration-velocity transition
  ``Ht = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2)``, f3 = f4 = 2 Hz, Q4 = 0.63, gain 1.
- ISO 18738-1 style **peak-to-peak** values of the weighted signal: the signal is cut
  into half-cycles at its zero crossings; each half-cycle's peak is its largest
  excursion; a peak-to-peak value is the difference of two adjacent peaks. Reported:
  their maximum and **A95**, the value that 95 % of them do not exceed (nearest-rank
  percentile: the ceil(0.95 N)-th smallest of N values).

The discrete filter is the bilinear transform of the continuous Wd at the signal's
sample rate, run as second-order sections; :func:`wd_gain` is the formula itself.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np
import scipy.linalg
from scipy import signal as sps

from ..errors import ModelError
from ..units import MG_M_S2

__all__ = ["WD_PARAMETERS", "wd_gain", "wd_zpk", "wd_state_space", "wd_filter_sections",
           "wd_filter", "peak_to_peak_values",
           "nearest_rank_percentile", "RideQuality", "ride_quality"]

#: ISO 2631-1 Wd parameters: f1, f2, f3, f4 (Hz), Q4, and the Butterworth Q of Hh, Hl
WD_PARAMETERS = {"f1_hz": 0.4, "f2_hz": 100.0, "f3_hz": 2.0, "f4_hz": 2.0, "q4": 0.63,
                 "q1": 1 / np.sqrt(2), "q2": 1 / np.sqrt(2)}


def _wd_of_s(s: np.ndarray) -> np.ndarray:
    p = WD_PARAMETERS
    w1, w2, w3, w4 = (2 * np.pi * p[k] for k in ("f1_hz", "f2_hz", "f3_hz", "f4_hz"))
    hh = s ** 2 / (s ** 2 + w1 * s / p["q1"] + w1 ** 2)
    hl = w2 ** 2 / (s ** 2 + w2 * s / p["q2"] + w2 ** 2)
    ht = (1 + s / w3) / (1 + s / (p["q4"] * w4) + s ** 2 / w4 ** 2)
    return hh * hl * ht


def wd_gain(frequency_hz: np.ndarray | float) -> np.ndarray:
    """|Wd(j 2 pi f)| from the ISO 2631-1 formula (dimensionless).

    Parameters
    ----------
    frequency_hz : numpy.ndarray or float
        Frequency, Hz.
    """
    return np.abs(_wd_of_s(2j * np.pi * np.asarray(frequency_hz, float)))


def wd_zpk() -> tuple[np.ndarray, np.ndarray, float]:
    """Continuous Wd as zeros, poles (rad/s) and gain."""
    p = WD_PARAMETERS
    w1, w2, w3, w4 = (2 * np.pi * p[k] for k in ("f1_hz", "f2_hz", "f3_hz", "f4_hz"))
    num = np.polymul(np.polymul([1, 0, 0], [w2 ** 2]), [1 / w3, 1])
    den = np.polymul(np.polymul([1, w1 / p["q1"], w1 ** 2], [1, w2 / p["q2"], w2 ** 2]),
                     [1 / w4 ** 2, 1 / (p["q4"] * w4), 1])
    return sps.tf2zpk(num, den)


def wd_state_space() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous Wd as a state space ``(A, B, C)`` (6 states, strictly proper: ``D = 0``):
    the three factors of ISO 2631-1 (band-limiting high- and low-pass, the a-v transition) in
    series, each a second-order section in companion form, then diagonally balanced
    (``scipy.linalg.matrix_balance``) so that no entry dwarfs the others (the 100 Hz
    low-pass and the 0.4 Hz high-pass differ by 6e4 in frequency squared), and the input
    and output maps evened out.
    """
    p = WD_PARAMETERS
    w1, w2, w3, w4 = (2 * np.pi * p[k] for k in ("f1_hz", "f2_hz", "f3_hz", "f4_hz"))
    sections = (([1.0, 0.0, 0.0], [1.0, w1 / p["q1"], w1 ** 2]),            # Hh
                ([w2 ** 2], [1.0, w2 / p["q2"], w2 ** 2]),                   # Hl
                ([w4 ** 2 / w3, w4 ** 2], [1.0, w4 / p["q4"], w4 ** 2]))     # Ht
    A = np.zeros((0, 0))
    B = np.zeros((0, 1))
    C = np.zeros((1, 0))
    D = np.ones((1, 1))
    for num, den in sections:              # series: the new section is fed by the old output
        a, b, c, d = sps.tf2ss(num, den)
        n0 = A.shape[0]
        A = np.block([[A, np.zeros((n0, 2))], [b @ C, a]])
        B = np.vstack([B, b @ D])
        C = np.hstack([d @ C, c])
        D = d @ D
    if np.any(D):  # pragma: no cover - the low-pass makes Wd strictly proper
        raise ModelError("Wd realisation has a direct feed-through")
    _, (scale, _perm) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    A = A * scale[None, :] / scale[:, None]
    B, C = B / scale[:, None], C * scale[None, :]
    even = np.sqrt(np.abs(C).max() / np.abs(B).max())    # input and output rows alike
    return A, B * even, C / even


def wd_filter_sections(dt_s: float) -> np.ndarray:
    """Second-order sections (scipy ``sos`` layout) of the discrete Wd filter at sample time
    ``dt_s``: the bilinear transform of :func:`wd_zpk`. The filter of :func:`wd_filter`, and
    of the controllers' comfort cost (:mod:`elevdesign.control.comfort`).

    Parameters
    ----------
    dt_s : float
        Sample time, s.

    Raises
    ------
    ModelError
        If the sample rate is not above twice the band limit f2 (200 Hz).
    """
    fs = 1.0 / dt_s
    if fs <= 2 * WD_PARAMETERS["f2_hz"]:
        raise ModelError(f"sample rate {fs:g} Hz is too low for the Wd weighting; it needs "
                         f"> {2 * WD_PARAMETERS['f2_hz']:g} Hz (use dt_s < "
                         f"{1 / (2 * WD_PARAMETERS['f2_hz']):g} s)")
    return _wd_sos(fs).copy()


def wd_filter(acceleration_m_s2: np.ndarray, dt_s: float) -> np.ndarray:
    """Wd-weighted acceleration (m/s^2) of a signal sampled every ``dt_s`` s.

    The filter starts from rest; the signal is filtered along its last axis.

    Parameters
    ----------
    acceleration_m_s2 : numpy.ndarray
        Acceleration sampled at ``dt_s``, m/s^2 (last axis is time).
    dt_s : float
        Sample time, s.
    """
    return sps.sosfilt(wd_filter_sections(dt_s), np.asarray(acceleration_m_s2, float), axis=-1)


@lru_cache(maxsize=16)
def _wd_sos(fs: float) -> np.ndarray:
    """Second-order sections of the bilinear Wd at sample rate ``fs`` (Hz); cached (a pure
    function of ``fs``), the caller gets a copy."""
    z, p, k = wd_zpk()
    zd, pd, kd = sps.bilinear_zpk(z, p, k, fs)
    sos = sps.zpk2sos(zd, pd, kd)
    sos.flags.writeable = False
    return sos


def peak_to_peak_values(x: np.ndarray) -> np.ndarray:
    """Peak-to-peak values between adjacent half-cycles (ISO 18738-1 style).

    Samples equal to zero take the sign of the sample before them. A signal with
    no zero crossing has no peak-to-peak value (empty array).
    """
    x = np.asarray(x, float)
    sign = np.sign(x)
    nz = np.flatnonzero(sign)
    if nz.size == 0:
        return np.empty(0)
    # carry the last non-zero sign over zero samples (none: the signs as they are)
    filled = sign if nz.size == x.size else \
        sign[nz][np.maximum(np.searchsorted(nz, np.arange(x.size), side="right") - 1, 0)]
    starts = np.concatenate([[0], np.flatnonzero(np.diff(filled)) + 1])
    high = np.maximum.reduceat(x, starts)        # each half-cycle's largest and smallest
    low = np.minimum.reduceat(x, starts)
    peaks = np.where(high >= -low, high, low)
    return np.abs(np.diff(peaks))


def nearest_rank_percentile(values: np.ndarray, percent: float) -> float:
    """The ceil(percent/100 * N)-th smallest value (nan for no values)."""
    v = np.sort(np.asarray(values, float))
    if v.size == 0:
        return float("nan")
    rank = int(np.ceil(percent / 100.0 * v.size))
    return float(v[max(rank, 1) - 1])


@dataclass(frozen=True)
class RideQuality:
    """Ride figures of one floor-acceleration signal.

    All ``*_m_s2`` in m/s^2, ``*_mg`` in milli-g (1 mg = 9.80665e-3 m/s^2).
    """

    signal: str
    weighted_rms_m_s2: float
    max_peak_to_peak_m_s2: float
    a95_peak_to_peak_m_s2: float
    n_peak_to_peak: int

    @property
    def weighted_rms_mg(self) -> float:
        """Wd-weighted RMS, mg."""
        return self.weighted_rms_m_s2 / MG_M_S2

    @property
    def max_peak_to_peak_mg(self) -> float:
        """Largest peak-to-peak, mg."""
        return self.max_peak_to_peak_m_s2 / MG_M_S2

    @property
    def a95_peak_to_peak_mg(self) -> float:
        """A95 peak-to-peak, mg."""
        return self.a95_peak_to_peak_m_s2 / MG_M_S2

    def to_dict(self) -> dict[str, float | int | str]:
        """Fields and the mg conversions."""
        return asdict(self) | {"weighted_rms_mg": self.weighted_rms_mg,
                               "max_peak_to_peak_mg": self.max_peak_to_peak_mg,
                               "a95_peak_to_peak_mg": self.a95_peak_to_peak_mg}


def ride_quality(acceleration_m_s2: np.ndarray, dt_s: float, signal: str = "") -> RideQuality:
    """Wd-weighted RMS, max and A95 peak-to-peak of a floor acceleration.

    Parameters
    ----------
    acceleration_m_s2 : numpy.ndarray
        Unweighted acceleration samples, m/s^2.
    dt_s : float
        Sample interval, s.
    signal : str
        Name recorded in the result.
    """
    weighted = wd_filter(acceleration_m_s2, dt_s)
    pp = peak_to_peak_values(weighted)
    rms = float(np.sqrt(np.mean(weighted ** 2)))
    return RideQuality(signal=signal, weighted_rms_m_s2=rms,
                       max_peak_to_peak_m_s2=float(pp.max()) if pp.size else 0.0,
                       a95_peak_to_peak_m_s2=nearest_rank_percentile(pp, 95) if pp.size else 0.0,
                       n_peak_to_peak=int(pp.size))
