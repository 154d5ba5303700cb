"""The sampled loop of a *dynamic* law on the car's sensors: certificate system and truth.

The comfort LQG (Kalman filter, its own Wd filter, the LQR of the Wd-weighted floor
acceleration) and an MPC's first move with no constraint active are, in the loop, discrete
LTI systems on the car's accelerometers and gap sensors
(:func:`elevdesign.control.linear_map.linear_controller`): ``xi+ = Ac xi + Bc y``, ``f = Cc xi
+ Dc y``. :func:`dynamic_sampled_system` writes one on the body-fixed descriptor as a
:class:`~elevdesign.certify.sampled.SampledSystem` with a
:class:`~elevdesign.certify.sampled.SampledLaw`: the gap sensors are rows of the state, the
accelerometers rows of the rates' derivatives at the sample (carried by the certificate as
jump variables bound by the car's equations; they are not affine in the load). The
sensors' delay is put on the command (for an LTI law, delaying what it reads and delaying
what it commands are the same loop; the truth delays the measurements instead).

:func:`dynamic_discrete_loop` builds the loop the simulator runs from the centre-of-mass
plant at one load -- exact ZOH of command and rails, the motor lag, the measurements ``d``
samples old in a buffer -- and :func:`dynamic_true_norms` takes its norms with
python-control: the independent construction of the truth check. The force limit is not in
either (the certificate is of the linear loop: the LQG clips its command at the limit, the
MPC's constraints bind; neither is certified here).
"""

from __future__ import annotations

from dataclasses import replace

import control
import numpy as np

from ..control.factory import actuator_model, lqg_controller, mpc_controller, with_sensors
from ..control.linear_map import LinearController as DynamicController
from ..control.linear_map import linear_controller
from ..errors import ModelError
from ..model.actuator import ActuatorModel
from ..model.descriptor import LoadDescriptor
from ..model.plant import build_plant
from ..model.signals import at_shoe, signal
from ..problem.specs import Problem
from .robust_loop import _FORCE_SCALE_N, _NQ, LinearController, _scales
from .sampled import SampledLaw, SampledSystem
from .sampled_loop import actuated_at, discrete_channel, discrete_loop_norms, sampled_system

__all__ = ["DYNAMIC_CONTROLLERS", "dynamic_law", "dynamic_sampled_system",
           "dynamic_discrete_loop", "dynamic_true_norms", "sensor_rows", "discrete_h2_norm"]

#: the certified controllers that are dynamic laws on the car's sensors, with what is certified
DYNAMIC_CONTROLLERS: dict[str, str] = {
    "lqg_comfort": "the comfort LQG (Kalman filter on the car's sensors, its own Wd filter, "
                   "the LQR of the Wd-weighted floor acceleration), its force limit not "
                   "reached",
    "mpc_comfort": "the comfort MPC's first move with no constraint active (its unconstrained "
                   "law, on the Kalman filter's estimate and its disturbance model): what the "
                   "MPC does while no force or stroke limit binds",
}

#: relative mismatch above which the descriptor's sensor rows are refused
_SENSOR_FIT = 1e-8


def dynamic_law(problem: Problem, kind: str) -> DynamicController:
    """The problem's controller ``kind`` (one of :data:`DYNAMIC_CONTROLLERS`) as the linear
    system it is while no limit binds, designed as the comparison designs it (at the nominal
    load, on the problem's sensors).

    Parameters
    ----------
    problem : Problem
        The study.
    kind : str
        ``"lqg_comfort"`` or ``"mpc_comfort"``.
    """
    act = actuator_model(problem)
    plant = build_plant(problem, problem.load.nominal_kg, actuators=act.locations)
    if kind == "lqg_comfort":
        ctrl = lqg_controller(problem, plant, cost="comfort")
    elif kind == "mpc_comfort":
        ctrl = mpc_controller(problem, plant, estimator="kalman", disturbance_model=True,
                              cost="comfort")
    else:
        raise ModelError(f"controller {kind!r}: the dynamic laws are "
                         f"{', '.join(DYNAMIC_CONTROLLERS)}")
    return linear_controller(with_sensors(problem, ctrl, plant))


def sensor_rows(desc: LoadDescriptor, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``(Cy, Ya)``: each sensor as a row on the descriptor's state (gap sensors, any
    body-fixed signal) or on its rates' derivatives ``v'`` (the shoe-point accelerometers
    ``acc_<axis><shoe>_m_s2``: the second derivative of ``car_<axis><shoe>_m``, whose rate
    shift is zero), SI.

    Parameters
    ----------
    desc : LoadDescriptor
        The car in body-fixed coordinates.
    names : tuple of str
        The law's measurements, in order.
    """
    n = desc.n_states
    Cy, Ya = np.zeros((len(names), n)), np.zeros((len(names), _NQ))
    for j, name in enumerate(names):
        sig = signal(name)
        if sig.kind == "acc" and sig.shoe is not None:      # the car's, at a shoe point
            Ya[j] = desc.signal_rows([at_shoe("car", sig.axis, sig.shoe).name])[0, :_NQ]
            continue
        Cy[j] = desc.signal_rows([name])[0]
        if np.any(desc.signal_feedthrough_rows([name])):
            raise ModelError(f"sensor {name!r} reads the rail directly (roller damping): the "
                             "dynamic law's certificate takes its measurements from the state")
    return Cy, Ya


def _check_sensor_rows(problem: Problem, desc: LoadDescriptor, lin: DynamicController,
                       actuator: ActuatorModel, Cy: np.ndarray, Ya: np.ndarray) -> float:
    """The descriptor's sensor rows against the centre-of-mass plant's own output map, at
    both ends of the envelope for a random state and command (refused above
    :data:`_SENSOR_FIT`); the largest relative deviation."""
    rng = np.random.default_rng(0)
    worst = 0.0
    rates = slice(_NQ, 2 * _NQ)
    for load in (desc.load_min_kg, desc.load_max_kg):
        plant, model = actuated_at(problem, load, actuator)
        Cm, Dm = model.signal_matrices(list(lin.measurement_names))
        if np.any(Dm[:, model.rail_input_indices]):
            raise ModelError("a sensor of the law reads the rail directly: not certified")
        x_p = rng.standard_normal(model.n_states)
        u = rng.standard_normal(len(model.force_input_indices))
        x_d = desc.transform(plant, actuator) @ x_p
        s = desc.fraction(load)
        xdot = np.linalg.solve(desc.E(load), (desc.A + s * desc.A1) @ x_d + desc.B_u @ u)
        mine = Cy @ x_d + Ya @ xdot[rates]
        theirs = Cm @ x_p + Dm[:, model.force_input_indices] @ u
        worst = max(worst, float(np.abs(mine - theirs).max() / np.abs(theirs).max()))
    if worst > _SENSOR_FIT:
        raise ModelError(f"the descriptor's sensor rows miss the plant's by {worst:.2e} "
                         f"relative (> {_SENSOR_FIT:g}): no certificate of the dynamic law")
    return worst


def dynamic_sampled_system(problem: Problem, desc: LoadDescriptor, lin: DynamicController,
                           actuator: ActuatorModel, sample_time_s: float, delay_samples: int,
                           output: str = "comfort", ke_tolerance: float = 0.0,
                           ce_tolerance: float = 0.0) -> SampledSystem:
    """The scaled sampled loop of a dynamic law (its command ``delay_samples`` late).

    The car, its outputs and the tolerance corners are those of
    :func:`~elevdesign.certify.sampled_loop.sampled_system` (energy scaling); the law's
    states are scaled to the closed loop's steady response to white unit rails (the
    square roots of the diagonal of its controllability Gramian at the middle of the
    envelope, from :func:`dynamic_discrete_loop`), so that they are of the car's scaled
    states' size.

    Parameters
    ----------
    problem : Problem
        The study.
    desc : LoadDescriptor
        The car in body-fixed coordinates, affine in the load.
    lin : elevdesign.control.linear_map.LinearController
        The law (:func:`dynamic_law`).
    actuator : ActuatorModel
        The motors (the lag is in ``desc``).
    sample_time_s : float
        Controller period, s (the law's).
    delay_samples : int
        Sensor delay in samples.
    output : str
        ``"displacement"`` or ``"comfort"``.
    ke_tolerance, ce_tolerance : float
        Relative tolerance of every shoe spring / damper.
    """
    if abs(lin.sample_time_s - sample_time_s) > 1e-12 * sample_time_s:
        raise ModelError(f"the law runs at {lin.sample_time_s!r} s, the loop at "
                         f"{sample_time_s!r} s")
    if tuple(lin.force_names) != tuple(desc.force_names):
        raise ModelError(f"the law drives {lin.force_names}, the car's motors are "
                         f"{desc.force_names}")
    base = sampled_system(problem, desc, LinearController("passive"), actuator, sample_time_s,
                          delay_samples, output, ke_tolerance, ce_tolerance)
    Cy, Ya = sensor_rows(desc, tuple(lin.measurement_names))
    _check_sensor_rows(problem, desc, lin, actuator, Cy, Ya)
    S, _R = _scales(desc)
    Cy_s = np.zeros((Cy.shape[0], base.n))
    Cy_s[:, :desc.n_states] = Cy @ np.diag(S)
    # only the rates the accelerometers read (the car body's: the rollers' stiff equations
    # stay out of the equality; the car's and the rollers' masses do not couple)
    read = np.flatnonzero(np.abs(Ya).sum(axis=0))
    Ya_s = (Ya @ np.diag(S[_NQ:2 * _NQ]))[:, read]
    D = _law_scale(problem, desc, lin, actuator, sample_time_s, delay_samples)
    law = SampledLaw(Ac=(lin.Ac * D[None, :]) / D[:, None], Bc=lin.Bc / D[:, None],
                     Cc=lin.Cc * D[None, :] / _FORCE_SCALE_N, Dc=lin.Dc / _FORCE_SCALE_N,
                     Cy=Cy_s, Ya=Ya_s, rate_rows=tuple(int(_NQ + r) for r in read))
    return replace(base, law=law)


def _law_scale(problem: Problem, desc: LoadDescriptor, lin: DynamicController,
               actuator: ActuatorModel, sample_time_s: float, delay_samples: int) -> np.ndarray:
    """Scale of each law state (``xi = D xi~``): root of its steady variance under white
    unit (1 mm) rails in the closed loop at the middle of the envelope, floored at 1e-6 of
    the largest (states the rails do not reach)."""
    import scipy.linalg

    mid = 0.5 * (desc.load_min_kg + desc.load_max_kg)
    A, B, _C, idx = _loop(problem, lin, mid, actuator, sample_time_s, delay_samples)
    if np.abs(np.linalg.eigvals(A)).max() >= 1.0:
        return np.ones(lin.Ac.shape[0])         # unstable: the pre-check will say so
    W = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
    d = np.sqrt(np.clip(np.diag(W)[idx], 0.0, None))
    return np.maximum(d, 1e-6 * d.max()) if d.max() > 0 else np.ones(d.size)


def dynamic_discrete_loop(problem: Problem, lin: DynamicController, load_kg: float,
                          actuator: ActuatorModel, sample_time_s: float, delay_samples: int,
                          ke_factor: float = 1.0, ce_factor: float = 1.0,
                          output: str = "comfort") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The discrete loop the simulator runs at one load, from the centre-of-mass plant:
    ``X+ = A X + B w``, ``z = C X`` (rails in mm; shoe-point displacements in mm or the
    Wd-weighted floor accelerations in m/s^2), state ``[x (, Wd filter); f applied; xi;
    y_(k-1) .. y_(k-d)]``: the law reads ``y_(k-d)``, the sensors' output ``Cm x + Dm f``
    at the sample before the new command.

    Parameters
    ----------
    problem : Problem
        The study.
    lin : elevdesign.control.linear_map.LinearController
        The law.
    load_kg : float
        Passenger load, kg.
    actuator : ActuatorModel
        The motors and their lag.
    sample_time_s : float
        Controller period, s.
    delay_samples : int
        Sensor delay in samples.
    ke_factor, ce_factor : float
        Every shoe spring / damper multiplied by this.
    output : str
        ``"displacement"`` or ``"comfort"``.
    """
    A, B, C, _idx = _loop(problem, lin, load_kg, actuator, sample_time_s, delay_samples,
                          ke_factor, ce_factor, output)
    return A, B, C


def _loop(problem: Problem, lin: DynamicController, load_kg: float, actuator: ActuatorModel,
          sample_time_s: float, delay_samples: int, ke_factor: float = 1.0,
          ce_factor: float = 1.0, output: str = "comfort"
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`dynamic_discrete_loop` and the indices of the law's states in it."""
    _plant, model = actuated_at(problem, load_kg, actuator, ke_factor, ce_factor)
    f, r = model.force_input_indices, model.rail_input_indices
    Ad, Bf, Bw, Cz = discrete_channel(model, sample_time_s, output)
    Cm, Dm = model.signal_matrices(list(lin.measurement_names))
    if np.any(Dm[:, r]):
        raise ModelError("a sensor of the law reads the rail directly: not certified")
    n1, nf, nc, ny = Ad.shape[0], Bf.shape[1], lin.Ac.shape[0], Cm.shape[0]
    d = int(delay_samples)
    Cm1 = np.hstack([Cm, np.zeros((ny, n1 - Cm.shape[1]))])
    N = n1 + nf + nc + d * ny
    ix, iff, ic, ib = slice(0, n1), slice(n1, n1 + nf), slice(n1 + nf, n1 + nf + nc), n1 + nf + nc
    y_now = np.zeros((ny, N))                     # the sensors at this sample
    y_now[:, ix], y_now[:, iff] = Cm1, Dm[:, f]
    read = y_now if d == 0 else np.eye(ny, N, ib + (d - 1) * ny)
    force = lin.Cc @ np.eye(nc, N, ic.start) + lin.Dc @ read
    A = np.zeros((N, N))
    A[ix] = Bf @ force
    A[ix, ix] += Ad
    A[iff] = force
    A[ic] = lin.Bc @ read
    A[ic, ic] += lin.Ac
    if d:
        A[ib:ib + ny] = y_now
        for j in range(1, d):
            A[ib + j * ny:ib + (j + 1) * ny, ib + (j - 1) * ny:ib + j * ny] = np.eye(ny)
    B = np.zeros((N, Bw.shape[1]))
    B[ix] = Bw
    C = np.zeros((Cz.shape[0], N))
    C[:, ix] = Cz
    return A, B, C, np.arange(ic.start, ic.stop)


def dynamic_true_norms(problem: Problem, lin: DynamicController, loads_kg: np.ndarray,
                       actuator: ActuatorModel, sample_time_s: float, delay_samples: int,
                       ke_factor: float = 1.0, ce_factor: float = 1.0,
                       output: str = "comfort") -> tuple[np.ndarray, np.ndarray]:
    """H-infinity and H2 norms of :func:`dynamic_discrete_loop` at each load (``inf`` where
    it is unstable), as :func:`~elevdesign.certify.sampled_loop.sampled_true_norms` takes
    them.

    Parameters
    ----------
    problem : Problem
        The study.
    lin : elevdesign.control.linear_map.LinearController
        The law.
    loads_kg : numpy.ndarray
        Passenger loads, kg.
    actuator : ActuatorModel
        The motors and their lag.
    sample_time_s : float
        Controller period, s.
    delay_samples : int
        Sensor delay in samples.
    ke_factor, ce_factor : float
        Every shoe spring / damper multiplied by this.
    output : str
        ``"displacement"`` or ``"comfort"``.
    """
    loops = [dynamic_discrete_loop(problem, lin, float(load), actuator, sample_time_s,
                                   delay_samples, ke_factor, ce_factor, output)
             for load in loads_kg]
    return discrete_loop_norms(loops, sample_time_s, h2_norm=discrete_h2_norm)


def discrete_h2_norm(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> float:
    """H2 norm of a stable strictly proper discrete system, ``sqrt(trace(C P C'))`` with
    ``P = A P A' + B B'`` from python-control's ``dlyap``: its ``norm(..., 2)`` says ``inf``
    whenever round-off leaves ``P`` an eigenvalue below zero (-1e-20 on a loop of 120
    states with a mode at ``|z| = 0.9999``), which the trace does not care about.

    Parameters
    ----------
    A, B, C : numpy.ndarray
        The system.
    """
    P = control.dlyap(A, B @ B.T, method="scipy")
    value = float(np.trace(C @ (0.5 * (P + P.T)) @ C.T))
    if not (np.isfinite(value) and value >= 0):
        raise ModelError(f"the H2 Gramian's trace is {value!r}: the loop is too close to "
                         "the unit circle for a truth value")
    return float(np.sqrt(value))
