"""Effort of the active shoe: motor force, saturation, energy, power, and shoe strokes.

The motor acts between car point and roller, so the mechanical power it delivers is
``P = f * delta_rate`` (delta = car point minus roller). Energy *in* is the integral
of the positive part of P (the motor drives the system), energy *out* of the negative
part (the motor absorbs, as a damper or a generator would). Time in saturation is
the time the controller asked for more than the force limit.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..model.car_model import AXES, SHOES
from ..model.signals import SIGNALS, at_shoe
from ..sim.results import SimulationResult

__all__ = ["MotorEffort", "EffortMetrics", "effort_metrics"]


@dataclass(frozen=True)
class MotorEffort:
    """Effort of one motor (one axis of the active shoe)."""

    motor: str
    peak_force_N: float
    rms_force_N: float
    time_in_saturation_s: float
    energy_in_J: float
    energy_out_J: float
    peak_power_W: float


@dataclass(frozen=True)
class EffortMetrics:
    """Motor effort and the peak stroke at every shoe and axis."""

    motors: dict[str, MotorEffort]
    peak_stroke_m: dict[str, float]
    stroke_limit_m: float

    @property
    def stroke_exceeded(self) -> bool:
        """True if any shoe's |delta| passed the stroke limit."""
        return any(v > self.stroke_limit_m for v in self.peak_stroke_m.values())

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {"motors": {k: asdict(v) for k, v in self.motors.items()},
                "peak_stroke_m": dict(self.peak_stroke_m), "stroke_limit_m": self.stroke_limit_m,
                "stroke_exceeded": self.stroke_exceeded}


def effort_metrics(result: SimulationResult, force_limit_N: float, stroke_limit_m: float,
                   case: int = 0, scenario: int = 0) -> EffortMetrics:
    """Effort of every motor in a closed-loop ``result`` (or none for a passive one).

    Needs the outputs ``motor_force_*_N`` and ``command_*_N`` (closed loop) and
    ``delta_rate_*`` at the motor's shoe; strokes use every ``delta_*_m`` present.

    Parameters
    ----------
    result : SimulationResult
        A (closed-loop) simulation result.
    force_limit_N : float
        Largest force magnitude of a motor, N.
    stroke_limit_m : float
        Usable stroke, m.
    case : int
        Index of the case (plant) in the batch.
    scenario : int
        Index of the scenario (excitation) in the batch.
    """
    t = result.time_s
    dt = float(t[1] - t[0])
    motors = {}
    for name in result.output_names:
        sig = SIGNALS.get(name)
        if sig is None or sig.kind != "motor_force":
            continue
        loc = sig.location  # e.g. "x1"
        f = result.signal(name, case, scenario)
        cmd = result.signal(at_shoe("command", sig.axis, sig.shoe).name, case, scenario)
        rate = result.signal(f"delta_rate_{loc}_m_s", case, scenario)
        power = f * rate
        motors[loc] = MotorEffort(
            motor=loc, peak_force_N=float(np.abs(f).max()),
            rms_force_N=float(np.sqrt(np.trapezoid(f ** 2, t) / (t[-1] - t[0]))),
            time_in_saturation_s=float(np.count_nonzero(np.abs(cmd) > force_limit_N) * dt),
            energy_in_J=float(np.trapezoid(np.clip(power, 0, None), t)),
            energy_out_J=float(np.trapezoid(np.clip(-power, 0, None), t)),
            peak_power_W=float(np.abs(power).max()))
    strokes = {f"{ax}{i}": float(np.abs(result.signal(f"delta_{ax}{i}_m", case, scenario)).max())
               for ax in AXES for i in SHOES if f"delta_{ax}{i}_m" in result.output_names}
    return EffortMetrics(motors=motors, peak_stroke_m=strokes, stroke_limit_m=stroke_limit_m)
