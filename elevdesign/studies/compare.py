"""Every controller of the active shoe against the same cost, and against the best possible.

:func:`run_comparison` simulates passive, PD + compensation, sky-hook, the saturated LQR and
the MPC (full state; Kalman filter without and with the rail-disturbance model; with preview
on running rides) on the problem's ``[compare]`` scenarios at empty, half and full load
(``[compare]`` load fractions). The LQR, the MPC and its filter are built once at the nominal
load (``load.nominal_kg``) and tested over the envelope, as a real controller would be. For
each scenario and load the clairvoyant bound (:mod:`elevdesign.control.clairvoyant`) is solved on the
true plant, and every controller's cost is reported as a ratio to it.
"""

from __future__ import annotations

import dataclasses
import io
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..analysis.effort import effort_metrics
from ..analysis.metrics import signal_metrics
from ..analysis.ride_quality import ride_quality
from ..atomic_io import write_json_atomic, write_text_atomic
from ..control.clairvoyant import ClairvoyantBound, clairvoyant_bound
from ..control.cost import STROKE_SIGNALS, ControlCost
from ..control.factory import (
    actuator_model,
    control_cost,
    lqr_controller,
    mpc_controller,
    passive_controller,
    pd_controller,
    sensor_model,
    skyhook_controller,
)
from ..model.actuator import motor_force_names
from ..model.plant import Plant, build_plant
from ..model.signals import at_shoe, signal
from ..problem.choices import COMPARED_CONTROLLERS
from ..problem.loader import check_compare
from ..problem.specs import Problem, RideScenario
from ..process_pool import worker_pool
from ..sim.closed_loop import simulate_closed_loop
from ..sim.excitation import Excitation, excitation_for
from ..sim.results import SimulationResult

__all__ = ["CONTROLLERS", "ComparisonRow", "ComparisonCheck", "Comparison", "run_comparison",
]

#: controller key -> label, in the table's order
CONTROLLERS = COMPARED_CONTROLLERS
#: the MPC the acceptance statements are about (the problem's default configuration)
MAIN_MPC = "mpc_kf"


@dataclass(frozen=True)
class ComparisonRow:
    """One controller on one scenario at one load. SI units in every field name."""

    controller: str
    scenario: str
    load_kg: float
    cost: float
    cost_ratio_to_bound: float
    max_x_m: float
    max_y_m: float
    iae_x_m_s: float
    iae_y_m_s: float
    peak_floor_acc_x_m_s2: float
    peak_floor_acc_y_m_s2: float
    a95_pp_floor_acc_x_mg: float
    a95_pp_floor_acc_y_mg: float
    peak_force_N: float
    energy_in_J: float
    peak_stroke_m: float
    solve_median_s: float = float("nan")
    solve_p99_s: float = float("nan")
    solve_max_s: float = float("nan")
    solver_failures: int = 0


@dataclass(frozen=True)
class ComparisonCheck:
    """One acceptance statement and whether the comparison bears it out."""

    statement: str
    passed: bool
    detail: str


@dataclass
class Comparison:
    """Result of :func:`run_comparison`."""

    problem: str
    source: str
    model_load_kg: float
    loads_kg: tuple[float, ...]
    scenarios: tuple[str, ...]
    duration_s: float
    force_limit_N: float
    cost: ControlCost
    rows: list[ComparisonRow]
    bounds: dict[tuple[str, float], ClairvoyantBound]
    timing: dict[str, dict[str, float]]
    checks: list[ComparisonCheck]
    wall_time_s: float
    replay_mismatch: float
    results: dict[str, SimulationResult] = field(default_factory=dict, repr=False)
    labels: dict[str, str] = field(default_factory=lambda: dict(CONTROLLERS))

    def row(self, controller: str, scenario: str, load_kg: float) -> ComparisonRow:
        """The row of one controller, scenario and load.

        Parameters
        ----------
        controller : str
            Controller key (see :data:`~elevdesign.problem.choices.COMPARED_CONTROLLERS`).
        scenario : str
            Scenario name.
        load_kg : float
            Passenger load, kg.
        """
        for r in self.rows:
            if r.controller == controller and r.scenario == scenario and \
                    abs(r.load_kg - load_kg) < 1e-9:
                return r
        raise KeyError((controller, scenario, load_kg))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (no time series)."""
        return {
            "problem": self.problem, "source": self.source,
            "model_load_kg": self.model_load_kg, "loads_kg": list(self.loads_kg),
            "scenarios": list(self.scenarios), "duration_s": self.duration_s,
            "force_limit_N": self.force_limit_N,
            "cost": {"output_weights": dict(self.cost.output_weights),
                     "force_weight": self.cost.force_weight,
                     "stroke_limit_m": self.cost.stroke_limit_m,
                     "stroke_penalty": self.cost.stroke_penalty},
            "controllers": self.labels,
            "rows": [{k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                      for k, v in dataclasses.asdict(r).items()} for r in self.rows],
            "clairvoyant": [{"scenario": s, "load_kg": load} | b.to_dict()
                            for (s, load), b in self.bounds.items()],
            "timing": self.timing,
            "checks": [dataclasses.asdict(c) for c in self.checks],
            "replay_mismatch": self.replay_mismatch,
            "wall_time_s": self.wall_time_s,
        }

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """The table, one row per controller, scenario and load, atomically.

        Parameters
        ----------
        path : str or path-like
            File to write (atomically).
        """
        names = [f.name for f in dataclasses.fields(ComparisonRow)]
        buf = io.StringIO()
        buf.write(",".join(names) + "\n")
        for r in self.rows:
            buf.write(",".join(str(v) if isinstance(v, str) else f"{v:.10g}"
                               for v in dataclasses.astuple(r)) + "\n")
        write_text_atomic(path, buf.getvalue())

    def to_json(self, path: str | os.PathLike[str]) -> None:
        """:meth:`to_dict` as JSON, atomically.

        Parameters
        ----------
        path : str or path-like
            File to write (atomically).
        """
        write_json_atomic(path, self.to_dict())


def _comparison_problem(problem: Problem) -> Problem:
    """The problem with the simulation cut to the comparison's duration."""
    sim = dataclasses.replace(problem.simulation, duration_s=problem.compare.duration_s)
    return dataclasses.replace(problem, simulation=sim)


def _outputs(force_names: Sequence[str]) -> list[str]:
    shoe_rates = [at_shoe("delta_rate", signal(n).axis, signal(n).shoe).name for n in force_names]
    return list(dict.fromkeys(["x_m", "y_m", "acc_floor_x_m_s2", "acc_floor_y_m_s2",
                               *STROKE_SIGNALS, *shoe_rates,
                               *motor_force_names(tuple(force_names))]))


def _row(controller: str, result: SimulationResult, case: int, scen: int, load_kg: float,
         cost: ControlCost, bound: float, force_limit: float, stroke_limit: float,
         timing: dict[str, float] | None) -> ComparisonRow:
    t = result.time_s
    dt = float(t[1] - t[0])
    sig = {n: result.signal(n, case, scen) for n in ("x_m", "y_m", "acc_floor_x_m_s2",
                                                     "acc_floor_y_m_s2")}
    effort = effort_metrics(result, force_limit, stroke_limit, case, scen)
    disp = {n: signal_metrics(t, sig[n], n) for n in ("x_m", "y_m")}
    value = cost.evaluate(result, case, scen).total
    timing = timing or {}
    return ComparisonRow(
        controller=controller, scenario=result.scenario_names[scen], load_kg=load_kg,
        cost=value, cost_ratio_to_bound=value / bound if bound > 0 else float("nan"),
        max_x_m=disp["x_m"].max_abs, max_y_m=disp["y_m"].max_abs,
        iae_x_m_s=disp["x_m"].iae, iae_y_m_s=disp["y_m"].iae,
        peak_floor_acc_x_m_s2=float(np.abs(sig["acc_floor_x_m_s2"]).max()),
        peak_floor_acc_y_m_s2=float(np.abs(sig["acc_floor_y_m_s2"]).max()),
        a95_pp_floor_acc_x_mg=ride_quality(sig["acc_floor_x_m_s2"], dt).a95_peak_to_peak_mg,
        a95_pp_floor_acc_y_mg=ride_quality(sig["acc_floor_y_m_s2"], dt).a95_peak_to_peak_mg,
        peak_force_N=max((m.peak_force_N for m in effort.motors.values()), default=0.0),
        energy_in_J=sum(m.energy_in_J for m in effort.motors.values()),
        peak_stroke_m=max(effort.peak_stroke_m.values()),
        solve_median_s=timing.get("median_s", float("nan")),
        solve_p99_s=timing.get("p99_s", float("nan")),
        solve_max_s=timing.get("max_s", float("nan")),
        solver_failures=int(timing.get("failures", 0)))


def _robust_lmi(problem: Problem, act: Any, plants: list[Plant], n_scenarios: int,
                say: Callable[[str], None]) -> Any:
    """The robust state feedback of ``elevdesign certify --controller robust`` (synthesised
    over the envelope from the PD, displacement channel), in each run's coordinates."""
    from ..certify.robust_gain import synthesize_robust_gain
    from ..certify.robust_loop import controller_for, simulator_controller
    from ..model.descriptor import load_descriptor
    from ..sim.excitation import pulse_energy_mm2_s

    say("synthesising the robust LMI gain")
    desc = load_descriptor(problem, act)
    res = synthesize_robust_gain(desc, controller_for(problem, "pd", desc), "displacement",
                                 act.force_limit_N, pulse_energy_mm2_s(problem))
    return simulator_controller(res.controller, desc, plants, act, n_scenarios,
                                problem.actuator.sample_time_s)


def _bound_job(args: tuple) -> ClairvoyantBound:
    return clairvoyant_bound(*args)


def run_comparison(problem: Problem, controllers: Sequence[str] | None = None,
                   progress: Callable[[str], None] | None = None,
                   workers: int | None = None) -> Comparison:
    """Run every controller on every ``[compare]`` scenario and load, and the bound.

    Parameters
    ----------
    problem : Problem
        The problem; ``[compare]`` says what is compared, ``[control.mpc]`` the cost.
    controllers : sequence of str, optional
        Keys of :data:`CONTROLLERS` to run (default: all). ``clairvoyant`` is always solved.
    progress : callable, optional
        Called with a short message as each stage starts.
    workers : int, optional
        Processes for the clairvoyant QPs (default: the machine's cores, at most 4).

    Returns
    -------
    Comparison
    """
    t_start = time.perf_counter()
    check_compare(problem)
    workers = max(1, min(4, os.cpu_count() or 1)) if workers is None else max(1, workers)
    say = progress or (lambda _msg: None)
    keys = [k for k in CONTROLLERS if k != "clairvoyant"] if controllers is None \
        else [k for k in controllers if k != "clairvoyant"]
    unknown = [k for k in keys if k not in CONTROLLERS]
    if unknown:
        raise ValueError(f"unknown controller(s) {unknown}; choose from {list(CONTROLLERS)}")
    cmp_problem = _comparison_problem(problem)
    act = actuator_model(problem)
    sensors = sensor_model(problem)
    cost = control_cost(problem)
    loads = problem.load.at_fractions(problem.compare.load_fractions)
    names = tuple(problem.compare.scenarios)
    excitations = [excitation_for(cmp_problem, n) for n in names]
    plants = [build_plant(problem, load, actuators=act.locations) for load in loads]
    model = build_plant(problem, problem.load.nominal_kg, actuators=act.locations)
    outputs = _outputs(act.force_names)

    jobs = [(c, s) for c in range(len(loads)) for s in range(len(excitations))]
    say(f"clairvoyant bounds: {len(jobs)} QPs on {min(workers, len(jobs))} processes")
    args = [(plants[c], act, excitations[s], cost, problem.actuator.sample_time_s)
            for c, s in jobs]
    if workers > 1 and len(jobs) > 1:
        with worker_pool(min(workers, len(jobs))) as pool:
            solved = pool.map(_bound_job, args)
    else:
        solved = [_bound_job(a) for a in args]
    bounds = {(excitations[s].name, loads[c]): b for (c, s), b in zip(jobs, solved, strict=True)}

    results: dict[str, SimulationResult] = {}
    timing: dict[str, dict[str, float]] = {}
    rows: list[ComparisonRow] = []

    def run(key: str, controller: Any, plant_list: list[Plant], excs: list[Excitation]) -> None:
        say(f"{CONTROLLERS[key]}: {len(plant_list) * len(excs)} runs")
        res = simulate_closed_loop(plant_list, excs, controller, actuator=act, sensors=sensors,
                                   outputs=outputs)
        results[key] = res
        stats = controller.timing() if hasattr(controller, "timing") else None
        if stats is not None:
            timing[key] = stats
        for c, load in enumerate(loads):
            for s, exc in enumerate(excs):
                rows.append(_row(key, res, c, s, load, cost, bounds[(exc.name, load)].cost,
                                 act.force_limit_N, cost.stroke_limit_m, stats))

    builders: dict[str, Callable[[], Any]] = {
        "passive": lambda: passive_controller(problem),
        "pd": lambda: pd_controller(problem),
        "skyhook": lambda: skyhook_controller(problem),
        "lqr": lambda: lqr_controller(problem, model),
        "mpc_full_state": lambda: mpc_controller(problem, model, estimator="full_state"),
        "mpc_kf_no_disturbance": lambda: mpc_controller(problem, model, estimator="kalman",
                                                        disturbance_model=False),
        "mpc_kf": lambda: mpc_controller(problem, model, estimator="kalman",
                                         disturbance_model=True),
    }
    for key in keys:
        if key == "mpc_kf_preview":
            continue
        if key == "robust_lmi":
            run(key, _robust_lmi(problem, act, plants, len(excitations), say), plants,
                excitations)
            continue
        run(key, builders[key](), plants, excitations)
    if "mpc_kf_preview" in keys:
        spacing = problem.car.a_m + problem.car.b_m
        rides = [e for e, n in zip(excitations, names, strict=True)
                 if isinstance(problem.scenarios[n], RideScenario)]
        for exc in rides:          # preview only means something on a run along the rails
            delay = spacing / problem.scenarios[exc.name].speed_m_s
            ctrl = mpc_controller(problem, model, estimator="kalman", disturbance_model=True,
                                  preview_delay_s=delay)
            run("mpc_kf_preview", ctrl, plants, [exc])
            results[f"mpc_kf_preview:{exc.name}"] = results.pop("mpc_kf_preview")
            timing[f"mpc_kf_preview:{exc.name}"] = timing.pop("mpc_kf_preview")

    # the bound, replayed through the closed-loop simulator (its cost must be the QP's)
    say("replaying the clairvoyant forces")
    mismatch = 0.0
    replay = {}
    for c, load in enumerate(loads):
        for exc in excitations:
            b = bounds[(exc.name, load)]
            res = simulate_closed_loop(plants[c], exc, b.controller(), actuator=act,
                                       outputs=outputs)
            replay[(exc.name, load)] = res
            row = _row("clairvoyant", res, 0, 0, load, cost, b.cost, act.force_limit_N,
                       cost.stroke_limit_m, None)
            rows.append(row)
            mismatch = max(mismatch, abs(row.cost - b.cost) / max(b.cost, 1e-300))
    results["clairvoyant"] = _stack_replays(replay, loads, names)
    comparison = Comparison(
        problem=problem.name, source=problem.source, model_load_kg=problem.load.nominal_kg,
        loads_kg=loads, scenarios=names, duration_s=problem.compare.duration_s,
        force_limit_N=act.force_limit_N, cost=cost, rows=rows, bounds=bounds, timing=timing,
        checks=[], wall_time_s=0.0, replay_mismatch=mismatch, results=results)
    comparison.checks = acceptance_checks(comparison, problem)
    comparison.wall_time_s = time.perf_counter() - t_start
    return comparison


def _stack_replays(replay: dict[tuple[str, float], SimulationResult], loads: Sequence[float],
                   names: Sequence[str]) -> SimulationResult:
    """One result (loads x scenarios) from the single-run replays."""
    first = replay[(names[0], loads[0])]
    outs = np.stack([np.stack([replay[(n, load)].outputs[0, 0] for n in names])
                     for load in loads])
    ins = np.stack([np.stack([replay[(n, load)].inputs[0, 0] for n in names]) for load in loads])
    return dataclasses.replace(first, outputs=outs, inputs=ins, states=None,
                               case_labels=tuple(f"load={v:g}kg" for v in loads),
                               scenario_names=tuple(names))


def acceptance_checks(cmp: Comparison, problem: Problem) -> list[ComparisonCheck]:
    """The MPC issue's acceptance statements, evaluated on the comparison."""
    checks: list[ComparisonCheck] = []
    have = {r.controller for r in cmp.rows}
    if MAIN_MPC not in have:
        return checks
    far = [n for n in cmp.scenarios if n.endswith("shoe4")]
    rides = [n for n in cmp.scenarios if isinstance(problem.scenarios[n], RideScenario)]
    for rival in ("pd", "skyhook"):
        if rival not in have:
            continue
        worst, where = -np.inf, ""
        for s in cmp.scenarios:
            for load in cmp.loads_kg:
                ratio = cmp.row(MAIN_MPC, s, load).cost / cmp.row(rival, s, load).cost
                if ratio > worst:
                    worst, where = ratio, f"{s} at {load:g} kg"
        checks.append(ComparisonCheck(
            statement=f"MPC's cost is no worse than {CONTROLLERS[rival]}'s on every scenario "
                      "and load",
            passed=bool(worst <= 1.0),
            detail=f"largest MPC / {rival} cost ratio {worst:.3f} ({where})"))
        for s in far + rides:
            worst = max(cmp.row(MAIN_MPC, s, load).cost / cmp.row(rival, s, load).cost
                        for load in cmp.loads_kg)
            checks.append(ComparisonCheck(
                statement=f"MPC strictly better than {CONTROLLERS[rival]} on {s}",
                passed=bool(worst < 1.0),
                detail=f"largest cost ratio over the loads {worst:.3f}"))
    for s in far if "passive" in have else []:
        for load in cmp.loads_kg:
            mpc, passive = cmp.row(MAIN_MPC, s, load), cmp.row("passive", s, load)
            cut_x = 1 - mpc.max_x_m / passive.max_x_m
            cut_y = 1 - mpc.max_y_m / passive.max_y_m
            checks.append(ComparisonCheck(
                statement=f"{s} at {load:g} kg: MPC cuts the x and y peaks by >= 50 % vs passive",
                passed=bool(min(cut_x, cut_y) >= 0.5),
                detail=f"x {-100 * cut_x:+.1f} %, y {-100 * cut_y:+.1f} %"))
            checks.append(ComparisonCheck(
                statement=f"{s} at {load:g} kg: MPC's cost within 2x of the clairvoyant bound",
                passed=bool(mpc.cost_ratio_to_bound <= 2.0),
                detail=f"ratio {mpc.cost_ratio_to_bound:.2f}"))
    lowest = min(r.cost_ratio_to_bound for r in cmp.rows if r.controller != "clairvoyant")
    checks.append(ComparisonCheck(
        statement="no controller beats the clairvoyant bound",
        passed=bool(lowest >= 1.0 - 1e-6),
        detail=f"lowest cost ratio {lowest:.4f}; bound replayed through the simulator to "
               f"{cmp.replay_mismatch:.1e} relative"))
    return checks
