"""REPORT.md, placement.csv/json and the A95-vs-force-limit figure of ``elevdesign placement``."""

from __future__ import annotations

import io
import os
from pathlib import Path

from ..atomic_io import write_json_atomic, write_text_atomic
from ..studies.placement import PlacementStudy
from .plotting import plot_placement

__all__ = ["write_placement", "render_placement"]


def _mean(st: object, name: str) -> float:
    return st.spread(name).mean


def render_placement(study: PlacementStudy) -> str:
    """REPORT.md text.

    Parameters
    ----------
    study : PlacementStudy
        The study's result.
    """
    p = study.protocol
    lines = [f"# Actuator placement and count: {study.problem}", "",
             f"From `{study.source}`; {study.wall_time_s:.0f} s on 2 cores. Ride "
             f"`{study.scenario}`, {p.describe()} per load (the ride-evaluation protocol of "
             "`compare`: the same rails and seeds), loads "
             f"{', '.join(f'{v:g}' for v in study.loads_kg)} kg. Every motor acts in "
             f"{' and '.join(study.axes)} at its shoe. Controller: " + _controller_text(study)
             + " Bound: the "
             "comfort bound of each placement (clairvoyant: the rail known in advance; no force "
             "limit), its forces replayed through the simulator.", ""]
    if not p.full_length:
        lines += ["**SHORT PROTOCOL: these are not ride statistics** ([ride_evaluation] "
                  "duration_s >= 30 and realisations >= 2).", ""]
    lines += [f"## {study.controller_label[0].upper()}{study.controller_label[1:]}: mean A95 "
              "x / y [mg] by placement and force limit", "",
              "| placement | shoes | load [kg] | "
              + " | ".join(f"{lim:g} N" for lim in study.force_limits_N)
              + " | peak force used [N] | comfort bound (no limit) | bound's peak force [N] |",
              "|---|---|---|" + "---|" * len(study.force_limits_N) + "---|---|---|"]
    for c in study.configurations:
        b = study.bound(c)
        for k, load in enumerate(study.loads_kg):
            cells = []
            peak = 0.0
            for lim in study.force_limits_N:
                st = study.run(c, lim).statistics[k]
                cells.append(f"{_mean(st, 'a95_x_mg'):.2f} / {_mean(st, 'a95_y_mg'):.2f}")
                peak = max(peak, st.spread("peak_force_N").worst)
            bs = b.statistics[k]
            lines.append(f"| {c} | {', '.join(map(str, b.shoes))} | {load:g} | "
                         + " | ".join(cells) + f" | {peak:.0f} | "
                         f"{_mean(bs, 'a95_x_mg'):.2f} / {_mean(bs, 'a95_y_mg'):.2f} | "
                         f"{bs.spread('peak_force_N').worst:.0f} |")
    lines += ["", "## What more force and more motors buy", ""]
    lines += _findings(study)
    lines += ["", "## Comfort cost against the bound", "",
              f"Mean comfort cost of the {study.controller_label} over its placement's bound "
              "(>= 1: no "
              "controller beats the bound; the bound has no force limit, so it stays a lower "
              "bound at every limit). The bound minimises the comfort *cost* (Wd-weighted "
              "acceleration, stroke and force terms); its A95 is that trajectory's, not a "
              "bound on the A95.", "",
              "| placement | load [kg] | "
              + " | ".join(f"{lim:g} N" for lim in study.force_limits_N) + " |",
              "|---|---|" + "---|" * len(study.force_limits_N)]
    for c in study.configurations:
        b = study.bound(c)
        for k, load in enumerate(study.loads_kg):
            ref = _mean(b.statistics[k], "cost:comfort")
            lines.append(f"| {c} | {load:g} | " + " | ".join(
                f"{_mean(study.run(c, lim).statistics[k], 'cost:comfort') / ref:.2f}"
                for lim in study.force_limits_N) + " |")
    if study.notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in study.notes]
    lines += ["", "Figure: `placement_a95.png`. Numbers: `placement.json`, `placement.csv`.", ""]
    return "\n".join(lines)


def _controller_text(study: PlacementStudy) -> str:
    """One sentence: which controller every placement ran."""
    if study.controller == "comfort_mpc_map":
        return ("the comfort MPC with a rail map (one survey run per hoistway with the motors "
                "off, the map read ahead at the car's position and handed to the Kalman filter; "
                "`[control.rail_map]`), designed for each placement at each weighed load.")
    return ("the comfort MPC (Wd-weighted floor acceleration, Kalman filter from the car's "
            "sensors, `[control.mpc]`'s comfort preset), built for each placement at the "
            "nominal load.")


def _findings(study: PlacementStudy) -> list[str]:
    """The answers, in numbers: the force limit's effect, the best placement, the bound."""
    out = []
    lo, hi = min(study.force_limits_N), max(study.force_limits_N)
    for k, load in enumerate(study.loads_kg):
        changes = []
        for c in study.configurations:
            a = study.run(c, lo).statistics[k]
            b = study.run(c, hi).statistics[k]
            changes.append(max(abs(_mean(b, f) / _mean(a, f) - 1) for f in ("a95_x_mg",
                                                                          "a95_y_mg")))
        best = min(study.configurations, key=lambda c: max(
            _mean(study.run(c, hi).statistics[k], f) for f in ("a95_x_mg", "a95_y_mg")))
        st = study.run(best, hi).statistics[k]
        bound = min(study.configurations, key=lambda c: _mean(study.bound(c).statistics[k],
                                                              "cost:comfort"))
        out.append(f"- {load:g} kg: from {lo:g} to {hi:g} N the {study.controller_label}'s "
                   "mean A95 moves "
                   f"by at most {100 * max(changes):.1f} % in any placement; the best placement "
                   f"at {hi:g} N is `{best}` ({_mean(st, 'a95_x_mg'):.2f} / "
                   f"{_mean(st, 'a95_y_mg'):.2f} mg); the lowest comfort bound is `{bound}`'s.")
    peak = max(st.spread("peak_force_N").worst for r in study.runs for st in r.statistics)
    if peak < lo:
        out.append(f"- The {study.controller_label} never uses more than {peak:.0f} N on this "
                   "ride: the force "
                   "limit does not bind, its cost and what the filter knows of the rail do "
                   "(the bound, which knows the rail, uses up to "
                   f"{max(b.peak_force_N for b in study.bounds):.0f} N).")
    return out


def write_placement(study: PlacementStudy, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write REPORT.md, placement.json, placement.csv and placement_a95.png (atomically).

    Parameters
    ----------
    study : PlacementStudy
        The study's result.
    out_dir : str or path-like
        Output folder (created if missing).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = study.rows()
    buf = io.StringIO()
    buf.write(",".join(rows[0]) + "\n")
    for r in rows:
        buf.write(",".join(v if isinstance(v, str) else f"{v:.10g}" for v in r.values()) + "\n")
    paths = [write_text_atomic(out / "placement.csv", buf.getvalue()),
             write_json_atomic(out / "placement.json", study.to_dict())]
    curves = {load: {ax: {c: (list(study.force_limits_N),
                              [_mean(study.run(c, lim).statistics[k], f"a95_{ax}_mg")
                               for lim in study.force_limits_N])
                          for c in study.configurations} for ax in ("x", "y")}
              for k, load in enumerate(study.loads_kg)}
    bounds = {load: {ax: {c: (_mean(study.bound(c).statistics[k], f"a95_{ax}_mg"),
                              study.bound(c).statistics[k].spread("peak_force_N").worst)
                          for c in study.configurations} for ax in ("x", "y")}
              for k, load in enumerate(study.loads_kg)}
    plot_placement(curves, bounds, out / "placement_a95.png",
                   title=f"{study.problem}: {study.scenario}, ride A95 by actuator placement",
                   protocol=study.protocol.describe(), controller=study.controller_label)
    paths.append(out / "placement_a95.png")
    paths.append(write_text_atomic(out / "REPORT.md", render_placement(study)))
    return paths
