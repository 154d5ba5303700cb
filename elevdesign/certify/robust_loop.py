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

from collections.abc import Callable
from dataclasses import dataclass

import control
import numpy as np

from ..analysis.ride_quality import wd_state_space
from ..control.factory import actuator_model, lqr_controller, pd_controller, skyhook_controller
from ..control.laws import StateFeedbackController
from ..errors import ModelError
from ..model.actuator import ActuatorModel, actuated_plant
from ..model.descriptor import LoadDescriptor, shoe_scaled_parameters
from ..model.plant import Plant, build_plant, build_plants
from ..problem.choices import CERTIFIED_CONTROLLERS, CERTIFIED_OUTPUTS
from ..problem.specs import Problem
from .lmi import AffineSystem

__all__ = ["LinearController", "controller_for", "affine_system", "true_norms",
           "closed_loop_state_space", "peak_gain", "refined_peak", "rail_gain",
           "wd_descriptor_rows", "bordered",
           "simulator_controller", "tolerance_corners",
           "tolerance_closed_loops"]

#: performance channels: rail displacements (mm) to ...
_NQ = 13
_RAIL_MM = 1e-3
_FORCE_SCALE_N = 100.0
#: why a ce tolerance with roller damping is refused on the continuous loop
_TOLERANCE_MOVES_RAIL_INPUT = (
    "a ce tolerance with roller damping (cr > 0) is not certified on the continuous loop: the "
    "rails then drive the car through the shoe dampers too (B_w - C H), so the rails' input "
    "moves with ce and the continuous certificate holds one input matrix; use the sampled "
    "loop (--loop sampled, the default for the displacement channel), or set cr = 0")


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

    def rail_feedthrough(self, desc: LoadDescriptor) -> np.ndarray:
        """``L`` (N per m of rail, (n_u, 8)) of ``u = -K x + L w``: the rails the law reads
        directly -- nonzero only with roller damping (``cr > 0``), when it feeds back a
        stroke rate (the roller's rate is ``v_r + H w``, see
        :mod:`~elevdesign.model.descriptor`).

        Parameters
        ----------
        desc : LoadDescriptor
            The car in body-fixed coordinates, affine in the load.
        """
        if self.gain is None or self.state_gain is not None:
            return np.zeros((desc.B_u.shape[1], desc.B_w.shape[1]))
        return self.gain @ desc.signal_feedthrough_rows(list(self.signals))

    def closed_loop_B(self, desc: LoadDescriptor) -> np.ndarray:
        """Closed-loop rail input ``B_w + B_u L`` of the descriptor (``B_w`` without a rail
        feed-through in the law).

        Parameters
        ----------
        desc : LoadDescriptor
            The car in body-fixed coordinates, affine in the load.
        """
        return desc.B_w + desc.B_u @ self.rail_feedthrough(desc)


def controller_for(problem: Problem, kind: str, desc: LoadDescriptor) -> LinearController:
    """The problem's linear controller ``kind`` (one of passive, pd, skyhook, lqr).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    kind : str
        One of :data:`~elevdesign.problem.choices.CERTIFIED_CONTROLLERS` except ``"robust"``
        and the dynamic laws (:data:`~elevdesign.certify.dynamic_loop.DYNAMIC_CONTROLLERS`).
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
    if kind in CERTIFIED_CONTROLLERS:
        raise ModelError(f"controller {kind!r} is a dynamic law on the car's sensors (no static "
                         "gain): see elevdesign.certify.dynamic_loop.dynamic_law")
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
                  A_vertices: tuple[np.ndarray, ...] = (),
                  B_cl: np.ndarray | None = None) -> AffineSystem:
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
    B_cl : numpy.ndarray, optional
        Closed-loop rail input (:meth:`LinearController.closed_loop_B`; default
        ``desc.B_w``, a law that reads no rail), the same at every vertex.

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
    B = Rd @ (desc.B_w if B_cl is None else B_cl) * _RAIL_MM
    if output == "displacement":
        names = [f"car_{ax}{i}_m" for ax in "xy" for i in (1, 2, 3, 4)]
        C = 1e3 * desc.signal_rows(names) @ Sd
        return AffineSystem(E0, E1, A, B, C, A_vertices=extra, A1=A1)
    rows = np.arange(_NQ, 2 * _NQ)
    Sacc = desc.floor_acceleration @ np.diag(S[rows])
    if output == "acceleration":
        return AffineSystem(E0, E1, A, B, np.zeros((2, desc.n_states)), Sacc, rows, extra, A1)
    return _comfort_system(E0, E1, A, B, Sacc, rows, extra, A1)


def _comfort_system(E0: np.ndarray, E1: np.ndarray, A: np.ndarray, B: np.ndarray,
                    Sacc: np.ndarray, rows: np.ndarray, extra: tuple[np.ndarray, ...],
                    A1: np.ndarray | None) -> AffineSystem:
    """The scaled loop with the continuous Wd filter of each floor acceleration appended.
    The filter is driven by ``a = Sacc v'``, a rate of the car's state; written as a
    descriptor row ``xf' - Bf Sacc v' = Af xf`` it needs no ``E^-1``, so the augmented

        [E(s), 0; -Bf Sacc J_v, I] [x; xf]' = [A(s), 0; 0, Af] [x; xf] + [B; 0] w

    is still affine in the load, and the output ``z = Cf xf`` has no feed-through (Wd is
    strictly proper): the plain (Finsler-free) certificates apply."""
    couple, Af, Cf = wd_descriptor_rows(Sacc, rows, A.shape[0])
    nf = Af.shape[0]
    return AffineSystem(bordered(E0, nf, couple, np.eye(nf)), bordered(E1, nf),
                        bordered(A, nf, corner=Af), bordered(B, nf, columns=False),
                        np.hstack([np.zeros((Cf.shape[0], A.shape[0])), Cf]),
                        A_vertices=tuple(bordered(Av, nf, corner=Af) for Av in extra),
                        A1=None if A1 is None else bordered(A1, nf))


def wd_descriptor_rows(Sacc: np.ndarray, rows: np.ndarray, n: int
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The continuous Wd filter of each floor acceleration ``a = Sacc v'`` as descriptor
    rows ``xf' - Bf Sacc v' = Af xf`` of an ``n``-state system whose rates ``v`` are the
    states ``rows``: ``(coupling (nf, n) in E, Af, Cf)``, the output ``Cf xf``.

    Parameters
    ----------
    Sacc : numpy.ndarray
        (n_acc, len(rows)): floor accelerations from the rates.
    rows : numpy.ndarray
        The rate rows of the state.
    n : int
        States of the system the rows are appended to.
    """
    Af1, Bf1, Cf1 = wd_state_space()
    Af, Bf, Cf = (np.kron(np.eye(Sacc.shape[0]), M) for M in (Af1, Bf1, Cf1))
    couple = np.zeros((Af.shape[0], n))
    couple[:, rows] = -Bf @ Sacc
    return couple, Af, Cf


def bordered(M: np.ndarray, nf: int, lower: np.ndarray | None = None,
             corner: np.ndarray | None = None, columns: bool = True) -> np.ndarray:
    """``M`` with ``nf`` rows appended (``lower`` under it, zero by default) and, unless
    ``columns`` is false (an input matrix), ``nf`` columns (``corner`` at the new rows,
    zero by default; zero above).

    Parameters
    ----------
    M : numpy.ndarray
        The matrix grown.
    nf : int
        Rows (and columns) added.
    lower, corner : numpy.ndarray, optional
        The new rows under ``M``, and their block in the new columns.
    columns : bool
        Add the columns too.
    """
    low = np.zeros((nf, M.shape[1])) if lower is None else lower
    if not columns:
        return np.vstack([M, low])
    return np.block([[M, np.zeros((M.shape[0], nf))],
                     [low, np.zeros((nf, nf)) if corner is None else corner]])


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
    nominal_B = None
    for kf, cf in tolerance_corners(ke_tolerance, ce_tolerance):
        corner = load_descriptor(problem, actuator, ke_factor=kf, ce_factor=cf)
        B = law.closed_loop_B(corner)
        if nominal_B is None:
            nominal_B = B
        elif np.abs(B - nominal_B).max() > 1e-12 * np.abs(nominal_B).max():
            raise ModelError(_TOLERANCE_MOVES_RAIL_INPUT)
        out.append(law.closed_loop_A(corner))
    return out



def _through_wd(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The system ``(A, B, C, D)`` (two acceleration outputs) in series with the continuous
    Wd filter of each output (:func:`~elevdesign.analysis.ride_quality.wd_state_space`)."""
    Af1, Bf1, Cf1 = wd_state_space()
    Af, Bf, Cf = (np.kron(np.eye(C.shape[0]), M) for M in (Af1, Bf1, Cf1))
    n, nf = A.shape[0], Af.shape[0]
    As = np.block([[A, np.zeros((n, nf))], [Bf @ C, Af]])
    Bs = np.vstack([B, Bf @ D])
    Cs = np.hstack([np.zeros((Cf.shape[0], n)), Cf])
    return As, Bs, Cs, np.zeros((Cf.shape[0], B.shape[1]))


def rail_gain(law: LinearController, model: Plant) -> np.ndarray | None:
    """The rails ``law`` reads directly (N per m, (n_f, 8)) from the plant's own output
    map -- its stroke rates with roller damping -- or None (independent of the
    descriptor's feed-through rows, which the certificate uses).

    Parameters
    ----------
    law : LinearController
        The linear law.
    model : Plant
        The actuated centre-of-mass plant.
    """
    if law.gain is None or law.state_gain is not None:
        return None
    Dm = model.signal_matrices(list(law.signals))[1][:, model.rail_input_indices]
    return law.gain @ Dm if np.any(Dm) else None


def closed_loop_state_space(problem: Problem, controller: LinearController,
                            desc: LoadDescriptor, output: str, load_kg: float,
                            actuator: ActuatorModel, ke_factor: float = 1.0,
                            ce_factor: float = 1.0
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The closed loop from the centre-of-mass plant at one load, ``(A, B, C, D)`` from the
    rails (mm) to ``output`` (mm, or m/s^2; comfort: through the continuous Wd filter): the
    truth's system, built independently of the descriptor.

    Parameters
    ----------
    problem : Problem
        The study.
    controller : LinearController
        The linear law closing the loop.
    desc : LoadDescriptor
        The car in body-fixed coordinates (maps a state gain to the plant's coordinates).
    output : str
        Performance channel (see :data:`~elevdesign.problem.choices.CERTIFIED_OUTPUTS`).
    load_kg : float
        Passenger load, kg.
    actuator : ActuatorModel
        Motors (their lag) of the loop.
    ke_factor, ce_factor : float
        Every shoe spring / damper multiplied by this.
    """
    if output not in CERTIFIED_OUTPUTS:
        raise ModelError(f"output {output!r}: choose one of {', '.join(CERTIFIED_OUTPUTS)}")
    out_names = ([f"car_{ax}{i}_m" for ax in "xy" for i in (1, 2, 3, 4)]
                 if output == "displacement" else ["acc_floor_x_m_s2", "acc_floor_y_m_s2"])
    scale = 1e3 if output == "displacement" else 1.0
    params = shoe_scaled_parameters(problem, float(load_kg), ke_factor, ce_factor)
    plant = build_plants([params], actuator.locations, load_kg=[float(load_kg)])[0]
    model = actuated_plant(plant, actuator)
    f, r = model.force_input_indices, model.rail_input_indices
    Lw = rail_gain(controller, model)
    Lw = np.zeros((f.size, r.size)) if Lw is None else Lw
    if controller.state_gain is not None:
        Kx = -controller.state_gain @ desc.transform(plant, actuator)      # u = Kx x
    elif controller.gain is not None:
        Cm, Dm = model.signal_matrices(list(controller.signals))
        if np.any(Dm[:, f]):
            raise ModelError("a measured signal reads the force command directly")
        Kx = controller.gain @ Cm
    else:
        Kx = np.zeros((f.size, model.n_states))
    A = model.A + model.B[:, f] @ Kx
    Cz, Dz = model.signal_matrices(out_names)
    C = scale * (Cz + Dz[:, f] @ Kx)
    D = scale * (Dz[:, r] + Dz[:, f] @ Lw) * _RAIL_MM
    Bw = (model.B[:, r] + model.B[:, f] @ Lw) * _RAIL_MM
    if output == "comfort":           # each floor acceleration through the Wd filter
        A, Bw, C, D = _through_wd(A, Bw, C, D)
    return A, Bw, C, D


def peak_gain(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
              band_hz: tuple[float, float] = (1e-3, 1e3)) -> float:
    """Largest singular value of ``C (j w - A)^-1 B + D`` over ``band_hz``: a log sweep of
    600 frequencies, then a bounded scalar search (scipy) around the three highest: a lower
    bound of the H-infinity norm of a stable system, sharp at its peak.

    Parameters
    ----------
    A, B, C, D : numpy.ndarray
        A stable continuous system.
    band_hz : tuple of float
        Frequencies searched, Hz.
    """
    n = A.shape[0]

    def gain(log_f: float) -> float:
        w = 2j * np.pi * 10.0 ** log_f
        G = C @ np.linalg.solve(w * np.eye(n) - A, B) + D
        return float(np.linalg.svd(G, compute_uv=False)[0])
    return refined_peak(gain, np.log10(band_hz[0]), np.log10(band_hz[1]))


def refined_peak(gain: Callable[[float], float], lo: float, hi: float) -> float:
    """The largest value of ``gain`` (a function of log10 frequency) on ``[lo, hi]``: a sweep
    of 600 points, then a bounded scalar search (scipy) around the three highest.

    Parameters
    ----------
    gain : callable
        ``log10(f) -> largest singular value``.
    lo, hi : float
        The band, log10 Hz.
    """
    from scipy.optimize import minimize_scalar

    grid = np.linspace(lo, hi, 600)
    vals = np.array([gain(x) for x in grid])
    best = float(vals.max())
    for k in np.argsort(vals)[-3:]:
        a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
        res = minimize_scalar(lambda x: -gain(x), bounds=(a, b), method="bounded",
                              options={"xatol": 1e-10})
        best = max(best, -float(res.fun))
    return best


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
    hinf, h2 = [], []
    for load in loads_kg:
        A, Bw, C, D = closed_loop_state_space(problem, controller, desc, output, float(load),
                                              act, ke_factor, ce_factor)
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
        # python-control's value can sit a little below the peak on a stiff realisation
        # (measured 5e-5 with the 100 Hz Wd poles): the larger of it and a refined
        # frequency sweep, both lower bounds of the true norm
        hinf.append(max(float(control.norm(sys, "inf", tol=1e-8, method="scipy")),
                        peak_gain(A, Bw, C, D)))
        h2.append(float(control.norm(sys, 2, method="scipy")) if not np.any(D) else np.inf)
    return np.asarray(hinf), np.asarray(h2)
