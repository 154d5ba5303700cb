"""The single-run jobs: the modes of the car, and one passive scenario with its metrics.

``elevdesign modes`` and ``elevdesign simulate`` are one call here plus writing what it
returns (:mod:`elevdesign.report.scenario`), so both can be done from a notebook.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..analysis.metrics import RunMetrics, run_metrics
from ..analysis.modal import Mode, modal_analysis
from ..model.plant import build_plant
from ..problem.specs import Problem, resolve_load
from ..sim.excitation import excitation_for
from ..sim.results import SimulationResult
from ..sim.simulator import simulate

__all__ = ["ModesReport", "modes_report", "ScenarioRun", "run_scenario"]

@dataclass(frozen=True)
class ModesReport:
    """Modes of the car at one load."""

    problem: str
    load_kg: float
    modes: list[Mode]

    def to_dict(self) -> dict[str, Any]:
        """``{"modes": [...]}`` sorted by frequency (the ``modes --json`` format)."""
        return {"modes": [m.to_dict() for m in self.modes]}

    def to_text(self) -> str:
        """A table for people."""
        lines = [f"modes of '{self.problem}' at load {self.load_kg:g} kg",
                 f"{'#':>3} {'frequency [Hz]':>15} {'damping ratio [-]':>18} "
                 f"{'dominant':>10} {'energy share [-]':>17}"]
        for k, m in enumerate(self.modes, 1):
            lines.append(f"{k:>3} {m.frequency_hz:>15.4f} {m.damping_ratio:>18.4f} "
                         f"{m.dominant:>10} {m.energy_share:>17.2f}")
        return "\n".join(lines)


def modes_report(problem: Problem, load_kg: float | None = None) -> ModesReport:
    """Modal analysis of the car of ``problem`` at ``load_kg`` (default nominal).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    load_kg : float, optional
        Passenger load, kg (default ``load.nominal_kg``).
    """
    load = resolve_load(problem, load_kg)
    return ModesReport(problem=problem.name, load_kg=load,
                       modes=modal_analysis(build_plant(problem, load)))


@dataclass(frozen=True)
class ScenarioRun:
    """One passive simulation of a scenario with its metrics."""

    problem: str
    scenario: str
    load_kg: float
    result: SimulationResult
    metrics: RunMetrics

    def metrics_dict(self) -> dict[str, Any]:
        """Metrics as written to ``metrics.json``."""
        return {"problem": self.problem, "scenario": self.scenario, "load_kg": self.load_kg,
                **self.metrics.to_dict()}


def run_scenario(problem: Problem, scenario: str, load_kg: float | None = None,
                 max_memory_bytes: float | None = None) -> ScenarioRun:
    """Simulate the passive car under one named scenario and compute its metrics.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    scenario : str
        Scenario name in the problem file.
    load_kg : float, optional
        Passenger load, kg (default ``load.nominal_kg``).
    max_memory_bytes : float, optional
        Refuse before allocating if the simulation would need more (default: half of the
        memory available).
    """
    load = resolve_load(problem, load_kg)
    excitation = excitation_for(problem, scenario)
    result = simulate(build_plant(problem, load, body_loads=excitation.has_body_loads),
                      excitation, max_memory_bytes=max_memory_bytes)
    return ScenarioRun(problem=problem.name, scenario=scenario, load_kg=load, result=result,
                       metrics=run_metrics(result))
