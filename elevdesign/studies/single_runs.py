"""The single-run jobs: the modes of the car, and one passive scenario with its metrics.

``elevdesign modes`` and ``elevdesign simulate`` are one call here plus writing what it
returns (:mod:`elevdesign.report.scenario`), so both can be done from a notebook.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..analysis.metrics import RunMetrics, run_metrics
from ..analysis.modal import Mode, modal_analysis
from ..model.car_model import OUTPUT_NAMES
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
    roller_model: str = "inertial"

    def to_dict(self) -> dict[str, Any]:
        """``{"modes": [...]}`` sorted by frequency (the ``modes --json`` format)."""
        return {"modes": [m.to_dict() for m in self.modes]}

    def to_text(self) -> str:
        """A table for people."""
        rollers = "" if self.roller_model == "inertial" else \
            " (quasi-static rollers: a roller's own mode is first order, damping 1)"
        lines = [f"modes of '{self.problem}' at load {self.load_kg:g} kg{rollers}",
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
    plant = build_plant(problem, load, quasi_static_ok=True)
    return ModesReport(problem=problem.name, load_kg=load, modes=modal_analysis(plant),
                       roller_model=plant.rollers)


@dataclass(frozen=True)
class ScenarioRun:
    """One passive simulation of a scenario with its metrics."""

    problem: str
    scenario: str
    load_kg: float
    result: SimulationResult
    metrics: RunMetrics
    notes: tuple[str, ...] = ()
    roller_model: str = "inertial"

    def metrics_dict(self) -> dict[str, Any]:
        """Metrics as written to ``metrics.json``."""
        return {"problem": self.problem, "scenario": self.scenario, "load_kg": self.load_kg,
                "roller_model": self.roller_model, "notes": list(self.notes),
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
    plant = build_plant(problem, load, body_loads=excitation.has_body_loads,
                        quasi_static_ok=True)
    result = simulate(plant, excitation, max_memory_bytes=max_memory_bytes)
    left_out = tuple(o for o in OUTPUT_NAMES if o not in plant.output_names)
    notes = () if not left_out else (
        f"quasi-static rollers on damped tyres: {', '.join(left_out)} follow the rail's "
        "velocity directly and are not computed (see docs/MODEL.md)",)
    return ScenarioRun(problem=problem.name, scenario=scenario, load_kg=load, result=result,
                       metrics=run_metrics(result), notes=notes,
                       roller_model=plant.rollers)
