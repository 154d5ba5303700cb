"""Closed loops of the active shoe over the load envelope, as certificate-ready systems.

Joins :mod:`elevdesign.model.descriptor` (the car affine in the load) and :mod:`elevdesign.certify.lmi`
(the certificates): a linear controller -- none (passive), the paper's PD + compensation or
sky-hook (static feedback of body-fixed signals), or full-state feedback on the body-fixed
state -- closes the loop in the descriptor; the result is scaled ("energy coordinates":
displacements by ``1/sqrt(K_ii)``, rates by ``1/sqrt(M_ii)``, motor forces by 100 N, rails
in mm) into an :class:`~elevdesign.certify.lmi.AffineSystem`. The controllers are linear: no force
limit, and the 1 kHz sample-and-hold is treated as continuous (the certificates are for that
model; the truth check of :func:`true_norms` uses the same model, built independently from
the centre-of-mass plant with python-control).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from ..control.factory import actuator_model, lqr_controller, pd_controller, skyhook_controller
from ..control.laws import StateFeedbackController
from ..errors import ModelError
from ..model.actuator import ActuatorModel, actuated_plant
from ..model.descriptor import LoadDescriptor, shoe_scaled_parameters
from ..model.plant import build_plant, build_plants
from ..problem.choices import CERTIFIED_CONTROLLERS, CERTIFIED_OUTPUTS
from ..problem.specs import Problem
from .lmi import AffineSystem

__all__ = ["LinearController", "controller_for", "affine_system", "true_norms",
           "simulator_controller", "tolerance_corners",
           "tolerance_closed_loops"]

#: performance channels: rail displacements (mm) to ...
_NQ = 13
_RAIL_MM = 1e-3
_FORCE_SCALE_N = 100.0


@dataclass(frozen=True)
class LinearController:
    """``u = K y`` with ``y`` body-fixed signals (``signals``), or ``u = -K_state x`` on the
    descriptor's state (``state_gain``; N per SI state unit)."""

    name: str
    signals: tuple[str, ...] = ()
    gain: np.ndarray | None = None
    state_gain: np.ndarray | None = None

    def closed_loop_A(self, desc: LoadDescriptor) -> np.ndarray:
        """Closed-loop ``A`` of the descriptor (``E`` is unchanged by feedback).

        Parameters
        ----------
        desc : LoadDescriptor
            The car in body-fixed coordinates, affine in the load.
        """
        if self.state_gain is not None:
            return desc.A - desc.B_u @ self.state_gain
        if self.gain is None:
            return desc.A.copy()
        return desc.A + desc.B_u @ self.gain @ desc.signal_rows(list(self.signals))

    def state_feedback(self, desc: LoadDescriptor) -> np.ndarray:
        """The same law as ``u = -K x`` on the descriptor's state.

        Parameters
        ----------
        desc : LoadDescriptor
            The car in body-fixed coordinates, affine in the load.
        """
        if self.state_gain is not None:
            return self.state_gain
        if self.gain is None:
            return np.zeros((desc.B_u.shape[1], desc.n_states))
        return -self.gain @ desc.signal_rows(list(self.signals))


def controller_for(problem: Problem, kind: str, desc: LoadDescriptor) -> LinearController:
    """The problem's linear controller ``kind`` (one of passive, pd, skyhook, lqr).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    kind : str
        One of :data:`~elevdesign.problem.choices.CERTIFIED_CONTROLLERS` except ``"robust"``.
    desc : LoadDescriptor
        The car in body-fixed coordinates, affine in the load.
    """
    if kind == "passive":
        return LinearController("passive")
    if kind == "pd":
        c = pd_controller(problem)
        if problem.sensors.derive_velocity:
            raise ModelError("certificates need measured velocities (sensors.derive_velocity "
                             "= false): the differencing filter is not modelled")
        return LinearController("pd", tuple(c.measurement_names), c.gains())
    if kind == "skyhook":
        c = skyhook_controller(problem)
        return LinearController("skyhook", tuple(c.measurement_names), c.gains())
    if kind == "lqr":
        plant = build_plant(problem, problem.load.nominal_kg,
                            actuators=actuator_model(problem).locations)
        lqr = lqr_controller(problem, plant)
        T = desc.transform(plant, actuator_model(problem))
        return LinearController("lqr", state_gain=lqr.gain @ np.linalg.inv(T))
    raise ModelError(f"controller {kind!r}: choose one of {', '.join(CERTIFIED_CONTROLLERS)}")


def simulator_controller(law: LinearController, desc: LoadDescriptor, plants: list,
                         actuator: ActuatorModel, n_scenarios: int,
                         sample_time_s: float) -> StateFeedbackController:
    """The law as a (saturated in the loop) state feedback on the simulator's centre-of-mass
    states: the same physical gain, written in each run's coordinates (runs ordered case-major,
    as :func:`~elevdesign.sim.closed_loop.simulate_closed_loop` orders them)."""
    K_fixed = law.state_feedback(desc)
    gains = [K_fixed @ desc.transform(p, actuator) for p in plants for _ in range(n_scenarios)]
    model = actuated_plant(plants[0], actuator)
    return StateFeedbackController(gain=np.stack(gains), state_names=model.state_names,
                                   force_names=actuator.force_names, sample_time_s=sample_time_s)


def _scales(desc: LoadDescriptor) -> tuple[np.ndarray, np.ndarray]:
    """Column scaling ``S`` (x = S x~) and row scaling ``R`` of the descriptor."""
    K = -desc.A[_NQ:2 * _NQ, :_NQ]
    M_mid = desc.E(0.5 * (desc.load_min_kg + desc.load_max_kg))[_NQ:2 * _NQ, _NQ:2 * _NQ]
    kq = np.diag(K).copy()
    if np.any(kq <= 0) or np.any(np.diag(M_mid) <= 0):
        raise ModelError("energy scaling needs positive stiffness and mass on every coordinate")
    sq, sv = 1.0 / np.sqrt(kq), 1.0 / np.sqrt(np.diag(M_mid))
    n_m = desc.n_states - 2 * _NQ
    S = np.r_[sq, sv, np.full(n_m, _FORCE_SCALE_N)]
    R = np.r_[1.0 / sq, sv, np.full(n_m, 1.0 / _FORCE_SCALE_N)]
    return S, R


def affine_system(desc: LoadDescriptor, A_cl: np.ndarray, output: str,
                  A_vertices: tuple[np.ndarray, ...] = ()) -> AffineSystem:
    """The scaled certificate system of a closed loop for an output channel (``A_vertices``:
    further closed-loop ``A`` of the same descriptor, e.g. ke/ce tolerance corners).

    Parameters
    ----------
    desc : LoadDescriptor
        The car in body-fixed coordinates, affine in the load.
    A_cl : numpy.ndarray
        Closed-loop ``A`` at the empty end of the envelope (the controller adds a
        load-independent term to ``desc.A``, so at the full end it is ``A_cl + desc.A1``).
    output : str
        Performance channel (see :data:`~elevdesign.problem.choices.CERTIFIED_OUTPUTS`).
    A_vertices : tuple of numpy.ndarray
        Further closed-loop ``A`` at the empty end.

    Returns
    -------
    AffineSystem
        With ``A1 = desc.A1`` (scaled) when gravity makes ``A`` depend on the load: every
        vertex moves by the same ``s A1`` (the controller's terms do not depend on the load).
    """
    if output not in CERTIFIED_OUTPUTS:
        raise ModelError(f"output {output!r}: choose one of {', '.join(CERTIFIED_OUTPUTS)}")
    S, R = _scales(desc)
    Sd, Rd = np.diag(S), np.diag(R)
    E0, E1 = Rd @ desc.E0 @ Sd, Rd @ desc.E1 @ Sd
    A = Rd @ A_cl @ Sd
    extra = tuple(Rd @ Av @ Sd for Av in A_vertices)
    A1 = Rd @ desc.A1 @ Sd if np.any(desc.A1) else None
    B = Rd @ desc.B_w * _RAIL_MM
    if output == "displacement":
        names = [f"car_{ax}{i}_m" for ax in "xy" for i in (1, 2, 3, 4)]
        C = 1e3 * desc.signal_rows(names) @ Sd
        return AffineSystem(E0, E1, A, B, C, A_vertices=extra, A1=A1)
    rows = np.arange(_NQ, 2 * _NQ)
    Sacc = desc.floor_acceleration @ np.diag(S[rows])
    return AffineSystem(E0, E1, A, B, np.zeros((2, desc.n_states)), Sacc, rows, extra, A1)


def tolerance_corners(ke_tolerance: float, ce_tolerance: float) -> list[tuple[float, float]]:
    """``(ke factor, ce factor)`` at the corners of the tolerance box (1 where no tolerance)."""
    kes = (1 - ke_tolerance, 1 + ke_tolerance) if ke_tolerance > 0 else (1.0,)
    ces = (1 - ce_tolerance, 1 + ce_tolerance) if ce_tolerance > 0 else (1.0,)
    return [(k, c) for k in kes for c in ces]


def tolerance_closed_loops(problem: Problem, law: LinearController, actuator: ActuatorModel,
                           ke_tolerance: float, ce_tolerance: float) -> list[np.ndarray]:
    """Closed-loop ``A`` of the body-fixed descriptor at every corner of the ke/ce tolerance
    box (the model is affine in ke and ce, the controller keeps its nominal gains)."""
    from ..model.descriptor import load_descriptor

    if not (0 <= ke_tolerance < 1 and 0 <= ce_tolerance < 1):
        raise ModelError(f"tolerances must be in [0, 1): ke {ke_tolerance!r}, ce {ce_tolerance!r}")
    out = []
    for kf, cf in tolerance_corners(ke_tolerance, ce_tolerance):
        corner = load_descriptor(problem, actuator, ke_factor=kf, ce_factor=cf)
        out.append(law.closed_loop_A(corner))
    return out


def true_norms(problem: Problem, controller: LinearController, desc: LoadDescriptor,
               output: str, loads_kg: np.ndarray, actuator: ActuatorModel | None = None,
               ke_factor: float = 1.0, ce_factor: float = 1.0
               ) -> tuple[np.ndarray, np.ndarray]:
    """H-infinity and H2 norms (python-control, ``method="scipy"``) of the closed loop built
    from the centre-of-mass plant at each load (every shoe's ke/ce times the factors): the
    truth a certificate must bound.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    controller : LinearController
        The linear law closing the loop.
    desc : LoadDescriptor
        The car in body-fixed coordinates, affine in the load.
    output : str
        Performance channel (see :data:`~elevdesign.problem.choices.CERTIFIED_OUTPUTS`).
    loads_kg : numpy.ndarray
        Passenger loads, kg.
    actuator : ActuatorModel, optional
        Motors (their lag) of the loop (default: the problem's).
    ke_factor : float
        Every shoe spring multiplied by this.
    ce_factor : float
        Every shoe damper multiplied by this.
    """
    act = actuator or actuator_model(problem)
    out_names = ([f"car_{ax}{i}_m" for ax in "xy" for i in (1, 2, 3, 4)]
                 if output == "displacement" else ["acc_floor_x_m_s2", "acc_floor_y_m_s2"])
    scale = 1e3 if output == "displacement" else 1.0
    hinf, h2 = [], []
    for load in loads_kg:
        params = shoe_scaled_parameters(problem, float(load), ke_factor, ce_factor)
        plant = build_plants([params], act.locations, load_kg=[float(load)])[0]
        model = actuated_plant(plant, act)
        f, r = model.force_input_indices, model.rail_input_indices
        if controller.state_gain is not None:
            Kx = -controller.state_gain @ desc.transform(plant, act)      # u = Kx x
        elif controller.gain is not None:
            Cm, Dm = model.signal_matrices(list(controller.signals))
            if np.any(Dm):
                raise ModelError("a measured signal has direct feedthrough")
            Kx = controller.gain @ Cm
        else:
            Kx = np.zeros((f.size, model.n_states))
        A = model.A + model.B[:, f] @ Kx
        Cz, Dz = model.signal_matrices(out_names)
        C = scale * (Cz + Dz[:, f] @ Kx)
        D = scale * Dz[:, r]
        Bw = model.B[:, r] * _RAIL_MM
        D = D * _RAIL_MM
        # python-control 0.10's scipy H-infinity routine needs as many outputs as inputs:
        # pad with zero rows or columns (norms unchanged)
        p_out, m_in = C.shape[0], Bw.shape[1]
        if p_out < m_in:
            C = np.vstack([C, np.zeros((m_in - p_out, C.shape[1]))])
            D = np.vstack([D, np.zeros((m_in - p_out, m_in))])
        elif p_out > m_in:
            Bw = np.hstack([Bw, np.zeros((Bw.shape[0], p_out - m_in))])
            D = np.hstack([D, np.zeros((p_out, p_out - m_in))])
        sys = control.ss(A, Bw, C, D)
        if np.linalg.eigvals(A).real.max() >= 0:
            hinf.append(np.inf)
            h2.append(np.inf)
            continue
        hinf.append(float(control.norm(sys, "inf", tol=1e-8, method="scipy")))
        h2.append(float(control.norm(sys, 2, method="scipy")) if not np.any(D) else np.inf)
    return np.asarray(hinf), np.asarray(h2)
