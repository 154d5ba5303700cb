"""Robust design by nonlinear programming: CasADi builds the NLP, IPOPT solves it.

The worst case over the design loads is minimised in epigraph form,

    minimise t  over (s, t)
    subject to  J(theta(s), load_j) <= t             for every design load j
                g(theta(s), load_j) <= limit          (strokes, forces)
                |static_i(theta(s), case, load_j)| + dynamic_i(theta(s), load_j) <= stroke limit
                0 <= s <= 1,

with ``theta = lower + s (upper - lower)`` for the free variables (the others stay at the
problem's values) and ``J`` the weighted sum of the normalised smooth terms of
:mod:`elevdesign.design.model`. IPOPT uses exact first derivatives (CasADi AD) and a
limited-memory Hessian. Several starts (the baseline plus seeded random points); the best
successful one is returned, and every start's status is kept.

The stroke budget: at every shoe and axis, the static stroke of each quasi-static case
(:mod:`elevdesign.analysis.static`) plus the dynamic stroke of the pulse (and step) at the
same load stays within the stroke limit. Cases that apply at every load are imposed at every
design load; an eccentric load at the design load nearest its own, if its load lies within
the design loads' range (a design for the empty car alone does not see the rated load). The
dynamic part is that of the centred car at that load (an eccentric load moves the dynamic
stroke by ~0.1 %; the verification combines both exactly at every verification load).

The multipliers of the best start are kept (``lam_g``, ``lam_x``), with a label for every
constraint: the sensitivity of the worst-case objective to each limit.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..analysis.static import cases_at_loads, static_case_inputs
from ..errors import ModelError
from ..interrupts import raise_if_stopped, stop_requested
from ..model.car_model import PARAMETER_NAMES
from ..native_output import stop_notices_filtered
from ..problem.specs import Problem
from ..solver_stats import SolverStats
from .eigen_callback import ModalCallback
from .model import (
    STROKE_LOCATIONS,
    VARIABLES,
    budget_kinds,
    design_function,
    parameter_vector,
    static_stroke_function,
    variable_values,
)

__all__ = ["StartResult", "OptimizationResult", "MinmaxResult", "objective_weights",
           "optimize_design", "solve_minmax", "TERM_GROUPS"]

#: objective term -> the design-model terms it averages (x and y)
TERM_GROUPS = {"ride_acc": ("ride_acc_x", "ride_acc_y"),
               "pulse_peak": ("pulse_peak_x", "pulse_peak_y"),
               "pulse_iae": ("pulse_iae_x", "pulse_iae_y"),
               "step_peak": ("step_peak_x", "step_peak_y"),
               "step_iae": ("step_iae_x", "step_iae_y"),
               "settling": ("settling_x", "settling_y")}


def objective_weights(problem: Problem) -> dict[str, float]:
    """Non-zero weights of the objective, by term group."""
    w = problem.design.weights
    return {k: getattr(w, k) for k in TERM_GROUPS if getattr(w, k) > 0}


@dataclass(frozen=True)
class StartResult:
    """One IPOPT run."""

    start: list[float]
    status: str
    success: bool
    objective: float
    iterations: int
    time_s: float
    values: list[float]
    multipliers: list[float] = field(default_factory=list)
    bound_multipliers: list[float] = field(default_factory=list)
    constraint_values: list[float] = field(default_factory=list)

    @property
    def solver_stats(self) -> SolverStats:
        """This start as a :class:`~elevdesign.solver_stats.SolverStats`."""
        return SolverStats(solver="ipopt", status=self.status, success=self.success,
                           iterations=self.iterations, solve_time_s=self.time_s)


@dataclass(frozen=True)
class OptimizationResult:
    """The best of several IPOPT starts.

    Attributes
    ----------
    label : str
        What was optimised (e.g. ``"passive"``).
    values : dict of str to float
        All design variables at the optimum (SI), free and fixed.
    free : tuple of str
        The variables the optimiser moved.
    objective : float
        Smoothed worst-case objective over the design loads (the optimiser's own number).
    success : bool
        Whether the best start converged (IPOPT ``Solve_Succeeded`` or
        ``Solved_To_Acceptable_Level``).
    status : str
        IPOPT status of the best start.
    iterations : int
        Its iteration count.
    starts : list of StartResult
        Every start.
    time_s : float
        Wall time of all starts.
    n_evaluations : int
        Objective/constraint evaluations over all starts.
    time_per_iteration_s : float
        Wall time divided by total IPOPT iterations.
    """

    label: str
    values: dict[str, float]
    free: tuple[str, ...]
    objective: float
    success: bool
    status: str
    iterations: int
    starts: list[StartResult] = field(default_factory=list)
    time_s: float = 0.0
    n_evaluations: int = 0
    time_per_iteration_s: float = 0.0
    constraint_labels: list[str] = field(default_factory=list)
    constraint_limits: list[str] = field(default_factory=list)
    lower: dict[str, float] = field(default_factory=dict)
    upper: dict[str, float] = field(default_factory=dict)

    def vector(self) -> np.ndarray:
        """Values in :data:`~elevdesign.design.model.VARIABLES` order."""
        return np.array([self.values[v] for v in VARIABLES])


def _aggregate(terms: ca.MX, names: list[str], weights: dict[str, float],
               refs: np.ndarray) -> ca.MX:
    total = 0
    for group, w in weights.items():
        parts = [terms[names.index(t)] / refs[names.index(t)] for t in TERM_GROUPS[group]]
        total = total + w * sum(parts) / len(parts)
    return total


def optimize_design(problem: Problem, free: Sequence[str], active: bool, *,
                    loads: Sequence[float] | None = None, start: np.ndarray | None = None,
                    label: str = "design", refs: np.ndarray | None = None,
                    multistart: int | None = None,
                    function: tuple[ca.Function, list[str], list[str]] | None = None,
                    progress: Callable[[str], None] | None = None) -> OptimizationResult:
    """Minimise the worst case of the design objective over ``loads``.

    Parameters
    ----------
    problem : Problem
        The study (design settings in ``problem.design``).
    free : sequence of str
        Variables to optimise (subset of :data:`VARIABLES`; fixed ones in the problem file
        are removed).
    active : bool
        With the active shoe (PD + compensation) in the loop.
    loads : sequence of float, optional
        Design loads (default: ``problem.design.loads`` spread over the envelope).
    start : numpy.ndarray, optional
        Values of all variables to start from and to hold the fixed ones at (default: the
        problem's own values).
    label : str
        Name recorded in the result.
    refs : numpy.ndarray, optional
        Normalisation of each term (default: its value for ``start`` at the nominal load).
    multistart : int, optional
        Number of starts (default ``problem.design.multistart``).
    function : tuple, optional
        A prebuilt :func:`~elevdesign.design.model.design_function` result for this
        ``problem`` and ``active`` (saves building it again).
    progress : callable, optional
        Called with a line as each IPOPT start ends.
    """
    spec = problem.design
    bounds = {v: getattr(spec.variables, v) for v in VARIABLES}
    free = tuple(v for v in free if not bounds[v].fixed)
    unknown = set(free) - set(VARIABLES)
    if unknown:
        raise ModelError(f"unknown design variables {sorted(unknown)}; known: {VARIABLES}")
    base = variable_values(problem) if start is None else np.asarray(start, float)
    loads = problem.load.envelope(spec.loads) if loads is None else np.asarray(loads, float)
    F, term_names, cons_names = function or design_function(problem, active)
    weights = objective_weights(problem)
    if not weights:
        raise ModelError("every design weight is zero: nothing to optimise "
                         "(set [design.weights] in the problem file)")
    if refs is None:
        refs = np.asarray(F(base, parameter_vector(problem, problem.load.nominal_kg))[0]).ravel()
    limits, limit_kinds = _constraint_limits(problem, cons_names)
    budget = stroke_budget_cases(problem, loads)
    S = static_stroke_function() if any(budget) else None

    lo = np.array([bounds[v].lower for v in free])
    hi = np.array([bounds[v].upper for v in free])
    s = ca.MX.sym("s", len(free))
    theta_entries = []
    for k, v in enumerate(VARIABLES):
        theta_entries.append(lo[free.index(v)] + s[free.index(v)] * (hi - lo)[free.index(v)]
                             if v in free else ca.MX(base[k]))
    theta = ca.vertcat(*theta_entries)
    g_list, J_list, labels, kinds_of = [], [], [], []
    modal = _modal_constraints(problem, F)
    stroke_cap = problem.actuator.stroke_limit_m * spec.constraint_margin
    preload_cap = problem.shoes.roller_preload_N * spec.constraint_margin
    kinds = budget_kinds(problem)
    for j, load in enumerate(loads):
        terms, cons, a_cl = F(theta, parameter_vector(problem, load))
        J_list.append(_aggregate(terms, term_names, weights, refs))
        g_list.append(cons / ca.DM(limits * spec.constraint_margin) - 1.0)
        labels += [f"{n} @ {load:g} kg" for n in cons_names]
        kinds_of += limit_kinds
        for case, p_case, w, b in budget[j]:
            static = S(theta, p_case, w, b)
            for kind in kinds:
                for r, (ax, i) in enumerate(STROKE_LOCATIONS):
                    dyn = cons[cons_names.index(f"{kind}_stroke_{ax}{i}_m")]
                    g_list.append((ca.sqrt(static[r] ** 2 + 1e-10) + dyn) / stroke_cap - 1.0)
                    labels.append(f"stroke budget {case} + {kind} at {ax}{i} @ {load:g} kg")
                    kinds_of.append("stroke")
                    # roller contact: static shoe force ke x stroke + dynamic roller force
                    ke = theta[VARIABLES.index(f"ke_{ax}")]
                    dyn_f = cons[cons_names.index(f"{kind}_roller_force_{ax}{i}_N")]
                    g_list.append((ca.sqrt((ke * static[r]) ** 2 + 1e-6) + dyn_f) / preload_cap
                                  - 1.0)
                    labels.append(f"roller preload {case} + {kind} at {ax}{i} @ {load:g} kg")
                    kinds_of.append("roller")
        if modal is not None:
            g_list.append(modal(a_cl))
            labels += [f"modal constraint {k} @ {load:g} kg" for k in range(modal.size1_out(0))]
            kinds_of += ["modal"] * modal.size1_out(0)
    s0 = np.clip((base[[VARIABLES.index(v) for v in free]] - lo) / np.where(hi > lo, hi - lo, 1),
                 0, 1)
    core = solve_minmax(s, J_list, g_list_constraints(g_list), s0,
                        multistart=spec.multistart if multistart is None else multistart,
                        seed=spec.seed, max_iterations=spec.max_iterations,
                        progress=progress, label=label)
    best = core.best
    x = np.asarray(best.values)
    values = [float(lo[free.index(v)] + x[free.index(v)] * (hi - lo)[free.index(v)])
              if v in free else float(base[k]) for k, v in enumerate(VARIABLES)]
    starts = [StartResult(start=r.start, status=r.status, success=r.success,
                          objective=r.objective, iterations=r.iterations, time_s=r.time_s,
                          values=[float(lo[free.index(v)] + r.values[free.index(v)]
                                        * (hi - lo)[free.index(v)]) if v in free else float(base[k])
                                  for k, v in enumerate(VARIABLES)],
                          multipliers=r.multipliers, bound_multipliers=r.bound_multipliers,
                          constraint_values=r.constraint_values)
              for r in core.starts]
    return OptimizationResult(label=label, values=dict(zip(VARIABLES, values, strict=True)),
                              free=free, objective=best.objective, success=best.success,
                              status=best.status, iterations=best.iterations, starts=starts,
                              time_s=core.time_s, n_evaluations=core.n_evaluations,
                              time_per_iteration_s=core.time_s / max(core.total_iterations, 1),
                              constraint_labels=labels, constraint_limits=kinds_of,
                              lower={v: float(bounds[v].lower) for v in free},
                              upper={v: float(bounds[v].upper) for v in free})


def stroke_budget_cases(problem: Problem, loads: Sequence[float]
                        ) -> list[list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]]:
    """For each design load, the static cases of its stroke budget: ``(case, parameter
    vector, rail offsets w, wrench b)`` (see the module docstring for which load each case
    is imposed at).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    loads : sequence of float
        Design loads, kg.

    Returns
    -------
    list of list of tuple
    """
    out = []
    for at_load in cases_at_loads(problem, loads, within_range=True):
        row = []
        for case, load in at_load:
            params, w, b, _ = static_case_inputs(problem, problem.scenario(case), load)
            row.append((case, np.array([params[n] for n in PARAMETER_NAMES]), w, b))
        out.append(row)
    return out


def g_list_constraints(g_list: list[ca.MX]) -> ca.MX:
    """Stack constraint expressions (each must be <= 0)."""
    return ca.vertcat(*g_list) if g_list else ca.MX.zeros(0, 1)


@dataclass(frozen=True)
class MinmaxResult:
    """Result of :func:`solve_minmax`: every start and the best successful one."""

    best: StartResult
    starts: list[StartResult]
    time_s: float
    n_evaluations: int
    total_iterations: int


def solve_minmax(s: ca.MX, objectives: Sequence[ca.MX], constraints: ca.MX, s0: np.ndarray, *,
                 multistart: int = 1, seed: int = 0, max_iterations: int = 300,
                 progress: Callable[[str], None] | None = None,
                 label: str = "design") -> MinmaxResult:
    """Minimise ``max_j objectives[j](s)`` subject to ``constraints(s) <= 0``, ``0 <= s <= 1``.

    Epigraph form ``min t, objectives[j] - t <= 0`` solved by IPOPT (exact gradients by
    CasADi, limited-memory Hessian), from ``s0`` and ``multistart - 1`` seeded random points
    in the box. The best start that converged is returned (the best of all if none did).
    ``progress`` (if given) hears of each start as it ends, under ``label``.
    """
    t = ca.MX.sym("t")
    g = ca.vertcat(*[J - t for J in objectives], constraints)
    nlp = {"x": ca.vertcat(s, t), "f": t, "g": g}
    opts = {"ipopt.max_iter": max_iterations, "ipopt.tol": 1e-6,
            "ipopt.acceptable_tol": 1e-4, "ipopt.hessian_approximation": "limited-memory",
            "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
    solver = ca.nlpsol("robust_design", "ipopt", nlp, opts)
    worst = ca.Function("worst", [s], [ca.mmax(ca.vertcat(*objectives))])
    n = s.numel()
    rng = np.random.default_rng(seed)
    starts_s = [np.asarray(s0, float)] + [rng.uniform(0.05, 0.95, n) for _ in range(multistart - 1)]
    results, t_all, n_eval, n_iter = [], time.perf_counter(), 0, 0
    for k_start, s_init in enumerate(starts_s):
        t0 = time.perf_counter()
        t_init = float(worst(s_init)) * 1.05 + 1e-9
        with stop_notices_filtered(stop_requested):
            sol = solver(x0=np.r_[s_init, t_init], lbx=np.r_[np.zeros(n), -np.inf],
                         ubx=np.r_[np.ones(n), np.inf], lbg=-np.inf, ubg=0.0)
        raise_if_stopped()      # CasADi ends IPOPT on Ctrl-C but swallows the interrupt
        stats = solver.stats()
        x = np.asarray(sol["x"]).ravel()
        n_obj = len(objectives)
        lam_g = np.asarray(sol["lam_g"]).ravel()[n_obj:]
        g_val = np.asarray(sol["g"]).ravel()[n_obj:]
        status = str(stats.get("return_status", "unknown"))
        iters = int(stats.get("iter_count", 0))
        n_iter += iters
        n_eval += int(stats.get("n_call_nlp_f", 0)) + int(stats.get("n_call_nlp_g", 0))
        results.append(StartResult(start=[float(v) for v in s_init], status=status,
                                   success=status in ("Solve_Succeeded",
                                                      "Solved_To_Acceptable_Level"),
                                   objective=float(sol["f"]), iterations=iters,
                                   time_s=time.perf_counter() - t0,
                                   values=[float(v) for v in x[:n]],
                                   multipliers=[float(v) for v in lam_g],
                                   bound_multipliers=[float(v) for v in
                                                      np.asarray(sol["lam_x"]).ravel()[:n]],
                                   constraint_values=[float(v) for v in g_val]))
        if progress is not None:
            progress(f"{label}: start {k_start + 1}/{len(starts_s)} {status}, {iters} "
                     f"iterations, {time.perf_counter() - t0:.1f} s")
    ok = [r for r in results if r.success] or results
    return MinmaxResult(best=min(ok, key=lambda r: r.objective), starts=results,
                        time_s=time.perf_counter() - t_all, n_evaluations=n_eval,
                        total_iterations=n_iter)


def _modal_constraints(problem: Problem, F: ca.Function):
    """``vec(A) -> g <= 0`` for the damping-ratio floor and the lowest-frequency band, or
    None when neither is asked for."""
    des = problem.design
    if des.min_damping_ratio <= 0 and des.lowest_frequency_min_hz <= 0 and \
            des.lowest_frequency_max_hz >= 1000.0:
        return None
    n = int(round(np.sqrt(F.size1_out(2))))
    cb = ModalCallback("modal_values", n)
    a = ca.MX.sym("a", n * n)
    vals = cb(a)
    zeta, freq = vals[:n], vals[n:]
    g = []
    if des.min_damping_ratio > 0:
        g.append((des.min_damping_ratio - zeta) / des.min_damping_ratio)
    if des.lowest_frequency_min_hz > 0:  # every mode above: the same set, and smooth
        g.append((des.lowest_frequency_min_hz - freq) / des.lowest_frequency_min_hz)
    if des.lowest_frequency_max_hz < 1000.0:
        g.append((freq[0] - des.lowest_frequency_max_hz) / des.lowest_frequency_max_hz)
    f = ca.Function("modal_constraints", [a], [ca.vertcat(*g)])
    f._callback = cb  # keep the callback alive as long as the function
    return f


def _constraint_limits(problem: Problem, names: list[str]) -> tuple[np.ndarray, list[str]]:
    """Each design-model constraint's limit (SI) and its kind (``stroke``, ``force``,
    ``rms_force``), from the constraint names the design model writes."""
    act, des = problem.actuator, problem.design
    limits, kinds = [], []
    for name in names:
        if "roller_force" in name:
            limits.append(problem.shoes.roller_preload_N)
            kinds.append("roller")
        elif "stroke" in name:
            limits.append(act.stroke_limit_m)
            kinds.append("stroke")
        elif name.startswith("pulse_peak_force"):
            limits.append(act.force_limit_N)
            kinds.append("force")
        elif name.startswith("ride_rms_force"):
            limits.append(des.max_rms_force_N)
            kinds.append("rms_force")
        else:  # pragma: no cover - guards the name tables against drift
            raise ModelError(f"no limit for design constraint {name!r}")
    return np.array(limits), kinds
