"""Exact verification of designs: the true objective at many loads, grid search, tolerances.

A design is re-evaluated with **exact, non-smoothed** metrics on a dense load grid:
- pulse (and step) terms from the exact simulator at the problem's time step (1 ms): true
  max |.|, trapezoidal IAE and ITAE; an active design runs the real closed loop (1 kHz
  sample-and-hold, force limit, current-loop lag);
- the ride term as the exact H2 norm of the same stochastic rail model, by scipy's
  ``solve_continuous_lyapunov`` and ``expm`` for the top/bottom delay (a second method for
  the optimiser's doubling iteration);
  for an active design the continuous closed loop with the lag (no sampling) is used;
- constraints: true peak stroke at every shoe, peak motor force, ride RMS force.
The objective is the same weighted sum, normalised by the same baseline computed the same
(exact) way, so the baseline design scores ``sum(weights)`` at the nominal load.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import scipy.linalg
from scipy import signal as sps

from ..analysis.metrics import signal_metrics
from ..analysis.ride_quality import wd_zpk
from ..analysis.static import StaticResult, cases_at_loads, static_response
from ..control.factory import active_axes, actuator_model, pd_controller
from ..control.laws import PDCompensationController
from ..errors import ModelError
from ..model.car_model import AXES, SHOES, per_shoe_parameter
from ..model.plant import Plant, build_plants, car_parameters, uniform_shoe_parameters
from ..model.signals import at_shoe
from ..problem.specs import PDSpec, Problem
from ..sim.closed_loop import simulate_closed_loop
from ..sim.excitation import excitation_for
from ..sim.simulator import simulate
from .eigen_callback import modal_values
from .model import VARIABLES, ride_delay_pairs, ride_delay_s, ride_shaping, trajectory_kinds
from .optimize import TERM_GROUPS, objective_weights

__all__ = ["LoadEvaluation", "evaluate_design", "evaluate_designs", "exact_terms", "worst_case",
           "design_pd_controller", "design_shoe_parameters"]

#: designs simulated together by :func:`evaluate_designs` (x loads x 20 outputs x 30,001 steps)
_BATCH_DESIGNS = 8
_PULSE_OUTPUTS = (["x_m", "y_m"] + [at_shoe("delta", ax, i).name for ax in AXES for i in SHOES]
                  + [at_shoe("car", ax, i).name for ax in AXES for i in SHOES])


@dataclass(frozen=True)
class LoadEvaluation:
    """Exact terms, objective and constraint values of one design at one load."""

    load_kg: float
    objective: float
    terms: dict[str, float]
    peak_stroke_m: float
    peak_force_N: float
    ride_rms_force_N: float
    min_damping_ratio: float
    lowest_frequency_hz: float
    feasible: bool
    static_stroke_m: float = 0.0
    budget_stroke_m: float = 0.0
    budget_binding: str = ""
    peak_roller_force_N: float = 0.0
    roller_binding: str = ""

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return asdict(self)


def design_shoe_parameters(values: np.ndarray) -> dict[str, float]:
    """Per-shoe ke/ce of a design vector (the same at every shoe of an axis)."""
    v = dict(zip(VARIABLES, values, strict=True))
    return uniform_shoe_parameters({k: v[k] for k in ("ke_x", "ke_y", "ce_x", "ce_y")})


def design_pd_controller(problem: Problem, values: np.ndarray) -> PDCompensationController:
    """The PD + compensation law of a design vector: its gains, and its ke/ce (the same at
    every shoe) as the passive values the compensation assumes."""
    v = dict(zip(VARIABLES, values, strict=True))
    gains = PDSpec(kp_x_N_m=v["kp_x"], kp_y_N_m=v["kp_y"], kd_x_N_s_m=v["kd_x"],
                   kd_y_N_s_m=v["kd_y"], compensation_gain=v["compensation_gain"])
    axes = active_axes(problem)
    return pd_controller(problem, ke_N_m=[v[f"ke_{ax}"] for ax in axes],
                         ce_N_s_m=[v[f"ce_{ax}"] for ax in axes], gains=gains)


#: largest backward error accepted from the Lyapunov solve (residual relative to |A||P| + |Q|,
#: in the balanced coordinates)
LYAPUNOV_RESIDUAL = 1e-12


def _lyapunov(A: np.ndarray, Q: np.ndarray, symmetric: bool = True) -> np.ndarray:
    """``P`` with ``A P + P A' = Q``, solved in balanced coordinates (``symmetric=False``: a
    cross covariance, ``Q`` not symmetric).

    The ride system is stiff and badly scaled (the rail shaping's corner against the Wd
    low-pass, the rollers and, in a closed loop, the motor lag: condition numbers up to
    ~1e13), and scipy's Bartels-Stewart on it is backward stable but loses up to 5 digits
    forward (the ride RMS moved by 1e-5 relative; measured against a Kronecker solve).
    A diagonal similarity (scipy's ``matrix_balance``, no permutation) brings the condition
    number to ~1e4; the solution there agrees with the Kronecker solve to 1e-13. One step of
    iterative refinement follows; a backward error above :data:`LYAPUNOV_RESIDUAL` is refused
    rather than reported.
    """
    _, (scale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    Ab = A / scale[:, None] * scale[None, :]
    Qb = Q / scale[:, None] / scale[None, :]
    P = scipy.linalg.solve_continuous_lyapunov(Ab, Qb)
    R = Qb - (Ab @ P + P @ Ab.T)
    P = P + scipy.linalg.solve_continuous_lyapunov(Ab, R)
    if symmetric:
        P = 0.5 * (P + P.T)
    backward = float(np.abs(Qb - (Ab @ P + P @ Ab.T)).max()
                     / (2 * np.abs(Ab).max() * np.abs(P).max() + np.abs(Qb).max()))
    if not np.isfinite(backward) or backward > LYAPUNOV_RESIDUAL:
        raise ModelError(f"the ride covariance (continuous Lyapunov equation) did not solve "
                         f"accurately: backward error {backward:.1e} > {LYAPUNOV_RESIDUAL:g}; "
                         "the closed loop is nearly unstable or badly scaled")
    return P * scale[:, None] * scale[None, :]


def _ride_h2(plant: Plant, problem: Problem, gain: np.ndarray | None,
             meas_idx: list[int], lag_s: float
             ) -> tuple[dict[str, float], np.ndarray, np.ndarray]:
    """Exact H2 RMS of the Wd-weighted floor accelerations and of the motor forces, and the
    closed-loop state matrix."""
    shaping = ride_shaping(problem)
    rail = plant.rail_input_indices
    f_idx = plant.force_input_indices
    A, B, C, D = plant.A, plant.B, plant.C, plant.D
    n = A.shape[0]
    if gain is None:
        A_cl, B_w, C_out, C_f = A, B[:, rail], C, np.zeros((0, n))
    else:
        K = gain @ C[meas_idx]
        nf = f_idx.size
        if lag_s > 0:
            A_cl = np.block([[A, B[:, f_idx]], [K / lag_s, -np.eye(nf) / lag_s]])
            B_w = np.vstack([B[:, rail], np.zeros((nf, rail.size))])
            C_out = np.hstack([C, D[:, f_idx]])
            C_f = np.hstack([np.zeros((nf, n)), np.eye(nf)])
        else:
            A_cl = A + B[:, f_idx] @ K
            B_w = B[:, rail]
            C_out = C + D[:, f_idx] @ K
            C_f = K
    nz = A_cl.shape[0]
    Aw, Bw, Cw, Dw = sps.zpk2ss(*wd_zpk())
    nw = Aw.shape[0]
    acc = [C_out[plant.output_index(f"acc_floor_{ax}_m_s2")] for ax in AXES]
    nr = rail.size * len(shaping)
    N = nz + nr + 2 * nw
    big = np.zeros((N, N))
    G = np.zeros((N, N))
    G_cross = np.zeros((N, N))
    big[:nz, :nz] = A_cl
    for c, (corner, q) in enumerate(shaping):
        r0 = nz + c * rail.size
        big[:nz, r0:r0 + rail.size] = B_w
        big[r0:r0 + rail.size, r0:r0 + rail.size] = -corner * np.eye(rail.size)
        G[r0:r0 + rail.size, r0:r0 + rail.size] = q * np.eye(rail.size)
        for top, bottom in ride_delay_pairs():
            G_cross[r0 + top, r0 + bottom] = q
    for k in range(2):
        s0 = nz + nr + k * nw
        big[s0:s0 + nw, s0:s0 + nw] = Aw
        big[s0:s0 + nw, :nz] = Bw @ acc[k][None, :]
    # the bottom shoe sees the top shoe's rail T later: P = P(G) + Phi X + (Phi X)',
    # X the undelayed cross covariance, Phi = e^{big T} (scipy's expm)
    P = _lyapunov(big, -G)
    delay = ride_delay_s(problem)
    if delay > 0:
        PhiX = scipy.linalg.expm(big * delay) @ _lyapunov(big, -G_cross, symmetric=False)
        P = P + PhiX + PhiX.T
    out = {}
    for k, ax in enumerate(AXES):
        s0 = nz + nr + k * nw
        c = np.zeros(N)
        c[s0:s0 + nw] = Cw[0]
        c[:nz] = Dw[0, 0] * acc[k]
        out[f"ride_acc_{ax}"] = float(np.sqrt(c @ P @ c))
    forces = np.array([np.sqrt(cf @ P[:nz, :nz] @ cf) for cf in C_f])
    for ax in AXES:               # RMS stroke and roller deflection (roller - rail)
        for i in SHOES:
            delta = C_out[plant.output_index(at_shoe("delta", ax, i).name)]
            out[f"ride_rms_stroke_{ax}{i}"] = float(np.sqrt(delta @ P[:nz, :nz] @ delta))
            c = np.zeros(N)
            c[:nz] = C_out[plant.output_index(at_shoe("car", ax, i).name)] - delta
            r_in = int(np.flatnonzero(rail == plant.input_names.index(
                at_shoe("rail", ax, i).name))[0])
            for k in range(len(shaping)):
                c[nz + k * rail.size + r_in] = -1.0
            out[f"ride_rms_tyre_{ax}{i}"] = float(np.sqrt(c @ P @ c))
    return out, forces, A_cl


def exact_terms(problem: Problem, values: np.ndarray, loads: Sequence[float], active: bool
                ) -> list[dict[str, float]]:
    """Exact terms and constraint values of one design at each load (batched simulation).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    values : numpy.ndarray
        Design vector, one value per design variable in
        :data:`~elevdesign.design.model.VARIABLES` order (SI).
    loads : sequence of float
        Passenger loads, kg.
    active : bool
        True for the active design (PD + compensation at the active shoe), False for the passive
        car.
    """
    return _exact_rows(problem, [np.asarray(values, float)], loads, active)[0]


def _exact_rows(problem: Problem, designs: Sequence[np.ndarray], loads: Sequence[float],
                active: bool) -> list[list[dict[str, float]]]:
    """:func:`exact_terms` for several designs at once (one batched simulation of every
    design x load; passive designs only when there is more than one)."""
    if active and len(designs) != 1:
        raise ModelError("batched exact terms are for passive designs (one controller per run)")
    params = [car_parameters(problem, m, **design_shoe_parameters(v))
              for v in designs for m in loads]
    case_loads = [float(m) for _ in designs for m in loads]
    values = designs[0]
    kinds = trajectory_kinds(problem)
    excs = [excitation_for(problem, name) for _, name in kinds]
    rows: list[dict[str, float]] = [{} for _ in params]
    body = any(e.has_body_loads for e in excs)
    if active:
        ctrl = design_pd_controller(problem, values)
        outputs = sorted(set(_PULSE_OUTPUTS) | set(ctrl.measurement_names)
                         | {f"acc_floor_{ax}_m_s2" for ax in AXES} | {"delta_rate_x1_m_s"})
        plants = build_plants(params, actuators=problem.actuator.locations, outputs=outputs,
                              load_kg=case_loads, body_loads=body)
        res = simulate_closed_loop(plants, excs, ctrl, actuator=actuator_model(problem),
                                   outputs=_PULSE_OUTPUTS + [
                                       f"motor_force_{ax}{s}_N"
                                       for ax, s in problem.actuator.locations])
        meas_idx = [plants[0].output_index(n) for n in ctrl.measurement_names]
        gain = ctrl.gains()
    else:
        plants = build_plants(params, outputs=_PULSE_OUTPUTS + [
            f"acc_floor_{ax}_m_s2" for ax in AXES], load_kg=case_loads, body_loads=body)
        res = simulate(plants, excs, store_states=False)
        meas_idx, gain = [], None
    t = res.time_s
    for c in range(len(params)):
        row = rows[c]
        strokes, forces = [], []
        for s, (kind, _) in enumerate(kinds):
            for ax in ("x", "y"):
                y = res.signal(f"{ax}_m", c, s)
                m = signal_metrics(t, y - (y[-1] if kind == "step" else 0.0), f"{ax}_m")
                row[f"{kind}_peak_{ax}"] = m.max_abs
                row[f"{kind}_iae_{ax}"] = m.iae
                if kind == "pulse":
                    row[f"settling_{ax}"] = float(np.trapezoid(t * np.abs(y), t))
            strokes += [np.abs(res.signal(f"delta_{ax}{i}_m", c, s)).max()
                        for ax in AXES for i in SHOES]
            for ax in AXES:
                for i in SHOES:
                    loc = f"{ax}{i}"
                    delta = res.signal(at_shoe("delta", ax, i).name, c, s)
                    tyre = (res.signal(at_shoe("car", ax, i).name, c, s) - delta
                            - res.signal(at_shoe("rail", ax, i).name, c, s))
                    kr = params[c][per_shoe_parameter("kr_N_m", i, ax)]
                    row[f"dyn_stroke_{loc}"] = max(row.get(f"dyn_stroke_{loc}", 0.0),
                                                   float(np.abs(delta).max()))
                    row[f"dyn_roller_force_{loc}"] = max(row.get(f"dyn_roller_force_{loc}", 0.0),
                                                         float(kr * np.abs(tyre).max()))
            if active and kind == "pulse":
                forces += [np.abs(res.signal(f"motor_force_{ax}{sh}_N", c, s)).max()
                           for ax, sh in problem.actuator.locations]
        ride, rms, a_cl = _ride_h2(plants[c], problem, gain, meas_idx, problem.actuator.lag_s)
        factor = problem.design.ride_peak_factor
        for ax in AXES:         # the ride extreme is one more event of the budget
            for i in SHOES:
                loc = f"{ax}{i}"
                kr = params[c][per_shoe_parameter("kr_N_m", i, ax)]
                row[f"ride_stroke_{loc}"] = factor * ride.pop(f"ride_rms_stroke_{loc}")
                row[f"ride_roller_force_{loc}"] = factor * kr * ride.pop(f"ride_rms_tyre_{loc}")
                row[f"dyn_stroke_{loc}"] = max(row[f"dyn_stroke_{loc}"],
                                               row[f"ride_stroke_{loc}"])
                row[f"dyn_roller_force_{loc}"] = max(row[f"dyn_roller_force_{loc}"],
                                                     row[f"ride_roller_force_{loc}"])
        row.update(ride)
        zeta, freq, _ = modal_values(a_cl)
        row["min_damping_ratio"] = float(zeta.min())
        row["lowest_frequency_hz"] = float(freq.min())
        row["peak_stroke_m"] = float(max(strokes))
        row["peak_force_N"] = float(max(forces)) if forces else 0.0
        row["ride_rms_force_N"] = float(rms.max()) if rms.size else 0.0
    n = len(loads)
    return [rows[k * n:(k + 1) * n] for k in range(len(designs))]


def _objective(row: dict[str, float], weights: dict[str, float], refs: dict[str, float]) -> float:
    total = 0.0
    for group, w in weights.items():
        names = TERM_GROUPS[group]
        total += w * sum(row[n] / refs[n] for n in names) / len(names)
    return total


def evaluate_design(problem: Problem, values: np.ndarray, loads: Sequence[float], active: bool,
                    refs: dict[str, float]) -> list[LoadEvaluation]:
    """Exact objective and constraints of a design at every load in ``loads``.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    values : numpy.ndarray
        Design vector, one value per design variable in
        :data:`~elevdesign.design.model.VARIABLES` order (SI).
    loads : sequence of float
        Passenger loads, kg.
    active : bool
        True for the active design (PD + compensation at the active shoe), False for the passive
        car.
    refs : dict of str to float
        Reference value of each objective term (normalisation).
    """
    return _evaluations(problem, values, loads, exact_terms(problem, values, loads, active), refs)


def evaluate_designs(problem: Problem, designs: Sequence[np.ndarray], loads: Sequence[float],
                     refs: dict[str, float]) -> list[list[LoadEvaluation]]:
    """:func:`evaluate_design` for many passive designs, simulated in one batch.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    designs : sequence of numpy.ndarray
        Design vectors (passive: the gains are not used).
    loads : sequence of float
        Passenger loads, kg.
    refs : dict of str to float
        Reference value of each objective term (normalisation).

    Returns
    -------
    list of list of LoadEvaluation
        One list (per load) for each design.
    """
    designs = [np.asarray(v, float) for v in designs]
    out = []
    for k in range(0, len(designs), _BATCH_DESIGNS):     # bounded memory: 30 s x 20 outputs
        chunk = designs[k:k + _BATCH_DESIGNS]
        out += [_evaluations(problem, v, loads, rows, refs)
                for v, rows in zip(chunk, _exact_rows(problem, chunk, loads, False), strict=True)]
    return out


def _evaluations(problem: Problem, values: np.ndarray, loads: Sequence[float],
                 rows: list[dict[str, float]], refs: dict[str, float]) -> list[LoadEvaluation]:
    """Objective, budget and feasibility of one design from its exact rows."""
    weights = objective_weights(problem)
    act, des = problem.actuator, problem.design
    out = []
    statics = _static_at_loads(problem, values, loads)
    for load, row, cases in zip(loads, rows, statics, strict=True):
        budget = _budget(row, cases, problem.shoes.roller_preload_N)
        feasible = (budget["budget_stroke_m"] <= act.stroke_limit_m * (1 + 1e-9)
                    and budget["peak_roller_force_N"] <= problem.shoes.roller_preload_N
                    * (1 + 1e-9)
                    and row["ride_rms_force_N"] <= des.max_rms_force_N * (1 + 1e-9)
                    and row["min_damping_ratio"] >= des.min_damping_ratio * (1 - 1e-9)
                    and des.lowest_frequency_min_hz * (1 - 1e-9) <= row["lowest_frequency_hz"]
                    <= des.lowest_frequency_max_hz * (1 + 1e-9))
        out.append(LoadEvaluation(
            load_kg=float(load), objective=_objective(row, weights, refs),
            terms={k: v for k, v in row.items() if k in refs}, peak_stroke_m=row["peak_stroke_m"],
            peak_force_N=row["peak_force_N"], ride_rms_force_N=row["ride_rms_force_N"],
            min_damping_ratio=row["min_damping_ratio"],
            lowest_frequency_hz=row["lowest_frequency_hz"], feasible=feasible, **budget))
    return out


def _static_at_loads(problem: Problem, values: np.ndarray, loads: Sequence[float]
                     ) -> list[list[StaticResult]]:
    """The static cases of each load's budget, for the design ``values``: every case that
    applies at every load, and an eccentric load at the load nearest its own."""
    shoe = design_shoe_parameters(values)
    return [[static_response(problem, case, load, **shoe) for case, load in at_load]
            for at_load in cases_at_loads(problem, loads)]


def _budget(row: dict[str, float], cases: Sequence[StaticResult], preload_N: float
            ) -> dict[str, object]:
    """Static + dynamic stroke and roller force at every shoe: the worst over the cases."""
    worst = {"static_stroke_m": 0.0, "budget_stroke_m": 0.0, "budget_binding": "",
             "peak_roller_force_N": 0.0, "roller_binding": ""}
    locs = [f"{ax}{i}" for ax in AXES for i in SHOES]
    for r in cases or [None]:
        for loc in locs:
            st = 0.0 if r is None else abs(r.stroke_m[loc])
            sf = 0.0 if r is None else abs(r.shoe_force_N[loc])
            name = "no static case" if r is None else r.case
            worst["static_stroke_m"] = max(worst["static_stroke_m"], st)
            total = st + row[f"dyn_stroke_{loc}"]
            if total > worst["budget_stroke_m"]:
                worst["budget_stroke_m"], worst["budget_binding"] = total, f"{name} at {loc}"
            force = sf + row[f"dyn_roller_force_{loc}"]
            if force > worst["peak_roller_force_N"]:
                worst["peak_roller_force_N"], worst["roller_binding"] = force, f"{name} at {loc}"
    return worst


def worst_case(evals: Sequence[LoadEvaluation]) -> LoadEvaluation:
    """The load with the largest objective.

    Parameters
    ----------
    evals : sequence of LoadEvaluation
        Evaluations of one design at several loads.
    """
    return max(evals, key=lambda e: e.objective)


