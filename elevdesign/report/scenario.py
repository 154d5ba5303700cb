"""Files of one passive scenario run: ``timeseries.csv``, ``metrics.json``, ``response.png``
and ``REPORT.md``."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from ..atomic_io import write_json_atomic, write_text_atomic
from ..studies.single_runs import ScenarioRun
from .plotting import Trace, plot_six_panel

__all__ = ["write_scenario_run", "render_scenario_report"]

#: (SI unit of a metric key, the unit shown, factor)
_SHOWN = {"m": ("mm", 1e3), "rad": ("mrad", 1e3), "m_s": ("mm/s", 1e3), "m_s2": ("m/s^2", 1.0)}


def _unit_of(signal_name: str) -> str:
    for unit in ("m_s2", "m_s", "rad", "m"):
        if signal_name.endswith("_" + unit):
            return unit
    return ""


def render_scenario_report(run: ScenarioRun) -> str:
    """REPORT.md text of one scenario run: ride quality at the floor and every output's peak,
    IAE, RMS and settling time, in the units the figures use.

    Parameters
    ----------
    run : ScenarioRun
        The run.
    """
    t = run.result.time_s
    lines = [f"# Scenario '{run.scenario}' on {run.problem}: the passive car",
             "",
             f"Passenger load {run.load_kg:g} kg; rollers: {run.roller_model}; "
             f"{t[-1] - t[0]:g} s at {1.0 / float(t[1] - t[0]):g} Hz output rate "
             f"({t.size} samples). One run of this scenario: for a random-rail ride it is one "
             "rail realisation, not the ride protocol's statistic over several (that is what "
             "`elevdesign compare` and `design` report).",
             ""]
    lines += [f"Note: {n}" for n in run.notes] + ([""] if run.notes else [])
    ride = run.metrics.ride
    if ride:
        lines += ["## Ride quality at the floor (ISO 2631-1 Wd weighting)", "",
                  "| signal | weighted RMS [mg] | A95 peak-to-peak [mg] | max peak-to-peak [mg] "
                  "| peak-to-peak counted [-] |", "|---|---|---|---|---|"]
        for name, q in ride.items():
            d = q.to_dict()
            lines.append(f"| {name} | {d['weighted_rms_mg']:.3f} | "
                         f"{d['a95_peak_to_peak_mg']:.3f} | {d['max_peak_to_peak_mg']:.3f} | "
                         f"{d['n_peak_to_peak']} |")
        lines.append("")
    lines += ["## Responses", "",
              "| signal | max abs | unit | at [s] | IAE [unit s] | RMS | settling time [s] |",
              "|---|---|---|---|---|---|---|"]
    for name, m in run.metrics.signals.items():
        shown, factor = _SHOWN.get(_unit_of(name), ("", 1.0))
        lines.append(f"| {name} | {m.max_abs * factor:.4g} | {shown} | {m.time_of_max_s:.3f} | "
                     f"{m.iae * factor:.4g} | {m.rms * factor:.4g} | {m.settling_time_s:.3f} |")
    lines += ["", "## Files", "",
              "- `response.png`: rail excitation, yaw, tilt, pitch and car displacement x, y "
              "against time (the paper's Fig. 4 layout)",
              "- `timeseries.csv`: every sample of the inputs and outputs (SI units in the "
              "column names)",
              "- `metrics.json`: the numbers above, SI", ""]
    return "\n".join(lines)


def write_scenario_run(run: ScenarioRun, out_dir: str | os.PathLike[str],
                       columns: Sequence[str] | None = None) -> list[Path]:
    """Write ``timeseries.csv``, ``metrics.json``, ``response.png`` and ``REPORT.md`` into
    ``out_dir``.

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
    md_path = write_text_atomic(out / "REPORT.md", render_scenario_report(run))
    return [csv_path, json_path, png_path, md_path]
