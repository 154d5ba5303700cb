"""Numeric plants: the symbolic car model evaluated at one parameter point.

:func:`car_parameters` turns a :class:`~elevdesign.problem.Problem` and a load into
the model's parameter vector (:data:`~elevdesign.model.car_model.PARAMETER_NAMES`);
:func:`build_plant` evaluates the symbolic state space there and keeps the inputs
(8 rail displacements plus the chosen actuator forces) and outputs asked for.
:func:`build_plants` does the same for many parameter points in one CasADi call.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from ..errors import ModelError
from ..problem.choices import QUASI_STATIC_COMMANDS
from ..problem.specs import Problem, resolve_load
from .car_model import (
    AXES,
    BODY_INPUTS,
    FORCE_INPUTS,
    OUTPUT_NAMES,
    PARAMETER_NAMES,
    RAIL_INPUTS,
    SHOES,
    CarModel,
    build_car_model,
    per_shoe_parameter,
)
from .load_model import mass_properties
from .signals import at_shoe, signal

__all__ = ["Plant", "car_parameters", "build_plant", "build_plants", "actuator_inputs",
           "Actuator", "uniform_shoe_parameters", "case_labels", "require_inertial_rollers"]

#: an actuator location: (axis, shoe), e.g. ("x", 1)
Actuator = tuple[str, int]


def actuator_inputs(actuators: Sequence[Actuator]) -> tuple[str, ...]:
    """Input names of the force inputs at the given (axis, shoe) locations."""
    names = []
    for axis, shoe in actuators:
        if axis not in AXES or shoe not in SHOES:
            raise ModelError(f"actuator location {(axis, shoe)!r}: axis must be one of {AXES} "
                             f"and shoe one of {SHOES}")
        names.append(at_shoe("force", axis, shoe).name)
    if len(set(names)) != len(names):
        raise ModelError(f"actuator locations repeat: {list(actuators)!r}")
    return tuple(names)


_UNIT_OF_KIND = {"ke": "N_m", "ce": "N_s_m", "kr": "N_m", "cr": "N_s_m"}


def uniform_shoe_parameters(values: Mapping[str, float]) -> dict[str, float]:
    """Per-shoe model parameters giving every shoe the same value per axis.

    Parameters
    ----------
    values : mapping of str to float
        ``{"ke_x": N/m, "ce_y": N s/m, ...}``: one value per kind and axis.

    Examples
    --------
    >>> uniform_shoe_parameters({"ke_x": 5e4})["ke_x3_N_m"]
    50000.0
    """
    out = {}
    for key, value in values.items():
        kind, axis = key.split("_")
        for i in SHOES:
            out[per_shoe_parameter(f"{kind}_{_UNIT_OF_KIND[kind]}", i, axis)] = float(value)
    return out


def case_labels(plants: Sequence[Plant]) -> tuple[str, ...]:
    """``"load=<kg>kg"`` for plants made at a load, else the case index."""
    return tuple(f"load={p.load_kg:g}kg" if np.isfinite(p.load_kg) else str(c)
                 for c, p in enumerate(plants))


def require_inertial_rollers(problem: Problem) -> None:
    """Refuse a problem with quasi-static rollers in a computation built on the inertial
    model (everything but ``simulate``, ``modes`` and ``static``), with the reason.

    Parameters
    ----------
    problem : Problem
        The study.

    Raises
    ------
    ModelError
        If ``shoes.roller_model`` is not ``"inertial"``.
    """
    if problem.shoes.roller_model != "inertial":
        raise ModelError(
            f"{problem.source}: shoes.roller_model = {problem.shoes.roller_model!r} (massless "
            f"rollers) is supported by {', '.join(QUASI_STATIC_COMMANDS)} only; the design, "
            "the controllers, the certificates and the Monte Carlo study are built on rollers "
            "with mass: set shoes.roller_model = 'inertial' (a roller mass of 10 g or more)")


def car_parameters(problem: Problem, load_kg: float | None = None, *,
                   offset_x_m: float | None = None, offset_y_m: float | None = None,
                   quasi_static_ok: bool = False, **replace_values: float) -> dict[str, float]:
    """Model parameters (SI, named as :data:`PARAMETER_NAMES`) of the car at a load.

    Parameters
    ----------
    problem : Problem
        The study.
    load_kg : float, optional
        Passenger load, kg (default ``problem.load.nominal_kg``; checked by
        :func:`~elevdesign.problem.specs.resolve_load`).
    offset_x_m, offset_y_m : float, optional
        Load placement offset from the floor centre, m (default from the problem).
    quasi_static_ok : bool
        The caller builds the model the problem's ``shoes.roller_model`` names (default
        False: a problem with quasi-static rollers is refused,
        :func:`require_inertial_rollers`).
    **replace_values : float
        Parameters to replace after the load model, by name, e.g. ``ke_x1_N_m=5e4``.

    Returns
    -------
    dict of str to float
    """
    if not quasi_static_ok:
        require_inertial_rollers(problem)
    load = resolve_load(problem, load_kg)
    props = mass_properties(problem.car, problem.load, load, offset_x_m, offset_y_m).as_dict()
    params: dict[str, float] = {k: float(v) for k, v in props.items() if k in PARAMETER_NAMES}
    params["d_m"] = problem.car.d_m
    sus = problem.suspension
    params["gravity_m_s2"] = sus.gravity_m_s2
    params["hitch_x_m"], params["hitch_y_m"] = sus.hitch_x_m, sus.hitch_y_m
    params["hitch_z_m"] = sus.hitch_height(problem.car) - props["cg_z_m"]
    params["rope_length_m"] = sus.rope_length_m
    shoes = problem.shoes
    for i in SHOES:
        params[per_shoe_parameter("roller_mass_kg", i)] = shoes.value("roller_mass_kg", i)
        for ax in AXES:
            for kind, key in (("ke_N_m", "ke"), ("ce_N_s_m", "ce"), ("kr_N_m", "kr"),
                              ("cr_N_s_m", "cr")):
                params[per_shoe_parameter(kind, i, ax)] = shoes.value(f"{key}_{ax}", i)
    for name, value in replace_values.items():
        if name not in params:
            raise ModelError(f"unknown model parameter {name!r}; known: {', '.join(PARAMETER_NAMES)}")
        params[name] = float(value)
    missing = set(PARAMETER_NAMES) - set(params)
    if missing:  # pragma: no cover - guards the name tables against drift
        raise ModelError(f"parameters not set: {sorted(missing)}")
    return {name: params[name] for name in PARAMETER_NAMES}


@dataclass(frozen=True)
class Plant:
    """Continuous-time linear state space of the car at one parameter point.

    ``ẋ = A x + B u``, ``y = C x + D u``; all SI. Inputs are the 8 rail
    displacements (m) followed by the chosen actuator forces (N) and, when asked for, the
    five body loads (N, N m, at the car's reference point;
    :data:`~elevdesign.model.car_model.BODY_INPUTS`).

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        State-space matrices.
    state_names, input_names, output_names : tuple of str
        Names with units (e.g. ``"x_m"``, ``"force_x1_N"``, ``"acc_floor_x_m_s2"``).
    parameters : dict of str to float
        The parameter point (SI), see :data:`~elevdesign.model.car_model.PARAMETER_NAMES`.
    load_kg : float
        Passenger load the parameters were made for (``nan`` if not from a load).
    rollers : str
        Roller model, ``"inertial"`` or ``"quasi_static"`` (massless rollers; 18 states).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    parameters: Mapping[str, float] = field(default_factory=dict)
    load_kg: float = float("nan")
    rollers: str = "inertial"

    @property
    def n_states(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def rail_input_indices(self) -> np.ndarray:
        """Indices of the rail-displacement inputs in ``input_names``."""
        return np.array([k for k, n in enumerate(self.input_names) if signal(n).kind == "rail"],
                        int)

    @property
    def body_input_indices(self) -> np.ndarray:
        """Indices of the body-load inputs in ``input_names`` (empty unless built with
        ``body_loads=True``)."""
        return np.array([k for k, n in enumerate(self.input_names) if n in BODY_INPUTS], int)

    @property
    def force_input_indices(self) -> np.ndarray:
        """Indices of the actuator-force inputs in ``input_names``."""
        return np.array([k for k, n in enumerate(self.input_names) if signal(n).kind == "force"],
                        int)

    def output_index(self, name: str) -> int:
        """Index of output ``name``; :class:`ModelError` listing the outputs if unknown.

        Parameters
        ----------
        name : str
            Output name.
        """
        try:
            return self.output_names.index(name)
        except ValueError:
            raise ModelError(f"unknown output {name!r}; outputs are: "
                             f"{', '.join(self.output_names)}") from None

    def signal_matrices(self, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """``(C, D)`` rows of the named outputs, or of states (a state ``x_i`` is the row
        ``e_i`` with no feed-through): what a controller that measures them reads.

        Parameters
        ----------
        names : sequence of str
            Output or state names.
        """
        rows_c, rows_d = [], []
        for n in names:
            if n in self.output_names:
                k = self.output_names.index(n)
                rows_c.append(self.C[k])
                rows_d.append(self.D[k])
            elif n in self.state_names:
                e = np.zeros(self.n_states)
                e[self.state_names.index(n)] = 1.0
                rows_c.append(e)
                rows_d.append(np.zeros(len(self.input_names)))
            else:
                raise ModelError(f"unknown signal {name_hint(n)}; outputs are: "
                                 f"{', '.join(self.output_names)}; states are: "
                                 f"{', '.join(self.state_names)}")
        nu = len(self.input_names)
        return (np.array(rows_c).reshape(len(names), self.n_states),
                np.array(rows_d).reshape(len(names), nu))

    def select_outputs(self, names: Sequence[str]) -> Plant:
        """The same plant with only the outputs ``names`` (in that order).

        Parameters
        ----------
        names : sequence of str
            Outputs to keep, in this order.
        """
        idx = [self.output_index(n) for n in names]
        return replace(self, C=self.C[idx], D=self.D[idx], output_names=tuple(names))

    def to_control(self, name: str = "car") -> object:
        """python-control ``StateSpace`` with named states, inputs and outputs.

        Parameters
        ----------
        name : str
            Name of the python-control system.
        """
        import control

        return control.ss(self.A, self.B, self.C, self.D, states=list(self.state_names),
                          inputs=list(self.input_names), outputs=list(self.output_names),
                          name=name)

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A (rad/s), sorted by magnitude."""
        lam = np.linalg.eigvals(self.A)
        return lam[np.argsort(np.abs(lam), kind="stable")]

    def steady_state(self, u: np.ndarray) -> np.ndarray:
        """State of static equilibrium under a constant input ``u``.

        Parameters
        ----------
        u : numpy.ndarray
            Constant input (n_inputs,) in SI units.
        """
        return -np.linalg.solve(self.A, self.B @ np.asarray(u, float))


def _input_selection(actuators: Sequence[Actuator], body_loads: bool
                     ) -> tuple[list[int], tuple[str, ...]]:
    force_names = actuator_inputs(actuators)
    all_inputs = RAIL_INPUTS + FORCE_INPUTS + BODY_INPUTS
    names = RAIL_INPUTS + force_names + (BODY_INPUTS if body_loads else ())
    return [all_inputs.index(n) for n in names], names


def build_plants(parameter_sets: Sequence[Mapping[str, float]],
                 actuators: Sequence[Actuator] = (), outputs: Sequence[str] | None = None,
                 model: CarModel | None = None, load_kg: Sequence[float] | None = None,
                 body_loads: bool = False, rollers: str = "inertial") -> list[Plant]:
    """Evaluate the symbolic model at many parameter points in one CasADi call.

    Parameters
    ----------
    parameter_sets : sequence of mapping
        Each a full parameter dict (see :func:`car_parameters`).
    actuators : sequence of (axis, shoe)
        Where actuator forces act (their inputs follow the 8 rail inputs).
    outputs : sequence of str, optional
        Output names to keep (default: all of :data:`OUTPUT_NAMES`).
    model : CarModel, optional
        A prebuilt symbolic model (default: :func:`build_car_model`).
    load_kg : sequence of float, optional
        Load of each parameter set, recorded in the plants.
    body_loads : bool
        Keep the five body-load inputs (after the forces), for aerodynamic scenarios.
    rollers : str
        ``"inertial"`` (default) or ``"quasi_static"`` (massless rollers: 18 states). With
        quasi-static rollers on damped tyres (``cr > 0``) the accelerations and the stroke
        rates follow the rail's velocity directly and are not defined for a rail given as
        displacements: by default those outputs are left out, and asking for one is refused.
    """
    model = model or build_car_model(rollers=rollers)
    if model.rollers != rollers:
        raise ModelError(f"build_plants: the model given has {model.rollers} rollers, "
                         f"rollers={rollers!r} was asked for")
    n = len(parameter_sets)
    if n == 0:
        return []
    pmat = np.empty((len(PARAMETER_NAMES), n))
    for j, ps in enumerate(parameter_sets):
        unknown = set(ps) - set(PARAMETER_NAMES)
        if unknown:
            raise ModelError(f"unknown model parameters {sorted(unknown)}")
        pmat[:, j] = [ps[name] for name in PARAMETER_NAMES]
    if not np.all(np.isfinite(pmat)):
        raise ModelError("a model parameter is not finite")
    if rollers == "quasi_static":
        _check_massless_rollers(pmat)
    fmap = model.state_space_function.map(n)
    A, B, C, D = (np.asarray(ca.DM(m)) for m in fmap(ca.DM(pmat)))
    nx = len(model.state_names)
    nu = len(RAIL_INPUTS) + len(FORCE_INPUTS) + len(BODY_INPUTS)
    cols, input_names = _input_selection(actuators, body_loads)
    rate_fed = _rail_rate_outputs(model, pmat)
    if outputs is None:
        out_names = tuple(o for o in OUTPUT_NAMES if o not in rate_fed)
    else:
        out_names = tuple(_known(o) for o in outputs)
        refused = [o for o in out_names if o in rate_fed]
        if refused:
            raise ModelError(
                f"outputs {', '.join(refused)}: with massless (quasi-static) rollers on damped "
                "tyres (cr > 0) they follow the rail's velocity directly, which a simulation "
                "driven by rail displacements does not define; ask for displacements and car "
                "velocities only, set the tyre damping cr to 0, or use inertial rollers")
    rows = [OUTPUT_NAMES.index(o) for o in out_names]
    loads = [float("nan")] * n if load_kg is None else [float(v) for v in load_kg]
    plants = []
    for j in range(n):
        Aj = A[:, j * nx:(j + 1) * nx]
        Bj = B[:, j * nu:(j + 1) * nu][:, cols]
        Cj = C[:, j * nx:(j + 1) * nx][rows]
        Dj = D[:, j * nu:(j + 1) * nu][rows][:, cols]
        plants.append(Plant(A=Aj.copy(), B=Bj.copy(), C=Cj.copy(), D=Dj.copy(),
                            state_names=model.state_names, input_names=input_names,
                            output_names=out_names, parameters=dict(parameter_sets[j]),
                            load_kg=loads[j], rollers=model.rollers))
    return plants


def _check_massless_rollers(pmat: np.ndarray) -> None:
    """A massless roller moves only through the dampers across it: refuse ce + cr = 0."""
    for i in SHOES:
        for ax in AXES:
            damping = sum(pmat[PARAMETER_NAMES.index(per_shoe_parameter(kind, i, ax))]
                          for kind in ("ce_N_s_m", "cr_N_s_m"))
            if np.any(damping <= 0):
                raise ModelError(
                    f"quasi-static rollers: roller {ax}{i} has no damping across it (ce + cr = "
                    "0), so a massless roller has no dynamics of its own (it would jump with "
                    "every rail step); give the shoe damper ce or the tyre damping cr a "
                    "positive value, or use inertial rollers")


def _rail_rate_outputs(model: CarModel, pmat: np.ndarray) -> set[str]:
    """Outputs with a feed-through of the rail velocity at any of the parameter points."""
    if model.rollers == "inertial":
        return set()
    E = np.asarray(ca.DM(model.rail_rate_function.map(pmat.shape[1])(ca.DM(pmat))))
    fed = np.any(E != 0, axis=1)
    return {name for name, f in zip(OUTPUT_NAMES, fed, strict=True) if f}


def name_hint(name: str) -> str:
    """``'name'`` quoted for messages."""
    return repr(name)


def _known(name: str) -> str:
    if name not in OUTPUT_NAMES:
        raise ModelError(f"unknown output {name!r}; outputs are: {', '.join(OUTPUT_NAMES)}")
    return name


def build_plant(problem: Problem, load_kg: float | None = None,
                actuators: Sequence[Actuator] = (), outputs: Sequence[str] | None = None,
                model: CarModel | None = None, body_loads: bool = False,
                quasi_static_ok: bool = False, **replace_values: float) -> Plant:
    """The car of ``problem`` at ``load_kg`` as a numeric :class:`Plant`.

    Parameters
    ----------
    problem : Problem
        The study.
    load_kg : float, optional
        Passenger load, kg (default ``problem.load.nominal_kg``).
    actuators : sequence of (axis, shoe)
        Actuator locations, e.g. ``[("x", 1), ("y", 1)]``.
    outputs : sequence of str, optional
        Outputs to keep (default all).
    model : CarModel, optional
        A prebuilt symbolic model.
    body_loads : bool
        Keep the body-load inputs (forces and moments on the car, after the actuator forces).
    quasi_static_ok : bool
        Build the roller model the problem names (``shoes.roller_model``); default False:
        a problem with quasi-static rollers is refused (:func:`require_inertial_rollers`),
        for callers whose computations assume rollers with mass.
    **replace_values : float
        Model parameters to replace by name (see :func:`car_parameters`).
    """
    load = resolve_load(problem, load_kg)
    params = car_parameters(problem, load, quasi_static_ok=quasi_static_ok, **replace_values)
    rollers = problem.shoes.roller_model if quasi_static_ok else "inertial"
    return build_plants([params], actuators, outputs, model, [load], body_loads, rollers)[0]
