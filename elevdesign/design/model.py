"""The design problem's model: objective terms and constraints as CasADi expressions of the
design variables, at one load.

Design variables (physical units, :data:`VARIABLES`): ``ke_x, ke_y, ce_x, ce_y`` (the same at
all four shoes), ``kp_x, kp_y, kd_x, kd_y, compensation_gain`` (the PD + compensation law of
the active shoe, as continuous static output feedback through the actuator's first-order lag;
the 1 kHz sample-and-hold and the force limit are left to the verification, which simulates
them).

Terms (each a smooth function with exact derivatives):
- ``ride_acc_{x,y}``: RMS of the Wd-weighted floor acceleration when every rail input is an
  independent band-limited random walk with the ride scenario's spectrum
  (``S(f) = S0 v / f^2`` above ``f_c = v / max_wavelength``: a leaky integrator of white
  noise) plus the joint steps as a second leaky integrator (:func:`ride_shaping`). Exact H2
  via the sampled covariance (:mod:`elevdesign.design.casadi_linalg`), with the top/bottom
  delay ``(a + b) / v`` exact: the bottom shoe of a rail sees the top shoe's profile and
  joints that much later (:func:`ride_delay_s`).
- ``pulse_peak``, ``pulse_iae``, ``step_peak``, ``step_iae``, ``settling`` from trajectories
  of the exact zero-order-hold discretisation at ``design.dt_s`` (the tail, once the input
  is constant, every fifth step: :func:`_tail_sampling`): peaks by log-sum-exp of
  ``sqrt(y^2 + eps^2)``, integrals by sums. Step terms are about the final value.
- constraints: smooth peak stroke ``|delta|`` at every shoe and axis (pulse and step), smooth
  peak motor force under the pulse, RMS motor force under the ride spectrum.
- static strokes (:func:`static_stroke_function`): the quasi-static load cases' equilibrium,
  symbolic in the variables, for the stroke budget ``|static| + dynamic <= limit`` per shoe.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg
from scipy import signal as sps

from ..analysis.ride_quality import wd_zpk
from ..errors import ModelError
from ..model.car_model import (
    AXES,
    BODY_LOADS,
    FORCE_INPUTS,
    OUTPUT_NAMES,
    PARAMETER_NAMES,
    RAIL_INPUTS,
    SHOES,
    build_car_model,
    per_shoe_parameter,
)
from ..model.plant import car_parameters
from ..model.signals import BELOW, at_shoe
from ..problem.specs import Problem
from ..sim.excitation import excitation_for
from .casadi_linalg import (
    matrix_power_of_two,
    sampled_noise,
    squarings_for,
    stationary_covariance,
    zoh,
)

__all__ = ["VARIABLES", "DesignTerms", "design_terms", "variable_values", "ride_shaping",
           "parameter_vector", "design_function", "static_stroke_function", "STROKE_LOCATIONS",
           "trajectory_kinds", "budget_kinds", "PASSIVE", "GAINS", "ride_delay_s",
           "ride_delay_pairs"]

VARIABLES = ("ke_x", "ke_y", "ce_x", "ce_y", "kp_x", "kp_y", "kd_x", "kd_y", "compensation_gain")
#: the passive shoe's variables and the active shoe's gains
PASSIVE = ("ke_x", "ke_y", "ce_x", "ce_y")
GAINS = ("kp_x", "kp_y", "kd_x", "kd_y", "compensation_gain")
#: the stationary covariance's horizon: this many time constants of the slowest mode (at
#: the baseline, with :data:`_SLOW_MARGIN` for the optimiser's moves); its error is
#: ``e^(-2 x _HORIZON_TIME_CONSTANTS)``
_HORIZON_TIME_CONSTANTS = 25.0
_SLOW_MARGIN = 8.0
_RIDE_DT = 0.1


def variable_values(problem: Problem) -> np.ndarray:
    """The problem's own values of :data:`VARIABLES` (its baseline design)."""
    sh, pd = problem.shoes, problem.control.pd
    return np.array([sh.ke_x, sh.ke_y, sh.ce_x, sh.ce_y, pd.kp_x_N_m, pd.kp_y_N_m,
                     pd.kd_x_N_s_m, pd.kd_y_N_s_m, pd.compensation_gain], float)


@dataclass(frozen=True)
class DesignTerms:
    """Objective terms and constraint values (CasADi expressions of the variables)."""

    terms: dict[str, ca.MX]
    constraints: dict[str, ca.MX]
    closed_loop: ca.MX


def ride_shaping(problem: Problem) -> list[tuple[float, float]]:
    """The ride's rail model at every shoe as independent leaky integrators of white noise,
    ``w' = -a w + xi``, ``E[xi xi] = q delta``: ``[(a rad/s, q m^2/s), ...]``, their outputs
    added.

    1. the rail profile (spectrum ``S0 (n/n0)^-2`` above ``1 / max_wavelength``);
    2. the joint steps (when ``joint_offset_rms_m > 0``): a level of RMS ``sigma`` redrawn
       every section of length ``L``, met at speed ``v``: steps of variance ``2 sigma^2`` at a
       rate ``v / L``, whose high-frequency spectrum ``2 sigma^2 (v / L) / omega^2`` (what a
       damper transmits) and variance ``sigma^2`` the leaky integrator with ``a = v / L``,
       ``q = 2 sigma^2 v / L`` reproduces.

    Parameters
    ----------
    problem : Problem
        The study (``design.ride_scenario`` gives the rail).

    Returns
    -------
    list of (float, float)
    """
    sc = problem.scenario(problem.design.ride_scenario)
    v = sc.speed_m_s
    corner = 2 * np.pi * v / sc.max_wavelength_m
    # one-sided S(f) = S0 n0^e v^(e-1) f^-e with e = 2; w' = -a w + xi, E[xi xi] = q delta:
    # one-sided PSD of w = 2 q / ((2 pi f)^2 + a^2) -> q = 2 pi^2 S0 n0^2 v for e = 2
    s0 = sc.psd_level_m3 * sc.psd_reference_cycles_per_m ** sc.psd_exponent
    parts = [(corner, 2 * np.pi ** 2 * s0 * v)]
    if sc.joint_offset_rms_m > 0:
        rate = v / sc.section_length_m
        parts.append((rate, 2 * sc.joint_offset_rms_m ** 2 * rate))
    return parts


def ride_delay_s(problem: Problem) -> float:
    """Time between the top and the bottom shoes meeting the same rail point on the ride,
    ``(a + b) / v``, s.

    Parameters
    ----------
    problem : Problem
        The study (``design.ride_scenario`` gives the speed).

    Returns
    -------
    float
    """
    return problem.preview_delay_s(problem.design.ride_scenario)


def ride_delay_pairs() -> list[tuple[int, int]]:
    """``(top, bottom)`` rail-input indices (of ``RAIL_INPUTS``) of the same rail and axis:
    the bottom shoe sees the top shoe's rail :func:`ride_delay_s` later.

    Returns
    -------
    list of (int, int)
    """
    return [(RAIL_INPUTS.index(at_shoe("rail", ax, top).name),
             RAIL_INPUTS.index(at_shoe("rail", ax, bottom).name))
            for ax in AXES for top, bottom in BELOW.items()]


def _wd_state_space() -> tuple[np.ndarray, ...]:
    z, p, k = wd_zpk()
    return sps.zpk2ss(z, p, k)


def _box_corners(problem: Problem) -> list[np.ndarray]:
    """The design variables all at their lower, and all at their upper, bounds."""
    v = problem.design.variables
    return [np.array([getattr(v, n).lower for n in VARIABLES]),
            np.array([getattr(v, n).upper for n in VARIABLES])]


def _sym_parameters(p_base: ca.MX, theta: ca.MX) -> ca.MX:
    entries = []
    for k, name in enumerate(PARAMETER_NAMES):
        value = p_base[k]
        for kind, idx in (("ke", {"x": 0, "y": 1}), ("ce", {"x": 2, "y": 3})):
            for ax in AXES:
                if name in {f"{kind}_{ax}{i}_{'N_m' if kind == 'ke' else 'N_s_m'}" for i in SHOES}:
                    value = theta[idx[ax]]
        entries.append(value)
    return ca.vertcat(*entries)


def _smooth_abs(y: ca.MX, eps: float) -> ca.MX:
    return ca.sqrt(y ** 2 + eps ** 2)


def _smooth_max(values: ca.MX, sharpness: float) -> ca.MX:
    """log-sum-exp of a row of (normalised, positive) values."""
    m = ca.mmax(values)
    return m + ca.log(ca.sum2(ca.exp(sharpness * (values - m)))) / sharpness


def trajectory_kinds(problem: Problem) -> list[tuple[str, str]]:
    """``(kind, scenario name)`` of the design's time trajectories: the pulse, the step when a
    step term has a weight, and the counterweight pass (``"aero"``, body loads) when
    ``design.aero_scenario`` names one. Each adds its strokes and roller forces to the
    budget.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).

    Returns
    -------
    list of (str, str)
    """
    w = problem.design.weights
    kinds = [("pulse", problem.design.pulse_scenario)]
    if w.step_peak > 0 or w.step_iae > 0:
        kinds.append(("step", problem.design.step_scenario))
    if problem.design.aero_scenario:
        kinds.append(("aero", problem.design.aero_scenario))
    return kinds


def budget_kinds(problem: Problem) -> list[str]:
    """The dynamic events whose stroke and roller force enter the budget (each added to the
    static cases separately): :func:`trajectory_kinds`, and ``"ride"`` (``ride_peak_factor``
    x the RMS under the ride spectrum) unless the factor is 0.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).

    Returns
    -------
    list of str
    """
    kinds = [kind for kind, _ in trajectory_kinds(problem)]
    return kinds + (["ride"] if problem.design.ride_peak_factor > 0 else [])


def parameter_vector(problem: Problem, load_kg: float) -> np.ndarray:
    """Numeric model parameters of the car at ``load_kg`` (the design variables' entries are
    overwritten inside the design function).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    load_kg : float
        Passenger load, kg.
    """
    base = car_parameters(problem, load_kg)
    return np.array([base[n] for n in PARAMETER_NAMES])


def design_terms(problem: Problem, p_base: ca.MX, theta: ca.MX, active: bool,
                 scales: dict[str, float] | None = None) -> DesignTerms:
    """Terms and constraints as expressions of ``theta`` (physical units) and of the load's
    parameter vector ``p_base`` (:func:`parameter_vector`).

    ``scales`` normalise signals inside the smooth peaks (name -> typical size, SI); by
    default 1 cm.
    """
    scales = scales or {}
    model = build_car_model()
    p = _sym_parameters(p_base, theta)
    A, B, C, D = model.state_space_function(p)
    n = A.shape[0]
    rail = list(range(8))
    body = list(range(len(RAIL_INPUTS) + len(FORCE_INPUTS), B.shape[1]))   # BODY_INPUTS
    act = problem.actuator
    axes = tuple(ax for ax, _ in act.locations) if active else ()
    f_cols = [len(RAIL_INPUTS) + FORCE_INPUTS.index(at_shoe("force", ax, act.shoe).name) for ax in axes]
    out = {name: k for k, name in enumerate(OUTPUT_NAMES)}
    na = len(axes)
    if active:
        i = act.shoe
        idx = {"x": 0, "y": 1}
        kp = ca.vertcat(*[theta[4 + idx[ax]] for ax in axes])
        kd = ca.vertcat(*[theta[6 + idx[ax]] for ax in axes])
        ke = ca.vertcat(*[theta[0 + idx[ax]] for ax in axes])
        ce = ca.vertcat(*[theta[2 + idx[ax]] for ax in axes])
        g = theta[8]
        rows = ([out[f"car_{ax}{i}_m"] for ax in axes] + [out[f"delta_{ax}{i}_m"] for ax in axes]
                + [out[f"vel_{ax}{i}_m_s"] for ax in axes]
                + [out[f"delta_rate_{ax}{i}_m_s"] for ax in axes])
        Cm = C[rows, :]
        K = ca.horzcat(ca.diag(-kp), ca.diag(g * ke), ca.diag(-kd), ca.diag(g * ce))
        Bf = B[:, f_cols]
        tau = act.lag_s
        if tau > 0:
            A_cl = ca.vertcat(ca.horzcat(A, Bf), ca.horzcat(K @ Cm / tau, -ca.MX.eye(na) / tau))
            B_w = ca.vertcat(B[:, rail], ca.MX.zeros(na, 8))
            B_body = ca.vertcat(B[:, body], ca.MX.zeros(na, len(body)))
            C_out = ca.horzcat(C, D[:, f_cols])
            C_force = ca.horzcat(ca.MX.zeros(na, n), ca.MX.eye(na))
        else:
            A_cl = A + Bf @ K @ Cm
            B_w = B[:, rail]
            B_body = B[:, body]
            C_out = C + D[:, f_cols] @ K @ Cm
            C_force = K @ Cm
    else:
        A_cl, B_w, C_out, C_force = A, B[:, rail], C, None
        B_body = B[:, body]
    theta0 = variable_values(problem)
    p0 = parameter_vector(problem, problem.load.nominal_kg)
    blocks, rails_of = _decoupled_blocks(problem, theta, p_base, A_cl, B_w, theta0, p0)
    f_num = ca.Function("num", [theta, p_base], [A_cl, C_out, B_body])
    A0, C0, Bb0 = (np.asarray(v) for v in f_num(theta0, p0))

    terms: dict[str, ca.MX] = {}
    cons: dict[str, ca.MX] = {}

    # --- ride: rail shaping (leaky integrators) -> car -> Wd filters on floor acc x, y,
    # block by block (the blocks share no rail, so their variances add). Each rail's profile
    # reaches the bottom shoe T = (a + b) / v after the top shoe: with the top and bottom
    # shaping states driven by the same white noise, T apart, the stationary covariance is
    # exactly P(G_top + G_bottom) + Phi X + (Phi X)', Phi = e^{M T}, X the cross covariance
    # of the undelayed pair (see :func:`ride_delay_pairs`).
    shaping = ride_shaping(problem)
    delay = ride_delay_s(problem)
    pairs = ride_delay_pairs()
    Aw, Bw_, Cw, Dw = _wd_state_space()
    nw = Aw.shape[0]
    var = {ax: 0 for ax in AXES}
    var_f = {ax: 0 for ax in axes}
    peak_factor = problem.design.ride_peak_factor
    var_stroke = {loc: 0 for loc in STROKE_LOCATIONS}
    var_tyre = {loc: 0 for loc in STROKE_LOCATIONS}
    for b, rails_b in zip(blocks, rails_of, strict=True):
        bl, rl = b.tolist(), rails_b.tolist()
        nb, nr = b.size, rails_b.size * len(shaping)     # rail states of every component
        acc_axes = [ax for ax in AXES if np.any(C0[out[f"acc_floor_{ax}_m_s2"], b] != 0)]
        big_n = nb + nr + nw * len(acc_axes)
        M = ca.MX.zeros(big_n, big_n)
        M[:nb, :nb] = A_cl[bl, bl]
        G = ca.MX.zeros(big_n, big_n)       # top and bottom noises, each alone
        G_cross = ca.MX.zeros(big_n, big_n)  # E[top noise, bottom noise] before the delay
        for c, (corner, q) in enumerate(shaping):
            r0 = nb + c * rails_b.size
            r1 = r0 + rails_b.size
            M[:nb, r0:r1] = B_w[bl, rl]
            M[r0:r1, r0:r1] = -corner * ca.MX.eye(rails_b.size)
            G[r0:r1, r0:r1] = q * ca.MX.eye(rails_b.size)
            for top, bottom in pairs:
                if (top in rl) != (bottom in rl):
                    raise ModelError("the top and bottom shoes of one rail drive different "
                                     "state blocks; the delayed ride covariance needs them in "
                                     "one")
                if top in rl:
                    G_cross[r0 + rl.index(top), r0 + rl.index(bottom)] = q
        rows = {}
        for k, ax in enumerate(acc_axes):
            s0 = nb + nr + k * nw
            acc_row = C_out[out[f"acc_floor_{ax}_m_s2"], bl]
            M[s0:s0 + nw, s0:s0 + nw] = Aw
            M[s0:s0 + nw, :nb] = ca.MX(Bw_) @ acc_row
            c_row = ca.MX.zeros(1, big_n)
            c_row[0, s0:s0 + nw] = Cw
            c_row[0, :nb] = Dw[0, 0] * acc_row
            rows[ax] = c_row
        # Van Loan needs e^{-A dt} too: keep |lambda| dt small for the fastest mode (the lag,
        # the Wd low-pass), judged at the baseline with a margin for the optimiser's moves;
        # dt divides the delay by a power of two, so that Phi = Ad^(2^k) exactly.
        M_of = ca.Function("m0", [theta, p_base], [M])
        M0 = np.asarray(M_of(theta0, p0))
        radius = float(np.abs(np.linalg.eigvals(M0)).max())
        dt_ride = min(_RIDE_DT, 2.0 / radius)
        halvings = max(0, int(np.ceil(np.log2(delay / dt_ride)))) if delay > 0 else 0
        if delay > 0:
            dt_ride = delay / 2 ** halvings
        # balanced coordinates (a diagonal similarity D found at the baseline): the ride
        # system is badly scaled (|M|_1 ~ 1e9 against a spectral radius ~ 1e3), and the
        # squarings follow the norm: 25 -> 7 here. Squarings from the largest balanced norm
        # at the baseline and at the corners of the design box.
        _, (scale, _) = scipy.linalg.matrix_balance(M0, permute=False, separate=True)
        to_bal = ca.DM(1.0 / scale)
        corners = [M0] + [np.asarray(M_of(th, p0)) for th in _box_corners(problem)]
        norm = max(float(np.abs(Mc * scale[None, :] / scale[:, None]).sum(axis=0).max())
                   for Mc in corners)
        sq = squarings_for(norm * dt_ride * 2, margin=3)
        slowest = float(np.abs(np.linalg.eigvals(M0).real).min()) / _SLOW_MARGIN
        horizon = _HORIZON_TIME_CONSTANTS / max(slowest, 1e-9)
        doublings = int(np.clip(np.ceil(np.log2(horizon / dt_ride)), 1, 60))
        Mb = (to_bal @ ca.DM(scale).T) * M        # D^-1 M D, elementwise
        sandwich = to_bal @ to_bal.T                # D^-1 (.) D^-1, elementwise
        Ad_r, Qd_r = sampled_noise(Mb, sandwich * G, dt_ride, sq)
        P = stationary_covariance(Ad_r, Qd_r, doublings)
        if delay > 0:
            _, Qd_x = sampled_noise(Mb, sandwich * G_cross, dt_ride, sq)
            PhiX = matrix_power_of_two(Ad_r, halvings) @ stationary_covariance(
                Ad_r, Qd_x, doublings, symmetric=False)
            P = P + PhiX + PhiX.T
        P = (ca.DM(scale) @ ca.DM(scale).T) * P     # back: D P_b D
        for ax, c_row in rows.items():
            var[ax] = var[ax] + c_row @ P @ c_row.T
        for k, ax in enumerate(axes):
            c_row = ca.MX.zeros(1, big_n)
            c_row[0, :nb] = C_force[k, bl]
            var_f[ax] = var_f[ax] + c_row @ P @ c_row.T
        if peak_factor > 0:     # ride extreme of the stroke and the roller force
            for ax, i in STROKE_LOCATIONS:
                delta_row = C_out[out[at_shoe("delta", ax, i).name], bl]
                c_row = ca.MX.zeros(1, big_n)
                c_row[0, :nb] = delta_row
                var_stroke[(ax, i)] = var_stroke[(ax, i)] + c_row @ P @ c_row.T
                # roller - rail: the roller is the car point minus the stroke; the rail is
                # the sum of its shaping states
                c_row = ca.MX.zeros(1, big_n)
                c_row[0, :nb] = C_out[out[at_shoe("car", ax, i).name], bl] - delta_row
                r_in = RAIL_INPUTS.index(at_shoe("rail", ax, i).name)
                if r_in in rl:
                    for c in range(len(shaping)):
                        c_row[0, nb + c * rails_b.size + rl.index(r_in)] = -1.0
                var_tyre[(ax, i)] = var_tyre[(ax, i)] + c_row @ P @ c_row.T
    for ax in AXES:
        terms[f"ride_acc_{ax}"] = ca.sqrt(var[ax] + 1e-12)
    for ax in axes:
        cons[f"ride_rms_force_{ax}"] = ca.sqrt(var_f[ax] + 1e-6)  # +1 mN^2
    if peak_factor > 0:
        for ax, i in STROKE_LOCATIONS:
            kr_i = p[PARAMETER_NAMES.index(per_shoe_parameter("kr_N_m", i, ax))]
            cons[f"ride_stroke_{ax}{i}_m"] = peak_factor * ca.sqrt(var_stroke[(ax, i)] + 1e-14)
            cons[f"ride_roller_force_{ax}{i}_N"] = (peak_factor * kr_i
                                                    * ca.sqrt(var_tyre[(ax, i)] + 1e-14))

    # --- pulse and step trajectories (exact ZOH at design.dt_s), block by block
    dt = problem.design.dt_s
    sharp = problem.design.smooth_max_sharpness
    kinds = trajectory_kinds(problem)
    sel = [out["x_m"], out["y_m"]] + [out[f"delta_{ax}{i}_m"] for ax in AXES for i in SHOES]
    C_sel = C_out[sel, :]
    if active:
        C_sel = ca.vertcat(C_sel, C_force)
    car_row0 = C_sel.shape[0]          # then the car points: roller = car point - stroke
    C_sel = ca.vertcat(C_sel, C_out[[out[at_shoe("car", ax, i).name]
                                     for ax, i in STROKE_LOCATIONS], :])
    kr = [p[PARAMETER_NAMES.index(per_shoe_parameter("kr_N_m", i, ax))]
          for ax, i in STROKE_LOCATIONS]
    for kind, name in kinds:
        exc = excitation_for(problem, name)
        stride = max(1, int(round(dt / exc.dt_s)))
        u = exc.rail_m[::stride]                              # (N, 8), held dt
        # what drives the car: the rails, or (counterweight pass) the body loads
        drive, B_drive = (exc.body_N[::stride], B_body) if exc.has_body_loads else (u, B_w)
        N = u.shape[0]
        fine, mids, coarse = _tail_sampling(drive, u, dt)
        Y = 0
        for b, rails_b in zip(blocks, rails_of, strict=True):
            if exc.has_body_loads:
                inputs_b = np.flatnonzero(np.any(Bb0[b] != 0, axis=0))
            else:
                inputs_b = rails_b
            live = np.intersect1d(np.flatnonzero(np.any(drive != 0, axis=0)), inputs_b)
            if live.size == 0:
                continue  # nothing excites this block: its states stay at zero
            bl, nb = b.tolist(), b.size
            norm_b = float(np.abs(A0[np.ix_(b, b)]).sum(axis=0).max())
            Ad, Bd = zoh(A_cl[bl, bl], B_drive[bl, live.tolist()], dt,
                         squarings_for(norm_b * dt, 3))
            x = ca.MX.sym("x", nb)
            uk = ca.MX.sym("u", live.size)
            Ads, Bds = ca.MX.sym("Ad", nb, nb), ca.MX.sym("Bd", nb, live.size)
            Cs = ca.MX.sym("C", C_sel.shape[0], nb)
            step = ca.Function("step", [x, uk, Ads, Bds, Cs], [Ads @ x + Bds @ uk, Cs @ x])
            n_fine = N if mids is None else int(mids[0])     # run up to the first tail sample
            X, Yb = step.mapaccum("traj", n_fine, [0], [0])(
                ca.MX.zeros(nb), ca.DM(drive[:n_fine, live].T), Ad, Bd, C_sel[:, bl])
            if mids is not None:
                # the tail: the input is constant there, so `coarse` fine steps at once are
                # exact (Ad^c, sum_j Ad^j Bd); one sample at the middle of each block of them
                Ad_c, Bd_c = Ad, Bd
                for _ in range(coarse - 1):
                    Ad_c, Bd_c = Ad @ Ad_c, Ad @ Bd_c + Bd
                _, Yt = step.mapaccum("tail", mids.size, [0], [0])(
                    X[:, n_fine - 1], ca.repmat(ca.DM(drive[mids[0], live]), 1, mids.size),
                    Ad_c, Bd_c, C_sel[:, bl])
                Yb = ca.horzcat(Yb[:, :fine], Yt)
            Y = Y + Yb                                        # (rows, samples)
        if mids is None:
            index, weight = np.arange(N), np.full(N, dt)
        else:
            index = np.r_[np.arange(fine), mids]
            weight = np.r_[np.full(fine, dt), np.full(mids.size, coarse * dt)]
        t = index * dt
        u = u[index]
        for r, ax in enumerate(("x", "y")):
            y = Y[r, :]
            if kind == "step":
                y = y - Y[r, -1]
            ref = scales.get(f"{kind}_{ax}", 1e-2)
            mag = _smooth_abs(y / ref, 1e-3)
            terms[f"{kind}_peak_{ax}"] = _smooth_max(mag, sharp) * ref
            terms[f"{kind}_iae_{ax}"] = ca.sum2(mag * ca.DM(weight).T) * ref
            if kind == "pulse":
                terms[f"settling_{ax}"] = ca.sum2(mag * ca.DM(t * weight).T) * ref
        stroke = _smooth_abs(Y[2:10, :] / 1e-2, 1e-3)
        for r, (ax, i) in enumerate(STROKE_LOCATIONS):  # per shoe: the budget adds statics
            cons[f"{kind}_stroke_{ax}{i}_m"] = _smooth_max(stroke[r, :], sharp) * 1e-2
            # roller force on the rail kr (roller - rail); the budget adds the static force
            tyre = Y[car_row0 + r, :] - Y[2 + r, :] - ca.DM(u[:, r]).T
            force = _smooth_abs(kr[r] * tyre / 1e3, 1e-3)
            cons[f"{kind}_roller_force_{ax}{i}_N"] = _smooth_max(force, sharp) * 1e3
        if active and kind == "pulse":
            for k, ax in enumerate(axes):
                f = _smooth_abs(Y[10 + k, :] / 100.0, 1e-3)
                cons[f"pulse_peak_force_{ax}"] = _smooth_max(f, sharp) * 100.0
    return DesignTerms(terms=terms, constraints=cons, closed_loop=A_cl)


#: the trajectories' tail (from this long after the input's last change, and not before
#: :data:`_TAIL_START_S`) is sampled every :data:`_TAIL_STRIDE` design steps
_TAIL_AFTER_S = 5.0
_TAIL_START_S = 10.0
_TAIL_STRIDE = 5


def _tail_sampling(drive: np.ndarray, rail: np.ndarray, dt: float
                   ) -> tuple[int, np.ndarray | None, int]:
    """``(fine, mids, stride)``: samples ``0 .. fine - 1`` at every design step, then (when the
    input stays constant long enough) one sample at the middle of each block of ``stride``
    steps, ``mids``, each standing for its block in sums; ``mids = None``: every step."""
    n = drive.shape[0]
    both = np.hstack([drive, rail])
    changes = np.flatnonzero(np.any(np.diff(both, axis=0) != 0, axis=1))
    last = int(changes[-1]) + 1 if changes.size else 0
    start = max(last + int(np.ceil(_TAIL_AFTER_S / dt)), int(np.ceil(_TAIL_START_S / dt)))
    blocks = (n - start) // _TAIL_STRIDE
    if blocks < 2:
        return n, None, 1
    fine = n - blocks * _TAIL_STRIDE
    return fine, fine + _TAIL_STRIDE // 2 + _TAIL_STRIDE * np.arange(blocks), _TAIL_STRIDE


def _decoupled_blocks(problem: Problem, theta: ca.MX, p_base: ca.MX, A_cl: ca.MX, B_w: ca.MX,
                      theta0: np.ndarray, p0: np.ndarray) -> tuple[list[np.ndarray],
                                                                   list[np.ndarray]]:
    """State blocks no entry of A couples (checked at the baseline and at a random design at
    full load), and the rail inputs of each. One block if any rail drives two blocks."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    f = ca.Function("pattern", [theta, p_base], [A_cl, B_w])
    lo, hi = _box_corners(problem)
    rng = np.random.default_rng(1)
    samples = [(theta0, p0), (lo + rng.uniform(0.2, 0.8, lo.size) * (hi - lo),
                              parameter_vector(problem, problem.load.rated_kg))]
    pat_a, pat_b = 0, 0
    for th, pp in samples:
        a, b = (np.asarray(m) for m in f(th, pp))
        pat_a = pat_a + (a != 0)
        pat_b = pat_b + (b != 0)
    pat_a, pat_b = pat_a > 0, pat_b > 0
    n_blocks, labels = connected_components(csr_matrix(pat_a | pat_a.T), directed=False)
    blocks = [np.flatnonzero(labels == k) for k in range(n_blocks)]
    rails = [np.flatnonzero(np.any(pat_b[blk], axis=0)) for blk in blocks]
    owners = np.zeros(pat_b.shape[1], int)
    for r in rails:
        owners[r] += 1
    if np.any(owners > 1):
        all_states = np.arange(pat_a.shape[0])
        return [all_states], [np.flatnonzero(np.any(pat_b, axis=0))]
    keep = [k for k, r in enumerate(rails) if r.size]  # blocks no rail drives stay at zero
    return [blocks[k] for k in keep], [rails[k] for k in keep]


#: the stroke constraints' (axis, shoe) order (the rows of ``delta_*`` in the trajectories)
STROKE_LOCATIONS: tuple[tuple[str, int], ...] = tuple((ax, i) for ax in AXES for i in SHOES)


def static_stroke_function() -> ca.Function:
    """``S(theta, p, w, b) -> stroke (8)``: the static stroke at every shoe and axis
    (:data:`STROKE_LOCATIONS` order) of the car with the design variables ``theta`` put into
    the parameter vector ``p``, under rail offsets ``w`` (8, m) and a wrench ``b`` (5, N and
    N m, :data:`~elevdesign.model.car_model.BODY_LOADS`) -- the equilibrium
    ``K q = F_0 + B_w w + B_b b`` of :mod:`elevdesign.analysis.static`, differentiable.

    Returns
    -------
    casadi.Function
    """
    model = build_car_model()
    theta = ca.MX.sym("theta", len(VARIABLES))
    p_base = ca.MX.sym("p", len(PARAMETER_NAMES))
    w = ca.MX.sym("w", len(RAIL_INPUTS))
    b = ca.MX.sym("b", len(BODY_LOADS))
    p = _sym_parameters(p_base, theta)
    K, Bw, Bb, F0 = model.static_function(p)
    q = ca.solve(K, F0 + Bw @ w + Bb @ b)
    C = model.state_space_function(p)[2]
    n_q = K.shape[0]
    rows = [OUTPUT_NAMES.index(at_shoe("delta", ax, i).name) for ax, i in STROKE_LOCATIONS]
    return ca.Function("static_strokes", [theta, p_base, w, b], [C[rows, :n_q] @ q],
                       ["theta", "p", "w", "b"], ["stroke_m"])


def design_function(problem: Problem, active: bool) -> tuple[ca.Function, list[str], list[str]]:
    """``F(theta, p_base) -> (terms, constraints, vec(A_closed_loop))`` built once, called
    per load.

    Returns the function and the names of its term and constraint outputs (in order).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    active : bool
        True for the active design (PD + compensation at the active shoe), False for the passive
        car.
    """
    theta = ca.MX.sym("theta", len(VARIABLES))
    p_base = ca.MX.sym("p", len(PARAMETER_NAMES))
    d = design_terms(problem, p_base, theta, active)
    F = ca.Function("design_terms", [theta, p_base],
                    [ca.vertcat(*d.terms.values()), ca.vertcat(*d.constraints.values()),
                     ca.vec(d.closed_loop)],
                    ["theta", "p"], ["terms", "constraints", "closed_loop"])
    return F, list(d.terms), list(d.constraints)
