"""The car as a descriptor system that is *exactly affine in the passenger load*.

The symbolic model's coordinates sit at the centre of mass of car + load, which moves with
the load, so its matrices depend on the load rationally. Expressed instead in coordinates
fixed in the car body -- the displacements of five car points at the shoes (plus the eight
rollers) -- kinetic energy is additive in the load (a uniform box of fixed size whose mass
scales), the springs, dampers, rails and motors act at body-fixed points, and so

    E(l) x' = A(l) x + B_w w + B_u u,   E(l) = diag(I, M_f(l), I),   M_f(l) affine in l,

with ``B_w``, ``B_u`` and every output map independent of the load ``l``, and ``A(l) = A +
s A1`` affine too: with gravity the hitch's restoring stiffness ``m g h`` and the pendulum
``m g / L`` grow with the suspended mass (``m h`` and ``m`` are affine in the load), so only
the stiffness block of ``A`` moves (``A1 = 0`` without gravity). The load envelope is then
*exactly* the segment between the two ends. The certificates treat ``A`` as a polytope with
vertices ``A`` and ``A + A1`` for every ``E(s)``: a superset of the segment, so still a
guarantee (exact without gravity).
:func:`load_descriptor` builds it from the model's own matrices and *checks* the claim at
many loads (the deviation is reported; above 1e-8 relative it refuses).

State ``x = [q_f; v_f; f]``: body-point and roller displacements (m), their rates (m/s) and,
with a current-loop lag, the motor forces (N); ``u`` are force commands (N), ``w`` rail
displacements (m).

Roller (tyre) damping ``cr > 0`` puts the rail's *velocity* into the equations (``M q'' + C
q' + K q = B_w w + B_wd w' + ...``). As in the centre-of-mass plant
(:mod:`~elevdesign.model.lagrange`) the rate state is then ``v = q' - H w`` with ``H = M^-1
B_wd``: ``B_wd`` acts on the rollers only and their masses do not depend on the load, so
``H`` is a constant (checked), and

    q_f' = v_f + H w,   M_f(l) v_f' = -K q_f - C v_f + (B_w - C H) w + B_f f,

still affine in the load, with ``B_w`` now also in the displacement rows. The roller's true
rate is ``v_r + H w``: the stroke rates (``delta_rate_*``) read the rail directly
(``LoadDescriptor.signal_feedthrough``), so a law that feeds them back has a rail
feed-through, which the certificates carry. A step of the rail makes the roller's velocity
jump by ``H`` times the step; ``v`` stays continuous, which is why it is the state (and why
holding the rail over a sample, as the simulator does, is exact in it).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

from ..errors import ModelError
from ..problem.specs import Problem
from .actuator import ActuatorModel, actuated_plant, motor_force_names
from .car_model import AXES, FORCE_INPUTS, PARAMETER_NAMES, SHOES, build_car_model
from .plant import Plant, build_plants, car_parameters
from .signals import signal

__all__ = ["LoadDescriptor", "load_descriptor", "shoe_scaled_parameters", "ENCLOSURE_TOLERANCE"]

#: largest relative deviation from exact affinity accepted
ENCLOSURE_TOLERANCE = 1e-8
_NQ = 13
_CAR_POINTS = tuple(f"car_{ax}{i}_m" for ax in AXES for i in SHOES)


@dataclass(frozen=True)
class LoadDescriptor:
    """``E(s) x' = A x + B_w w + B_u u`` with ``E(s) = E0 + s E1``, ``s`` = load fraction.

    Attributes
    ----------
    E0, E1, A, A1, B_w, B_u : numpy.ndarray
        Descriptor matrices (SI, unscaled), ``E(s) = E0 + s E1``, ``A(s) = A + s A1``,
        ``s = (l - load_min_kg) / (load_max_kg - load_min_kg)``.
    state_names, force_names : tuple of str
        Names of ``x`` and ``u``.
    load_min_kg, load_max_kg : float
        The envelope.
    signals : dict of str to numpy.ndarray
        Row map (1, n) from ``x`` to each body-fixed signal: ``car_*``, ``delta_*``,
        ``vel_*``, ``delta_rate_*`` (and ``motor_force_*`` with a lag).
    signal_feedthrough : dict of str to numpy.ndarray
        Row map (1, 8) from the rails ``w`` to each signal (``signal = row x + feedthrough
        w``): zero except the stroke rates with roller damping ``cr > 0``.
    rail_rate_shift : numpy.ndarray
        ``H`` (n_q, 8) of ``v = q' - H w`` (zero without roller damping).
    floor_acceleration : numpy.ndarray
        (2, n_q): ``acc_floor_{x,y} = S q_f''`` (m/s^2).
    enclosure_error : float
        Largest relative deviation from exact affinity found at ``check_loads_kg``.
    check_loads_kg : tuple of float
        Loads the claim was checked at (including loads between the vertices).
    """

    E0: np.ndarray
    E1: np.ndarray
    A: np.ndarray
    A1: np.ndarray
    B_w: np.ndarray
    B_u: np.ndarray
    state_names: tuple[str, ...]
    force_names: tuple[str, ...]
    load_min_kg: float
    load_max_kg: float
    signals: dict[str, np.ndarray]
    floor_acceleration: np.ndarray
    enclosure_error: float
    check_loads_kg: tuple[float, ...]
    point_rows: tuple[str, ...]
    signal_feedthrough: dict[str, np.ndarray]
    rail_rate_shift: np.ndarray

    @property
    def has_rail_rate(self) -> bool:
        """Roller damping present: the rate state is shifted and stroke rates read the rail."""
        return bool(np.any(self.rail_rate_shift))

    @property
    def n_states(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    def fraction(self, load_kg: float) -> float:
        """``s`` of a load.

        Parameters
        ----------
        load_kg : float
            Passenger load, kg.
        """
        return (load_kg - self.load_min_kg) / (self.load_max_kg - self.load_min_kg)

    def E(self, load_kg: float) -> np.ndarray:
        """``E`` at a load.

        Parameters
        ----------
        load_kg : float
            Passenger load, kg.
        """
        return self.E0 + self.fraction(load_kg) * self.E1

    def signal_rows(self, names: tuple[str, ...] | list[str]) -> np.ndarray:
        """Stacked row maps of body-fixed signals.

        Parameters
        ----------
        names : tuple[str, ...] or list[str]
            Body-fixed signal names (see ``signals``).
        """
        missing = [n for n in names if n not in self.signals]
        if missing:
            raise ModelError(f"signals {missing} are not body-fixed outputs of the descriptor; "
                             f"available: {', '.join(self.signals)}")
        return np.vstack([self.signals[n] for n in names])

    def signal_feedthrough_rows(self, names: tuple[str, ...] | list[str]) -> np.ndarray:
        """Stacked rail feed-through rows (n_signals, 8) of body-fixed signals.

        Parameters
        ----------
        names : tuple[str, ...] or list[str]
            Body-fixed signal names (see ``signals``).
        """
        self.signal_rows(names)                       # the same refusal for unknown names
        return np.vstack([self.signal_feedthrough[n] for n in names])

    def transform(self, plant: Plant, actuator: ActuatorModel | None = None) -> np.ndarray:
        """``T`` with ``x_descriptor = T x_plant`` for a centre-of-mass plant (actuated with
        ``actuator`` if given) of this car at any load.

        Parameters
        ----------
        plant : Plant
            The centre-of-mass plant at one load.
        actuator : ActuatorModel, optional
            Motors whose lag states are appended (default: none).
        """
        T = _point_transform(plant, self.point_rows)
        blocks = [T, T] + ([np.eye(self.n_states - 2 * _NQ)] if self.n_states > 2 * _NQ else [])
        return scipy.linalg.block_diag(*blocks)

    def state_space(self, load_kg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(E^-1 A, E^-1 B_w, E^-1 B_u)`` at a load (ordinary state space, SI).

        Parameters
        ----------
        load_kg : float
            Passenger load, kg.
        """
        E = self.E(load_kg)
        A = self.A + self.fraction(load_kg) * self.A1
        return tuple(np.linalg.solve(E, M) for M in (A, self.B_w, self.B_u))


def _point_transform(plant: Plant, points: tuple[str, ...]) -> np.ndarray:
    """``T`` with ``q_body = T q`` for the plant's coordinates: the five car points' rows,
    then the rollers unchanged."""
    T = np.eye(_NQ)
    T[:5] = plant.signal_matrices(list(points))[0][:, :_NQ]
    return T


def shoe_scaled_parameters(problem: Problem, load_kg: float, ke_factor: float = 1.0,
                           ce_factor: float = 1.0) -> dict[str, float]:
    """The car's parameters at a load with every shoe's ``ke`` and ``ce`` scaled."""
    params = car_parameters(problem, float(load_kg))
    for name in params:
        if name.startswith("ke_"):
            params[name] *= ke_factor
        elif name.startswith("ce_"):
            params[name] *= ce_factor
    return params


def _point_selection(plant: Plant) -> tuple[str, ...]:
    """Five car points at the shoes whose displacements fix the car's five rigid DOFs."""
    C8 = plant.signal_matrices(list(_CAR_POINTS))[0][:, :5]
    _, _, piv = scipy.linalg.qr(C8.T, pivoting=True)
    if np.linalg.matrix_rank(C8[piv[:5]]) < 5:
        raise ModelError("the shoe points do not determine the car's rigid-body motion")
    return tuple(_CAR_POINTS[k] for k in sorted(piv[:5]))


def load_descriptor(problem: Problem, actuator: ActuatorModel | None = None,
                    n_check: int = 41, ke_factor: float = 1.0,
                    ce_factor: float = 1.0) -> LoadDescriptor:
    """The problem's car over its load envelope, affine in the load (see module doc).

    Parameters
    ----------
    problem : Problem
        The study (envelope ``load.min_kg`` .. ``load.rated_kg``).
    actuator : ActuatorModel, optional
        Motors (their lag becomes states; their commands the inputs ``u``).
    n_check : int
        Loads at which affinity is checked (evenly spaced, vertices included).
    ke_factor, ce_factor : float
        Every shoe spring ``ke`` / damper ``ce`` multiplied by this (tolerance corners).

    Raises
    ------
    ModelError
        The model is not affine in the load to :data:`ENCLOSURE_TOLERANCE` (e.g. a load
        model that changes the car's geometry), or roller damping ties the rail's velocity
        to a coordinate whose mass depends on the load.
    """
    lo, hi = problem.load.min_kg, problem.load.rated_kg
    if not hi > lo:
        raise ModelError(f"load envelope {lo:g}..{hi:g} kg is empty: certificates need "
                         "load.rated_kg > load.min_kg")
    loads = problem.load.envelope(n_check)
    params = [shoe_scaled_parameters(problem, v, ke_factor, ce_factor) for v in loads]
    locations = () if actuator is None else actuator.locations
    plants = build_plants(params, locations, load_kg=list(loads))
    model = build_car_model()
    fmap = model.matrices_function.map(n_check)
    pmat = ca.DM(np.array([[ps[n] for n in PARAMETER_NAMES] for ps in params]).T)
    M_all, C_all, K_all, Bw_all, Bwd_all, Bf_all = (np.asarray(ca.DM(m)) for m in fmap(pmat))
    points = _point_selection(plants[0])
    f_cols = [FORCE_INPUTS.index(plants[0].input_names[k]) for k in plants[0].force_input_indices]
    fixed = []
    for j, plant in enumerate(plants):
        sl = slice(j * _NQ, (j + 1) * _NQ)
        T = _point_transform(plant, points)
        Ti = np.linalg.inv(T)
        M, C, K = M_all[:, sl], C_all[:, sl], K_all[:, sl]
        Bw = Bw_all[:, j * 8:(j + 1) * 8]
        # roller damping: v = q' - H w with H = M^-1 B_wd (the plant's own shift)
        H = np.linalg.solve(M, Bwd_all[:, j * 8:(j + 1) * 8])
        Bf = Bf_all[:, j * 8:(j + 1) * 8][:, f_cols] if f_cols else np.zeros((_NQ, 0))
        Ti2 = scipy.linalg.block_diag(Ti, Ti)
        names = [n for n in plant.output_names if signal(n).kind in ("car", "delta", "delta_rate", "vel")]
        Crows, Drows = plant.signal_matrices(names)
        # floor acceleration = S_cg q'' with q'' = A_low x + B_low u (exactly, by construction)
        Cacc, _ = plant.signal_matrices(["acc_floor_x_m_s2", "acc_floor_y_m_s2"])
        A_low = plant.A[_NQ:]
        S_cg = np.linalg.lstsq(A_low.T, Cacc.T, rcond=None)[0].T
        fixed.append({"M": Ti.T @ M @ Ti, "K": Ti.T @ K @ Ti, "C": Ti.T @ C @ Ti,
                      "Bw": Ti.T @ (Bw - C @ H), "Bf": Ti.T @ Bf, "rows": Crows @ Ti2,
                      "rows_w": Drows[:, :8].copy(), "H": T @ H,
                      "acc": S_cg @ Ti, "acc_fit": float(np.abs(S_cg @ A_low - Cacc).max())})
    first, last = fixed[0], fixed[-1]
    err = 0.0
    for j, f in enumerate(fixed):
        s = (loads[j] - lo) / (hi - lo)
        ref = {key: first[key] + s * (last[key] - first[key]) for key in ("M", "K")}
        for key in ("M", "K", "C", "Bw", "Bf", "rows", "rows_w", "H", "acc"):
            target = ref.get(key, first[key])
            if target.size == 0:
                continue
            if not np.any(target) and not np.any(f[key]):
                continue
            scale = max(np.abs(target).max(), 1e-300)
            err = max(err, float(np.abs(f[key] - target).max() / scale))
        err = max(err, f["acc_fit"] / max(np.abs(f["acc"]).max(), 1e-300))
    H = first["H"]
    h_scale = max(np.abs(H).max(), 1e-300)
    if (np.abs(H[:5]).max() > 1e-12 * h_scale
            or np.abs(first["acc"] @ H).max() > 1e-10 * h_scale * np.abs(first["acc"]).max()):
        raise ModelError("roller damping ties the rail's velocity to the car body (not only to "
                         "the rollers): the shifted rate state would depend on the load")
    if err > ENCLOSURE_TOLERANCE:
        raise ModelError(f"the car is not affine in the load in body-fixed coordinates "
                         f"(deviation {err:.2e} relative > {ENCLOSURE_TOLERANCE:g}); the load "
                         "model must keep the car's geometry fixed")
    # round-off dust (e.g. 1e-17 of a y-coordinate in an x-signal) would hide that the x
    # and y families decouple; entries below 1e-13 of their row's largest are exact zeros,
    # and the fit is checked again after cleaning
    acc_clean = _without_dust(first["acc"], by_row=True)
    for plant in plants:
        Cacc = plant.signal_matrices(["acc_floor_x_m_s2", "acc_floor_y_m_s2"])[0]
        T = _point_transform(plant, points)
        fit = np.abs(acc_clean @ T @ plant.A[_NQ:] - Cacc).max() / np.abs(Cacc).max()
        err = max(err, float(fit))
    if err > ENCLOSURE_TOLERANCE:
        raise ModelError(f"floor acceleration is not a fixed combination of body-point "
                         f"accelerations (deviation {err:.2e})")
    first = dict(first, acc=acc_clean, rows=_without_dust(first["rows"], by_row=True),
                 rows_w=_without_dust(first["rows_w"]), H=_without_dust(H))
    nf = first["Bf"].shape[1]
    lag = 0.0 if actuator is None else actuator.lag_s
    n_motor = nf if (nf and lag > 0) else 0
    n = 2 * _NQ + n_motor
    I = np.eye(_NQ)

    def E_of(Mf: np.ndarray) -> np.ndarray:
        return scipy.linalg.block_diag(I, Mf, np.eye(n_motor))

    A = np.zeros((n, n))
    A[:_NQ, _NQ:2 * _NQ] = I
    A[_NQ:2 * _NQ, :_NQ] = -first["K"]
    A[_NQ:2 * _NQ, _NQ:2 * _NQ] = -first["C"]
    A1 = np.zeros((n, n))
    dK = last["K"] - first["K"]           # the load's stiffness (gravity); round-off dust -> 0
    dK[np.abs(dK) < 1e-12 * np.abs(first["K"]).max()] = 0.0
    A1[_NQ:2 * _NQ, :_NQ] = -dK
    B_w = np.vstack([first["H"], first["Bw"], np.zeros((n_motor, 8))])
    B_u = np.zeros((n, nf))
    if n_motor:
        A[_NQ:2 * _NQ, 2 * _NQ:] = first["Bf"]
        A[2 * _NQ:, 2 * _NQ:] = -np.eye(nf) / lag
        B_u[2 * _NQ:] = np.eye(nf) / lag
    elif nf:
        B_u[_NQ:2 * _NQ] = first["Bf"]
    signals, feedthrough = {}, {}
    rows_w = first["rows_w"]
    for k, name in enumerate(names):
        row = np.zeros((1, n))
        row[0, :2 * _NQ] = first["rows"][k]
        signals[name] = row
        feedthrough[name] = rows_w[k:k + 1].copy()
    force_names = tuple(plants[0].input_names[k] for k in plants[0].force_input_indices)
    for k, fname in enumerate(force_names if n_motor else ()):
        row = np.zeros((1, n))
        row[0, 2 * _NQ + k] = 1.0
        signals[motor_force_names((fname,))[0]] = row
        feedthrough[motor_force_names((fname,))[0]] = np.zeros((1, 8))
    state_names = plants[0].state_names + motor_force_names(force_names[:n_motor])
    return LoadDescriptor(
        E0=E_of(first["M"]), E1=E_of(last["M"]) - E_of(first["M"]), A=A, A1=A1, B_w=B_w, B_u=B_u,
        state_names=state_names, force_names=force_names, load_min_kg=float(lo),
        load_max_kg=float(hi), signals=signals, floor_acceleration=first["acc"],
        enclosure_error=err, check_loads_kg=tuple(float(v) for v in loads), point_rows=points,
        signal_feedthrough=feedthrough, rail_rate_shift=first["H"])


def _without_dust(M: np.ndarray, by_row: bool = False) -> np.ndarray:
    """``M`` with round-off dust set to exact zeros: entries below 1e-13 of their row's
    largest (``by_row``) or of the matrix's largest (so that decoupled families stay
    decoupled)."""
    out = M.copy()
    top = np.abs(out).max(axis=1, keepdims=True) if by_row else np.abs(out).max(initial=0.0)
    out[np.abs(out) < 1e-13 * np.maximum(top, 1e-300)] = 0.0
    return out


def check_against_plant(desc: LoadDescriptor, plant: Plant, actuator: ActuatorModel | None
                        ) -> float:
    """Largest relative difference between the descriptor's state space (``A`` and the
    rails' input ``B_w``) at the plant's load and the (actuated) centre-of-mass plant mapped
    into body-fixed coordinates."""
    model = actuated_plant(plant, actuator) if actuator is not None else plant
    T = desc.transform(plant, actuator)
    A_ref = T @ model.A @ np.linalg.inv(T)
    Bw_ref = T @ model.B[:, model.rail_input_indices]
    A, Bw, _ = desc.state_space(plant.load_kg)
    return float(max(np.abs(A - A_ref).max() / np.abs(A_ref).max(),
                     np.abs(Bw - Bw_ref).max() / np.abs(Bw_ref).max()))
