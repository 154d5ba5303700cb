"""Time-domain metrics of simulated signals.

For every output: largest magnitude ``max |y|``, the time it occurs, IAE
``integral |y| dt`` (the paper's "cumulative displacement"), RMS
``sqrt(integral y^2 dt / T)`` and settling time. Integrals use the trapezoidal
rule on the sample grid. **Settling time** is the last time |y| exceeds 5 % of its
own peak (0 for a signal that is zero throughout); for a step response it is measured
about the final value instead (``settle_to``). For acceleration outputs
``max |y|`` is the peak acceleration. Floor accelerations also get ride-quality
figures (:mod:`elevdesign.analysis.ride_quality`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model.signals import signal
from ..sim.results import SimulationResult
from .ride_quality import RideQuality, ride_quality

__all__ = ["SignalMetrics", "signal_metrics", "RunMetrics", "run_metrics", "SETTLING_FRACTION",
           "FLOOR_ACCELERATIONS"]

#: fraction of the peak that defines the settling time
SETTLING_FRACTION = 0.05
#: outputs that get ride-quality figures
FLOOR_ACCELERATIONS = ("acc_floor_x_m_s2", "acc_floor_y_m_s2")


@dataclass(frozen=True)
class SignalMetrics:
    """Metrics of one signal; values in the signal's unit (``unit``), IAE in unit x s."""

    signal: str
    unit: str
    max_abs: float
    time_of_max_s: float
    iae: float
    rms: float
    settling_time_s: float

    def to_dict(self) -> dict[str, float]:
        """Keys carry units, e.g. ``max_abs_m``, ``iae_m_s``, ``rms_m``, ``settling_time_s``."""
        u = self.unit
        return {f"max_abs_{u}": self.max_abs, "time_of_max_s": self.time_of_max_s,
                f"iae_{u}_s": self.iae, f"rms_{u}": self.rms,
                "settling_time_s": self.settling_time_s}


def signal_metrics(time_s: np.ndarray, y: np.ndarray, name: str,
                   settling_fraction: float = SETTLING_FRACTION,
                   settle_to: float | None = None) -> SignalMetrics:
    """Metrics of the samples ``y`` at times ``time_s`` of the signal ``name``.

    ``settle_to`` (default 0) is the value the signal settles to: for a step response
    pass its final value, and the settling time becomes the last time
    ``|y - settle_to|`` exceeds ``settling_fraction`` of its own peak.

    Parameters
    ----------
    time_s : numpy.ndarray
        Time grid, s.
    y : numpy.ndarray
        The signal on ``time_s``, SI.
    name : str
        Signal name (gives the unit).
    settling_fraction : float
        Settled when within this fraction of the peak deviation.
    settle_to : float, optional
        Value to settle to (default: the last value).
    """
    t = np.asarray(time_s, float)
    y = np.asarray(y, float)
    mag = np.abs(y)
    k = int(np.argmax(mag))
    peak = float(mag[k])
    duration = float(t[-1] - t[0])
    iae = float(np.trapezoid(mag, t))
    rms = float(np.sqrt(np.trapezoid(y ** 2, t) / duration)) if duration > 0 else peak
    dev = mag if settle_to is None else np.abs(y - settle_to)
    dev_peak = float(dev.max())
    above = np.flatnonzero(dev > settling_fraction * dev_peak) if dev_peak > 0 else \
        np.empty(0, int)
    settling = float(t[above[-1]] - t[0]) if above.size else 0.0
    return SignalMetrics(signal=name, unit=signal(name).unit, max_abs=peak,
                         time_of_max_s=float(t[k]), iae=iae, rms=rms, settling_time_s=settling)


@dataclass(frozen=True)
class RunMetrics:
    """Every metric of one simulated run (one case, one scenario)."""

    case: str
    scenario: str
    signals: dict[str, SignalMetrics]
    ride: dict[str, RideQuality]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"case": self.case, "scenario": self.scenario,
                "signals": {k: v.to_dict() for k, v in self.signals.items()},
                "ride_quality": {k: v.to_dict() for k, v in self.ride.items()}}


def run_metrics(result: SimulationResult, case: int = 0, scenario: int = 0,
                names: Sequence[str] | None = None) -> RunMetrics:
    """Metrics of every output (or of ``names``) of one run of ``result``.

    Parameters
    ----------
    result : SimulationResult
        A (closed-loop) simulation result.
    case : int
        Index of the case (plant) in the batch.
    scenario : int
        Index of the scenario (excitation) in the batch.
    names : sequence of str, optional
        Outputs to analyse (default every output).
    """
    names = list(result.output_names if names is None else names)
    t = result.time_s
    signals = {n: signal_metrics(t, result.signal(n, case, scenario), n) for n in names}
    dt = float(t[1] - t[0])
    ride = {n: ride_quality(result.signal(n, case, scenario), dt, n)
            for n in FLOOR_ACCELERATIONS if n in result.output_names}
    return RunMetrics(case=result.case_labels[case], scenario=result.scenario_names[scenario],
                      signals=signals, ride=ride)
