"""Robustness by simulation: a controller on a ride with the car at the ke/ce tolerance corners.

:func:`~elevdesign.studies.robustness.loop_robustness` needs a controller's finite linear form.
A controller that reads a long history (the rail preview's smoother over ``(a + b) / v``) has
none here, so its robustness is measured as a user would on a test tower: the controller is
designed for the nominal car at each load (what it believes), and rides the car whose every
``ke`` and ``ce`` is off by the tolerance (what is built), one realisation of the ride per load
and corner; the passive car at the same corner, on the same rail, is the reference. A
controller that makes the car worse than passive at a corner, or runs the shoe past its stroke
limit, fails: it is not robust to the spring and damper tolerance it will meet. This is a
sample (one ride per corner), not a proof; a loop that is unstable shows as a growing A95 and
stroke, one that is only badly damped may pass.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control.factory import actuator_model, passive_controller, sensor_model
from ..errors import ModelError
from ..model.plant import Plant, build_plant, build_plants
from ..problem.specs import Problem
from ..sim.closed_loop import simulate_closed_loop
from ..sim.excitation import Excitation
from .ride_protocol import RIDE_OUTPUTS, RideProtocol, ride_statistics
from .robustness import TOLERANCE_CORNERS, corner_label, corner_parameters

__all__ = ["CornerRide", "CornerRobustness", "corner_ride_robustness", "corner_ride"]


@dataclass(frozen=True)
class CornerRide:
    """One load and tolerance corner: the controller's ride and the passive car's.

    A95 are Wd-weighted peak-to-peak floor accelerations (ISO 2631-1 / ISO 18738), mg.
    """

    load_kg: float
    corner: str
    a95_x_mg: float
    a95_y_mg: float
    passive_a95_x_mg: float
    passive_a95_y_mg: float
    peak_stroke_m: float
    peak_force_N: float

    @property
    def ratio_to_passive(self) -> float:
        """The larger of the x and y A95 ratios to the passive car at the same corner."""
        return max(self.a95_x_mg / self.passive_a95_x_mg, self.a95_y_mg / self.passive_a95_y_mg)


@dataclass(frozen=True)
class CornerRobustness:
    """A controller's rides at every load x tolerance corner (:func:`corner_ride_robustness`)."""

    controller: str
    scenario: str
    tolerance: float
    duration_s: float
    seed: int
    stroke_limit_m: float
    rides: tuple[CornerRide, ...]
    #: why the corners are simulated (the reports say it)
    reason: str = "no linear form"

    @property
    def worst(self) -> CornerRide:
        """The ride with the largest A95 ratio to passive."""
        return max(self.rides, key=lambda r: r.ratio_to_passive)

    @property
    def passed(self) -> bool:
        """No worse than passive (x and y) and within the stroke limit at every corner."""
        return all(r.ratio_to_passive <= 1.0 and r.peak_stroke_m <= self.stroke_limit_m
                   for r in self.rides)

    def summary(self) -> str:
        """One line: verdict, the worst corner and the largest stroke."""
        w = self.worst
        s = max(self.rides, key=lambda r: r.peak_stroke_m)
        return (f"{'passed' if self.passed else 'FAILED'}: simulated on {self.scenario} "
                f"(1 x {self.duration_s:g} s per load and ke/ce +/-{100 * self.tolerance:g} % "
                f"corner); worst {w.ratio_to_passive:.2f}x passive's A95 at {w.load_kg:g} kg, "
                f"{w.corner} (x {w.a95_x_mg:.1f} / y {w.a95_y_mg:.1f} mg against "
                f"{w.passive_a95_x_mg:.1f} / {w.passive_a95_y_mg:.1f}); peak stroke "
                f"{1e3 * s.peak_stroke_m:.1f} mm at {s.load_kg:g} kg, {s.corner} (limit "
                f"{1e3 * self.stroke_limit_m:g} mm)")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record (SI units in the names)."""
        return {"controller": self.controller, "scenario": self.scenario,
                "tolerance": self.tolerance, "duration_s": self.duration_s, "seed": self.seed,
                "stroke_limit_m": self.stroke_limit_m, "passed": self.passed,
                "reason": self.reason, "summary": self.summary(),
                "rides": [dataclasses.asdict(r) | {"ratio_to_passive": r.ratio_to_passive}
                          for r in self.rides]}


def corner_ride(problem: Problem, scenario: str, duration_s: float) -> tuple[Excitation, int]:
    """The ride every corner rides (:func:`corner_ride_robustness`): the ride protocol's first
    realisation, ``duration_s`` long; (excitation, its seed).

    Parameters
    ----------
    problem : Problem
        The study.
    scenario : str
        A ride scenario of the file.
    duration_s : float
        Length of the ride, s.
    """
    protocol = dataclasses.replace(RideProtocol.of(problem), duration_s=float(duration_s),
                                   realisations=1)
    (ride,) = protocol.excitations(problem, scenario)
    return ride, int(protocol.seeds(problem, scenario)[0])


def corner_ride_robustness(problem: Problem, controller: str,
                           design: Callable[[Plant], Any], scenario: str,
                           loads_kg: Sequence[float], *, tolerance: float,
                           duration_s: float = 10.0,
                           progress: Callable[[str], None] | None = None,
                           reason: str = "no linear form") -> CornerRobustness:
    """``design(nominal car)`` riding ``scenario`` on the car at every tolerance corner.

    The corners of a load are the runs of one batch (one controller, its state per run).

    Parameters
    ----------
    problem : Problem
        The study (actuator, sensors, the ride).
    controller : str
        The controller's name in the record.
    design : callable
        The controller for a car (with the actuator's force inputs): called once per load
        with the nominal car; that controller rides the load's corners as one batch (its
        runs in the order of :data:`~.robustness.TOLERANCE_CORNERS`, on
        :func:`corner_ride`).
    scenario : str
        A ride scenario of the file.
    loads_kg : sequence of float
        Loads, kg.
    tolerance : float
        Relative tolerance of every ``ke`` and ``ce`` (0 < t < 1).
    duration_s : float
        Length of each ride, s (one realisation: the ride protocol's first seed).
    progress : callable, optional
        Called with a line per load.
    reason : str
        Why the corners are simulated (kept in the record for the reports).
    """
    if not 0 < tolerance < 1:
        raise ModelError(f"corner_ride_robustness: tolerance {tolerance!r} (0 < t < 1)")
    act = actuator_model(problem)
    ride, seed = corner_ride(problem, scenario, duration_s)
    sensors = sensor_model(problem)
    labels = [corner_label(ke, ce, tolerance) for ke, ce in TOLERANCE_CORNERS]
    rides = []
    for load in (float(v) for v in loads_kg):
        if progress is not None:
            progress(f"{controller}: {scenario} at {load:g} kg on {len(TOLERANCE_CORNERS)} "
                     f"ke/ce corners (+/-{100 * tolerance:g} %)")
        nominal = build_plant(problem, load, actuators=act.locations)
        cars = build_plants([corner_parameters(problem, load, ke, ce, tolerance)
                             for ke, ce in TOLERANCE_CORNERS], act.locations,
                            load_kg=[load] * len(TOLERANCE_CORNERS))
        # every corner one run of a batch: one controller (designed for the nominal car)
        stats = {}
        for key, ctrl in (("ctrl", design(nominal)), ("passive", passive_controller(problem))):
            res = simulate_closed_loop(cars, [ride], ctrl, actuator=act, sensors=sensors,
                                       outputs=list(RIDE_OUTPUTS))
            stats[key] = ride_statistics(res, key, scenario, [load] * len(cars), [seed])
        for label, st, ps in zip(labels, stats["ctrl"], stats["passive"], strict=True):
            values = [st.a95_x_mg[0], st.a95_y_mg[0], ps.a95_x_mg[0], ps.a95_y_mg[0],
                      st.peak_stroke_m[0], st.peak_force_N[0]]
            if not np.all(np.isfinite(values)):
                raise ModelError(f"corner_ride_robustness: {controller} at {load:g} kg, "
                                 f"{label}: non-finite ride statistics {values}")
            rides.append(CornerRide(load, label, *map(float, values)))
    return CornerRobustness(controller, scenario, float(tolerance), float(duration_s), int(seed),
                            float(problem.actuator.stroke_limit_m), tuple(rides), reason)
