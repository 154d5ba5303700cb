"""Files of one passive scenario run: ``timeseries.csv``, ``metrics.json``, ``response.png``."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from ..atomic_io import write_json_atomic
from ..studies.single_runs import ScenarioRun
from .plotting import Trace, plot_six_panel

__all__ = ["write_scenario_run"]


def write_scenario_run(run: ScenarioRun, out_dir: str | os.PathLike[str],
                       columns: Sequence[str] | None = None) -> list[Path]:
    """Write ``timeseries.csv``, ``metrics.json`` and ``response.png`` into ``out_dir``.

    Every file is written atomically; returns the paths.

    Parameters
    ----------
    run : ScenarioRun
        The run to write.
    out_dir : str or path-like
        Output folder (created if missing); every file is written atomically.
    columns : sequence of str, optional
        Signals of ``timeseries.csv`` after the time (default: every input and output).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path, json_path, png_path = out / "timeseries.csv", out / "metrics.json", out / "response.png"
    names = (list(run.result.input_names) + list(run.result.output_names)
             if columns is None else list(columns))
    run.result.to_csv(csv_path, names=names)
    write_json_atomic(json_path, run.metrics_dict())
    plot_six_panel([Trace(run.result, "passive")], png_path,
                   title=f"{run.problem}: scenario '{run.scenario}', load {run.load_kg:g} kg")
    return [csv_path, json_path, png_path]
