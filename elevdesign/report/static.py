"""Files of the quasi-static load cases: ``STATIC.md``, ``static.json``, ``static_strokes.png``."""

from __future__ import annotations

import os
from pathlib import Path

from ..analysis.static import StaticReport
from ..atomic_io import write_json_atomic, write_text_atomic
from .plotting import plot_static_strokes

__all__ = ["write_static", "render_static", "static_table"]


def static_table(report: StaticReport) -> list[str]:
    """Markdown table: every case at its worst load, with stroke, shoe force and sill motion.

    Parameters
    ----------
    report : StaticReport
        The static cases.

    Returns
    -------
    list of str
        Table lines.
    """
    lim = report.stroke_limit_m
    lines = ["| case | kind | worst load [kg] | largest stroke [mm] | at | share of the limit "
             "| largest shoe force [N] | sill motion x/y/z [mm] |",
             "|---|---|---|---|---|---|---|---|"]
    for case in dict.fromkeys(r.case for r in report.results):
        r = report.worst(case)
        force = max(abs(v) for v in r.shoe_force_N.values())
        sill = "--" if r.sill_motion_m is None else \
            " / ".join(f"{1e3 * v:+.1f}" for v in r.sill_motion_m)
        flag = " **over**" if r.max_stroke_m > lim else ""
        lines.append(f"| {case} | {r.kind} | {r.load_kg:.0f} | {1e3 * r.max_stroke_m:.2f} | "
                     f"{r.worst_shoe} | {r.max_stroke_m / lim:.0%}{flag} | {force:.0f} | {sill} |")
    return lines


def render_static(report: StaticReport) -> str:
    """STATIC.md text.

    Parameters
    ----------
    report : StaticReport
        The static cases.

    Returns
    -------
    str
    """
    lines = [f"# Quasi-static load cases: {report.problem}", "",
             "Static equilibrium of the car hung from its ropes (gravity, the hitch, the shoes' "
             "springs in series with the roller tyres) under each case, at every load it "
             "applies to (an eccentric load at its own load). Stroke = car point minus roller "
             f"(the limit is +/-{1e3 * report.stroke_limit_m:g} mm, shared with the dynamic "
             "stroke); shoe force = ke x stroke = the roller's force on the rail.", ""]
    lines += static_table(report)
    lines += ["", "![static strokes](static_strokes.png)", ""]
    return "\n".join(lines) + "\n"


def write_static(report: StaticReport, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write STATIC.md, static.json and static_strokes.png (each atomically).

    Parameters
    ----------
    report : StaticReport
        The static cases.
    out_dir : str or path-like
        Output folder (created if missing); every file is written atomically.

    Returns
    -------
    list of Path
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "static.json", report.to_dict())
    write_text_atomic(out / "STATIC.md", render_static(report))
    worst = {case: {k: 1e3 * v for k, v in report.worst(case).stroke_m.items()}
             for case in dict.fromkeys(r.case for r in report.results)}
    plot_static_strokes(worst, 1e3 * report.stroke_limit_m, out / "static_strokes.png",
                        title=f"{report.problem}: static stroke of each case at its worst load")
    return [out / "STATIC.md", out / "static.json", out / "static_strokes.png"]
