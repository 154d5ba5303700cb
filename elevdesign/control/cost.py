"""The one cost every controller is judged by (MPC, its clairvoyant bound, the comparison).

For a run sampled every ``dt`` (the simulation step)::

    J = dt * sum_k [ sum_j w_j y_j[k]^2 + r * sum_i f_i[k]^2 + p * s[k] ]
    s[k] = max(0, max_i |delta_i[k]| - stroke_limit)

with ``y_j`` the weighted outputs (floor accelerations, car displacements ...; a name
``wd_<output>`` is ``<output>`` through the ride metric's Wd filter, from rest:
:mod:`elevdesign.control.comfort`), ``f_i`` the
force commands actually applied (after the limit) and ``delta_i`` the relative car-to-roller
travel at every shoe and axis. It is the MPC's stage cost integrated over the run; the MPC
minimises it over its horizon, the clairvoyant bound over the whole run.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..analysis.ride_quality import wd_filter
from ..errors import ModelError
from ..model.car_model import AXES, SHOES
from ..model.signals import signal
from ..sim.results import SimulationResult
from .comfort import unweighted

__all__ = ["ControlCost", "CostBreakdown", "STROKE_SIGNALS"]

#: relative travel at every shoe and axis (the soft stroke limit applies to each)
STROKE_SIGNALS = tuple(f"delta_{ax}{i}_m" for ax in AXES for i in SHOES)


@dataclass(frozen=True)
class CostBreakdown:
    """A run's cost and its parts (same units as :attr:`total`)."""

    total: float
    outputs: float
    force: float
    stroke: float

    def to_dict(self) -> dict[str, float]:
        """JSON-ready dict."""
        return {"total": self.total, "outputs": self.outputs, "force": self.force,
                "stroke": self.stroke}


@dataclass(frozen=True)
class ControlCost:
    """Weights of the control cost.

    Attributes
    ----------
    output_weights : mapping of str to float
        ``w_j`` per output name, per (unit of the output)^2 per s.
    force_weight : float
        ``r``, per N^2 per s.
    stroke_limit_m : float
        Soft limit on every shoe's ``|delta|``, m.
    stroke_penalty : float
        ``p``, per metre of excess per s (an exact L1 penalty).
    """

    output_weights: Mapping[str, float] = field(default_factory=dict)
    force_weight: float = 1e-4
    stroke_limit_m: float = 0.01
    stroke_penalty: float = 1e4

    def __post_init__(self) -> None:
        bad = {k: v for k, v in self.output_weights.items() if not (np.isfinite(v) and v >= 0)}
        if bad or not (np.isfinite(self.force_weight) and self.force_weight >= 0):
            raise ModelError(f"cost weights must be finite and >= 0; got {bad or self.force_weight}")

    @property
    def output_names(self) -> tuple[str, ...]:
        """Weighted outputs, in a fixed order."""
        return tuple(self.output_weights)

    def evaluate(self, result: SimulationResult, case: int = 0, scenario: int = 0
                 ) -> CostBreakdown:
        """The cost of one run of a (closed-loop) simulation.

        ``result`` must hold the weighted outputs and every ``delta_*`` signal; the forces
        are its force inputs (the applied, limited commands).

        Parameters
        ----------
        result : SimulationResult
            A (closed-loop) simulation result.
        case : int
            Index of the case (plant) in the batch.
        scenario : int
            Index of the scenario (excitation) in the batch.
        """
        dt = float(result.time_s[1] - result.time_s[0])
        y = sum(w * self._output(result, n, case, scenario, dt) ** 2
                for n, w in self.output_weights.items())
        forces = [n for n in result.input_names if signal(n).kind == "force"]
        f2 = sum(result.signal(n, case, scenario) ** 2 for n in forces) if forces else 0.0
        stroke = np.max([np.abs(result.signal(n, case, scenario)) for n in STROKE_SIGNALS], axis=0)
        excess = np.maximum(stroke - self.stroke_limit_m, 0.0)
        parts = (dt * float(np.sum(y)), dt * self.force_weight * float(np.sum(f2)),
                 dt * self.stroke_penalty * float(np.sum(excess)))
        return CostBreakdown(total=sum(parts), outputs=parts[0], force=parts[1], stroke=parts[2])

    @staticmethod
    def _output(result: SimulationResult, name: str, case: int, scenario: int, dt: float
                ) -> np.ndarray:
        """A weighted output of a run: the signal, or (``wd_*``) its Wd-weighted version."""
        base = unweighted(name)
        if base is None:
            return result.signal(name, case, scenario)
        return wd_filter(result.signal(base, case, scenario), dt)

    @property
    def simulated_outputs(self) -> tuple[str, ...]:
        """The outputs a simulation must record to evaluate this cost (``wd_*`` outputs
        are computed from the output they weight)."""
        return tuple(dict.fromkeys(unweighted(n) or n for n in self.output_weights))
