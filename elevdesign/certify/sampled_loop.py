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

from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from ..errors import ModelError
from ..model.actuator import ActuatorModel, actuated_plant
from ..model.descriptor import LoadDescriptor, load_descriptor, shoe_scaled_parameters
from ..model.discretize import discretize_zoh
from ..model.plant import build_plants
from ..problem.specs import Problem
from .robust_loop import (
    _FORCE_SCALE_N,
    _NQ,
    _RAIL_MM,
    LinearController,
    _scales,
    _through_wd,
    bordered,
    rail_gain,
    refined_peak,
    wd_descriptor_rows,
)
from .sampled import SampledSystem, delayed_feedback, delayed_input

__all__ = ["sampled_system", "sampled_true_norms", "delay_samples_of", "discrete_hinf_norm",
           "discrete_peak_gain",
           "saturated_gains", "SaturatedTruth", "discrete_loop", "worst_sinusoid",
           "plant_and_gain", "loop_of", "with_wd_rows", "SAMPLED_OUTPUTS",
           "worst_sinusoid_over_loads", "saturated_runs", "discrete_channel", "actuated_at",
           "discrete_loop_norms"]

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
        ``"displacement"`` (the eight shoe-point car displacements, mm per mm of rail) or
        ``"comfort"`` (the Wd-weighted floor accelerations at the samples, m/s^2 per mm: the
        continuous Wd filter appended as descriptor rows, see :func:`with_wd_rows`).
    ke_tolerance, ce_tolerance : float
        Relative tolerance of every shoe spring / damper (0: none).
    """
    if output not in SAMPLED_OUTPUTS:
        raise ModelError(f"output {output!r}: the sampled certificate has the "
                         f"{' and '.join(SAMPLED_OUTPUTS)} channels (the raw floor "
                         "acceleration at the samples depends on the load through M(s)^-1 "
                         "and on the held command; use --loop continuous for it)")
    S, R = _scales(desc)
    Sd, Rd = np.diag(S), np.diag(R)
    K = -law.state_feedback(desc)                      # u = K x + L w (N per SI unit)
    L = law.rail_feedthrough(desc)
    # A is affine in the ke and in the ce factor (no product terms): A at the box's low
    # corner plus one slope per tolerance, each over a parameter k in [0, 1]; with roller
    # damping B_w too (the rails drive the car through the shoe dampers: B_w - C H)
    low = (1.0 - ke_tolerance, 1.0 - ce_tolerance)
    low_desc = load_descriptor(problem, actuator, ke_factor=low[0], ce_factor=low[1]) \
        if (ke_tolerance or ce_tolerance) else desc
    A_low, B_low = low_desc.A, low_desc.B_w
    slopes, b_slopes = [], []
    corners = ([(1.0 + ke_tolerance, low[1])] if ke_tolerance else []) + \
        ([(low[0], 1.0 + ce_tolerance)] if ce_tolerance else [])
    for kf, cf in corners:
        end = load_descriptor(problem, actuator, ke_factor=kf, ce_factor=cf)
        slopes.append(end.A - A_low)
        b_slopes.append(end.B_w - B_low)    # zero without roller damping
    if ke_tolerance or ce_tolerance:        # the model's claim, checked at the far corner
        far = load_descriptor(problem, actuator, ke_factor=1.0 + ke_tolerance,
                              ce_factor=1.0 + ce_tolerance)
        dev = max(np.abs(far.A - A_low - sum(slopes)).max() / np.abs(desc.A).max(),
                  np.abs(far.B_w - B_low - sum(b_slopes)).max() / np.abs(desc.B_w).max())
        if dev > 1e-9 or np.any(far.E1 != desc.E1):
            raise ModelError(f"the car is not affine in the ke/ce factors (deviation "
                             f"{dev:.2g}): no tolerance certificate")
    moves = any(np.abs(B).max() > 1e-12 * np.abs(desc.B_w).max() for B in b_slopes)
    sys = SampledSystem(
        E0=Rd @ desc.E0 @ Sd, E1=Rd @ desc.E1 @ Sd, A=Rd @ A_low @ Sd,
        B_u=Rd @ desc.B_u * _FORCE_SCALE_N, B_w=Rd @ B_low * _RAIL_MM,
        K=K @ Sd / _FORCE_SCALE_N, C=1e3 * desc.signal_rows(list(_DISPLACEMENTS)) @ Sd,
        sample_time_s=float(sample_time_s), delay_samples=int(delay_samples),
        A1=Rd @ desc.A1 @ Sd if np.any(desc.A1) else None,
        A_tol=tuple(Rd @ A @ Sd for A in slopes),
        L=L * _RAIL_MM / _FORCE_SCALE_N if np.any(L) else None,
        B_tol=tuple(Rd @ B * _RAIL_MM for B in b_slopes) if moves else ())
    if output == "displacement":
        return sys
    rows = np.arange(_NQ, 2 * _NQ)
    return with_wd_rows(sys, desc.floor_acceleration @ np.diag(S[rows]), rows)


#: output channels of the sampled certificate
SAMPLED_OUTPUTS = ("displacement", "comfort")


def with_wd_rows(sys: SampledSystem, Sacc: np.ndarray, rows: np.ndarray) -> SampledSystem:
    """The sampled loop with the continuous Wd filter of each floor acceleration ``a = Sacc
    v'`` appended as descriptor rows ``xf' - Bf Sacc v' = Af xf`` (no ``E^-1``: ``E`` stays
    affine in the load), the output ``z_k = Cf xf(t_k)``: the Wd-weighted acceleration at
    the samples. The law does not read the filter (``K`` gets zero columns).

    Parameters
    ----------
    sys : SampledSystem
        The scaled loop (its ``C`` is replaced).
    Sacc : numpy.ndarray
        (2, len(rows)): floor accelerations from the scaled rates ``rows``.
    rows : numpy.ndarray
        The rate rows of the scaled state.
    """
    couple, Af, Cf = wd_descriptor_rows(Sacc, rows, sys.n)
    nf = Af.shape[0]

    def inputs(M: np.ndarray) -> np.ndarray:
        return bordered(M, nf, columns=False)
    return SampledSystem(
        E0=bordered(sys.E0, nf, couple, np.eye(nf)), E1=bordered(sys.E1, nf),
        A=bordered(sys.A, nf, corner=Af), B_u=inputs(sys.B_u), B_w=inputs(sys.B_w),
        K=np.hstack([sys.K, np.zeros((sys.K.shape[0], nf))]),
        C=np.hstack([np.zeros((Cf.shape[0], sys.n)), Cf]), sample_time_s=sys.sample_time_s,
        delay_samples=sys.delay_samples, A1=None if sys.A1 is None else bordered(sys.A1, nf),
        A_tol=tuple(bordered(A, nf) for A in sys.A_tol), L=sys.L,
        B_tol=tuple(inputs(B) for B in sys.B_tol))


def sampled_true_norms(problem: Problem, law: LinearController, desc: LoadDescriptor,
                       loads_kg: np.ndarray, actuator: ActuatorModel, sample_time_s: float,
                       delay_samples: int, ke_factor: float = 1.0, ce_factor: float = 1.0,
                       output: str = "displacement") -> tuple[np.ndarray, np.ndarray]:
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
    output : str
        One of :data:`SAMPLED_OUTPUTS`.
    """
    loops = [discrete_loop(problem, law, desc, float(load), actuator, sample_time_s,
                           delay_samples, ke_factor, ce_factor, output) for load in loads_kg]
    return discrete_loop_norms(loops, sample_time_s)


def discrete_loop_norms(loops: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
                        sample_time_s: float,
                        h2_norm: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """H-infinity and H2 norms of discrete loops ``(A, B, C)`` (``inf`` where unstable):
    H-infinity the larger of python-control's and :func:`discrete_peak_gain` (python-control's
    value can sit a little below the peak on a stiff realisation: the Wd filter's 100 Hz
    poles), H2 python-control's or ``h2_norm(A, B, C)``.

    Parameters
    ----------
    loops : list of tuple of numpy.ndarray
        The loops.
    sample_time_s : float
        Their sample time, s.
    h2_norm : callable, optional
        The H2 routine (default python-control's ``norm(..., 2, method="scipy")``).
    """
    hinf, h2 = [], []
    for A, B, C in loops:
        N = A.shape[0]
        if np.abs(np.linalg.eigvals(A)).max() >= 1.0:
            hinf.append(np.inf)
            h2.append(np.inf)
            continue
        p_out, m_in = C.shape[0], B.shape[1]     # python-control's scipy routine: square
        Cs = np.vstack([C, np.zeros((max(m_in - p_out, 0), N))])
        Bs = np.hstack([B, np.zeros((N, max(p_out - m_in, 0)))])
        D = np.zeros((Cs.shape[0], Bs.shape[1]))
        hinf.append(max(discrete_hinf_norm(A, Bs, Cs, D, sample_time_s),
                        discrete_peak_gain(A, Bs, Cs, sample_time_s)))
        h2.append(h2_norm(A, B, C) if h2_norm is not None else
                  float(control.norm(control.ss(A, Bs, Cs, D, sample_time_s), 2,
                                     method="scipy")))
    return np.asarray(hinf), np.asarray(h2)


def discrete_peak_gain(A: np.ndarray, B: np.ndarray, C: np.ndarray, sample_time_s: float,
                       low_hz: float = 1e-3) -> float:
    """Largest singular value of ``C (z - A)^-1 B`` on the unit circle from ``low_hz`` to the
    Nyquist frequency: a log sweep of 600 frequencies, then a bounded scalar search (scipy)
    around the three highest -- a lower bound of the H-infinity norm, sharp at its peak.

    Parameters
    ----------
    A, B, C : numpy.ndarray
        A stable discrete system.
    sample_time_s : float
        Its sample time, s.
    low_hz : float
        Lowest frequency searched, Hz.
    """
    n = A.shape[0]

    def gain(log_f: float) -> float:
        z = np.exp(2j * np.pi * 10.0 ** log_f * sample_time_s)
        return float(np.linalg.svd(C @ np.linalg.solve(z * np.eye(n) - A, B),
                                   compute_uv=False)[0])
    return refined_peak(gain, np.log10(low_hz), np.log10(0.5 / sample_time_s))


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


def discrete_loop(problem: Problem, law: LinearController, desc: LoadDescriptor, load_kg: float,
                  actuator: ActuatorModel, sample_time_s: float, delay_samples: int,
                  ke_factor: float = 1.0, ce_factor: float = 1.0,
                  output: str = "displacement") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The discrete loop the simulator runs at one load, from the centre-of-mass plant:
    ``X+ = A X + B w``, ``z = C X`` (rails in mm, shoe-point car displacements in mm or, for
    ``output="comfort"``, the Wd-weighted floor accelerations in m/s^2: the plant's
    continuous floor accelerations through the continuous Wd filter, discretised with the
    car; state ``[x; (filter;) command buffer]``).

    Parameters
    ----------
    problem : Problem
        The study.
    law : LinearController
        The linear law.
    desc : LoadDescriptor
        The car in body-fixed coordinates (maps the law to the plant's coordinates).
    load_kg : float
        Passenger load, kg.
    actuator : ActuatorModel
        The motors and their lag.
    sample_time_s : float
        Controller period, s.
    delay_samples : int
        Measurement delay in samples.
    ke_factor, ce_factor : float
        Every shoe spring / damper multiplied by this.
    output : str
        One of :data:`SAMPLED_OUTPUTS`.
    """
    model, Kx = plant_and_gain(problem, law, desc, load_kg, actuator, ke_factor, ce_factor)
    return loop_of(model, Kx, sample_time_s, delay_samples, rail_gain(law, model), output)


def loop_of(model: Any, Kx: np.ndarray, sample_time_s: float, delay_samples: int,
            Lw: np.ndarray | None = None, output: str = "displacement"
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`discrete_loop` of an actuated plant and a gain on its state (both from
    :func:`plant_and_gain`).

    Parameters
    ----------
    model : Plant
        The actuated centre-of-mass plant.
    Kx : numpy.ndarray
        The gain, ``u = Kx x + Lw w``.
    sample_time_s : float
        Controller period, s.
    delay_samples : int
        Measurement delay in samples.
    Lw : numpy.ndarray, optional
        The rails the law reads directly, N per m (:func:`rail_gain`; default none).
    output : str
        One of :data:`SAMPLED_OUTPUTS`.
    """
    Ad, Bf, Bw, Cz = discrete_channel(model, sample_time_s, output)
    n = Ad.shape[0]
    Kx = np.hstack([Kx, np.zeros((Kx.shape[0], n - Kx.shape[1]))])   # the filter: unread
    A = delayed_feedback(Ad, Bf, Kx, delay_samples)
    N = A.shape[0]
    # the newest command reads this sample's rail (mm -> N)
    B = delayed_input(Bw, Bf, None if Lw is None else Lw * _RAIL_MM, delay_samples)
    C = np.zeros((Cz.shape[0], N))
    C[:, :n] = Cz
    return A, B, C


def discrete_channel(model: Any, sample_time_s: float, output: str
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The actuated plant with an output channel, exact ZOH at the controller period:
    ``(Ad, Bf, Bw, Cz)`` -- state ``x`` (with ``output="comfort"``, the continuous Wd filter
    of each floor acceleration appended, discretised with the car), the force and rail inputs
    (rails in mm), and the output rows (shoe-point displacements in mm, or the Wd-weighted
    floor accelerations in m/s^2).

    Parameters
    ----------
    model : Plant
        The actuated centre-of-mass plant.
    sample_time_s : float
        Controller period, s.
    output : str
        One of :data:`SAMPLED_OUTPUTS`.
    """
    f, r = model.force_input_indices, model.rail_input_indices
    if output == "comfort":        # the continuous Wd filter of each floor acceleration
        Ca, Da = model.signal_matrices(["acc_floor_x_m_s2", "acc_floor_y_m_s2"])
        Ac, Bc, Cz, _ = _through_wd(model.A, model.B, Ca, Da)
    elif output == "displacement":
        Ac, Bc = model.A, model.B
        Cz, Dz = model.signal_matrices(list(_DISPLACEMENTS))
        if np.any(Dz):
            raise ModelError("a displacement output has direct feedthrough")
        Cz = 1e3 * Cz
    else:
        raise ModelError(f"output {output!r}: choose one of {', '.join(SAMPLED_OUTPUTS)}")
    dt = discretize_zoh(Ac, Bc, np.zeros((0, Ac.shape[0])), np.zeros((0, Bc.shape[1])),
                        sample_time_s)
    return dt.Ad, dt.Bd[:, f], dt.Bd[:, r] * _RAIL_MM, Cz


def actuated_at(problem: Problem, load_kg: float, actuator: ActuatorModel,
                ke_factor: float = 1.0, ce_factor: float = 1.0) -> tuple[Any, Any]:
    """The centre-of-mass plant at one load (every shoe's ke/ce times the factors) and it
    with the motors' lag.

    Parameters
    ----------
    problem : Problem
        The study.
    load_kg : float
        Passenger load, kg.
    actuator : ActuatorModel
        The motors and their lag.
    ke_factor, ce_factor : float
        Every shoe spring / damper multiplied by this.
    """
    params = shoe_scaled_parameters(problem, float(load_kg), ke_factor, ce_factor)
    plant = build_plants([params], actuator.locations, load_kg=[float(load_kg)])[0]
    return plant, actuated_plant(plant, actuator)


def plant_and_gain(problem: Problem, law: LinearController, desc: LoadDescriptor,
                   load_kg: float, actuator: ActuatorModel, ke_factor: float = 1.0,
                   ce_factor: float = 1.0) -> tuple:
    """The actuated centre-of-mass plant at one load and the law's gain on its state
    (``u = Kx x``, N per SI state unit).

    Parameters
    ----------
    problem : Problem
        The study.
    law : LinearController
        The linear law.
    desc : LoadDescriptor
        The car in body-fixed coordinates (maps the law to the plant's coordinates).
    load_kg : float
        Passenger load, kg.
    actuator : ActuatorModel
        The motors and their lag.
    ke_factor, ce_factor : float
        Every shoe spring / damper multiplied by this.
    """
    plant, model = actuated_at(problem, load_kg, actuator, ke_factor, ce_factor)
    Kx = -law.state_feedback(desc) @ desc.transform(plant, actuator)
    return model, Kx


def worst_sinusoid(A: np.ndarray, B: np.ndarray, C: np.ndarray, sample_time_s: float,
                   band_hz: tuple[float, float] = (0.05, 100.0)) -> tuple[float, np.ndarray, float]:
    """The rail input a linear loop amplifies most: ``(frequency_hz, direction, gain)`` with
    ``direction`` the complex right singular vector at the peak of ``|G(e^(j w T))|``
    (log grid of 4000 frequencies in ``band_hz``, then a 400-point refinement).

    Parameters
    ----------
    A, B, C : numpy.ndarray
        The discrete loop.
    sample_time_s : float
        Its sample time, s.
    band_hz : tuple of float
        Frequencies searched, Hz.
    """
    def top(fr: float) -> tuple[float, np.ndarray]:
        z = np.exp(2j * np.pi * fr * sample_time_s)
        G = C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B)
        _u, sv, vh = np.linalg.svd(G)
        return float(sv[0]), vh[0].conj()
    grid = np.geomspace(*band_hz, 4000)
    gains = [top(f)[0] for f in grid]
    k = int(np.argmax(gains))
    fine = np.linspace(grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)], 400)
    best = max(fine, key=lambda f: top(f)[0])
    g, v = top(best)
    return float(best), v, g


@dataclass(frozen=True)
class SaturatedTruth:
    """Energy gains of the saturated loop in simulation (mm of car per mm of rail).

    Attributes
    ----------
    probes : list of str
        What each probe input is (a sinusoid: frequency, direction, length).
    rows : list of dict
        One per probe and amplitude: ``probe`` (index), ``amplitude_mm``,
        ``peak_command_N`` (largest force the law asked for, over loads: above the limit the
        motor saturates) and ``gain_mm_per_mm`` (one per load).
    loads_kg : list of float
        Loads simulated, kg.
    force_limit_N : float
        The motor's limit.
    linear_peak_gain : list of float
        The linear loop's H-infinity norm at each load (its frequency-response peak).
    """

    probes: list[str]
    rows: list[dict]
    loads_kg: list[float]
    force_limit_N: float
    linear_peak_gain: list[float]

    def worst(self) -> float:
        """Largest gain over every probe, amplitude and load."""
        return float(max(max(r["gain_mm_per_mm"]) for r in self.rows))

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return {"probes": self.probes, "rows": self.rows, "loads_kg": self.loads_kg,
                "force_limit_N": self.force_limit_N,
                "linear_peak_gain_mm_per_mm": self.linear_peak_gain,
                "worst_gain_mm_per_mm": self.worst()}


def saturated_gains(problem: Problem, law: LinearController, desc: LoadDescriptor,
                    loads_kg: np.ndarray, actuator: ActuatorModel, delay_samples: int,
                    amplitudes_mm: tuple[float, ...] = (0.1, 1.0, 10.0, 100.0),
                    periods: int = 100) -> SaturatedTruth:
    """The saturated loop in the closed-loop simulator (the law as a state feedback, the
    motor's force limit and lag, measurements ``delay_samples`` old, no noise) under two
    probe inputs at each amplitude: the sinusoid the *linear* loop amplifies most, and the
    one the *passive* car amplifies most (where a saturated motor leaves the car: at large
    amplitude the loop tends to it), each at its peak frequency in its worst direction
    (:func:`worst_sinusoid`, at the load with the largest norm), ``periods`` periods long (at
    least 10 s). The energy gain ``sqrt(sum |z_k|^2 / sum |w_k|^2)`` at each load is a lower
    bound on the saturated loop's L2 gain: a certified bound must be above every entry; where
    it passes the linear loop's bound, saturation has made the loop worse than the linear
    certificate says.

    Parameters
    ----------
    problem : Problem
        The study (its time grid).
    law : LinearController
        The linear law (saturated by the simulator).
    desc : LoadDescriptor
        The car in body-fixed coordinates (maps the law to each plant).
    loads_kg : numpy.ndarray
        Loads, kg.
    actuator : ActuatorModel
        Motors: limit and lag.
    delay_samples : int
        Measurement delay in controller samples.
    amplitudes_mm : tuple of float
        Peak rail displacement of the sinusoid, mm.
    periods : int
        Length of each run in periods of the sinusoid.
    """
    from ..model.plant import build_plant
    from ..sim.excitation import Excitation

    T = problem.actuator.sample_time_s
    plants = [build_plant(problem, float(load), actuators=actuator.locations)
              for load in loads_kg]
    linear_gain: list[float] = []
    probes, rows = [], []
    for p_idx, probe_law in enumerate((law, LinearController("passive"))):
        freq, direction, worst, gains = worst_sinusoid_over_loads(
            problem, probe_law, desc, loads_kg, actuator, delay_samples)
        if p_idx == 0:
            linear_gain = gains
        t = np.arange(0.0, max(10.0, periods / freq), T)
        shape = np.real(np.outer(np.exp(2j * np.pi * freq * t), direction))
        shape /= np.abs(shape).max()
        probes.append(f"worst sinusoid of the {'linear' if p_idx == 0 else 'passive'} loop: "
                      f"{freq:.3f} Hz, direction at {float(loads_kg[worst]):.0f} kg, "
                      f"{t[-1]:.0f} s")
        excs = [Excitation(f"probe{p_idx}@{a:g}mm", t, shape * (a * 1e-3))
                for a in amplitudes_mm]
        z, cmd, finite = saturated_runs(plants, law, desc, actuator, delay_samples, T, excs)
        if not np.all(finite):
            raise ModelError("the saturated loop's simulation is not finite")
        w2 = np.array([float(np.sum((e.rail_m / _RAIL_MM) ** 2)) for e in excs])
        gain = np.sqrt(np.sum(z ** 2, axis=(2, 3)) / w2[None, :])           # (case, exc)
        peak_cmd = np.abs(cmd).max(axis=(0, 2, 3))
        for j, a in enumerate(amplitudes_mm):
            rows.append({"probe": p_idx, "amplitude_mm": float(a),
                         "peak_command_N": float(peak_cmd[j]),
                         "gain_mm_per_mm": [float(v) for v in gain[:, j]]})
    return SaturatedTruth(probes=probes, rows=rows, loads_kg=[float(v) for v in loads_kg],
                          force_limit_N=float(actuator.force_limit_N),
                          linear_peak_gain=linear_gain)


def worst_sinusoid_over_loads(problem: Problem, law: LinearController, desc: LoadDescriptor,
                              loads_kg: np.ndarray, actuator: ActuatorModel,
                              delay_samples: int) -> tuple[float, np.ndarray, int, list[float]]:
    """The discrete loop's worst sinusoid (:func:`worst_sinusoid`) at the load where its
    H-infinity peak is largest: ``(frequency_hz, direction, index of that load, the peak
    gain at every load)``.

    Parameters
    ----------
    problem : Problem
        The study.
    law : LinearController
        The linear law.
    desc : LoadDescriptor
        The car in body-fixed coordinates.
    loads_kg : numpy.ndarray
        Loads searched, kg.
    actuator : ActuatorModel
        The motors and their lag.
    delay_samples : int
        Measurement delay in controller samples.
    """
    T = problem.actuator.sample_time_s
    peaks = [worst_sinusoid(*discrete_loop(problem, law, desc, float(v), actuator, T,
                                           delay_samples), T) for v in loads_kg]
    gains = [float(g) for _f, _v, g in peaks]
    k = int(np.argmax(gains))
    return float(peaks[k][0]), peaks[k][1], k, gains


def saturated_runs(plants: list, law: LinearController, desc: LoadDescriptor,
                   actuator: ActuatorModel, delay_samples: int, sample_time_s: float,
                   excs: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The saturated loop in the closed-loop simulator (the law as a state feedback, the
    force limit and lag, measurements ``delay_samples`` old, no noise) at every plant under
    every excitation: shoe-point displacements (mm) and commands (N), ``(case, exc, t,
    channel)``, and which runs stayed finite, ``(case, exc)``.

    Parameters
    ----------
    plants : list of Plant
        The centre-of-mass plants (one per load), with the actuators.
    law : LinearController
        The linear law (saturated by the simulator).
    desc : LoadDescriptor
        The car in body-fixed coordinates (maps the law to each plant).
    actuator : ActuatorModel
        Motors: limit and lag.
    delay_samples : int
        Measurement delay in controller samples.
    sample_time_s : float
        Controller period, s.
    excs : list of Excitation
        The rail inputs.
    """
    from ..model.sensors import SensorModel
    from ..sim.closed_loop import simulate_closed_loop
    from .robust_loop import simulator_controller

    ctrl = simulator_controller(law, desc, plants, actuator, len(excs), sample_time_s)
    with np.errstate(all="ignore"):
        res = simulate_closed_loop(plants, excs, ctrl, actuator=actuator,
                                   sensors=SensorModel(delay_s=delay_samples * sample_time_s),
                                   outputs=list(_DISPLACEMENTS))
    names = list(res.output_names)
    z = res.outputs[..., [names.index(n) for n in _DISPLACEMENTS]] * 1e3
    cmd = res.outputs[..., [i for i, n in enumerate(names) if n.startswith("command_")]]
    finite = np.all(np.isfinite(z), axis=(2, 3)) & np.all(np.isfinite(cmd), axis=(2, 3))
    return z, cmd, finite
