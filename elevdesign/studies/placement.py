"""Actuator placement and count (``elevdesign placement``): what one more motor, another
shoe or more force buys in ride comfort.

For every configuration of ``[placement]`` (one active shoe at each of the four, the two top
shoes, all four; every motor in ``[actuator] axes``) and every force limit, the comfort MPC
(:func:`~elevdesign.control.factory.mpc_controller`, ``cost="comfort"``, Kalman filter and
rail model as in ``compare``; built at the nominal load for that configuration) rides the
ride protocol (:mod:`.ride_protocol`: the same rails, seeds and statistics as ``compare``) at
every load. Beside it, per configuration, the **comfort bound**: the clairvoyant optimum of
the same comfort cost with the rail known in advance and *no* force limit (the exact Riccati
sweep of :func:`~elevdesign.control.clairvoyant.clairvoyant_bound`), replayed through the
simulator for its A95. Its peak force says from which force limit on it is the exact bound
for that configuration; below that it is a lower bound on the comfort cost (a force limit can
only raise the optimum), not the constrained optimum.

Limits are run from the largest down; a run in which no constraint was ever active and no
plan asked for more than the next limit is that limit's run too (the unconstrained minimiser
does not depend on the limit), and is reused (``run_at_limit_N`` says so).

Exact relations a test checks: the bound with more motors is never worse (a configuration's
motors include another's, forces there may be zero); no MPC run's comfort cost is below its
configuration's bound on the same rail and load.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..control.clairvoyant import clairvoyant_bound
from ..control.factory import comfort_cost, map_comfort_mpc, mpc_controller
from ..control.mpc import merged_timing
from ..errors import ModelError
from ..model.actuator import ActuatorModel
from ..model.plant import Plant, build_plant
from ..problem.choices import PLACEMENT_CONTROLLERS, PLACEMENTS
from ..problem.specs import Problem, RideScenario
from ..process_pool import worker_pool
from ..sim.closed_loop import simulate_closed_loop
from ..sim.results import stack_results
from .rail_survey import survey_rail_maps
from .ride_protocol import (
    RIDE_OUTPUTS,
    RideProtocol,
    RideStatistics,
    ride_statistics,
    run_rides,
)

__all__ = ["PlacementRun", "PlacementBound", "PlacementStudy", "run_placement",
           "placement_actuator", "placement_scenario"]


def placement_actuator(problem: Problem, configuration: str,
                       force_limit_N: float) -> ActuatorModel:
    """The motors of a configuration: every shoe of it, in ``[actuator] axes``, with the
    problem's lag and the given force limit.

    Parameters
    ----------
    problem : Problem
        The study.
    configuration : str
        A key of :data:`~elevdesign.problem.choices.PLACEMENTS`.
    force_limit_N : float
        Force limit of every motor, N (``inf``: none).
    """
    if configuration not in PLACEMENTS:
        raise ModelError(f"placement {configuration!r}: choose one of {', '.join(PLACEMENTS)}")
    axes = tuple(ax for ax, _ in problem.actuator.locations)
    return ActuatorModel(locations=tuple((ax, shoe) for shoe in PLACEMENTS[configuration]
                                         for ax in axes),
                         force_limit_N=force_limit_N, lag_s=problem.actuator.lag_s)


def placement_scenario(problem: Problem) -> str:
    """The study's ride: ``[placement] scenario``, or the file's first ride when the default
    name is not one of its scenarios.

    Parameters
    ----------
    problem : Problem
        The study.
    """
    name = problem.placement.scenario
    if isinstance(problem.scenarios.get(name), RideScenario):
        return name
    rides = [n for n, sc in problem.scenarios.items() if isinstance(sc, RideScenario)]
    if not rides:
        raise ModelError("placement: the problem file has no ride scenario")
    return rides[0]


@dataclass(frozen=True)
class PlacementRun:
    """The comfort MPC of one configuration at one force limit: one statistic per load.

    Attributes
    ----------
    configuration : str
        Placement name.
    shoes : tuple of int
        Its active shoes.
    force_limit_N : float
        Force limit of every motor, N.
    statistics : list of RideStatistics
        Per load (``costs["comfort"]`` per realisation).
    unconstrained_share : float
        Share of the MPC's steps on which no constraint was active (the QP's unconstrained
        minimiser was its optimum).
    max_plan_force_N : float
        Largest force any unconstrained plan asked for (whole horizon), N.
    run_at_limit_N : float
        The limit the runs were made at: this one, or a larger one whose run had every step
        unconstrained with no plan above this limit (the same run, reused).
    """

    configuration: str
    shoes: tuple[int, ...]
    force_limit_N: float
    statistics: list[RideStatistics]
    unconstrained_share: float
    max_plan_force_N: float = float("nan")
    run_at_limit_N: float = float("nan")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"configuration": self.configuration, "shoes": list(self.shoes),
                "force_limit_N": self.force_limit_N,
                "unconstrained_share": self.unconstrained_share,
                "max_plan_force_N": self.max_plan_force_N,
                "run_at_limit_N": self.run_at_limit_N,
                "statistics": [s.to_dict() for s in self.statistics]}


@dataclass(frozen=True)
class PlacementBound:
    """The comfort bound of one configuration (no force limit): one statistic per load.

    Attributes
    ----------
    configuration : str
        Placement name.
    shoes : tuple of int
        Its active shoes.
    statistics : list of RideStatistics
        The bound's forces replayed (per load; ``costs["comfort"]`` equal to the bound's).
    peak_force_N : float
        Largest force of the bound on any run: from this force limit on, it is the exact
        comfort bound of the configuration.
    replay_mismatch : float
        Largest relative difference between a replay's comfort cost and the bound's.
    """

    configuration: str
    shoes: tuple[int, ...]
    statistics: list[RideStatistics]
    peak_force_N: float
    replay_mismatch: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"configuration": self.configuration, "shoes": list(self.shoes),
                "peak_force_N": self.peak_force_N, "replay_mismatch": self.replay_mismatch,
                "statistics": [s.to_dict() for s in self.statistics]}


@dataclass
class PlacementStudy:
    """Result of :func:`run_placement`."""

    problem: str
    source: str
    scenario: str
    protocol: RideProtocol
    loads_kg: tuple[float, ...]
    axes: tuple[str, ...]
    configurations: tuple[str, ...]
    force_limits_N: tuple[float, ...]
    runs: list[PlacementRun]
    bounds: list[PlacementBound]
    wall_time_s: float = 0.0
    notes: list[str] = field(default_factory=list)
    #: ``[placement] controller``: a key of :data:`~elevdesign.problem.choices.PLACEMENT_CONTROLLERS`
    controller: str = "comfort_mpc"

    @property
    def controller_label(self) -> str:
        """The controller's name for reports."""
        return PLACEMENT_CONTROLLERS[self.controller]

    def run(self, configuration: str, force_limit_N: float) -> PlacementRun:
        """The comfort MPC's run of a configuration at a force limit.

        Parameters
        ----------
        configuration : str
            Placement name.
        force_limit_N : float
            One of :attr:`force_limits_N`.
        """
        for r in self.runs:
            if r.configuration == configuration and r.force_limit_N == force_limit_N:
                return r
        raise KeyError((configuration, force_limit_N))

    def bound(self, configuration: str) -> PlacementBound:
        """The comfort bound of a configuration.

        Parameters
        ----------
        configuration : str
            Placement name.
        """
        return next(b for b in self.bounds if b.configuration == configuration)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (``placement.json``)."""
        return {"problem": self.problem, "source": self.source, "scenario": self.scenario,
                "protocol": self.protocol.describe(),
                "full_length": self.protocol.full_length, "loads_kg": list(self.loads_kg),
                "axes": list(self.axes), "configurations": list(self.configurations),
                "force_limits_N": list(self.force_limits_N),
                "runs": [r.to_dict() for r in self.runs],
                "bounds": [b.to_dict() for b in self.bounds], "controller": self.controller,
                "wall_time_s": self.wall_time_s, "notes": self.notes}

    def rows(self) -> list[dict[str, Any]]:
        """One flat row per configuration, force limit (``inf`` for the bound) and load, for
        the CSV: means over the realisations, SI units and mg in the names."""
        out = []
        for kind, items in ((self.controller, self.runs), ("comfort_bound", self.bounds)):
            for item in items:
                for st in item.statistics:
                    out.append({
                        "controller": kind, "configuration": item.configuration,
                        "shoes": " ".join(map(str, item.shoes)),
                        "force_limit_N": getattr(item, "force_limit_N", float("inf")),
                        "load_kg": st.load_kg,
                        "a95_x_mean_mg": st.spread("a95_x_mg").mean,
                        "a95_y_mean_mg": st.spread("a95_y_mg").mean,
                        "a95_x_std_mg": st.spread("a95_x_mg").std,
                        "a95_y_std_mg": st.spread("a95_y_mg").std,
                        "max_pp_x_mean_mg": st.spread("max_pp_x_mg").mean,
                        "max_pp_y_mean_mg": st.spread("max_pp_y_mg").mean,
                        "comfort_cost_mean": st.spread("cost:comfort").mean,
                        "peak_force_N": st.spread("peak_force_N").worst,
                        "peak_stroke_m": st.spread("peak_stroke_m").worst,
                        "realisations": st.spread("a95_x_mg").n,
                    })
        return out


def _mpc_job(args: tuple) -> list[PlacementRun]:
    """The comfort MPC of one configuration at every force limit over the protocol (a
    worker), the largest limit first: when no constraint was active on any step of a run and
    no plan asked for more than the next limit, the run at that limit is the same run (the
    unconstrained minimiser does not depend on the limit), and it is reused, not re-run."""
    problem, configuration, limits, scenario, protocol, loads, maps = args
    act = placement_actuator(problem, configuration, max(limits))
    plants = [build_plant(problem, load, actuators=act.locations) for load in loads]
    model = build_plant(problem, problem.load.nominal_kg, actuators=act.locations)
    label = PLACEMENT_CONTROLLERS[problem.placement.controller]
    runs, previous = {}, None
    for limit in sorted(limits, reverse=True):
        if previous is not None and previous[1]["steps"] == previous[1]["unconstrained_steps"] \
                and previous[1]["max_unconstrained_force_N"] <= limit:
            stats, timing = previous[0], previous[1]
            reused = previous[2]
        else:
            act = placement_actuator(problem, configuration, limit)
            made: list[Any] = []
            if maps is None:
                made.append(mpc_controller(problem, model, estimator="kalman",
                                           disturbance_model=True, cost="comfort",
                                           actuator=act))
                ctrl: Any = made[0]
            else:                       # the rail map's MPC, designed at each weighed load
                def ctrl(plant: Plant, act: Any = act, made: list[Any] = made) -> Any:
                    made.append(map_comfort_mpc(problem, plant, scenario, maps, actuator=act))
                    return made[-1]
            _, stats = run_rides(problem, ctrl, scenario,
                                 label=f"{label}, {configuration}", loads_kg=loads,
                                 protocol=protocol, plants=plants,
                                 costs={"comfort": comfort_cost(problem)}, actuator=act)
            timing, reused = merged_timing(made), limit
            previous = (stats, timing, limit)
        share = timing["unconstrained_steps"] / max(timing["steps"], 1)
        runs[limit] = PlacementRun(configuration, tuple(PLACEMENTS[configuration]),
                                   float(limit), stats, float(share),
                                   float(timing["max_unconstrained_force_N"]), float(reused))
    return [runs[lim] for lim in limits]


def _bound_job(args: tuple) -> PlacementBound:
    """The comfort bound of one configuration (no force limit), replayed (a worker)."""
    problem, configuration, scenario, protocol, loads = args
    act = placement_actuator(problem, configuration, float("inf"))
    cost = comfort_cost(problem)
    excitations = protocol.excitations(problem, scenario)
    dt = problem.actuator.sample_time_s
    outputs = list(dict.fromkeys([*RIDE_OUTPUTS, *cost.simulated_outputs]))
    replays, peak, mismatch = [], 0.0, 0.0
    for load in loads:
        plant = build_plant(problem, load, actuators=act.locations)
        per_load = []
        for exc in excitations:
            b = clairvoyant_bound(plant, act, exc, cost, dt)
            res = simulate_closed_loop(plant, exc, b.controller(), actuator=act,
                                       outputs=outputs)
            replay = cost.evaluate(res).total
            mismatch = max(mismatch, abs(replay - b.cost) / max(b.cost, 1e-300))
            peak = max(peak, float(np.abs(b.forces_N).max()))
            per_load.append(res)
        replays.append(per_load)
    stats = ride_statistics(stack_results(replays), f"comfort bound, {configuration}", scenario, loads,
                            protocol.seeds(problem, scenario), {"comfort": cost})
    return PlacementBound(configuration, tuple(PLACEMENTS[configuration]), stats, peak,
                          mismatch)


def run_placement(problem: Problem, *, configurations: Sequence[str] | None = None,
                  force_limits_N: Sequence[float] | None = None,
                  protocol: RideProtocol | None = None,
                  progress: Callable[[str], None] | None = None,
                  workers: int | None = None) -> PlacementStudy:
    """Every configuration x force limit with the comfort MPC, and every configuration's
    comfort bound, on the ride protocol (see the module docstring).

    Parameters
    ----------
    problem : Problem
        The study (``[placement]``, ``[ride_evaluation]``, ``[control.mpc]``'s comfort
        preset, the actuator's axes and lag).
    configurations : sequence of str, optional
        Default: ``[placement] configurations``.
    force_limits_N : sequence of float, optional
        Default: ``[placement] force_limits_N``.
    protocol : RideProtocol, optional
        Default: the problem's ``[ride_evaluation]`` (shorter ones are for tests; the report
        says they are not statistics).
    progress : callable, optional
        Called with a line as jobs finish.
    workers : int, optional
        Processes (default: 2; 1 runs everything here, in order: the same numbers).
    """
    t0 = time.perf_counter()
    say = progress or (lambda _m: None)
    spec = problem.placement
    configs = tuple(spec.configurations if configurations is None else configurations)
    limits = tuple(float(v) for v in (spec.force_limits_N if force_limits_N is None
                                      else force_limits_N))
    for c in configs:
        placement_actuator(problem, c, 1.0)          # unknown names fail before any work
    if not limits or any(not (np.isfinite(v) and v > 0) for v in limits):
        raise ModelError(f"placement force limits {limits!r}: each must be finite and > 0 N")
    protocol = protocol or RideProtocol.of(problem)
    scenario = placement_scenario(problem)
    loads = tuple(float(v) for v in problem.load.at_fractions(spec.load_fractions))
    maps = None
    if spec.controller == "comfort_mpc_map":    # one survey of every hoistway, motors off
        say(f"rail survey of {protocol.realisations} hoistways ({scenario})")
        maps = survey_rail_maps(problem, scenario, protocol.excitations(problem, scenario))
    mpc_args = [(problem, c, limits, scenario, protocol, loads, maps) for c in configs]
    bound_args = [(problem, c, scenario, protocol, loads) for c in configs]
    n = len(mpc_args) + len(bound_args)
    say(f"{len(mpc_args)} comfort-MPC jobs ({len(limits)} force limits each) and "
        f"{len(bound_args)} comfort bounds "
        f"({protocol.describe()}, {len(loads)} loads) on {workers or 2} processes")
    workers = 2 if workers is None else int(workers)
    with contextlib.ExitStack() as stack:
        if workers > 1:
            pool = stack.enter_context(worker_pool(workers))
            pending = [pool.apply_async(_bound_job, (a,)) for a in bound_args] + \
                      [pool.apply_async(_mpc_job, (a,)) for a in mpc_args]
            done = -1
            while True:
                ready = sum(p.ready() for p in pending)
                if ready != done:
                    say(f"{ready} of {n} jobs done")
                    done = ready
                for p in pending:                 # a failed job stops the study now
                    if p.ready() and not p.successful():
                        p.get()
                if ready == n:
                    break
                time.sleep(0.5)
            results = [p.get() for p in pending]
        else:
            results = []
            for a in bound_args:
                say(f"comfort bound: {a[1]}")
                results.append(_bound_job(a))
            for a in mpc_args:
                say(f"comfort MPC: {a[1]} at {', '.join(f'{v:g}' for v in a[2])} N")
                results.append(_mpc_job(a))
    bounds = [r for r in results if isinstance(r, PlacementBound)]
    runs = [run for r in results if isinstance(r, list) for run in r]
    study = PlacementStudy(problem=problem.name, source=problem.source, scenario=scenario,
                           protocol=protocol, loads_kg=loads,
                           axes=tuple(ax for ax, _ in problem.actuator.locations),
                           configurations=configs, force_limits_N=limits, runs=runs,
                           bounds=bounds, controller=spec.controller)
    study.notes = _notes(study)
    study.wall_time_s = time.perf_counter() - t0
    return study


def _notes(study: PlacementStudy) -> list[str]:
    """What a reader must know: where a bound is exact, which runs were reused, replay errors
    (non-finite figures never get here: :func:`~.ride_protocol.ride_statistics` refuses them)."""
    notes = []
    for b in study.bounds:
        below = [lim for lim in study.force_limits_N if lim < b.peak_force_N]
        if below:
            notes.append(f"{b.configuration}: the comfort bound uses up to {b.peak_force_N:.0f} N; "
                         f"at {', '.join(f'{v:g}' for v in below)} N it is a lower bound on the "
                         "comfort cost (the constrained optimum is higher), not the optimum.")
        if b.replay_mismatch > 1e-6:
            notes.append(f"{b.configuration}: the bound's forces replayed differ from its cost "
                         f"by {b.replay_mismatch:.1e} (relative).")
    reused = [f"{r.configuration} at {r.force_limit_N:g} N (= its {r.run_at_limit_N:g} N run)"
              for r in study.runs if r.run_at_limit_N != r.force_limit_N]
    if reused:
        notes.append("Not re-run, because no constraint was active on any step of the larger "
                     "limit's run and no plan asked for more than this limit (the same run): "
                     + "; ".join(reused) + ".")
    return notes
