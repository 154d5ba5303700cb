"""The ``elevdesign montecarlo`` job: run (or resume) the study, then its statistics.

:func:`montecarlo_study` is what the command does, callable from a notebook; the report
(REPORT.md, summary.json, samples.parquet, figures) is written by
:mod:`elevdesign.report.montecarlo` from the :class:`MonteCarloReport` it returns.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ModelError
from ..model.car_model import AXES
from ..problem.specs import Problem
from .evaluate import metric_columns
from .population import FACTOR_COLUMNS
from .runner import MonteCarloRun, ProgressSink, run_montecarlo
from .statistics import MonteCarloSummary, summarize

__all__ = ["MonteCarloReport", "montecarlo_study", "summarize_run", "SENSITIVITY_METRICS"]

#: the figures whose sensitivity to every factor is reported
SENSITIVITY_METRICS = ("a95_x_mg", "a95_y_mg", "peak_stroke_m")


@dataclass(frozen=True)
class MonteCarloReport:
    """A finished study and its statistics.

    Attributes
    ----------
    problem : str
        Problem name.
    source : str
        Problem file.
    controller : str
        Controller simulated.
    run : MonteCarloRun
        The samples and how they were computed.
    summary : MonteCarloSummary
        Statistics with confidence intervals.
    comfort_threshold_mg : float
        A95 threshold per axis, mg.
    stroke_limit_m : float
        Stroke limit, m.
    """

    problem: str
    source: str
    controller: str
    run: MonteCarloRun
    summary: MonteCarloSummary
    comfort_threshold_mg: float
    stroke_limit_m: float

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict (the statistics; the samples are in samples.parquet)."""
        r = self.run
        return {"problem": self.problem, "source": self.source, "controller": self.controller,
                "identity": r.identity.to_dict(), "engine": r.engine, "dashboard": r.dashboard,
                "computed_chunks": r.computed_chunks, "resumed_chunks": r.resumed_chunks,
                "wall_time_s": r.wall_time_s, "comfort_threshold_mg": self.comfort_threshold_mg,
                "stroke_limit_m": self.stroke_limit_m, "summary": self.summary.to_dict()}


def summarize_run(problem: Problem, run: MonteCarloRun) -> MonteCarloSummary:
    """The statistics of a study's samples (figures, exceedances, sensitivities).

    Parameters
    ----------
    problem : Problem
        The study (thresholds, confidence, bootstrap settings).
    run : MonteCarloRun
        The samples.
    """
    mc = problem.montecarlo
    thr = mc.comfort_threshold_mg
    limit = problem.actuator.stroke_limit_m
    metrics = metric_columns(problem, run.identity.controller)
    limits = [(f"A95 {ax} above {thr:g} mg", f"a95_{ax}_mg", thr) for ax in AXES]
    limits.append((f"A95 above {thr:g} mg in x or y", "max:a95_x_mg,a95_y_mg", thr))
    limits.append((f"peak stroke beyond the {limit * 1e3:g} mm limit", "peak_stroke_m", limit))
    if "saturated_fraction" in metrics:
        limits.append(("motor saturated at least once", "saturated_fraction", 0.0))
    return summarize(run.columns, metrics, limits, FACTOR_COLUMNS, SENSITIVITY_METRICS,
                     mc.confidence, mc.bootstrap_resamples, run.identity.seed)


def montecarlo_study(problem: Problem, out: str | Path, *, samples: int | None = None,
                     controller: str = "passive", seed: int | None = None, workers: int = 2,
                     scheduler: str | None = None, resume: bool = False,
                     progress: ProgressSink | None = None,
                     command_line: Sequence[str] = (),
                     max_time_s: float | None = None) -> MonteCarloReport:
    """Run (or resume) a Monte Carlo study and compute its statistics.

    Parameters
    ----------
    problem : Problem
        The study; ``[montecarlo]`` sets the population, ride length and chunking.
    out : path-like
        Study folder.
    samples : int, optional
        Number of samples (default ``montecarlo.samples``).
    controller : str
        ``"passive"``, ``"pd"`` or ``"skyhook"``.
    seed : int, optional
        Study seed (default ``montecarlo.seed``).
    workers : int
        Processes of the embedded Dask ``LocalCluster`` (0: this process).
    scheduler : str, optional
        Address of an existing Dask scheduler.
    resume : bool
        Continue the study in ``out``.
    progress : callable, optional
        ``progress(done, total, message)``.
    command_line : sequence of str
        Recorded in the manifest.
    max_time_s : float, optional
        Refuse a study whose run-time estimate exceeds this, s.

    Returns
    -------
    MonteCarloReport
    """
    run = run_montecarlo(problem, out, samples=samples, controller=controller, seed=seed,
                         workers=workers, scheduler=scheduler, resume=resume, progress=progress,
                         command_line=command_line, max_time_s=max_time_s)
    for name, col in run.columns.items():
        if col.dtype.kind == "f" and not np.all(np.isfinite(col)):
            bad = int(run.columns["sample"][np.flatnonzero(~np.isfinite(col))[0]])
            raise ModelError(f"Monte Carlo: column {name} is not finite for sample {bad}")
    return MonteCarloReport(problem=problem.name, source=problem.source, controller=controller,
                            run=run, summary=summarize_run(problem, run),
                            comfort_threshold_mg=problem.montecarlo.comfort_threshold_mg,
                            stroke_limit_m=problem.actuator.stroke_limit_m)
