"""The jobs the CLI runs, as plain functions returning typed results.

Each CLI command is one call here plus writing what it returns, so everything
the ``elevdesign`` command does can be done from a notebook.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .atomic_io import write_json_atomic
from .errors import ModelError
from .excitation import excitation_for
from .metrics import RunMetrics, run_metrics
from .modal import Mode, modal_analysis
from .plant import build_plant
from .plotting import Trace, plot_six_panel
from .problem import Problem
from .reproduce import ReproduceReport, reproduce_study
from .reproduce_report import write_reproduction
from .results import SimulationResult
from .simulator import simulate

__all__ = ["ModesReport", "modes_report", "ScenarioRun", "run_scenario", "write_scenario_run",
           "resolve_load", "reproduce"]

#: loads above the rated load are allowed up to this factor (static overload tests use 1.25)
OVERLOAD_FACTOR = 1.25


def resolve_load(problem: Problem, load_kg: float | None) -> float:
    """The load to use: ``load_kg`` if given (checked), else the problem's nominal load."""
    if load_kg is None:
        return problem.load.nominal_kg
    limit = OVERLOAD_FACTOR * problem.load.rated_kg
    if not (0.0 <= load_kg <= limit):
        raise ModelError(f"--load {load_kg!r}: allowed 0 <= load <= {limit:g} kg "
                         f"({OVERLOAD_FACTOR:g} x the rated load {problem.load.rated_kg:g} kg "
                         f"of {problem.source})")
    return float(load_kg)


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
    """Modal analysis of the car of ``problem`` at ``load_kg`` (default nominal)."""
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


def run_scenario(problem: Problem, scenario: str, load_kg: float | None = None) -> ScenarioRun:
    """Simulate the passive car under one named scenario and compute its metrics."""
    load = resolve_load(problem, load_kg)
    excitation = excitation_for(problem, scenario)
    result = simulate(build_plant(problem, load), excitation)
    return ScenarioRun(problem=problem.name, scenario=scenario, load_kg=load, result=result,
                       metrics=run_metrics(result))


def write_scenario_run(run: ScenarioRun, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``timeseries.csv``, ``metrics.json`` and ``response.png`` into ``out_dir``.

    Every file is written atomically; returns the paths.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path, json_path, png_path = out / "timeseries.csv", out / "metrics.json", out / "response.png"
    run.result.to_csv(csv_path, names=list(run.result.input_names) + list(run.result.output_names))
    write_json_atomic(json_path, run.metrics_dict())
    plot_six_panel([Trace(run.result, "passive")], png_path,
                   title=f"{run.problem}: scenario '{run.scenario}', load {run.load_kg:g} kg")
    return [csv_path, json_path, png_path]


def reproduce(problem: Problem, out_dir: str | os.PathLike[str]) -> tuple[ReproduceReport, list[Path]]:
    """Run the paper's study on ``problem`` and write its figures, REPORT.md and report.json."""
    return write_reproduction(reproduce_study(problem), out_dir)
