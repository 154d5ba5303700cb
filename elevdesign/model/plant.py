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
from ..problem.specs import Problem, resolve_load
from .car_model import (
    AXES,
    BODY_INPUTS,
    FORCE_INPUTS,
    OUTPUT_NAMES,
    PARAMETER_NAMES,
    RAIL_INPUTS,
    SHOES,
    STATE_NAMES,
    CarModel,
    build_car_model,
    per_shoe_parameter,
)
from .load_model import mass_properties
from .signals import at_shoe, signal

__all__ = ["Plant", "car_parameters", "build_plant", "build_plants", "actuator_inputs",
           "Actuator", "uniform_shoe_parameters", "case_labels"]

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


def car_parameters(problem: Problem, load_kg: float | None = None, *,
                   offset_x_m: float | None = None, offset_y_m: float | None = None,
                   **replace_values: float) -> dict[str, float]:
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
    **replace_values : float
        Parameters to replace after the load model, by name, e.g. ``ke_x1_N_m=5e4``.

    Returns
    -------
    dict of str to float
    """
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
                 body_loads: bool = False) -> list[Plant]:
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
    """
    model = model or build_car_model()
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
    fmap = model.state_space_function.map(n)
    A, B, C, D = (np.asarray(ca.DM(m)) for m in fmap(ca.DM(pmat)))
    nx = len(STATE_NAMES)
    nu = len(RAIL_INPUTS) + len(FORCE_INPUTS) + len(BODY_INPUTS)
    ny = len(OUTPUT_NAMES)
    cols, input_names = _input_selection(actuators, body_loads)
    rows = list(range(ny)) if outputs is None else [OUTPUT_NAMES.index(_known(o)) for o in outputs]
    out_names = OUTPUT_NAMES if outputs is None else tuple(outputs)
    loads = [float("nan")] * n if load_kg is None else [float(v) for v in load_kg]
    plants = []
    for j in range(n):
        Aj = A[:, j * nx:(j + 1) * nx]
        Bj = B[:, j * nu:(j + 1) * nu][:, cols]
        Cj = C[:, j * nx:(j + 1) * nx][rows]
        Dj = D[:, j * nu:(j + 1) * nu][rows][:, cols]
        plants.append(Plant(A=Aj.copy(), B=Bj.copy(), C=Cj.copy(), D=Dj.copy(),
                            state_names=STATE_NAMES, input_names=input_names,
                            output_names=out_names, parameters=dict(parameter_sets[j]),
                            load_kg=loads[j]))
    return plants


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
                **replace_values: float) -> Plant:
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
    **replace_values : float
        Model parameters to replace by name (see :func:`car_parameters`).
    """
    load = resolve_load(problem, load_kg)
    params = car_parameters(problem, load, **replace_values)
    return build_plants([params], actuators, outputs, model, [load], body_loads)[0]
