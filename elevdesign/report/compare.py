"""REPORT.md, comparison.csv/json and the figures of ``elevdesign compare``."""

from __future__ import annotations

import os
from pathlib import Path

from ..atomic_io import write_text_atomic
from ..studies.compare import CONTROLLERS, MAIN_MPC, Comparison
from .plotting import (
    Trace,
    plot_controller_traces,
    plot_cost_ratios,
    plot_floor_acceleration,
    plot_ride_a95,
)

__all__ = ["write_comparison", "render_comparison"]

#: controllers drawn in the time-trace figures
_TRACED = ("passive", "pd", "skyhook", "lqr", MAIN_MPC, "mpc_comfort", "clairvoyant",
           "clairvoyant_comfort")


def _keys(cmp: Comparison, scenario: str) -> list[str]:
    """Controllers with a result on ``scenario``, in table order (rides: the protocol's)."""
    if scenario in cmp.rides:
        return [k for k in CONTROLLERS if (k, scenario) in cmp.ride_results]
    return [k for k in CONTROLLERS if k in cmp.results]


def _ratio_table(cmp: Comparison, attr: str) -> list[str]:
    cols = [(s, load) for s in cmp.scenarios for load in cmp.loads_kg]
    lines = ["| controller | " + " | ".join(f"{s} @ {load:g} kg" for s, load in cols) + " |",
             "|---|" + "---|" * len(cols)]
    for key in CONTROLLERS:
        label = cmp.labels.get(key, CONTROLLERS[key])
        cells, any_row = [], False
        for s, load in cols:
            try:
                cells.append(f"{getattr(cmp.row(key, s, load), attr):.2f}")
                any_row = True
            except KeyError:
                cells.append("--")
        if any_row:
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def _a95(r: object, ax: str) -> str:
    mean = getattr(r, f"a95_pp_floor_acc_{ax}_mg")
    if r.realisations == 1:
        return f"{mean:.2f}"
    return (f"{mean:.2f} +/- {getattr(r, f'a95_pp_floor_acc_{ax}_std_mg'):.2f} "
            f"({getattr(r, f'a95_pp_floor_acc_{ax}_worst_mg'):.2f})")


def _detail_table(cmp: Comparison, scenario: str) -> list[str]:
    lines = ["| controller | load [kg] | cost | / bound | comfort cost | / comfort bound | "
             "max x [mm] | max y [mm] | IAE x [mm s] | IAE y [mm s] | "
             "A95 p-p x [mg] | A95 p-p y [mg] | max p-p x / y [mg] | peak force [N] | "
             "at force limit [s] | energy in [J] | peak stroke [mm] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for key in CONTROLLERS:
        for load in cmp.loads_kg:
            try:
                r = cmp.row(key, scenario, load)
            except KeyError:
                continue
            lines.append(
                f"| {cmp.labels.get(key, CONTROLLERS[key])} | {load:g} | {r.cost:.4g} | "
                f"{r.cost_ratio_to_bound:.2f} | "
                f"{r.comfort_cost:.4g} | {r.comfort_cost_ratio_to_bound:.2f} | "
                f"{r.max_x_m * 1e3:.3f} | {r.max_y_m * 1e3:.3f} | {r.iae_x_m_s * 1e3:.3f} | "
                f"{r.iae_y_m_s * 1e3:.3f} | {_a95(r, 'x')} | {_a95(r, 'y')} | "
                f"{r.max_pp_floor_acc_x_mg:.2f} / {r.max_pp_floor_acc_y_mg:.2f} | "
                f"{r.peak_force_N:.0f} | {r.time_at_force_limit_s:.2f} | {r.energy_in_J:.3f} | "
                f"{r.peak_stroke_m * 1e3:.2f} |")
    return lines


def _mean_ratio(cmp: Comparison, a: str, b: str, scenarios: list[str],
                field: str = "cost") -> str:
    """Range and mean of ``a``'s ``field`` over ``b``'s on the runs both have."""
    vals = []
    for s in scenarios:
        for load in cmp.loads_kg:
            try:
                vals.append(getattr(cmp.row(a, s, load), field)
                            / getattr(cmp.row(b, s, load), field))
            except KeyError:
                continue
    if not vals:
        return "not run"
    what = "cost ratio" if field == "cost" else f"{field} ratio"
    return (f"{what} {min(vals):.3f}-{max(vals):.3f} "
            f"({100 * (sum(vals) / len(vals) - 1):+.1f} % on average over {len(vals)} runs)")


def render_comparison(cmp: Comparison) -> str:
    """REPORT.md text.

    Parameters
    ----------
    cmp : Comparison
        The comparison's result.
    """
    w = cmp.cost.output_weights
    cw = cmp.comfort_cost.output_weights
    short = [s for s in cmp.scenarios if s not in cmp.rides]
    lines = [f"# Controller comparison: {cmp.problem}", "",
             f"From `{cmp.source}`; {cmp.wall_time_s:.0f} s on this machine. Every controller "
             f"drives the same {cmp.force_limit_N:g} N two-axis motor (limit, lag and sample "
             "time from [actuator]) at loads "
             f"{', '.join(f'{v:g}' for v in cmp.loads_kg)} kg. LQR, LQG, the MPCs and their "
             f"Kalman filter are built at the nominal load ({cmp.model_load_kg:g} kg) and "
             "tested over the envelope.", "",
             f"**Sensing:** {cmp.sensing}.", "",
             f"- Pulses and steps ({', '.join(short) or 'none'}): one run of "
             f"{cmp.duration_s:g} s each.",
             f"- Rides ({', '.join(cmp.rides) or 'none'}): the ride protocol, "
             f"**{cmp.protocol.describe()}** per controller and load (seeds scenario.seed + "
             "0, 1, ...; every controller on the same rails): every figure is the mean over "
             "the realisations; A95 columns give mean +/- standard deviation (worst).", "",
             "Two costs score every run; each is a controller's stage cost integrated over "
             "the run:", "",
             "    J (displacement; the MPCs' [control.mpc] weights) = integral of [ "
             + " + ".join(f"{v:g} {k}^2" for k, v in w.items())
             + f" + {cmp.cost.force_weight:g} |f|^2 + {cmp.cost.stroke_penalty:g} * stroke "
             f"excess beyond {cmp.cost.stroke_limit_m * 1e3:g} mm ] dt", "",
             "    J (comfort) = integral of [ |Wd-weighted floor acceleration x, y|^2 "
             f"(m/s^2)^2 + {next(iter(v for k, v in cw.items() if k.startswith('delta')), 0):g} "
             f"sum of stroke^2 + {cmp.comfort_cost.force_weight:g} |f|^2 + "
             f"{cmp.comfort_cost.stroke_penalty:g} * stroke excess ] dt", "",
             "(Wd: ISO 2631-1, the same discrete filter the A95 metric uses.) Each "
             "**clairvoyant bound** minimises its cost with the whole rail input known in "
             "advance (on the true plant, forces held over each controller sample and within "
             "the limit): no causal controller can do better, so `cost / bound` is what each "
             "one leaves on the table (1 = physically best). The comfort bound's row shows "
             "the A95 that the best force trajectory of this motor achieves.", "",
             "## Acceptance statements", ""]
    for c in cmp.checks:
        lines.append(f"- **{'PASS' if c.passed else 'FAIL'}** {c.statement}: {c.detail}")
    lines += ["", "## Cost / clairvoyant bound (displacement cost)", "",
              *_ratio_table(cmp, "cost_ratio_to_bound"), "",
              "![cost ratios](cost_ratio.png)", "",
              "## Comfort cost / comfort bound", "",
              *_ratio_table(cmp, "comfort_cost_ratio_to_bound"), ""]
    if cmp.rides:
        lines += ["## Ride comfort (the ride protocol)", "",
                  f"Wd-weighted A95 of the floor acceleration, {cmp.protocol.describe()}: "
                  "bars the mean, error bars one standard deviation, triangles the worst "
                  "realisation.", ""]
        lines += [f"![ride A95 {r}](ride_a95_{r}.png)" for r in cmp.rides] + [""]
    if cmp.robustness:
        lines += ["## Robustness of the sampled loop", "",
                  "Every controller as built (nominal load; a controller designed at the "
                  "weighed load, the comfort MPC with a rail map, as designed for each load of "
                  "the grid, its map an exogenous input), its linear form (no limit "
                  "binding; `elevdesign.control.linear_map`, checked against the simulator to "
                  "1e-12) closing the 1 kHz loop (hold, motor lag, the sensors' delay) with "
                  "the car at every load of the table's grid and every ke/ce tolerance corner "
                  "([compare] robustness_loads, robustness_tolerance).", "",
                  "| controller | stable loops | worst spectral radius | where | "
                  "smallest damping ratio | at [Hz] | where |",
                  "|---|---|---|---|---|---|---|"]
        for r in cmp.robustness:
            if not r.cases:
                lines.append(f"| {cmp.labels.get(r.controller, r.controller)} | -- | -- | "
                             f"{r.note} | -- | -- | -- |")
                continue
            mark = "" if r.stable else " **UNSTABLE**"
            lines.append(f"| {cmp.labels.get(r.controller, r.controller)} | "
                         f"{r.stable_cases} of {r.cases}{mark} | "
                         f"{r.worst_spectral_radius:.6f} | {r.worst_at} | "
                         f"{r.min_damping_ratio:.4f} | {r.min_damping_hz:.2f} | "
                         f"{r.min_damping_at} |")
        lines += ["", "A damping ratio of -1 is a real unstable mode.", ""]
    for c in cmp.corner_robustness:
        lines += [f"### {cmp.labels.get(c.controller, c.controller)}: robustness by "
                  "simulation", "",
                  f"Simulated ({c.reason}): the controller, designed for the nominal "
                  f"car, rides the car with every ke and ce {100 * c.tolerance:+g} % / "
                  f"{-100 * c.tolerance:+g} % (one {c.duration_s:g} s realisation of "
                  f"{c.scenario}, seed {c.seed}, per load and corner); the passive car at the "
                  f"same corner on the same rail is the reference "
                  f"(`elevdesign.studies.corner_rides`). {c.summary()}.", "",
                  "| load [kg] | corner | A95 x [mg] | A95 y [mg] | passive A95 x [mg] | "
                  "passive A95 y [mg] | ratio to passive | peak stroke [mm] | "
                  "peak force [N] |",
                  "|---|---|---|---|---|---|---|---|---|"]
        lines += [f"| {r.load_kg:g} | {r.corner} | {r.a95_x_mg:.2f} | {r.a95_y_mg:.2f} | "
                  f"{r.passive_a95_x_mg:.2f} | {r.passive_a95_y_mg:.2f} | "
                  f"{r.ratio_to_passive:.2f}{' **worse**' if r.ratio_to_passive > 1 else ''} | "
                  f"{1e3 * r.peak_stroke_m:.2f} | {r.peak_force_N:.0f} |" for r in c.rides]
        lines.append("")
    full = [s for s in cmp.scenarios]
    rides = [s for s in cmp.rides if ("mpc_kf_preview", s) in cmp.ride_results]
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
    comfort_rides = [s for s in cmp.rides if ("mpc_comfort_preview", s) in cmp.ride_results]
    if comfort_rides:
        where = ", ".join(comfort_rides)
        lines.append(f"- Rail preview for the comfort MPC (rides {where}; the comfort cost, and "
                     "the mean A95 x and y): "
                     + "; ".join(_mean_ratio(cmp, "mpc_comfort_preview", "mpc_comfort",
                                             comfort_rides, f) for f in
                                 ("comfort_cost", "a95_pp_floor_acc_x_mg",
                                  "a95_pp_floor_acc_y_mg")) + ".")
    map_rides = [s for s in cmp.rides if ("mpc_comfort_map", s) in cmp.ride_results]
    if map_rides:
        lines.append(f"- A rail map for the comfort MPC (surveyed on an earlier run with the "
                     f"motors off; rides {', '.join(map_rides)}; the comfort cost, and the mean "
                     "A95 x and y): "
                     + "; ".join(_mean_ratio(cmp, "mpc_comfort_map", "mpc_comfort", map_rides, f)
                                 for f in ("comfort_cost", "a95_pp_floor_acc_x_mg",
                                           "a95_pp_floor_acc_y_mg")) + ".")
    ideal_rides = [s for s in cmp.rides if ("perfect_information", s) in cmp.ride_results]
    for key in ("mpc_comfort", "mpc_comfort_preview"):
        there = [s for s in ideal_rides if (key, s) in cmp.ride_results]
        if there:
            lines.append(f"- Perfect information (the true state, every rail met so far, the "
                         f"bottom shoes' rail previewed; a reference no car can run) against "
                         f"the {cmp.labels.get(key, key)} (rides {', '.join(there)}; the comfort "
                         "cost, and the mean A95 x and y): "
                         + "; ".join(_mean_ratio(cmp, "perfect_information", key, there, f)
                                     for f in ("comfort_cost", "a95_pp_floor_acc_x_mg",
                                               "a95_pp_floor_acc_y_mg")) + ".")
    lines += ["", "Ratios below 1 mean the first controller is better.", ""]
    lines += ["## Per-step solve time of the MPC", "",
              "| controller | steps | unconstrained steps | timed steps | median [ms] | "
              "p99 [ms] | max [ms] | setup [ms] | solver failures |",
              "|---|---|---|---|---|---|---|---|---|"]
    for key, t in cmp.timing.items():
        base = key.split(":")[0]
        label = cmp.labels.get(base, key) + (f" ({key.split(':')[1]})" if ":" in key else "")
        lines.append(f"| {label} | {t['steps']} | {t.get('unconstrained_steps', 0)} | "
                     f"{t.get('timed_steps', t['steps'])} | "
                     f"{t['median_s'] * 1e3:.3f} | {t['p99_s'] * 1e3:.3f} | "
                     f"{t['max_s'] * 1e3:.3f} | {t['setup_s'] * 1e3:.1f} | {t['failures']} |")
    lines += ["", "Solve time is the QP step alone, measured around every call in the "
              "closed-loop runs: first the QP's unconstrained minimiser (one product with the "
              "pre-inverted Hessian), which *is* the optimum when it keeps every constraint "
              "(the 'unconstrained steps'); otherwise the QP solver (DAQP by default). The "
              "runs of a batch step together where their plans are unconstrained; the times "
              "are those of the batch's first run, solved alone at every step as one car's "
              "controller would be, and of every QP solve ('timed steps'). Setup "
              "(matrices, Riccati, solver construction) is separate. A failed step falls back "
              "to the previous plan's next move (or zero) and is counted.", ""]
    for title, table in (("Clairvoyant bounds (displacement cost)", cmp.bounds),
                         ("Comfort bounds", cmp.comfort_bounds)):
        lines += [f"## {title}", "",
                  "| scenario | load [kg] | bound | method | status | iterations | variables | "
                  "solve [s] | peak force [N] |", "|---|---|---|---|---|---|---|---|---|"]
        for (s, load), b in table.items():
            lines.append(f"| {s} | {load:g} | {b.cost:.4g} | {b.method} | {b.status} | "
                         f"{b.iterations} | {b.n_variables} | {b.solve_time_s:.1f} | "
                         f"{abs(b.forces_N).max():.0f} |")
        lines.append("")
    lines += ["Method `riccati`: the exact unconstrained optimum (a backward Riccati sweep), "
              "which kept every force and stroke within its limit and is therefore the QP's "
              "optimum too; `qp`: Clarabel on the sparse QP. Each optimal force trajectory, "
              "replayed through the closed-loop simulator, reproduces its bound to "
              f"{cmp.replay_mismatch:.1e} relative.", ""]
    for s in cmp.scenarios:
        lines += [f"## {s}", "", *_detail_table(cmp, s), "", f"![{s}](traces_{s}.png)", ""]
        if s in cmp.rides:
            lines += ["Traces: the first realisation (the scenario's own seed).", "",
                      f"![{s} floor acceleration](floor_acc_{s}.png)", ""]
    return "\n".join(lines) + "\n"


def _traces(cmp: Comparison, scenario: str, load: float, keys: tuple[str, ...]) -> list[Trace]:
    out = []
    case = [abs(v - load) < 1e-9 for v in cmp.loads_kg].index(True)
    for key in keys:
        if scenario in cmp.rides:
            res = cmp.ride_results.get((key, scenario))
            index = 0                                    # the first realisation
        else:
            res = cmp.results.get(key)
            index = res.scenario_names.index(scenario) if res is not None else 0
        if res is not None:
            label = cmp.labels.get(key, CONTROLLERS[key])
            table = {"clairvoyant": cmp.bounds, "clairvoyant_comfort": cmp.comfort_bounds
                     }.get(key, {})
            bound = table.get((res.scenario_names[index], load))
            if bound is not None and bound.relaxed:    # its forces may pass the limit
                label += ", relaxed: no force limit (a lower bound)"
            out.append(Trace(res, label, case, index))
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
    ratios = {s: {cmp.labels.get(k, CONTROLLERS[k]): {load: cmp.row(k, s, load).cost_ratio_to_bound
                                   for load in cmp.loads_kg}
                  for k in _keys(cmp, s) if k != "clairvoyant"} for s in cmp.scenarios}
    plot_cost_ratios(ratios, out / "cost_ratio.png",
                     title=f"{cmp.problem}: cost / clairvoyant bound")
    paths.append(out / "cost_ratio.png")
    for ride in cmp.rides:
        a95 = {ax: {cmp.labels.get(k, CONTROLLERS[k]): {load: (
            getattr(cmp.row(k, ride, load), f"a95_pp_floor_acc_{ax}_mg"),
            getattr(cmp.row(k, ride, load), f"a95_pp_floor_acc_{ax}_std_mg"),
            getattr(cmp.row(k, ride, load), f"a95_pp_floor_acc_{ax}_worst_mg"))
            for load in cmp.loads_kg} for k in _keys(cmp, ride)} for ax in ("x", "y")}
        plot_ride_a95(a95, out / f"ride_a95_{ride}.png", title=f"{cmp.problem}: {ride}",
                      protocol=cmp.protocol.describe())
        paths.append(out / f"ride_a95_{ride}.png")
    load = min(cmp.loads_kg, key=lambda v: abs(v - cmp.model_load_kg))
    for s in cmp.scenarios:
        keys = _TRACED + (("mpc_kf_preview",) if s in cmp.rides else ())
        plot_controller_traces(_traces(cmp, s, load, keys), out / f"traces_{s}.png",
                               title=f"{s} at {load:g} kg")
        paths.append(out / f"traces_{s}.png")
        if s in cmp.rides:
            plot_floor_acceleration(
                _traces(cmp, s, load, ("passive", "pd", "mpc_comfort", "lqg_comfort",
                                       "mpc_comfort_preview", "mpc_comfort_map",
                                       "clairvoyant_comfort")),
                out / f"floor_acc_{s}.png", title=f"{s} at {load:g} kg (first realisation)")
            paths.append(out / f"floor_acc_{s}.png")
    write_text_atomic(out / "REPORT.md", render_comparison(cmp))
    paths.append(out / "REPORT.md")
    return paths
