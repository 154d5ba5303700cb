"""Quasi-static load cases: the car's static equilibrium under eccentric loads, sill loading,
rail misalignment and steady side forces, with the stroke and force at every shoe.

The equilibrium ``K q = F_0 + B_w w + B_b b`` comes from the same energies as the dynamics
(:mod:`elevdesign.model.car_model`): ``F_0`` is gravity's moment when the centre of mass is
not below the rope hitch (an eccentric load), ``w`` the rail offsets, ``b`` a wrench on the
car at its centre of mass (a sill force or a side force moved there). Simplifications
(docs/MODEL.md): the sill force and a steady side force do not change the suspended weight
(so not the hitch's stiffness), and the car's rotation is small.

Which loads each case is evaluated at: an eccentric load at its own load
(``load_fraction`` x rated, placed at its offset); every other case at every load asked for
(default: ``design.verification_loads`` over the envelope), the load centred.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ModelError
from ..model.car_model import (
    AXES,
    BODY_LOADS,
    COORDINATES,
    OUTPUT_NAMES,
    PARAMETER_NAMES,
    RAIL_INPUTS,
    SHOES,
    build_car_model,
    per_shoe_parameter,
)
from ..model.load_model import mass_properties
from ..model.plant import car_parameters
from ..model.signals import at_shoe
from ..problem.specs import (
    STATIC_KINDS,
    EccentricLoadCase,
    Problem,
    RailOffsetCase,
    SillLoadCase,
    SteadyForceCase,
)
from ..units import G_M_S2

__all__ = ["StaticResult", "StaticReport", "static_response", "static_load_cases",
           "static_case_names", "static_loads", "static_case_inputs", "cases_at_loads"]


@dataclass(frozen=True)
class StaticResult:
    """The static equilibrium of one case at one load (SI; keys ``"x1"``... = axis, shoe).

    Attributes
    ----------
    case, kind : str
        Scenario name and kind.
    load_kg : float
        Passenger load, kg.
    stroke_m : dict of str to float
        Shoe stroke (car point minus roller) at each axis and shoe, m.
    shoe_force_N : dict of str to float
        Force through each shoe's spring (= the roller's force on the rail), N.
    pose : dict of str to float
        The car's static displacement: ``x_m``, ``y_m``, ``yaw_rad``, ``pitch_rad``,
        ``tilt_rad``.
    sill_motion_m : list of float or None
        Displacement (x, y, z) of the sill point, m (sill cases only).
    """

    case: str
    kind: str
    load_kg: float
    stroke_m: dict[str, float]
    shoe_force_N: dict[str, float]
    pose: dict[str, float]
    sill_motion_m: list[float] | None = None

    @property
    def max_stroke_m(self) -> float:
        """Largest |stroke| over the shoes and axes, m."""
        return max(abs(v) for v in self.stroke_m.values())

    @property
    def worst_shoe(self) -> str:
        """Axis and shoe of the largest |stroke|, e.g. ``"x1"``."""
        return max(self.stroke_m, key=lambda k: abs(self.stroke_m[k]))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict.

        Returns
        -------
        dict
            The fields, plus ``max_stroke_m`` and ``worst_shoe``.
        """
        return asdict(self) | {"max_stroke_m": self.max_stroke_m, "worst_shoe": self.worst_shoe}


@dataclass(frozen=True)
class StaticReport:
    """Every static case of a problem at its loads.

    Attributes
    ----------
    problem : str
        Name of the study.
    stroke_limit_m : float
        ``actuator.stroke_limit_m``, m.
    results : list of StaticResult
        One per case and load.
    """

    problem: str
    stroke_limit_m: float
    results: list[StaticResult] = field(default_factory=list)

    def worst(self, case: str) -> StaticResult:
        """The load at which ``case`` strokes most.

        Parameters
        ----------
        case : str
            Scenario name.

        Returns
        -------
        StaticResult
        """
        rows = [r for r in self.results if r.case == case]
        if not rows:
            raise ModelError(f"no static case {case!r}; have {sorted({r.case for r in self.results})}")
        return max(rows, key=lambda r: r.max_stroke_m)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict.

        Returns
        -------
        dict
            ``problem``, ``stroke_limit_m`` and every result.
        """
        return {"problem": self.problem, "stroke_limit_m": self.stroke_limit_m,
                "results": [r.to_dict() for r in self.results]}


def static_case_names(problem: Problem) -> list[str]:
    """Names of the problem's quasi-static scenarios, in file order.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).

    Returns
    -------
    list of str
    """
    return [n for n, s in problem.scenarios.items() if isinstance(s, STATIC_KINDS)]


def static_loads(problem: Problem, case: str, loads: Sequence[float]) -> list[float]:
    """The loads a case is evaluated at: an eccentric load's own, else ``loads``.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    case : str
        Scenario name of a static case.
    loads : sequence of float
        Passenger loads, kg.

    Returns
    -------
    list of float
    """
    sc = problem.scenario(case)
    if isinstance(sc, EccentricLoadCase):
        return [sc.load_fraction * problem.load.rated_kg]
    return [float(v) for v in loads]


def cases_at_loads(problem: Problem, loads: Sequence[float], within_range: bool = False
                   ) -> list[list[tuple[str, float]]]:
    """For each load of ``loads``, the static cases counted there: ``(case, the case's own
    load)``. A case that applies at every load is counted at every one; an eccentric load at
    the load nearest its own (with ``within_range``, only if its load lies within the range
    of ``loads``: a design for the empty car alone does not see the rated load).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    loads : sequence of float
        Passenger loads, kg.
    within_range : bool
        Drop a case whose own load lies outside ``min(loads) .. max(loads)``.

    Returns
    -------
    list of list of (str, float)
    """
    loads = [float(v) for v in loads]
    out: list[list[tuple[str, float]]] = [[] for _ in loads]
    for case in static_case_names(problem):
        for load in static_loads(problem, case, loads):
            if within_range and not min(loads) - 1e-9 <= load <= max(loads) + 1e-9:
                continue
            out[int(np.argmin([abs(load - v) for v in loads]))].append((case, load))
    return out


def static_case_inputs(problem: Problem, sc: Any, load_kg: float
                       ) -> tuple[dict[str, float], np.ndarray, np.ndarray, np.ndarray | None]:
    """What a static case puts on the car at one load.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    sc : StaticCase
        The case (a scenario of a quasi-static kind).
    load_kg : float
        Passenger load, kg.

    Returns
    -------
    tuple
        (model parameters by name, rail offsets ``w`` (8, m), wrench ``b`` at the centre of
        mass (5, N and N m), sill point relative to the centre of mass (m) or None).
    """
    offsets = (sc.offset_x_m, sc.offset_y_m) if isinstance(sc, EccentricLoadCase) else (None, None)
    params = car_parameters(problem, load_kg, offset_x_m=offsets[0], offset_y_m=offsets[1],
                            quasi_static_ok=True)     # statics: the roller model does not enter
    props = mass_properties(problem.car, problem.load, load_kg, *offsets)
    floor_z = -problem.car.b_m + problem.load.floor_height_above_bottom_shoes_m
    w = np.zeros(len(RAIL_INPUTS))
    b = np.zeros(len(BODY_LOADS))
    sill = None
    if isinstance(sc, RailOffsetCase):
        for ax in AXES:
            if ax in sc.axis:
                for i in sc.shoes:
                    w[RAIL_INPUTS.index(at_shoe("rail", ax, i).name)] = sc.offset_m
    elif isinstance(sc, SillLoadCase):
        force = np.array([0.0, 0.0, -sc.force_fraction * problem.load.rated_kg * G_M_S2])
        sill = np.array([sc.sill_x_m - props.cg_x_m, sc.sill_y_m - props.cg_y_m,
                         floor_z - props.cg_z_m])
        b[2:5] = np.cross(sill, force)
    elif isinstance(sc, SteadyForceCase):
        force = np.array([sc.force_x_N, sc.force_y_N, 0.0])
        at = np.array([-props.cg_x_m, -props.cg_y_m,
                       floor_z + sc.height_above_floor_m - props.cg_z_m])
        b[:2] = force[:2]
        b[2:5] = np.cross(at, force)
    return params, w, b, sill


def static_response(problem: Problem, case: str, load_kg: float, **replace_values: float
                    ) -> StaticResult:
    """The static equilibrium of one quasi-static case at one load.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    case : str
        Name of a static scenario (``eccentric_load``, ``sill_load``, ``rail_offset`` or
        ``steady_force``).
    load_kg : float
        Passenger load, kg (an eccentric case uses its own load placement at this load).
    **replace_values : float
        Model parameters to replace by name (e.g. ``ke_x1_N_m``).

    Returns
    -------
    StaticResult
    """
    sc = problem.scenario(case)
    if not isinstance(sc, STATIC_KINDS):
        raise ModelError(f"scenario {case!r} (kind {sc.kind!r}) is not a quasi-static case")
    params, w, b, sill = static_case_inputs(problem, sc, load_kg)
    params.update({k: float(v) for k, v in replace_values.items()})
    pvec = ca.DM([params[n] for n in PARAMETER_NAMES])
    K, Bw, Bb, F0 = (np.asarray(m) for m in build_car_model().static_function(pvec))
    rhs = F0.ravel() + Bw @ w + Bb @ b
    q = np.linalg.solve(K, rhs)
    if not np.all(np.isfinite(q)):
        raise ModelError(f"static case {case!r} at {load_kg:g} kg: the stiffness matrix is "
                         "singular (a coordinate with no spring)")
    coord = dict(zip(COORDINATES, q, strict=True))
    pose = {n: float(coord[n]) for n in COORDINATES[:5]}
    C = np.asarray(build_car_model().state_space_function(pvec)[2])[:, :len(COORDINATES)]
    stroke, force = {}, {}
    for ax in AXES:
        for i in SHOES:
            loc = f"{ax}{i}"
            delta = float(C[OUTPUT_NAMES.index(at_shoe("delta", ax, i).name)] @ q)
            stroke[loc] = delta
            force[loc] = float(params[per_shoe_parameter("ke_N_m", i, ax)] * delta)
    phi = np.array([coord["pitch_rad"], coord["tilt_rad"], coord["yaw_rad"]])
    motion = None
    if sill is not None:
        motion = (np.array([coord["x_m"], coord["y_m"], 0.0]) + np.cross(phi, sill)).tolist()
    return StaticResult(case=case, kind=sc.kind, load_kg=float(load_kg), stroke_m=stroke,
                        shoe_force_N=force, pose=pose, sill_motion_m=motion)


def static_load_cases(problem: Problem, loads: Sequence[float] | None = None,
                      **replace_values: float) -> StaticReport:
    """Every quasi-static case of the problem at its loads.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    loads : sequence of float, optional
        Loads of the cases that apply at every load, kg (default:
        ``design.verification_loads`` spread over the envelope).
    **replace_values : float
        Model parameters to replace by name (e.g. a design's ``ke_x1_N_m``...).

    Returns
    -------
    StaticReport
    """
    loads = problem.load.envelope(problem.design.verification_loads) if loads is None else loads
    results = [static_response(problem, name, load, **replace_values)
               for name in static_case_names(problem)
               for load in static_loads(problem, name, loads)]
    return StaticReport(problem=problem.name, stroke_limit_m=problem.actuator.stroke_limit_m,
                        results=results)
