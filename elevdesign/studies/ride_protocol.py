"""The one ride-evaluation protocol: every ride figure of ``reproduce`` and ``compare``.

An A95 over a few seconds of one rail realisation is not a statistic (two commands that used
two such windows once gave opposite verdicts on the same controller). Here every ride figure
is a statistic over ``realisations`` full-length runs (``[ride_evaluation]``: at least 30 s
each, default 5), run ``j`` on a fresh rail of the scenario's spectrum and joints with seed
``scenario.seed + j`` (so realisation 0 is the scenario as the file gives it), at the
scenario's speed, every controller and load on the same rails. Reported per controller, ride
and load: mean, spread (sample standard deviation) and worst of the Wd-weighted A95 and of
the largest peak-to-peak, x and y, and of any control costs asked for.

:func:`run_rides` is the only function that simulates rides for a report, so the same
controller, car and ride give the same figure in every command.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..analysis.ride_quality import ride_quality
from ..control.cost import STROKE_SIGNALS, ControlCost
from ..control.factory import actuator_model, sensor_model
from ..errors import ModelError
from ..model.plant import Plant, build_plant
from ..model.signals import signal
from ..problem.specs import Problem, RideScenario
from ..sim.closed_loop import simulate_closed_loop
from ..sim.controller import Controller
from ..sim.excitation import Excitation, ride_realisations
from ..sim.results import SimulationResult, stack_results

__all__ = ["RideProtocol", "Spread", "RideStatistics", "ride_statistics", "run_rides",
           "RIDE_OUTPUTS"]

#: outputs every protocol run records (floor accelerations, displacements, every stroke)
RIDE_OUTPUTS = ("acc_floor_x_m_s2", "acc_floor_y_m_s2", "x_m", "y_m", *STROKE_SIGNALS)


@dataclass(frozen=True)
class RideProtocol:
    """Length and number of the ride runs behind every ride statistic.

    Attributes
    ----------
    duration_s : float
        Length of each run, s (the problem file asks for at least 30 s; shorter protocols
        are for tests and quick looks, and say so: :attr:`full_length`).
    realisations : int
        Rail realisations (seeds ``scenario.seed + 0, 1, ...``).
    """

    duration_s: float = 30.0
    realisations: int = 5

    def __post_init__(self) -> None:
        if not (np.isfinite(self.duration_s) and self.duration_s > 0):
            raise ModelError(f"ride protocol duration_s {self.duration_s!r}: must be > 0 s")
        if int(self.realisations) != self.realisations or self.realisations < 1:
            raise ModelError(f"ride protocol realisations {self.realisations!r}: must be a "
                             "whole number >= 1")

    @classmethod
    def of(cls, problem: Problem) -> RideProtocol:
        """The problem's ``[ride_evaluation]``.

        Parameters
        ----------
        problem : Problem
            The study (a validated problem file).
        """
        spec = problem.ride_evaluation
        return cls(duration_s=spec.duration_s, realisations=spec.realisations)

    @property
    def full_length(self) -> bool:
        """At least 30 s and 2 realisations (what a reported statistic needs)."""
        return self.duration_s >= 30.0 and self.realisations >= 2

    def describe(self) -> str:
        """One line for reports, e.g. ``"5 rail realisations x 30 s"``."""
        text = f"{self.realisations} rail realisation{'s' * (self.realisations > 1)} x " \
               f"{self.duration_s:g} s"
        return text if self.full_length else text + " (SHORT: not a ride statistic)"

    def seeds(self, problem: Problem, scenario: str) -> tuple[int, ...]:
        """Rail seeds of the realisations of ``scenario``.

        Parameters
        ----------
        problem : Problem
            The study.
        scenario : str
            A ride scenario of the file.
        """
        sc = problem.scenario(scenario)
        if not isinstance(sc, RideScenario):
            raise ModelError(f"{scenario!r} is a {sc.kind} scenario; the ride protocol runs "
                             "ride scenarios")
        return tuple(int(sc.seed) + j for j in range(int(self.realisations)))

    def excitations(self, problem: Problem, scenario: str) -> list[Excitation]:
        """The realisations of ``scenario``, ``duration_s`` long on the problem's step.

        Parameters
        ----------
        problem : Problem
            The study.
        scenario : str
            A ride scenario of the file.
        """
        sim = dataclasses.replace(problem.simulation, duration_s=self.duration_s)
        return ride_realisations(dataclasses.replace(problem, simulation=sim), scenario,
                                 self.seeds(problem, scenario))


@dataclass(frozen=True)
class Spread:
    """Mean, sample standard deviation (0 for one value) and worst (largest) of values."""

    mean: float
    std: float
    worst: float
    n: int

    @classmethod
    def of(cls, values: Sequence[float]) -> Spread:
        """The spread of ``values``.

        Parameters
        ----------
        values : sequence of float
            One value per realisation.
        """
        v = np.asarray(values, float)
        return cls(mean=float(v.mean()), std=float(v.std(ddof=1)) if v.size > 1 else 0.0,
                   worst=float(v.max()), n=int(v.size))


@dataclass(frozen=True)
class RideStatistics:
    """One controller on one ride at one load, over the protocol's realisations.

    Every per-realisation tuple is in the order of ``seeds``; mg = 9.80665e-3 m/s^2.
    """

    controller: str
    scenario: str
    load_kg: float
    duration_s: float
    seeds: tuple[int, ...]
    a95_x_mg: tuple[float, ...]
    a95_y_mg: tuple[float, ...]
    max_pp_x_mg: tuple[float, ...]
    max_pp_y_mg: tuple[float, ...]
    peak_force_N: tuple[float, ...]
    peak_stroke_m: tuple[float, ...]
    costs: Mapping[str, tuple[float, ...]] = field(default_factory=dict)

    def spread(self, name: str) -> Spread:
        """:class:`Spread` of a per-realisation field (``"a95_x_mg"``, ...) or of a cost
        (``"cost:<name>"``).

        Parameters
        ----------
        name : str
            Field name, or ``"cost:"`` and a key of ``costs``.
        """
        if name.startswith("cost:"):
            return Spread.of(self.costs[name.removeprefix("cost:")])
        return Spread.of(getattr(self, name))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: the per-realisation values and their spreads."""
        out: dict[str, Any] = dataclasses.asdict(self)
        out["costs"] = {k: list(v) for k, v in self.costs.items()}
        for name in ("a95_x_mg", "a95_y_mg", "max_pp_x_mg", "max_pp_y_mg", "peak_force_N",
                     "peak_stroke_m"):
            out[f"{name}_spread"] = dataclasses.asdict(self.spread(name))
        for name in self.costs:
            out[f"cost_{name}_spread"] = dataclasses.asdict(self.spread(f"cost:{name}"))
        return out


def ride_statistics(result: SimulationResult, controller: str, scenario: str,
                    loads_kg: Sequence[float], seeds: Sequence[int],
                    costs: Mapping[str, ControlCost] | None = None) -> list[RideStatistics]:
    """Reduce a protocol run (cases = loads, scenarios = realisations) to statistics.

    Parameters
    ----------
    result : SimulationResult
        Closed-loop result with the floor accelerations (and, for ``costs``, what they
        weight and every stroke).
    controller : str
        Label of the controller.
    scenario : str
        The ride scenario.
    loads_kg : sequence of float
        Load of each case, kg.
    seeds : sequence of int
        Seed of each scenario (realisation) of the result.
    costs : mapping of str to ControlCost, optional
        Costs to evaluate on every run.
    """
    dt = float(result.time_s[1] - result.time_s[0])
    forces = [n for n in result.input_names if signal(n).kind == "force"]
    strokes = [n for n in STROKE_SIGNALS if n in result.output_names]
    out = []
    for c, load in enumerate(loads_kg):
        fig: dict[str, list[float]] = {k: [] for k in ("a95_x_mg", "a95_y_mg", "max_pp_x_mg",
                                                       "max_pp_y_mg", "peak_force_N",
                                                       "peak_stroke_m")}
        cost_values: dict[str, list[float]] = {k: [] for k in (costs or {})}
        for s in range(len(seeds)):
            for ax in ("x", "y"):
                rq = ride_quality(result.signal(f"acc_floor_{ax}_m_s2", c, s), dt)
                fig[f"a95_{ax}_mg"].append(rq.a95_peak_to_peak_mg)
                fig[f"max_pp_{ax}_mg"].append(rq.max_peak_to_peak_mg)
            fig["peak_force_N"].append(max((float(np.abs(result.signal(n, c, s)).max())
                                            for n in forces), default=0.0))
            fig["peak_stroke_m"].append(max((float(np.abs(result.signal(n, c, s)).max())
                                             for n in strokes), default=float("nan")))
            for name, cost in (costs or {}).items():
                cost_values[name].append(cost.evaluate(result, c, s).total)
        checked = [fig[k] for k in ("a95_x_mg", "a95_y_mg", "max_pp_x_mg", "max_pp_y_mg",
                                    "peak_force_N")] + list(cost_values.values())
        if not np.all(np.isfinite(np.concatenate([np.asarray(v, float) for v in checked]))):
            raise ModelError(f"{controller} on {scenario} at {load:g} kg: a ride figure is "
                             "not finite")
        out.append(RideStatistics(
            controller=controller, scenario=scenario, load_kg=float(load),
            duration_s=float(result.time_s[-1]), seeds=tuple(int(v) for v in seeds),
            **{k: tuple(v) for k, v in fig.items()},
            costs={k: tuple(v) for k, v in cost_values.items()}))
    return out


def run_rides(problem: Problem, controller: Controller | Callable[[Plant], Controller],
              scenario: str, *, label: str, loads_kg: Sequence[float] | None = None,
              protocol: RideProtocol | None = None, plants: Sequence[Plant] | None = None,
              costs: Mapping[str, ControlCost] | None = None,
              outputs: Sequence[str] = RIDE_OUTPUTS, sensors: Any = None,
              actuator: Any = None) -> tuple[SimulationResult, list[RideStatistics]]:
    """Every realisation of ride ``scenario`` at every load with ``controller`` in the loop.

    Parameters
    ----------
    problem : Problem
        The study (actuator, sensors, the ride).
    controller : Controller or callable
        Drives the problem's actuator (a passive car: a zero-force controller); or a function
        of the car at one load returning the controller of that load's runs (a law written in
        each run's own coordinates, such as the robust LMI gain: the loads run one at a
        time, so a controller holding one gain per run of *every* load cannot be used).
    scenario : str
        A ride scenario of the file.
    label : str
        The controller's name in the statistics.
    loads_kg : sequence of float, optional
        Loads, kg (default: the nominal load).
    protocol : RideProtocol, optional
        Default: the problem's ``[ride_evaluation]``.
    plants : sequence of Plant, optional
        The car at each load with the actuator's force inputs (default: built here).
    costs : mapping of str to ControlCost, optional
        Costs evaluated on every run.
    outputs : sequence of str
        Outputs recorded (default :data:`RIDE_OUTPUTS`), plus what the costs weight.
    sensors : SensorModel, optional
        Default: the problem's ``[sensors]``.
    actuator : ActuatorModel, optional
        Default: the problem's ``[actuator]``.

    Returns
    -------
    tuple of (SimulationResult, list of RideStatistics)
        The runs (cases = loads, scenarios = realisations ``"<ride>@<seed>"``) and one
        statistic per load.
    """
    protocol = protocol or RideProtocol.of(problem)
    loads = [problem.load.nominal_kg] if loads_kg is None else [float(v) for v in loads_kg]
    act = actuator or actuator_model(problem)
    if plants is None:
        plants = [build_plant(problem, load, actuators=act.locations) for load in loads]
    if len(plants) != len(loads):
        raise ModelError(f"run_rides: {len(plants)} plants for {len(loads)} loads")
    excitations = protocol.excitations(problem, scenario)
    wanted = list(outputs)
    for cost in (costs or {}).values():
        wanted += [n for n in cost.simulated_outputs if n not in wanted]
    # one load at a time: the sensors' noise and bias streams are then the same for a load
    # whatever else is run beside it, so every command gives the same figure for the same
    # controller, car and ride (noise is drawn per run of a batch)
    sensors = sensor_model(problem) if sensors is None else sensors
    per_load = controller if not hasattr(controller, "step") else None
    result = stack_results([[simulate_closed_loop([plant], excitations,
                                                  controller if per_load is None
                                                  else per_load(plant), actuator=act,
                                                  sensors=sensors, outputs=wanted)]
                            for plant in plants])
    stats = ride_statistics(result, label, scenario, loads, protocol.seeds(problem, scenario),
                            costs)
    return result, stats
