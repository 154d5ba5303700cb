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

import contextlib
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
    comfort_cost,
    control_cost,
    lqg_controller,
    lqr_controller,
    map_comfort_mpc,
    mpc_controller,
    passive_controller,
    pd_controller,
    preview_comfort_mpc,
    sensing_label,
    sensor_model,
    skyhook_controller,
    with_sensors,
)
from ..control.mpc import merged_timing
from ..control.open_loop import ForcePlayback
from ..control.perfect_information import perfect_information_mpc
from ..control.sensed import EstimatedController
from ..model.actuator import motor_force_names
from ..model.plant import Plant, build_plant
from ..model.sensors import SensorModel
from ..model.signals import at_shoe, signal
from ..problem.choices import COMPARED_CONTROLLERS, OPT_IN_CONTROLLERS
from ..problem.loader import check_compare
from ..problem.specs import Problem, RideScenario
from ..process_pool import worker_pool
from ..sim.closed_loop import simulate_closed_loop
from ..sim.excitation import excitation_for
from ..sim.results import SimulationResult, stack_results
from .corner_rides import CornerRobustness, corner_ride, corner_ride_robustness
from .rail_survey import corner_rail_maps, survey_rail_maps
from .ride_protocol import RideProtocol, RideStatistics, ride_statistics, run_rides
from .robustness import LoopRobustness, loop_robustness

__all__ = ["CONTROLLERS", "ComparisonRow", "ComparisonCheck", "Comparison", "run_comparison",
]

#: controller key -> label, in the table's order
CONTROLLERS = COMPARED_CONTROLLERS
#: the MPC the acceptance statements are about (the problem's default configuration)
MAIN_MPC = "mpc_kf"
#: controllers that read the rail ahead of the bottom shoes: rides only
PREVIEW_CONTROLLERS = ("mpc_kf_preview", "mpc_comfort_preview")
#: references, not controllers: rides only, ideal sensors, no robustness analysis
REFERENCE_CONTROLLERS = ("perfect_information",)
#: controllers that read a rail map surveyed on an earlier run (rides only)
MAP_CONTROLLERS = ("mpc_comfort_map",)


@dataclass(frozen=True)
class ComparisonRow:
    """One controller on one scenario at one load. SI units in every field name.

    On a ride every figure is the mean over the ride protocol's realisations
    (:mod:`~elevdesign.studies.ride_protocol`; ``realisations`` runs of ``run_length_s``),
    with the A95's spread and worst beside it; ``cost_ratio_to_bound`` is the mean cost over
    the mean bound, ``min_cost_ratio_to_bound`` the smallest per-realisation ratio (>= 1: no
    run beats its bound). On a pulse or step: one run, the ratios are that run's.
    """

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
    comfort_cost: float = float("nan")
    comfort_cost_ratio_to_bound: float = float("nan")
    min_cost_ratio_to_bound: float = float("nan")
    min_comfort_cost_ratio_to_bound: float = float("nan")
    a95_pp_floor_acc_x_std_mg: float = 0.0
    a95_pp_floor_acc_y_std_mg: float = 0.0
    a95_pp_floor_acc_x_worst_mg: float = float("nan")
    a95_pp_floor_acc_y_worst_mg: float = float("nan")
    max_pp_floor_acc_x_mg: float = float("nan")
    max_pp_floor_acc_y_mg: float = float("nan")
    realisations: int = 1
    run_length_s: float = float("nan")
    time_at_force_limit_s: float = 0.0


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
    comfort_cost: ControlCost
    comfort_bounds: dict[tuple[str, float], ClairvoyantBound]
    protocol: RideProtocol
    ride_statistics: list[RideStatistics]
    robustness: list[LoopRobustness]
    corner_robustness: list[CornerRobustness]
    timing: dict[str, dict[str, float]]
    checks: list[ComparisonCheck]
    wall_time_s: float
    replay_mismatch: float
    results: dict[str, SimulationResult] = field(default_factory=dict, repr=False)
    ride_results: dict[tuple[str, str], SimulationResult] = field(default_factory=dict,
                                                                  repr=False)
    labels: dict[str, str] = field(default_factory=lambda: dict(CONTROLLERS))
    sensing: str = ""

    @property
    def rides(self) -> tuple[str, ...]:
        """The compared scenarios evaluated by the ride protocol."""
        return tuple(dict.fromkeys(st.scenario for st in self.ride_statistics))

    def ride_statistic(self, controller: str, scenario: str, load_kg: float) -> RideStatistics:
        """The protocol's statistics of one controller, ride and load.

        Parameters
        ----------
        controller : str
            Controller key.
        scenario : str
            Ride scenario name.
        load_kg : float
            Passenger load, kg.
        """
        return _find(self.ride_statistics, controller, scenario, load_kg)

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
        return _find(self.rows, controller, scenario, load_kg)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (no time series)."""
        return {
            "problem": self.problem, "source": self.source,
            "model_load_kg": self.model_load_kg, "loads_kg": list(self.loads_kg),
            "scenarios": list(self.scenarios), "duration_s": self.duration_s,
            "force_limit_N": self.force_limit_N,
            "cost": _cost_dict(self.cost), "comfort_cost": _cost_dict(self.comfort_cost),
            "ride_protocol": {"duration_s": self.protocol.duration_s,
                              "realisations": self.protocol.realisations,
                              "full_length": self.protocol.full_length},
            "controllers": self.labels,
            "rows": [{k: _finite_or_none(v) for k, v in dataclasses.asdict(r).items()}
                     for r in self.rows],
            "clairvoyant": [{"scenario": s, "load_kg": load} | b.to_dict()
                            for (s, load), b in self.bounds.items()],
            "clairvoyant_comfort": [{"scenario": s, "load_kg": load} | b.to_dict()
                                    for (s, load), b in self.comfort_bounds.items()],
            "ride_statistics": [st.to_dict() for st in self.ride_statistics],
            "robustness": [{k: _finite_or_none(v) for k, v in dataclasses.asdict(r).items()}
                           | {"stable": r.stable} for r in self.robustness],
            "corner_robustness": [c.to_dict() for c in self.corner_robustness],
            "timing": self.timing,
            "checks": [dataclasses.asdict(c) for c in self.checks],
            "replay_mismatch": self.replay_mismatch,
            "sensing": self.sensing,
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


def _finite_or_none(value: Any) -> Any:
    """JSON has no NaN: a non-finite float becomes null."""
    return None if isinstance(value, float) and not np.isfinite(value) else value


def _find(items: Sequence[Any], controller: str, scenario: str, load_kg: float) -> Any:
    """The item of one controller, scenario and load (rows, ride statistics)."""
    for it in items:
        if it.controller == controller and it.scenario == scenario and \
                abs(it.load_kg - load_kg) < 1e-9:
            return it
    raise KeyError((controller, scenario, load_kg))


def _cost_dict(cost: ControlCost) -> dict[str, Any]:
    return {"output_weights": dict(cost.output_weights), "force_weight": cost.force_weight,
            "stroke_limit_m": cost.stroke_limit_m, "stroke_penalty": cost.stroke_penalty}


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
         costs: tuple[ControlCost, ControlCost], bounds: tuple[float, float],
         force_limit: float, stroke_limit: float, timing: dict[str, float] | None
         ) -> ComparisonRow:
    """The row of one run: ``costs`` and ``bounds`` are (displacement, comfort)."""
    t = result.time_s
    dt = float(t[1] - t[0])
    sig = {n: result.signal(n, case, scen) for n in ("x_m", "y_m", "acc_floor_x_m_s2",
                                                     "acc_floor_y_m_s2")}
    effort = effort_metrics(result, force_limit, stroke_limit, case, scen)
    disp = {n: signal_metrics(t, sig[n], n) for n in ("x_m", "y_m")}
    value = costs[0].evaluate(result, case, scen).total
    comfort = costs[1].evaluate(result, case, scen).total
    ratio = value / bounds[0] if bounds[0] > 0 else float("nan")
    comfort_ratio = comfort / bounds[1] if bounds[1] > 0 else float("nan")
    rq = {ax: ride_quality(sig[f"acc_floor_{ax}_m_s2"], dt) for ax in ("x", "y")}
    timing = timing or {}
    return ComparisonRow(
        controller=controller, scenario=result.scenario_names[scen].split("@")[0],
        load_kg=load_kg, cost=value, cost_ratio_to_bound=ratio,
        max_x_m=disp["x_m"].max_abs, max_y_m=disp["y_m"].max_abs,
        iae_x_m_s=disp["x_m"].iae, iae_y_m_s=disp["y_m"].iae,
        peak_floor_acc_x_m_s2=float(np.abs(sig["acc_floor_x_m_s2"]).max()),
        peak_floor_acc_y_m_s2=float(np.abs(sig["acc_floor_y_m_s2"]).max()),
        a95_pp_floor_acc_x_mg=rq["x"].a95_peak_to_peak_mg,
        a95_pp_floor_acc_y_mg=rq["y"].a95_peak_to_peak_mg,
        peak_force_N=max((m.peak_force_N for m in effort.motors.values()), default=0.0),
        time_at_force_limit_s=max((m.time_in_saturation_s for m in effort.motors.values()),
                                  default=0.0),
        energy_in_J=sum(m.energy_in_J for m in effort.motors.values()),
        peak_stroke_m=max(effort.peak_stroke_m.values()),
        solve_median_s=timing.get("median_s", float("nan")),
        solve_p99_s=timing.get("p99_s", float("nan")),
        solve_max_s=timing.get("max_s", float("nan")),
        solver_failures=int(timing.get("failures", 0)),
        comfort_cost=comfort, comfort_cost_ratio_to_bound=comfort_ratio,
        min_cost_ratio_to_bound=ratio, min_comfort_cost_ratio_to_bound=comfort_ratio,
        a95_pp_floor_acc_x_worst_mg=rq["x"].a95_peak_to_peak_mg,
        a95_pp_floor_acc_y_worst_mg=rq["y"].a95_peak_to_peak_mg,
        max_pp_floor_acc_x_mg=rq["x"].max_peak_to_peak_mg,
        max_pp_floor_acc_y_mg=rq["y"].max_peak_to_peak_mg,
        realisations=1, run_length_s=float(t[-1]))


def _ride_row(rows: Sequence[ComparisonRow], bounds: Sequence[tuple[float, float]]
              ) -> ComparisonRow:
    """One row of a ride from its per-realisation rows: means, the A95's spread and worst,
    cost ratios of the means and the smallest per-realisation ratios."""
    first = rows[0]
    numeric = {f.name for f in dataclasses.fields(ComparisonRow)
               if f.type in ("float", float)} - {"load_kg"}
    mean = {k: float(np.mean([getattr(r, k) for r in rows])) for k in numeric}
    a95 = {ax: np.array([getattr(r, f"a95_pp_floor_acc_{ax}_mg") for r in rows])
           for ax in ("x", "y")}
    b = np.asarray(bounds, float)
    fixed = dict(
        cost_ratio_to_bound=mean["cost"] / b[:, 0].mean(),
        comfort_cost_ratio_to_bound=mean["comfort_cost"] / b[:, 1].mean(),
        min_cost_ratio_to_bound=min(r.cost_ratio_to_bound for r in rows),
        min_comfort_cost_ratio_to_bound=min(r.comfort_cost_ratio_to_bound for r in rows),
        a95_pp_floor_acc_x_std_mg=float(a95["x"].std(ddof=1)) if len(rows) > 1 else 0.0,
        a95_pp_floor_acc_y_std_mg=float(a95["y"].std(ddof=1)) if len(rows) > 1 else 0.0,
        a95_pp_floor_acc_x_worst_mg=float(a95["x"].max()),
        a95_pp_floor_acc_y_worst_mg=float(a95["y"].max()),
        peak_force_N=max(r.peak_force_N for r in rows),
        time_at_force_limit_s=max(r.time_at_force_limit_s for r in rows),
        peak_stroke_m=max(r.peak_stroke_m for r in rows),
        solve_max_s=max(r.solve_max_s for r in rows),
        solver_failures=first.solver_failures, realisations=len(rows))
    return dataclasses.replace(first, **(mean | fixed))


def _robust_lmi_law(problem: Problem, act: Any, say: Callable[[str], None]) -> tuple[Any, Any]:
    """The robust state feedback of ``elevdesign certify --controller robust`` (synthesised
    over the envelope from the PD, displacement channel) and its load descriptor."""
    from ..certify.robust_gain import synthesize_robust_gain
    from ..certify.robust_loop import controller_for
    from ..model.descriptor import load_descriptor
    from ..sim.excitation import pulse_energy_mm2_s

    say("synthesising the robust LMI gain")
    desc = load_descriptor(problem, act)
    res = synthesize_robust_gain(desc, controller_for(problem, "pd", desc), "displacement",
                                 act.force_limit_N, pulse_energy_mm2_s(problem))
    return res.controller, desc


def _robust_lmi(problem: Problem, act: Any, plants: list[Plant], n_scenarios: int,
                say: Callable[[str], None], law: tuple[Any, Any] | None = None) -> Any:
    """The robust LMI gain (``law``, default synthesised here) in each run's coordinates:
    runs of ``plants`` x ``n_scenarios``, case-major."""
    from ..certify.robust_loop import simulator_controller

    gain, desc = law or _robust_lmi_law(problem, act, say)
    return simulator_controller(gain, desc, plants, act, n_scenarios,
                                problem.actuator.sample_time_s)


def _labels(problem: Problem, keys: Sequence[str], built: dict[str, Any]) -> dict[str, str]:
    """The controllers' labels, saying which laws run on the Kalman filter's estimate (on
    realistic sensors: those that read a signal no sensor measures; the robust LMI gain, a
    state feedback, always)."""
    labels = dict(CONTROLLERS)
    for key in keys:
        if isinstance(built.get(key), EstimatedController) or (
                key == "robust_lmi" and not problem.sensors.ideal):
            labels[key] = f"{labels[key]}, on the filter's estimate"
    return labels


def _bound_job(args: tuple) -> ClairvoyantBound:
    return clairvoyant_bound(*args)


def _build_controller(problem: Problem, key: str, model: Plant, plants: list[Plant],
                      n_scenarios: int, preview_delay_s: float | None,
                      say: Callable[[str], None], robust_law: tuple[Any, Any] | None = None
                      ) -> Any:
    """The controller ``key`` of the comparison, built at the nominal-load ``model``, on the
    problem's sensors (:func:`~elevdesign.control.factory.with_sensors`); ``robust_law``:
    the robust LMI gain if already synthesised."""
    if key == "robust_lmi":
        return with_sensors(problem, _robust_lmi(problem, actuator_model(problem), plants,
                                                 n_scenarios, say, robust_law), model)
    builders: dict[str, Callable[[], Any]] = {
        "passive": lambda: passive_controller(problem),
        "pd": lambda: pd_controller(problem),
        "pd_filtered": lambda: pd_controller(problem, filtered=True),
        "skyhook": lambda: skyhook_controller(problem),
        "lqr": lambda: lqr_controller(problem, model),
        "mpc_full_state": lambda: mpc_controller(problem, model, estimator="full_state",
                                                 cost="displacement"),
        "mpc_kf_no_disturbance": lambda: mpc_controller(problem, model, estimator="kalman",
                                                        disturbance_model=False,
                                                        cost="displacement"),
        "mpc_kf": lambda: mpc_controller(problem, model, estimator="kalman",
                                         disturbance_model=True, cost="displacement"),
        "mpc_kf_preview": lambda: mpc_controller(problem, model, estimator="kalman",
                                                 disturbance_model=True,
                                                 preview_delay_s=preview_delay_s,
                                                 cost="displacement"),
        "lqg_comfort": lambda: lqg_controller(problem, model, cost="comfort"),
        "mpc_comfort": lambda: mpc_controller(problem, model, estimator="kalman",
                                              disturbance_model=True, cost="comfort"),
    }
    return with_sensors(problem, builders[key](), model)


def _preview_design(problem: Problem, key: str, ride: str, model: Plant,
                    say: Callable[[str], None]) -> Callable[[Plant], Any]:
    """The preview controller ``key`` for a car (the ride runs and the corner rides build it
    here): the comfort MPC with rail preview designed at the car's (weighed) load, the
    displacement MPC with the held-rail preview at the nominal load ``model``."""
    if key == "mpc_comfort_preview":
        return lambda plant: preview_comfort_mpc(problem, plant, ride)
    delay = problem.preview_delay_s(ride)
    return lambda _plant: _build_controller(problem, key, model, [model], 1, delay, say)


def _map_feedback(problem: Problem) -> Callable[[Plant], Any]:
    """The map MPC's loop for a car (the map an exogenous input): the comfort MPC that uses no
    rail estimate, designed for that car, on the problem's sensors."""
    return lambda plant: with_sensors(problem, mpc_controller(
        problem, plant, estimator="kalman", disturbance_model=False, cost="comfort"), plant)


def _map_corner_design(problem: Problem, ride: str, tolerance: float, duration_s: float
                       ) -> Callable[[Plant], Any]:
    """The map MPC for the corner rides: each corner's car surveys the corner ride's hoistway
    (:func:`~.rail_survey.corner_rail_maps`), and the MPC designed for the nominal car reads
    the map of the car it drives."""
    excitation, _seed = corner_ride(problem, ride, duration_s)
    maps = corner_rail_maps(problem, ride, excitation, tolerance)
    return lambda plant: map_comfort_mpc(problem, plant, ride, maps)


def _ride_job(args: tuple) -> tuple[str, str, SimulationResult, dict[str, float] | None]:
    """One controller over the ride protocol (every load x realisation): in a worker.
    ``args``: problem, controller key, ride, protocol, loads, and the robust LMI gain already
    synthesised (or None: synthesised here)."""
    problem, key, ride, protocol, loads, robust_law = args
    act = actuator_model(problem)
    plants = [build_plant(problem, load, actuators=act.locations) for load in loads]
    model = build_plant(problem, problem.load.nominal_kg, actuators=act.locations)
    made: list[Any] = []
    if key == "robust_lmi":      # one gain per run: mapped for each load's runs in turn
        law = robust_law or _robust_lmi_law(problem, act, lambda _m: None)

        def controller(plant: Plant) -> Any:
            return with_sensors(problem, _robust_lmi(problem, act, [plant],
                                                     protocol.realisations, lambda _m: None,
                                                     law), model)
    elif key == "mpc_comfort_preview":   # designed at each (weighed) load, the ride's preview
        design = _preview_design(problem, key, ride, model, lambda _m: None)

        def controller(plant: Plant) -> Any:
            made.append(design(plant))
            return made[-1]
    elif key == "perfect_information":   # the rails of the runs it rides, at each load
        runs = protocol.excitations(problem, ride)

        def controller(plant: Plant) -> Any:
            made.append(perfect_information_mpc(preview_comfort_mpc(problem, plant, ride),
                                                plant, act, runs))
            return made[-1]
    elif key == "mpc_comfort_map":       # a survey run per hoistway, designed at each load
        maps = survey_rail_maps(problem, ride, protocol.excitations(problem, ride))

        def controller(plant: Plant) -> Any:
            made.append(map_comfort_mpc(problem, plant, ride, maps))
            return made[-1]
    elif key in PREVIEW_CONTROLLERS:
        controller = _preview_design(problem, key, ride, model, lambda _m: None)(model)
    else:
        controller = _build_controller(problem, key, model, plants, protocol.realisations,
                                       None, lambda _m: None)
    result, _ = run_rides(problem, controller, ride, label=key, loads_kg=loads,
                          protocol=protocol, plants=plants, outputs=_outputs(act.force_names),
                          actuator=act,
                          sensors=SensorModel() if key in REFERENCE_CONTROLLERS else None)
    timing = controller.timing() if hasattr(controller, "timing") else \
        merged_timing(made) if made else None
    return key, ride, result, timing


def run_comparison(problem: Problem, controllers: Sequence[str] | None = None,
                   progress: Callable[[str], None] | None = None,
                   workers: int | None = None, protocol: RideProtocol | None = None
                   ) -> Comparison:
    """Run every controller on every ``[compare]`` scenario and load, and both bounds.

    Pulses and steps run ``[compare] duration_s``; rides run the ride protocol
    (``[ride_evaluation]``: every realisation, full length; :mod:`.ride_protocol`). Every run
    is scored by two costs: the displacement cost (``[control.mpc]`` weights, the MPCs' own)
    and the comfort cost (Wd-weighted floor acceleration,
    :func:`~elevdesign.control.factory.comfort_cost`), each against its clairvoyant bound.

    Parameters
    ----------
    problem : Problem
        The problem; ``[compare]`` says what is compared, ``[control.mpc]`` the costs.
    controllers : sequence of str, optional
        Keys of :data:`CONTROLLERS` to run (default: all but the opt-in ones,
        :data:`~elevdesign.problem.choices.OPT_IN_CONTROLLERS`). Both bounds are always solved.
    progress : callable, optional
        Called with a short message as each stage starts.
    workers : int, optional
        Processes for the bounds and the ride runs (default: the machine's cores, at most 4).
    protocol : RideProtocol, optional
        The ride protocol (default: the problem's ``[ride_evaluation]``; a shorter one is
        for tests, and the report says it is not a statistic).

    Returns
    -------
    Comparison
    """
    t_start = time.perf_counter()
    check_compare(problem)
    workers = max(1, min(4, os.cpu_count() or 1)) if workers is None else max(1, workers)
    say = progress or (lambda _msg: None)
    keys = [k for k in CONTROLLERS if not k.startswith("clairvoyant")
            and k not in OPT_IN_CONTROLLERS] if controllers is None \
        else [k for k in controllers if not k.startswith("clairvoyant")]
    unknown = [k for k in keys if k not in CONTROLLERS]
    if unknown:
        raise ValueError(f"unknown controller(s) {unknown}; choose from {list(CONTROLLERS)}")
    protocol = protocol or RideProtocol.of(problem)
    cmp_problem = _comparison_problem(problem)
    act = actuator_model(problem)
    sensors = sensor_model(problem)
    costs = (control_cost(problem), comfort_cost(problem))
    loads = problem.load.at_fractions(problem.compare.load_fractions)
    names = tuple(problem.compare.scenarios)
    rides = tuple(n for n in names if isinstance(problem.scenarios[n], RideScenario))
    short = tuple(n for n in names if n not in rides)
    excitations = [excitation_for(cmp_problem, n) for n in short]
    realisations = {r: protocol.excitations(problem, r) for r in rides}
    plants = [build_plant(problem, load, actuators=act.locations) for load in loads]
    model = build_plant(problem, problem.load.nominal_kg, actuators=act.locations)
    outputs = _outputs(act.force_names)
    dt_ctrl = problem.actuator.sample_time_s

    # every bound (two costs; short runs and every ride realisation) and every ride run
    every_run = excitations + [e for r in rides for e in realisations[r]]
    bound_jobs = [(k, c, exc) for k in range(2) for c in range(len(loads)) for exc in every_run]
    bound_args = [(plants[c], act, exc, costs[k], dt_ctrl) for k, c, exc in bound_jobs]
    say(f"{len(bound_jobs)} clairvoyant bounds and {len(rides) * len(keys)} ride-protocol "
        f"runs ({protocol.describe()}, {len(loads)} loads) on {workers} processes")
    results: dict[str, SimulationResult] = {}
    timing: dict[str, dict[str, float]] = {}
    built: dict[str, Any] = {}
    with contextlib.ExitStack() as stack:
        pool = stack.enter_context(worker_pool(workers)) if workers > 1 else None
        if pool is not None:
            bound_async = [pool.apply_async(_bound_job, (a,)) for a in bound_args]
        # the robust LMI gain once (a minute of SDPs), here while the workers solve bounds;
        # the short runs and the ride job take it from here
        robust_law = (_robust_lmi_law(problem, act, say) if "robust_lmi" in keys
                      and (rides or short) else None)
        ride_args = [(problem, key, ride, protocol, loads,
                      robust_law if key == "robust_lmi" else None)
                     for ride in rides for key in keys]
        if pool is not None:
            ride_async = [pool.apply_async(_ride_job, (a,)) for a in ride_args]
        # the short runs here, while the workers solve and ride
        for key in keys if short else ():
            if key in PREVIEW_CONTROLLERS + REFERENCE_CONTROLLERS + MAP_CONTROLLERS:
                continue                  # preview only means something on a run along rails
            say(f"{CONTROLLERS[key]}: {len(plants) * len(excitations)} short runs")
            ctrl = _build_controller(problem, key, model, plants, len(excitations), None, say,
                                     robust_law)
            built[key] = ctrl
            results[key] = simulate_closed_loop(plants, excitations, ctrl, actuator=act,
                                                sensors=sensors, outputs=outputs)
            stats = ctrl.timing() if hasattr(ctrl, "timing") else None
            if stats is not None:
                timing[key] = stats
        # the preview controllers have no finite linear form: their robustness by simulation
        tol = problem.compare.robustness_tolerance
        corners = [corner_ride_robustness(
            problem, key, _preview_design(problem, key, rides[0], model, say), rides[0], loads,
            tolerance=tol, duration_s=min(10.0, protocol.duration_s), progress=say)
            for key in keys if key in PREVIEW_CONTROLLERS and rides and tol > 0]
        corner_s = min(10.0, protocol.duration_s)
        corners += [corner_ride_robustness(
            problem, key, _map_corner_design(problem, rides[0], tol, corner_s), rides[0],
            loads, tolerance=tol, duration_s=corner_s, progress=say,
            reason="the map each mis-built car surveys itself, reconstructed with the nominal "
                   "shoes; the loop's stability is the linear table's")
            for key in keys if key in MAP_CONTROLLERS and rides and tol > 0]
        if pool is not None:
            solved, rode = _gather(bound_async, ride_async, say)
        else:
            solved = [_bound_job(a) for a in bound_args]
            rode = []
            for a in ride_args:
                say(f"{CONTROLLERS[a[1]]}: ride protocol on {a[2]}")
                rode.append(_ride_job(a))
    say(f"robustness: every controller's sampled loop at {problem.compare.robustness_loads} "
        f"loads x ke/ce +/-{100 * problem.compare.robustness_tolerance:g} % corners")
    for key in keys:
        if key not in built and key not in ("robust_lmi",) + PREVIEW_CONTROLLERS \
                + REFERENCE_CONTROLLERS + MAP_CONTROLLERS:
            built[key] = _build_controller(problem, key, model, plants, 1, None, say)
    for key in (k for k in MAP_CONTROLLERS if k in keys):
        # the map is an exogenous input: the loop is the filter and the LQ gain, as in the
        # comfort MPC that uses no rail estimate (the same unconstrained move, rails zero),
        # designed at each (weighed) load as the map MPC's rides are
        built[key] = _map_feedback(problem)
    built["robust_lmi"] = "a gain per car of the comparison, in body-fixed coordinates " \
                          "(elevdesign certify --controller robust certifies it)"
    simulated = {c.controller: c for c in corners}
    for key in PREVIEW_CONTROLLERS:
        built[key] = "preview reads the rail estimate's history (no finite linear form " \
                     "here)" + (f"; {simulated[key].summary()}" if key in simulated else "")
    for key in REFERENCE_CONTROLLERS:
        built[key] = "a reference, not a controller: it reads the true state and rails " \
                     "(ideal sensors); no robustness claimed"
    robustness = loop_robustness(problem, {k: built[k] for k in keys},
                                 loads=problem.compare.robustness_loads,
                                 tolerance=problem.compare.robustness_tolerance)
    bounds: dict[tuple[str, float], ClairvoyantBound] = {}
    comfort_bounds: dict[tuple[str, float], ClairvoyantBound] = {}
    for (k, c, exc), b in zip(bound_jobs, solved, strict=True):
        (bounds if k == 0 else comfort_bounds)[(exc.name, loads[c])] = b
    ride_results = {(key, ride): res for key, ride, res, _t in rode}
    for key, ride, _res, t in rode:
        if t is not None:
            timing[f"{key}:{ride}"] = t

    rows: list[ComparisonRow] = []

    def pair(name: str, load: float) -> tuple[float, float]:
        return bounds[(name, load)].cost, comfort_bounds[(name, load)].cost

    def ride_rows(key: str, res: SimulationResult, ride: str, stats: dict | None
                  ) -> list[ComparisonRow]:
        """One row per load of a ride: the protocol's realisations reduced."""
        out = []
        for c, load in enumerate(loads):
            per = [_row(key, res, c, s, load, costs, pair(e.name, load), act.force_limit_N,
                        costs[0].stroke_limit_m, stats)
                   for s, e in enumerate(realisations[ride])]
            out.append(_ride_row(per, [pair(e.name, load) for e in realisations[ride]]))
        return out

    for key in keys:
        if key in results:
            for c, load in enumerate(loads):
                for s, exc in enumerate(excitations):
                    rows.append(_row(key, results[key], c, s, load, costs, pair(exc.name, load),
                                     act.force_limit_N, costs[0].stroke_limit_m,
                                     timing.get(key)))
        for ride in rides:
            if (key, ride) in ride_results:
                rows += ride_rows(key, ride_results[(key, ride)], ride,
                                  timing.get(f"{key}:{ride}"))
    ride_stats = [st for (key, ride), res in ride_results.items()
                  for st in ride_statistics(res, key, ride, loads,
                                            protocol.seeds(problem, ride),
                                            {"displacement": costs[0], "comfort": costs[1]})]

    # the bounds, replayed through the closed-loop simulator (their costs must be the QPs')
    say("replaying the clairvoyant forces")
    mismatch = 0.0
    # a relaxed bound's forces may pass the limit: every bound is replayed without it (the
    # others' forces are within it, so the limit would change nothing), so that the replay
    # checks the bound's own cost; the runs of one load and group (the short runs, each
    # ride's realisations) in one batch
    unlimited = dataclasses.replace(act, force_limit_N=float("inf"))
    groups = ([excitations] if short else []) + [realisations[r] for r in rides]
    for label, k, table in (("clairvoyant", 0, bounds), ("clairvoyant_comfort", 1,
                                                          comfort_bounds)):
        replay = {}
        for c, load in enumerate(loads):
            for g, group in enumerate(groups):
                played = [table[(exc.name, load)] for exc in group]
                res = simulate_closed_loop(plants[c], group, _playback(played),
                                           actuator=unlimited, outputs=outputs)
                replay[(g, load)] = res
                for s, (exc, b) in enumerate(zip(group, played, strict=True)):
                    row = _row(label, res, 0, s, load, costs, pair(exc.name, load),
                               act.force_limit_N, costs[0].stroke_limit_m, None)
                    mismatch = max(mismatch, abs((row.cost, row.comfort_cost)[k] - b.cost)
                                   / max(b.cost, 1e-300))
                    if exc.name in short:
                        rows.append(row)
        if short:
            results[label] = stack_results([[replay[(0, load)]] for load in loads])
        for g, ride in enumerate(rides, start=1 if short else 0):
            res = stack_results([[replay[(g, load)]] for load in loads])
            ride_results[(label, ride)] = res
            rows += ride_rows(label, res, ride, None)
            ride_stats += ride_statistics(res, label, ride, loads, protocol.seeds(problem, ride),
                                          {"displacement": costs[0], "comfort": costs[1]})
    comparison = Comparison(
        problem=problem.name, source=problem.source, model_load_kg=problem.load.nominal_kg,
        loads_kg=loads, scenarios=names, duration_s=problem.compare.duration_s,
        force_limit_N=act.force_limit_N, cost=costs[0], rows=rows, bounds=bounds,
        comfort_cost=costs[1], comfort_bounds=comfort_bounds, protocol=protocol,
        ride_statistics=ride_stats, robustness=robustness, corner_robustness=corners,
        timing=timing, checks=[],
        wall_time_s=0.0,
        replay_mismatch=mismatch, results=results, ride_results=ride_results,
        sensing=sensing_label(problem), labels=_labels(problem, keys, built))
    comparison.checks = acceptance_checks(comparison, problem)
    comparison.wall_time_s = time.perf_counter() - t_start
    return comparison


def _playback(bounds: Sequence[ClairvoyantBound]) -> ForcePlayback:
    """One controller replaying each bound's forces in its own run of a batch (shorter
    trajectories padded with zero force, as a single playback ends)."""
    steps = max(b.forces_N.shape[0] for b in bounds)
    forces = np.zeros((len(bounds), steps, bounds[0].forces_N.shape[1]))
    for r, b in enumerate(bounds):
        forces[r, :b.forces_N.shape[0]] = b.forces_N
    return ForcePlayback(force_names=bounds[0].force_names,
                         sample_time_s=bounds[0].sample_time_s, forces_N=forces)


def _gather(bounds: list, rides: list, say: Callable[[str], None]) -> tuple[list, list]:
    """The workers' results, in submission order, with a progress line as each finishes; the
    main process wakes up every 0.5 s, so Ctrl-C stops the job at once."""
    last = (-1, -1)
    while True:
        done = (sum(r.ready() for r in bounds), sum(r.ready() for r in rides))
        if done != last:
            say(f"workers: {done[0]} of {len(bounds)} bounds, {done[1]} of {len(rides)} "
                "ride-protocol runs done")
            last = done
        if done == (len(bounds), len(rides)):
            return [r.get() for r in bounds], [r.get() for r in rides]
        for r in bounds + rides:               # a failed job stops the comparison now
            if r.ready() and not r.successful():
                r.get()
        time.sleep(0.5)


def _mpc_checks(cmp: Comparison, problem: Problem) -> list[ComparisonCheck]:
    """The MPC issue's statements about the displacement MPC (``MAIN_MPC``)."""
    checks: list[ComparisonCheck] = []
    have = {r.controller for r in cmp.rows}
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
    return checks


def acceptance_checks(cmp: Comparison, problem: Problem) -> list[ComparisonCheck]:
    """The acceptance statements, evaluated on the comparison: the displacement MPC's (when
    it was run), the bounds', the comfort statements, the step's force limit, robustness."""
    have = {r.controller for r in cmp.rows}
    checks = _mpc_checks(cmp, problem) if MAIN_MPC in have else []
    for label, attr, own in (("clairvoyant bound", "min_cost_ratio_to_bound", "clairvoyant"),
                             ("comfort bound", "min_comfort_cost_ratio_to_bound",
                              "clairvoyant_comfort")):
        lowest, where = min((getattr(r, attr), f"{r.controller} on {r.scenario} at "
                             f"{r.load_kg:g} kg") for r in cmp.rows if r.controller != own)
        checks.append(ComparisonCheck(
            statement=f"no controller beats the {label} (on any run)",
            passed=bool(lowest >= 1.0 - 1e-6),
            detail=f"lowest per-run cost ratio {lowest:.4f} ({where}); bounds replayed through "
                   f"the simulator to {cmp.replay_mismatch:.1e} relative"))
    checks += _comfort_checks(cmp)
    for s in (n for n in cmp.scenarios if n.startswith("step")):
        held = sorted(((r.time_at_force_limit_s, f"{r.controller} at {r.load_kg:g} kg")
                       for r in cmp.rows if r.scenario == s and not r.controller.startswith(
                           "clairvoyant")), reverse=True)
        over = [f"{w} {t:.2f} s" for t, w in held if t > 1.0]
        checks.append(ComparisonCheck(
            statement=f"{s}: no controller sits at its force limit for more than 1 s",
            passed=not over,
            detail=("over 1 s: " + ", ".join(over)) if over else
                   f"longest {held[0][0]:.2f} s ({held[0][1]})" if held else "no run"))
    if cmp.robustness:
        tol = 100 * problem.compare.robustness_tolerance
        bad = [f"{r.controller}: {r.cases - r.stable_cases} of {r.cases} unstable, worst "
               f"radius {r.worst_spectral_radius:.6f} at {r.worst_at}"
               for r in cmp.robustness if r.cases and not r.stable]
        skipped = [r.controller for r in cmp.robustness if not r.cases]
        checks.append(ComparisonCheck(
            statement=f"every controller's sampled loop is stable at every load x ke/ce "
                      f"+/-{tol:g} % corner",
            passed=not bad,
            detail=("; ".join(bad) if bad else "all stable")
                   + (f"; not analysed: {', '.join(skipped)}" if skipped else "")))
    for c in cmp.corner_robustness:
        checks.append(ComparisonCheck(
            statement=f"{cmp.labels.get(c.controller, c.controller)}: no worse than passive "
                      f"(A95 x and y) and within the stroke limit at every load x ke/ce "
                      f"+/-{100 * c.tolerance:g} % corner (simulated: {c.reason})",
            passed=c.passed, detail=c.summary()))
    return checks


def _a95_ratio(row: ComparisonRow, reference: ComparisonRow) -> dict[str, float]:
    """Mean A95 of ``row`` over ``reference``'s, per floor axis (``"x"``, ``"y"``)."""
    return {ax: getattr(row, f"a95_pp_floor_acc_{ax}_mg")
            / getattr(reference, f"a95_pp_floor_acc_{ax}_mg") for ax in "xy"}


def _comfort_checks(cmp: Comparison) -> list[ComparisonCheck]:
    """The ride-comfort statements on every ride: the comfort MPC never worse than passive,
    within 1.5x of the comfort bound's A95, and the -50 % goal against passive."""
    checks: list[ComparisonCheck] = []
    have = {r.controller for r in cmp.rows}
    if "clairvoyant_comfort" not in have:
        return checks
    # each controller's statements need only its own rows (and passive's for the plain MPC)
    if {"mpc_comfort", "passive"} <= have:
        for ride in cmp.rides:
            for load in cmp.loads_kg:
                mpc, passive = cmp.row("mpc_comfort", ride, load), cmp.row("passive", ride, load)
                bound = cmp.row("clairvoyant_comfort", ride, load)
                cut = {ax: 1 - ratio for ax, ratio in _a95_ratio(mpc, passive).items()}
                to_bound, bound_cut = _a95_ratio(mpc, bound), _a95_ratio(bound, passive)
                where = f"{ride} at {load:g} kg ({mpc.realisations} x {mpc.run_length_s:g} s)"
                checks.append(ComparisonCheck(
                    statement=f"{where}: comfort MPC's mean A95 no worse than passive (x and y)",
                    passed=bool(min(cut.values()) >= 0),
                    detail=f"x {-100 * cut['x']:+.1f} %, y {-100 * cut['y']:+.1f} %"))
                checks.append(ComparisonCheck(
                    statement=f"{where}: comfort MPC's mean A95 within 1.5x of the comfort "
                              "bound's (x and y)",
                    passed=bool(max(to_bound.values()) <= 1.5),
                    detail=f"x {to_bound['x']:.3f}x, y {to_bound['y']:.3f}x (bound "
                           f"{bound.a95_pp_floor_acc_x_mg:.2f} / {bound.a95_pp_floor_acc_y_mg:.2f} mg)"))
                checks.append(ComparisonCheck(
                    statement=f"{where}: goal A95 -50 % against passive (x and y)",
                    passed=bool(min(cut.values()) >= 0.5),
                    detail=f"comfort MPC x {-100 * cut['x']:+.1f} %, y {-100 * cut['y']:+.1f} %; "
                           f"the comfort bound (same motor) x {100 * (bound_cut['x'] - 1):+.1f} %, "
                           f"y {100 * (bound_cut['y'] - 1):+.1f} %"))
    if "mpc_comfort_preview" in have:     # the preview's reach, stated beside the robust MPC's
        for ride in (r for r in cmp.rides if ("mpc_comfort_preview", r) in cmp.ride_results):
            for load in cmp.loads_kg:
                prev = cmp.row("mpc_comfort_preview", ride, load)
                bound = cmp.row("clairvoyant_comfort", ride, load)
                to_bound = _a95_ratio(prev, bound)
                checks.append(ComparisonCheck(
                    statement=f"{ride} at {load:g} kg ({prev.realisations} x "
                              f"{prev.run_length_s:g} s): comfort MPC with rail preview "
                              "within 1.5x of the comfort bound's mean A95 (x and y; see its "
                              "robustness check)",
                    passed=bool(max(to_bound.values()) <= 1.5),
                    detail=f"x {to_bound['x']:.3f}x, y {to_bound['y']:.3f}x (A95 "
                           f"{prev.a95_pp_floor_acc_x_mg:.2f} / "
                           f"{prev.a95_pp_floor_acc_y_mg:.2f} mg)"))
    if "mpc_comfort_map" in have:         # the top shoes' future from a survey run
        for ride in (r for r in cmp.rides if ("mpc_comfort_map", r) in cmp.ride_results):
            for load in cmp.loads_kg:
                mapped = cmp.row("mpc_comfort_map", ride, load)
                bound = cmp.row("clairvoyant_comfort", ride, load)
                to_bound = _a95_ratio(mapped, bound)
                where = f"{ride} at {load:g} kg ({mapped.realisations} x " \
                        f"{mapped.run_length_s:g} s)"
                detail = (f"x {to_bound['x']:.3f}x, y {to_bound['y']:.3f}x (A95 "
                          f"{mapped.a95_pp_floor_acc_x_mg:.2f} / "
                          f"{mapped.a95_pp_floor_acc_y_mg:.2f} mg)")
                checks.append(ComparisonCheck(
                    statement=f"{where}: comfort MPC with a rail map (surveyed on an earlier "
                              "run) within 1.5x of the comfort bound's mean A95 (x and y)",
                    passed=bool(max(to_bound.values()) <= 1.5), detail=detail))
                if "passive" in have:
                    cut = {ax: 1 - r for ax, r in
                           _a95_ratio(mapped, cmp.row("passive", ride, load)).items()}
                    checks.append(ComparisonCheck(
                        statement=f"{where}: comfort MPC with a rail map no worse than "
                                  "passive (mean A95, x and y)",
                        passed=bool(min(cut.values()) >= 0),
                        detail=f"x {-100 * cut['x']:+.1f} %, y {-100 * cut['y']:+.1f} %"))
    if "perfect_information" in have:    # is the 1.5x reachable with a car's information?
        for ride in (r for r in cmp.rides if ("perfect_information", r) in cmp.ride_results):
            for load in cmp.loads_kg:
                ref = cmp.row("perfect_information", ride, load)
                bound = cmp.row("clairvoyant_comfort", ride, load)
                to_bound = _a95_ratio(ref, bound)
                mpc = ""
                if "mpc_comfort" in have:
                    r = _a95_ratio(cmp.row("mpc_comfort", ride, load), ref)
                    mpc = f"; the comfort MPC's A95 x {r['x']:.3f}x, y {r['y']:.3f}x the reference's"
                checks.append(ComparisonCheck(
                    statement=f"{ride} at {load:g} kg ({ref.realisations} x "
                              f"{ref.run_length_s:g} s): the perfect-information reference "
                              "(true state, the rails a car could know) within 1.5x of the "
                              "comfort bound's mean A95 (x and y; where not, the 1.5x is "
                              "beyond this controller even with perfect sensing)",
                    passed=bool(max(to_bound.values()) <= 1.5),
                    detail=f"x {to_bound['x']:.3f}x, y {to_bound['y']:.3f}x (A95 "
                           f"{ref.a95_pp_floor_acc_x_mg:.2f} / "
                           f"{ref.a95_pp_floor_acc_y_mg:.2f} mg, comfort cost "
                           f"{ref.comfort_cost_ratio_to_bound:.3f}x the bound's){mpc}"))
    return checks
