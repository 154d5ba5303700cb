"""The active shoe's sampled loop over the load envelope: certificate system and truth.

:func:`sampled_system` writes a linear law (:class:`~elevdesign.certify.robust_loop.
LinearController`) on the body-fixed descriptor as the scaled
:class:`~elevdesign.certify.sampled.SampledSystem` (the same energy scaling as the
continuous certificates). :func:`sampled_true_norms` builds the discrete loop the simulator
runs -- the centre-of-mass plant with the motor lag, exact ZOH at the controller period for
the force command *and* the rails, the command from the state ``d`` samples old -- and takes
its H-infinity and H2 norms with python-control (``method="scipy"``, discrete time): an
independent construction for the truth check.
"""

from __future__ import annotations

import control
import numpy as np

from ..errors import ModelError
from ..model.actuator import ActuatorModel, actuated_plant
from ..model.descriptor import LoadDescriptor, load_descriptor, shoe_scaled_parameters
from ..model.discretize import discretize_zoh
from ..model.plant import build_plants
from ..problem.specs import Problem
from .robust_loop import _FORCE_SCALE_N, _RAIL_MM, LinearController, _scales
from .sampled import SampledSystem

__all__ = ["sampled_system", "sampled_true_norms", "delay_samples_of", "discrete_hinf_norm"]

_DISPLACEMENTS = tuple(f"car_{ax}{i}_m" for ax in "xy" for i in (1, 2, 3, 4))


def delay_samples_of(delay_s: float, sample_time_s: float) -> int:
    """A measurement delay in whole controller samples (refused if it is not one).

    Parameters
    ----------
    delay_s : float
        Delay, s.
    sample_time_s : float
        Controller period, s.
    """
    d = delay_s / sample_time_s
    if abs(d - round(d)) > 1e-9 * max(1.0, d):
        raise ModelError(f"sensor delay {delay_s!r} s is not a whole number of controller "
                         f"samples ({sample_time_s!r} s): the sampled certificate needs one")
    return int(round(d))


def sampled_system(problem: Problem, desc: LoadDescriptor, law: LinearController,
                   actuator: ActuatorModel, sample_time_s: float, delay_samples: int,
                   output: str = "displacement", ke_tolerance: float = 0.0,
                   ce_tolerance: float = 0.0) -> SampledSystem:
    """The scaled sampled loop of ``law`` (its gain on the held state, ``delay_samples``
    old), with the ke/ce tolerance box's corners as extra vertices.

    Parameters
    ----------
    problem : Problem
        The study (for the tolerance corners' descriptors).
    desc : LoadDescriptor
        The car in body-fixed coordinates, affine in the load.
    law : LinearController
        The linear law (static feedback of body-fixed signals or state feedback).
    actuator : ActuatorModel
        The motors (the lag is in ``desc``).
    sample_time_s : float
        Controller period (the hold of the command and of the rails), s.
    delay_samples : int
        The controller reads the state this many samples old.
    output : str
        ``"displacement"`` (the eight shoe-point car displacements, mm per mm of rail).
    ke_tolerance, ce_tolerance : float
        Relative tolerance of every shoe spring / damper (0: none).
    """
    if output != "displacement":
        raise ModelError(f"output {output!r}: the sampled certificate has the displacement "
                         "channel only (the floor acceleration at the samples depends on "
                         "the load through M(s)^-1; use --loop continuous for it)")
    S, R = _scales(desc)
    Sd, Rd = np.diag(S), np.diag(R)
    K = -law.state_feedback(desc)                      # u = K x (N per SI state unit)
    # A is affine in the ke and in the ce factor (no product terms): A at the box's low
    # corner plus one slope per tolerance, each over a parameter k in [0, 1]
    low = (1.0 - ke_tolerance, 1.0 - ce_tolerance)
    A_low = load_descriptor(problem, actuator, ke_factor=low[0], ce_factor=low[1]).A \
        if (ke_tolerance or ce_tolerance) else desc.A
    slopes = []
    if ke_tolerance:
        slopes.append(load_descriptor(problem, actuator, ke_factor=1.0 + ke_tolerance,
                                      ce_factor=low[1]).A - A_low)
    if ce_tolerance:
        slopes.append(load_descriptor(problem, actuator, ke_factor=low[0],
                                      ce_factor=1.0 + ce_tolerance).A - A_low)
    if ke_tolerance or ce_tolerance:        # the model's claim, checked at the far corner
        far = load_descriptor(problem, actuator, ke_factor=1.0 + ke_tolerance,
                              ce_factor=1.0 + ce_tolerance)
        dev = np.abs(far.A - A_low - sum(slopes)).max() / np.abs(desc.A).max()
        if dev > 1e-9 or np.any(far.B_w != desc.B_w) or np.any(far.E1 != desc.E1):
            raise ModelError(f"the car is not affine in the ke/ce factors (deviation {dev:.2g}, "
                             "or the rails' input depends on them): no tolerance certificate")
    return SampledSystem(
        E0=Rd @ desc.E0 @ Sd, E1=Rd @ desc.E1 @ Sd, A=Rd @ A_low @ Sd,
        B_u=Rd @ desc.B_u * _FORCE_SCALE_N, B_w=Rd @ desc.B_w * _RAIL_MM,
        K=K @ Sd / _FORCE_SCALE_N, C=1e3 * desc.signal_rows(list(_DISPLACEMENTS)) @ Sd,
        sample_time_s=float(sample_time_s), delay_samples=int(delay_samples),
        A1=Rd @ desc.A1 @ Sd if np.any(desc.A1) else None,
        A_tol=tuple(Rd @ A @ Sd for A in slopes))


def sampled_true_norms(problem: Problem, law: LinearController, desc: LoadDescriptor,
                       loads_kg: np.ndarray, actuator: ActuatorModel, sample_time_s: float,
                       delay_samples: int, ke_factor: float = 1.0, ce_factor: float = 1.0
                       ) -> tuple[np.ndarray, np.ndarray]:
    """H-infinity and H2 norms of the discrete loop at each load (rail mm to shoe-point
    car displacement mm), from the centre-of-mass plant (every shoe's ke/ce times the
    factors); ``inf`` where the loop is unstable.

    Parameters
    ----------
    problem : Problem
        The study.
    law : LinearController
        The linear law.
    desc : LoadDescriptor
        The car in body-fixed coordinates (maps the law to each plant's coordinates).
    loads_kg : numpy.ndarray
        Passenger loads, kg.
    actuator : ActuatorModel
        The motors and their lag.
    sample_time_s : float
        Controller period, s.
    delay_samples : int
        Measurement delay in samples.
    ke_factor, ce_factor : float
        Every shoe spring / damper multiplied by this.
    """
    d = int(delay_samples)
    hinf, h2 = [], []
    for load in loads_kg:
        params = shoe_scaled_parameters(problem, float(load), ke_factor, ce_factor)
        plant = build_plants([params], actuator.locations, load_kg=[float(load)])[0]
        model = actuated_plant(plant, actuator)
        f, r = model.force_input_indices, model.rail_input_indices
        Kx = -law.state_feedback(desc) @ desc.transform(plant, actuator)     # u = Kx x
        dt = discretize_zoh(model.A, model.B, model.C, model.D, sample_time_s)
        Ad, Bf, Bw = dt.Ad, dt.Bd[:, f], dt.Bd[:, r] * _RAIL_MM
        Cz, Dz = model.signal_matrices(list(_DISPLACEMENTS))
        if np.any(Dz):
            raise ModelError("a displacement output has direct feedthrough")
        n, nu = Ad.shape[0], f.size
        N = n + d * nu
        A = np.zeros((N, N))
        A[:n, :n] = Ad
        if d == 0:
            A[:n, :n] += Bf @ Kx
        else:
            A[:n, n:n + nu] = Bf
            for i in range(d - 1):
                A[n + i * nu:n + (i + 1) * nu, n + (i + 1) * nu:n + (i + 2) * nu] = np.eye(nu)
            A[n + (d - 1) * nu:, :n] = Kx
        B = np.zeros((N, Bw.shape[1]))
        B[:n] = Bw
        C = np.zeros((Cz.shape[0], N))
        C[:, :n] = 1e3 * Cz
        if np.abs(np.linalg.eigvals(A)).max() >= 1.0:
            hinf.append(np.inf)
            h2.append(np.inf)
            continue
        p_out, m_in = C.shape[0], B.shape[1]     # python-control's scipy routine: square
        if p_out < m_in:
            C = np.vstack([C, np.zeros((m_in - p_out, N))])
        elif p_out > m_in:
            B = np.hstack([B, np.zeros((N, p_out - m_in))])
        D = np.zeros((C.shape[0], B.shape[1]))
        hinf.append(discrete_hinf_norm(A, B, C, D, sample_time_s))
        h2.append(float(control.norm(control.ss(A, B, C, D, sample_time_s), 2,
                                     method="scipy")))
    return np.asarray(hinf), np.asarray(h2)


def discrete_hinf_norm(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                       sample_time_s: float, route: str = "auto") -> float:
    """H-infinity norm of a stable discrete system by python-control (``method="scipy"``);
    with poles at ``z = 0`` (a delay buffer nothing feeds back), which that routine refuses
    without Slycot, through the bilinear map ``z = (1 + s) / (1 - s)``: it maps the unit
    circle onto the imaginary axis, so the norm is unchanged, and the continuous routine
    takes it (the two routes agree to 1e-8 where both apply: a test).

    Parameters
    ----------
    A, B, C, D : numpy.ndarray
        The discrete system (square: as many outputs as inputs).
    sample_time_s : float
        Its sample time, s.
    route : str
        ``"auto"``, ``"direct"`` or ``"bilinear"`` (to compare the two).
    """
    lam = np.linalg.eigvals(A)
    if route == "direct" or (route == "auto" and np.abs(lam).min() > 1e-9):
        return float(control.norm(control.ss(A, B, C, D, sample_time_s), "inf", tol=1e-8,
                                  method="scipy"))
    inv = np.linalg.inv(A + np.eye(A.shape[0]))     # stable: no pole at z = -1
    Ac = inv @ (A - np.eye(A.shape[0]))
    Bc = np.sqrt(2.0) * inv @ B
    Cc = np.sqrt(2.0) * C @ inv
    Dc = D - C @ inv @ B
    return float(control.norm(control.ss(Ac, Bc, Cc, Dc), "inf", tol=1e-8, method="scipy"))
