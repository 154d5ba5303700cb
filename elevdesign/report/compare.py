"""REPORT.md, comparison.csv/json and the figures of ``elevdesign compare``."""

from __future__ import annotations

import os
from pathlib import Path

from ..atomic_io import write_text_atomic
from ..studies.compare import CONTROLLERS, MAIN_MPC, Comparison
from .plotting import Trace, plot_controller_traces, plot_cost_ratios, plot_floor_acceleration

__all__ = ["write_comparison", "render_comparison"]

#: controllers drawn in the time-trace figures
_TRACED = ("passive", "pd", "skyhook", "lqr", MAIN_MPC, "clairvoyant")


def _keys(cmp: Comparison, scenario: str) -> list[str]:
    """Result keys present for a scenario, in table order (preview results carry ':scenario')."""
    keys = []
    for k in CONTROLLERS:
        if k == "mpc_kf_preview":
            if f"mpc_kf_preview:{scenario}" in cmp.results:
                keys.append(k)
        elif k in cmp.results:
            keys.append(k)
    return keys


def _ratio_table(cmp: Comparison) -> list[str]:
    cols = [(s, load) for s in cmp.scenarios for load in cmp.loads_kg]
    lines = ["| controller | " + " | ".join(f"{s} @ {load:g} kg" for s, load in cols) + " |",
             "|---|" + "---|" * len(cols)]
    for key, label in CONTROLLERS.items():
        cells, any_row = [], False
        for s, load in cols:
            try:
                cells.append(f"{cmp.row(key, s, load).cost_ratio_to_bound:.2f}")
                any_row = True
            except KeyError:
                cells.append("--")
        if any_row:
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def _detail_table(cmp: Comparison, scenario: str) -> list[str]:
    lines = ["| controller | load [kg] | cost | / bound | max x [mm] | max y [mm] | "
             "IAE x [mm s] | IAE y [mm s] | peak floor acc x / y [m/s^2] | "
             "A95 p-p x / y [mg] | peak force [N] | energy in [J] | peak stroke [mm] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for key in CONTROLLERS:
        for load in cmp.loads_kg:
            try:
                r = cmp.row(key, scenario, load)
            except KeyError:
                continue
            lines.append(
                f"| {CONTROLLERS[key]} | {load:g} | {r.cost:.4g} | {r.cost_ratio_to_bound:.2f} | "
                f"{r.max_x_m * 1e3:.3f} | {r.max_y_m * 1e3:.3f} | {r.iae_x_m_s * 1e3:.3f} | "
                f"{r.iae_y_m_s * 1e3:.3f} | {r.peak_floor_acc_x_m_s2:.3f} / "
                f"{r.peak_floor_acc_y_m_s2:.3f} | {r.a95_pp_floor_acc_x_mg:.2f} / "
                f"{r.a95_pp_floor_acc_y_mg:.2f} | {r.peak_force_N:.0f} | {r.energy_in_J:.3f} | "
                f"{r.peak_stroke_m * 1e3:.2f} |")
    return lines


def _mean_ratio(cmp: Comparison, a: str, b: str, scenarios: list[str]) -> str:
    vals = []
    for s in scenarios:
        for load in cmp.loads_kg:
            try:
                vals.append(cmp.row(a, s, load).cost / cmp.row(b, s, load).cost)
            except KeyError:
                continue
    if not vals:
        return "not run"
    return (f"cost ratio {min(vals):.3f}-{max(vals):.3f} "
            f"({100 * (sum(vals) / len(vals) - 1):+.1f} % on average over {len(vals)} runs)")


def render_comparison(cmp: Comparison) -> str:
    """REPORT.md text.

    Parameters
    ----------
    cmp : Comparison
        The comparison's result.
    """
    w = cmp.cost.output_weights
    lines = [f"# Controller comparison: {cmp.problem}", "",
             f"From `{cmp.source}`; {cmp.wall_time_s:.0f} s on this machine. Every controller "
             f"drives the same {cmp.force_limit_N:g} N two-axis motor (limit, lag and sample "
             "time from [actuator]) on runs of "
             f"{cmp.duration_s:g} s at loads {', '.join(f'{v:g}' for v in cmp.loads_kg)} kg. "
             f"LQR, MPC and its Kalman filter are built at the nominal load "
             f"({cmp.model_load_kg:g} kg) and tested over the envelope.", "",
             "Cost of a run (the MPC's own stage cost integrated over the run):", "",
             "    J = integral of [ " + " + ".join(f"{v:g} {k}^2" for k, v in w.items())
             + f" + {cmp.cost.force_weight:g} |f|^2 + {cmp.cost.stroke_penalty:g} * stroke "
             f"excess beyond {cmp.cost.stroke_limit_m * 1e3:g} mm ] dt", "",
             "The **clairvoyant bound** minimises the same J with the whole rail input known in "
             "advance (one QP per scenario and load, on the true plant, forces held over each "
             "controller sample and within the limit): no causal controller can do better, so "
             "`cost / bound` is what each one leaves on the table (1 = physically best).", "",
             "## Acceptance statements", ""]
    for c in cmp.checks:
        lines.append(f"- **{'PASS' if c.passed else 'FAIL'}** {c.statement}: {c.detail}")
    lines += ["", "## Cost / clairvoyant bound", "", *_ratio_table(cmp), "",
              "![cost ratios](cost_ratio.png)", ""]
    full = [s for s in cmp.scenarios]
    rides = [s for s in cmp.scenarios if f"mpc_kf_preview:{s}" in cmp.results]
    lines += ["## What estimation, the rail model and preview are worth", "",
              f"- Kalman filter from the car's sensors (accelerometers and gap sensors at every "
              f"shoe) instead of the full state, both without a rail model: "
              f"{_mean_ratio(cmp, 'mpc_kf_no_disturbance', 'mpc_full_state', full)}.",
              f"- Adding the rail-offset model to the filter (the paper's disturbance "
              f"compensation, generalised to every shoe): "
              f"{_mean_ratio(cmp, 'mpc_kf', 'mpc_kf_no_disturbance', full)}.",
              f"- MPC + filter + rail model against the full-state MPC: "
              f"{_mean_ratio(cmp, 'mpc_kf', 'mpc_full_state', full)}."]
    if rides:
        lines.append(f"- Preview of the bottom shoes' rail from the top shoes (rides "
                     f"{', '.join(rides)}): {_mean_ratio(cmp, 'mpc_kf_preview', 'mpc_kf', rides)}.")
    lines += ["", "Ratios below 1 mean the first controller is better.", ""]
    lines += ["## Per-step solve time of the MPC", "",
              "| controller | steps | median [ms] | p99 [ms] | max [ms] | setup [ms] | "
              "solver failures |", "|---|---|---|---|---|---|---|"]
    for key, t in cmp.timing.items():
        base = key.split(":")[0]
        label = CONTROLLERS.get(base, key) + (f" ({key.split(':')[1]})" if ":" in key else "")
        lines.append(f"| {label} | {t['steps']} | {t['median_s'] * 1e3:.3f} | "
                     f"{t['p99_s'] * 1e3:.3f} | {t['max_s'] * 1e3:.3f} | {t['setup_s'] * 1e3:.1f} | "
                     f"{t['failures']} |")
    lines += ["", "Solve time is the QP alone (including CasADi's call overhead), measured "
              "around every call in the closed-loop runs; setup (matrices, Riccati, solver "
              "construction) is separate. A failed step falls back to the previous plan's "
              "next move (or zero) and is counted.", ""]
    lines += ["## Clairvoyant QPs", "",
              "| scenario | load [kg] | bound | Clarabel status | iterations | variables | "
              "solve [s] | peak force [N] |", "|---|---|---|---|---|---|---|---|"]
    for (s, load), b in cmp.bounds.items():
        lines.append(f"| {s} | {load:g} | {b.cost:.4g} | {b.status} | {b.iterations} | "
                     f"{b.n_variables} | {b.solve_time_s:.1f} | "
                     f"{abs(b.forces_N).max():.0f} |")
    lines += ["", f"Each optimal force trajectory, replayed through the closed-loop simulator, "
              f"reproduces the QP's cost to {cmp.replay_mismatch:.1e} relative.", ""]
    for s in cmp.scenarios:
        lines += [f"## {s}", "", *_detail_table(cmp, s), "", f"![{s}](traces_{s}.png)", ""]
        if s in rides:
            lines += [f"![{s} floor acceleration](floor_acc_{s}.png)", ""]
    return "\n".join(lines) + "\n"


def _traces(cmp: Comparison, scenario: str, load: float, keys: tuple[str, ...]) -> list[Trace]:
    out = []
    for key in keys:
        name = f"mpc_kf_preview:{scenario}" if key == "mpc_kf_preview" else key
        if name not in cmp.results:
            continue
        res = cmp.results[name]
        case = [abs(v - load) < 1e-9 for v in cmp.loads_kg].index(True)
        out.append(Trace(res, CONTROLLERS[key], case, res.scenario_names.index(scenario)))
    return out


def write_comparison(cmp: Comparison, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write REPORT.md, comparison.csv, comparison.json and the figures; returns the paths.

    Parameters
    ----------
    cmp : Comparison
        The comparison's result.
    out_dir : str or path-like
        Output folder (created if missing); every file is written atomically.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    cmp.to_csv(out / "comparison.csv")
    cmp.to_json(out / "comparison.json")
    paths += [out / "comparison.csv", out / "comparison.json"]
    ratios = {s: {CONTROLLERS[k]: {load: cmp.row(k, s, load).cost_ratio_to_bound
                                   for load in cmp.loads_kg}
                  for k in _keys(cmp, s) if k != "clairvoyant"} for s in cmp.scenarios}
    plot_cost_ratios(ratios, out / "cost_ratio.png",
                     title=f"{cmp.problem}: cost / clairvoyant bound")
    paths.append(out / "cost_ratio.png")
    load = min(cmp.loads_kg, key=lambda v: abs(v - cmp.model_load_kg))
    for s in cmp.scenarios:
        keys = _TRACED + (("mpc_kf_preview",) if f"mpc_kf_preview:{s}" in cmp.results else ())
        plot_controller_traces(_traces(cmp, s, load, keys), out / f"traces_{s}.png",
                               title=f"{s} at {load:g} kg")
        paths.append(out / f"traces_{s}.png")
        if f"mpc_kf_preview:{s}" in cmp.results:
            plot_floor_acceleration(
                _traces(cmp, s, load, ("passive", "pd", MAIN_MPC, "mpc_kf_preview",
                                       "clairvoyant")),
                out / f"floor_acc_{s}.png", title=f"{s} at {load:g} kg")
            paths.append(out / f"floor_acc_{s}.png")
    write_text_atomic(out / "REPORT.md", render_comparison(cmp))
    paths.append(out / "REPORT.md")
    return paths
