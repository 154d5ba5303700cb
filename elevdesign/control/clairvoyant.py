"""The clairvoyant bound: the best any controller could do with the whole disturbance known.

For one scenario, one plant and one force limit this solves a single sparse QP for the force
trajectory (held over each controller sample, like every causal controller's) that
minimises the run's :class:`~elevdesign.control.cost.ControlCost` with the entire rail input
known in advance. Every causal controller at the same sample time and force limit is a
feasible point of this QP, so none can have a lower cost; the ratio
``controller cost / bound`` says how much of the physically possible improvement a
controller leaves on the table.

The QP (states at every simulation step, forces per controller sample, one stroke slack per
step) is solved with Clarabel directly (no modelling layer), with states scaled by the
passive response's size and forces by the limit. Where the unconstrained optimum (one
backward Riccati sweep) breaks no limit it is the answer; where it breaks one only early in
the run, the QP is solved over that window with the rest's exact cost to go as terminal cost,
and is exact when the rest keeps every limit (:func:`_windowed_qp`).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp

from ..errors import ModelError, SolverError
from ..model.actuator import ActuatorModel, actuated_plant
from ..model.plant import Plant
from ..sim.excitation import Excitation
from ..sim.simulator import input_array, simulate, starting_states
from ..solver_stats import SolverStats
from .comfort import WeightedModel, weighted_model
from .cost import STROKE_SIGNALS, ControlCost
from .open_loop import ForcePlayback

__all__ = ["ClairvoyantBound", "clairvoyant_bound", "BOUND_METHODS"]

#: how the bound is found: the sweep when it breaks no constraint, else the QP (up to
#: ``max_qp_steps``) or the relaxed sweep ("auto"); the QP; the sweep only when no constraint
#: binds ("riccati"); the sweep whatever binds ("relaxed", a looser lower bound)
BOUND_METHODS = ("auto", "qp", "riccati", "relaxed")


@dataclass(frozen=True)
class ClairvoyantBound:
    """Result of :func:`clairvoyant_bound`.

    Attributes
    ----------
    cost : float
        The optimal cost (the bound), in the units of :class:`ControlCost`.
    forces_N : numpy.ndarray
        Optimal force per controller sample (n_samples, n_forces), N.
    force_names : tuple of str
        Columns of ``forces_N``.
    sample_time_s : float
        Controller sample time the forces are held over, s.
    status : str
        Clarabel's status.
    iterations : int
        Interior-point iterations.
    solve_time_s : float
        Wall time of the solve, s.
    n_variables : int
        Size of the QP.
    method : str
        ``"qp"`` (Clarabel: the whole run's QP, or a window's proven to be its optimum),
        ``"riccati"`` (the exact unconstrained optimum, which broke
        no constraint, so it is the QP's optimum too) or ``"relaxed"`` (the unconstrained
        optimum where a limit binds: still a lower bound on every controller's cost, looser;
        its forces may exceed the limit).
    feasible_cost : float
        Cost of the bound's force trajectory limited to the motor (an upper bound on the
        exact optimum): equals ``cost`` unless relaxed.
    """

    cost: float
    forces_N: np.ndarray
    force_names: tuple[str, ...]
    sample_time_s: float
    status: str
    iterations: int
    solve_time_s: float
    n_variables: int
    method: str = "qp"
    feasible_cost: float = float("nan")

    def __post_init__(self) -> None:
        if not np.isfinite(self.feasible_cost):
            object.__setattr__(self, "feasible_cost", self.cost)

    @property
    def relaxed(self) -> bool:
        """The force or stroke limit binds and the bound is the unconstrained optimum."""
        return self.method == "relaxed"

    @property
    def solver_stats(self) -> SolverStats:
        """The QP solve as a :class:`~elevdesign.solver_stats.SolverStats`."""
        return SolverStats(solver="clarabel", status=self.status, success=True,
                           iterations=self.iterations, solve_time_s=self.solve_time_s)

    def controller(self) -> ForcePlayback:
        """A controller that replays the optimal forces (to simulate them)."""
        return ForcePlayback(force_names=self.force_names, sample_time_s=self.sample_time_s,
                             forces_N=self.forces_N)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (without the force trajectory)."""
        return {"cost": self.cost, "status": self.status, "method": self.method,
                "feasible_cost": self.feasible_cost,
                "iterations": self.iterations,
                "solve_time_s": self.solve_time_s, "n_variables": self.n_variables,
                "peak_force_N": float(np.abs(self.forces_N).max()) if self.forces_N.size else 0.0}


def _state_scale(plant: Plant, excitation: Excitation, wm: WeightedModel, force_limit: float
                 ) -> np.ndarray:
    """Per-state scale: the larger of the passive response's largest magnitude and the
    response to every motor pushing at the limit from the start (motor states: the limit; Wd
    filter states: theirs on both). Without the forced response a state the
    rails do not move (the y axis under an x-only pulse) was scaled by 1e-3 of the largest
    state, and Clarabel ended the QP NumericalError / AlmostSolved."""
    passive = simulate(plant, excitation, store_states=True)
    states = passive.states[0, 0]
    motor = force_limit if np.isfinite(force_limit) else 1e3
    n_forces = plant.force_input_indices.size
    quiet = dataclasses.replace(excitation, rail_m=np.zeros_like(excitation.rail_m),
                                body_N=None if excitation.body_N is None
                                else np.zeros_like(excitation.body_N),
                                start_at_equilibrium=False)
    pushed = simulate(plant, quiet, forces_N=np.full((excitation.time_s.size, n_forces), motor),
                      store_states=True)
    size = np.maximum(np.abs(states).max(axis=0), np.abs(pushed.states[0, 0]).max(axis=0))
    size = np.maximum(size, 1e-3 * size.max() + 1e-12)
    n_motor = wm.n_plant - size.size
    scales = [size, np.full(n_motor, motor)]
    if wm.channels:                 # both runs through the filters at once
        n = wm.n_plant
        pushing = np.zeros(wm.B.shape[1])
        pushing[wm.plant.force_input_indices] = motor
        x = np.stack([np.hstack([run, np.full((run.shape[0], n_motor), held)])
                      for run, held in ((states, 0.0), (pushed.states[0, 0], motor))])
        # xw[k+1] = Aw xw[k] + Ax x[k] + Bu u (u held: zero, then every motor at the limit)
        drive = x @ wm.A[n:, :n].T + np.stack([np.zeros_like(pushing), pushing])[:, None, :] \
            @ wm.B[n:].T
        aw_t = wm.A[n:, n:].T
        xw = np.zeros((2, wm.n_states - n))
        peak = np.zeros(wm.n_states - n)
        for k in range(x.shape[1]):
            xw = xw @ aw_t + drive[:, k]
            np.maximum(peak, np.abs(xw).max(axis=0), out=peak)
        scales.append(np.maximum(peak, 1e-3 * peak.max() + 1e-12))
    return np.concatenate(scales)


def clairvoyant_bound(plant: Plant, actuator: ActuatorModel, excitation: Excitation,
                      cost: ControlCost, sample_time_s: float, *,
                      tolerance: float = 1e-9, method: str = "auto",
                      max_qp_steps: int = 8000) -> ClairvoyantBound:
    """Optimal forces and cost with the whole disturbance known in advance.

    Parameters
    ----------
    plant : Plant
        Passive plant with force inputs at ``actuator.locations``.
    actuator : ActuatorModel
        Force limit (hard) and lag (part of the model).
    excitation : Excitation
        The scenario (its time step is the simulation step).
    cost : ControlCost
        What is minimised.
    sample_time_s : float
        Controller sample time: forces are held over it.
    tolerance : float
        Clarabel's gap and feasibility tolerances.
    method : str
        ``"auto"`` (default): with forces changing every simulation step, first the exact
        unconstrained optimum by a backward Riccati sweep (O(K n^3), seconds for a 30 s
        ride); if it keeps every force within the limit and every stroke within the soft
        limit it is the QP's optimum too; else the QP over the run's first steps with the
        unconstrained rest's cost to go, when the rest keeps every limit (exact: the whole
        QP's optimum; its status says so); else the whole run's QP. ``"qp"``: always the QP.
        ``"riccati"``: the sweep only (refused when a constraint would bind). ``"relaxed"``:
        the sweep whatever binds (a valid lower bound, looser when a limit binds; the cost of
        its trajectory limited to the motor is ``feasible_cost``).
    max_qp_steps : int
        With ``"auto"``: a run longer than this many steps whose sweep breaks a limit gets
        the relaxed bound instead of the QP (a 30 s QP needs ~6 GB and many minutes).

    Returns
    -------
    ClairvoyantBound

    Raises
    ------
    SolverError
        If Clarabel does not report a solution.
    """
    model = actuated_plant(plant, actuator)
    time_s = excitation.time_s
    dt = float(time_s[1] - time_s[0])
    hold = int(round(sample_time_s / dt))
    if hold < 1 or abs(hold * dt - sample_time_s) > 1e-9 * sample_time_s:
        raise ModelError(f"sample time {sample_time_s!r} s is not a whole multiple of the "
                         f"simulation step {dt!r} s")
    K = time_s.size
    f_idx, r_idx = model.force_input_indices, model.rail_input_indices
    names = cost.output_names
    wm = weighted_model(model, dt, names)          # Wd filter states for wd_* outputs
    nf, n = f_idx.size, wm.n_states
    A, Bf, Bw = wm.A, wm.B[:, f_idx], wm.B[:, r_idx]
    u_all = input_array(plant, [excitation], None)[0]                 # (K, nu) of the plant
    w = u_all[:, r_idx]
    x0 = np.zeros(n)             # the filters start from rest, as the metric's
    x0[:plant.n_states] = starting_states(plant, u_all[None], [excitation.start_at_equilibrium])[0]

    Cy, Dy = wm.rows(list(names))
    sw = np.sqrt(np.array([cost.output_weights[k] for k in names]))
    Cy, Dyf, Dyw = sw[:, None] * Cy, sw[:, None] * Dy[:, f_idx], sw[:, None] * Dy[:, r_idx]
    Cd, Dd = wm.rows(list(STROKE_SIGNALS))
    Ddw = Dd[:, r_idx]
    if np.any(Dd[:, f_idx]):
        raise ModelError("a stroke signal depends directly on the force; not supported")
    F = actuator.force_limit_N
    lim = cost.stroke_limit_m
    if method not in BOUND_METHODS:
        raise ModelError(f"method {method!r}: choose one of {BOUND_METHODS}")
    if method != "qp":
        if hold != 1:
            if method == "riccati":
                raise ModelError("the Riccati bound needs the controller sample time equal to "
                                 "the simulation step; use method='qp'")
        else:
            t0 = time.perf_counter()
            sweep = _unconstrained_optimum(A, Bf, Bw, Cy, Dyf, Dyw, w, x0, cost.force_weight)
            forces, states = sweep.forces, sweep.states
            stroke = np.abs(states @ Cd.T + w @ Ddw.T).max()
            within = np.abs(forces).max() <= F and stroke <= lim
            broken = (f"peak force {np.abs(forces).max():.1f} N of {F:g} N, peak stroke "
                      f"{1e3 * stroke:.2f} mm of {1e3 * lim:g} mm")
            if not within and method == "riccati":
                raise ModelError(f"the unconstrained optimum breaks a constraint ({broken}): "
                                 "use method='qp' (or 'auto')")
            if not within and method == "auto":
                windowed = _windowed_qp(plant, excitation, wm, actuator, cost, sweep, w, x0,
                                        (Cy, Dyf, Dyw, Cd, Ddw), tolerance, max_qp_steps,
                                        t0)
                if windowed is not None:
                    return windowed
            if within or method == "relaxed" or K > max_qp_steps:
                # within the limits: the QP's optimum; else a valid, looser bound (the optimum
                # without the limits is below the optimum with them; the clipped trajectory's
                # cost is above it: the gap says how tight)
                y = states @ Cy.T + forces @ Dyf.T + w @ Dyw.T
                value = dt * float(np.sum(y ** 2) + cost.force_weight * np.sum(forces ** 2))
                feasible = value if within else _clipped_cost(
                    A, Bf, Bw, Cy, Dyf, Dyw, Cd, Ddw, w, x0, forces, F, lim, cost, dt)
                status = ("Solved (Riccati sweep: no constraint active)" if within else
                          f"Relaxed (Riccati sweep; the limits bind: {broken}; the limited "
                          f"trajectory costs {100 * (feasible / value - 1):+.2f} %)")
                return ClairvoyantBound(
                    cost=value, forces_N=forces,
                    force_names=tuple(model.input_names[k] for k in f_idx),
                    sample_time_s=float(sample_time_s), status=status, iterations=0,
                    solve_time_s=time.perf_counter() - t0, n_variables=K * (n + nf + 1),
                    method="riccati" if within else "relaxed", feasible_cost=feasible)

    qp = _solve_qp(plant, excitation, wm, actuator, cost, w, x0,
                   (Cy, Dyf, Dyw, Cd, Ddw), tolerance, hold, K, None)
    return ClairvoyantBound(cost=qp.value, forces_N=qp.forces,
                            force_names=tuple(model.input_names[k] for k in f_idx),
                            sample_time_s=float(sample_time_s), status=qp.status,
                            iterations=qp.iterations, solve_time_s=qp.solve_time_s,
                            n_variables=qp.n_variables, method="qp")


def _windowed_qp(plant: Plant, excitation: Excitation, wm: WeightedModel,
                 actuator: ActuatorModel, cost: ControlCost, sweep: _Sweep, w: np.ndarray,
                 x0: np.ndarray, rows: tuple[np.ndarray, ...], tolerance: float,
                 max_qp_steps: int, t0: float) -> ClairvoyantBound | None:
    """The exact QP optimum from a QP over the run's first ``W`` steps only, or None.

    The unconstrained optimum (``sweep``) breaks a limit only up to some step (a pulse, a
    step): the QP over the first ``W`` steps, that step plus a margin, with the unconstrained
    rest's exact cost to go ``V_W`` as its terminal cost, is a relaxation of the whole run's
    QP (``V_W`` is at most the constrained rest's cost to go); when the unconstrained rest
    from the window's last state keeps every force and stroke within its limit, that
    trajectory is feasible for the whole QP at the relaxation's cost, so it is the whole QP's
    optimum. Else ``W`` doubles; None when ``W`` would reach the run's end or
    ``max_qp_steps`` (the caller solves the whole QP, or relaxes).
    """
    Cy, Dyf, Dyw, Cd, Ddw = rows
    K = w.shape[0]
    f_idx = wm.plant.force_input_indices
    A, Bf, Bw = wm.A, wm.B[:, f_idx], wm.B[:, wm.plant.rail_input_indices]
    c = w @ Bw.T
    F, lim = actuator.force_limit_N, cost.stroke_limit_m
    strokes = np.abs(sweep.states @ Cd.T + w @ Ddw.T).max(axis=1)
    broken = (np.abs(sweep.forces).max(axis=1) > F) | (strokes > lim)
    W = int(np.flatnonzero(broken).max()) + 1 + min(max(K // 8, 250), 1000)
    dt = float(excitation.time_s[1] - excitation.time_s[0])
    iterations, attempts = 0, []
    while W < K and W <= max_qp_steps:
        terminal = _cost_to_go(sweep, W)
        qp = _solve_qp(plant, excitation, wm, actuator, cost, w, x0, rows, tolerance, 1, W,
                       terminal)
        iterations += qp.iterations
        attempts.append(W)
        tail_f, tail_x = _law_from(sweep.gains, sweep.feed, A, Bf, c, W, qp.states[-1])
        tail_stroke = np.abs(tail_x @ Cd.T + w[W:] @ Ddw.T).max()
        if np.abs(tail_f).max() <= F and tail_stroke <= lim:
            forces = np.vstack([qp.forces, tail_f])
            value = _clipped_cost(A, Bf, Bw, Cy, Dyf, Dyw, Cd, Ddw, w, x0, forces, F, lim,
                                  cost, dt)
            steps = ", ".join(str(a) for a in attempts)
            return ClairvoyantBound(
                cost=value, forces_N=forces,
                force_names=tuple(wm.plant.input_names[k] for k in f_idx),
                sample_time_s=dt, iterations=iterations,
                status=(f"{qp.status} (QP over the first {W} of {K} steps, window(s) {steps}, "
                        "with the unconstrained rest's cost to go; the rest keeps every "
                        "limit: the whole run's optimum)"),
                solve_time_s=time.perf_counter() - t0, n_variables=qp.n_variables,
                method="qp")
        W *= 2
    return None


@dataclass(frozen=True)
class _QPSolution:
    """A solved clairvoyant QP: forces per controller sample, states per step, objective
    (with the constant of the rail-only output), Clarabel's status and effort."""

    forces: np.ndarray
    states: np.ndarray
    value: float
    status: str
    iterations: int
    solve_time_s: float
    n_variables: int


def _solve_qp(plant: Plant, excitation: Excitation, wm: WeightedModel, actuator: ActuatorModel,
              cost: ControlCost, w: np.ndarray, x0: np.ndarray, rows: tuple[np.ndarray, ...],
              tolerance: float, hold: int, K: int,
              terminal: tuple[np.ndarray, np.ndarray] | None) -> _QPSolution:
    """The clairvoyant QP over the first ``K`` steps, solved with Clarabel.

    ``terminal = (P, q)``: the state after the last step is a variable too, and costs
    ``x'P x + 2 q'x`` (the exact cost to go of the unconstrained rest of the run); None: the
    run ends after step ``K - 1``. ``rows``: the weighted output rows ``(Cy, Dyf, Dyw)`` and
    the stroke rows ``(Cd, Ddw)``.
    """
    Cy, Dyf, Dyw, Cd, Ddw = rows
    dt = float(excitation.time_s[1] - excitation.time_s[0])
    f_idx = wm.plant.force_input_indices
    nf, n = f_idx.size, wm.n_states
    A, Bf, Bw = wm.A, wm.B[:, f_idx], wm.B[:, wm.plant.rail_input_indices]
    nd = Cd.shape[0]
    F = actuator.force_limit_N
    lim = cost.stroke_limit_m
    w = w[:K]
    M = -(-K // hold)
    Kx = K + (terminal is not None)            # states X_0 .. X_{Kx-1}

    E = sp.csr_matrix((np.ones(K), (np.arange(K), np.arange(K) // hold)), shape=(K, M))
    IK = sp.identity(K, format="csr")
    pad = sp.csr_matrix((K, Kx - K))           # the terminal state has no stage cost
    Lx = sp.kron(sp.hstack([IK, pad]), sp.csr_matrix(Cy))
    Lu = sp.kron(E, sp.csr_matrix(Dyf))
    yw = (w @ Dyw.T).ravel()
    nx, nu_, ns = Kx * n, M * nf, K
    L = sp.hstack([Lx, Lu, sp.csr_matrix((Lx.shape[0], ns))]).tocsc()
    Ru = sp.kron(E, sp.identity(nf))
    R = sp.hstack([sp.csr_matrix((Ru.shape[0], nx)), Ru, sp.csr_matrix((Ru.shape[0], ns))])
    P = 2 * dt * (L.T @ L + cost.force_weight * (R.T @ R))
    q = 2 * dt * (L.T @ yw)
    q[nx + nu_:] = dt * cost.stroke_penalty
    const = dt * float(yw @ yw)
    if terminal is not None:                   # dt (x'P x + 2 q'x) on the last state
        ii, jj = np.meshgrid(np.arange(nx - n, nx), np.arange(nx - n, nx), indexing="ij")
        P = (P + sp.csc_matrix((2 * dt * terminal[0].ravel(), (ii.ravel(), jj.ravel())),
                               shape=P.shape)).tocsc()
        q[nx - n:nx] += 2 * dt * terminal[1]

    # dynamics: X_0 = x0; X_k - A X_{k-1} - Bf U_{(k-1)//hold} = Bw w_{k-1}
    sub = sp.diags(np.ones(Kx - 1), -1, shape=(Kx, Kx), format="csr")
    G = sp.csr_matrix((np.ones(Kx - 1), (np.arange(1, Kx), np.arange(Kx - 1) // hold)),
                      shape=(Kx, M))
    A_eq = sp.hstack([sp.identity(Kx * n, format="csr") - sp.kron(sub, sp.csr_matrix(A)),
                      -sp.kron(G, sp.csr_matrix(Bf)), sp.csr_matrix((Kx * n, ns))])
    b_eq = np.r_[x0, (w[:Kx - 1] @ Bw.T).ravel()]
    # stroke: |Cd X_k + Ddw w_k| - S_k <= limit; S >= 0; |U| <= limit
    Cdk = sp.kron(sp.hstack([IK, pad]), sp.csr_matrix(Cd))
    slack = sp.kron(IK, sp.csr_matrix(np.ones((nd, 1))))
    def zeros(r: int, c: int) -> sp.csr_matrix:
        return sp.csr_matrix((r, c))

    dw = (w @ Ddw.T).ravel()
    rows = [sp.hstack([Cdk, zeros(K * nd, nu_), -slack]),
            sp.hstack([-Cdk, zeros(K * nd, nu_), -slack]),
            sp.hstack([zeros(ns, nx), zeros(ns, nu_), -sp.identity(ns)])]
    b_in = [lim - dw, lim + dw, np.zeros(ns)]
    if np.isfinite(F):
        eye_u = sp.identity(nu_)
        rows += [sp.hstack([zeros(nu_, nx), eye_u, zeros(nu_, ns)]),
                 sp.hstack([zeros(nu_, nx), -eye_u, zeros(nu_, ns)])]
        b_in += [np.full(nu_, F), np.full(nu_, F)]
    A_in = sp.vstack(rows)

    # scaling: z = D zs (states by the passive response, forces by the limit, slack in mm)
    sx = _state_scale(plant, excitation, wm, F)
    Dz = np.r_[np.tile(sx, Kx), np.full(nu_, F if np.isfinite(F) else 1e3), np.full(ns, 1e-3)]
    row_eq = 1.0 / np.tile(sx, Kx)
    Ds = sp.diags(Dz)
    P_s = (Ds @ P @ Ds)
    q_s = Dz * q
    obj_scale = 1.0 / max(float(np.abs(P_s.diagonal()).max()), 1e-300)
    A_s = sp.vstack([sp.diags(row_eq) @ A_eq @ Ds, A_in @ Ds]).tocsc()
    b_s = np.r_[row_eq * b_eq, np.concatenate(b_in)]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = tolerance
    settings.tol_feas = tolerance
    cones = [clarabel.ZeroConeT(Kx * n), clarabel.NonnegativeConeT(A_in.shape[0])]
    t0 = time.perf_counter()
    solver = clarabel.DefaultSolver(sp.triu(P_s * obj_scale).tocsc(), q_s * obj_scale, A_s, b_s,
                                    cones, settings)
    sol = solver.solve()
    elapsed = time.perf_counter() - t0
    status = str(sol.status)
    if "Solved" not in status or "Almost" in status:
        raise SolverError("Clarabel", status,
                          "the clairvoyant QP did not solve; try a shorter scenario, a larger "
                          "tolerance, or check that the plant is stable")
    z = Dz * np.asarray(sol.x)
    forces = z[nx:nx + nu_].reshape(M, nf)
    if np.isfinite(F):
        forces = np.clip(forces, -F, F)
    value = float(sol.obj_val) / obj_scale + const
    return _QPSolution(forces=forces, states=z[:nx].reshape(Kx, n), value=value, status=status,
                       iterations=int(sol.iterations), solve_time_s=elapsed,
                       n_variables=int(P.shape[0]))


def _clipped_cost(A: np.ndarray, Bf: np.ndarray, Bw: np.ndarray, Cy: np.ndarray,
                  Dyf: np.ndarray, Dyw: np.ndarray, Cd: np.ndarray, Ddw: np.ndarray,
                  w: np.ndarray, x0: np.ndarray, forces: np.ndarray, limit: float,
                  stroke_limit: float, cost: ControlCost, dt: float) -> float:
    """The run's cost (stroke penalty included) with ``forces`` clipped to the limit."""
    u = np.clip(forces, -limit, limit)
    x = x0.copy()
    c = w @ Bw.T
    states = np.empty((w.shape[0], x0.size))
    for k in range(w.shape[0]):
        states[k] = x
        x = A @ x + Bf @ u[k] + c[k]
    y = states @ Cy.T + u @ Dyf.T + w @ Dyw.T
    stroke = np.abs(states @ Cd.T + w @ Ddw.T).max(axis=1)
    excess = np.maximum(stroke - stroke_limit, 0.0)
    return dt * float(np.sum(y ** 2) + cost.force_weight * np.sum(u ** 2)
                      + cost.stroke_penalty * np.sum(excess))


@dataclass(frozen=True)
class _Sweep:
    """The unconstrained optimum of a run: forces and states, the time-varying law
    ``u_k = -gains_k x_k - feed_k``, and the cost to go ``V_k(x) = x'P_k x + 2 q_k'x + c_k`` at
    checkpoints (``value_at``: k -> (P_k, q_k)); ``model`` its backward step."""

    forces: np.ndarray
    states: np.ndarray
    gains: np.ndarray
    feed: np.ndarray
    value_at: dict[int, tuple[np.ndarray, np.ndarray]]
    model: _SweepModel


#: the sweep keeps its cost to go every this many steps (a window's terminal cost resumes
#: the backward recursion from the next one)
_CHECKPOINT_STEPS = 250


def _unconstrained_optimum(A: np.ndarray, B: np.ndarray, Bw: np.ndarray, C: np.ndarray,
                           Df: np.ndarray, Dw: np.ndarray, w: np.ndarray, x0: np.ndarray,
                           r: float) -> _Sweep:
    """The exact minimiser of ``sum_k |C x_k + Df u_k + Dw w_k|^2 + r |u_k|^2`` over the run
    (k = 0 .. K-1; ``x_{k+1} = A x_k + B u_k + Bw w_k``, ``x_0`` given, the whole ``w``
    known): dynamic programming with ``V_k(x) = x'P_k x + 2 q_k'x + c``, ``V_K = 0``,
    swept backwards, then the optimal forces forwards; ``(P_k, q_k)`` kept every
    :data:`_CHECKPOINT_STEPS` steps and at ``K``.
    """
    K, n, nf = w.shape[0], A.shape[0], B.shape[1]
    model = _SweepModel(A, B, Bw, C, Df, Dw, w, r)
    gains = np.empty((K, nf, n))
    feed = np.empty((K, nf))
    P = np.zeros((n, n))
    q = np.zeros(n)
    value_at = {K: (P, q)}
    for k in range(K - 1, -1, -1):
        P, q, gains[k], feed[k] = model.backward(P, q, k)
        if k % _CHECKPOINT_STEPS == 0:
            value_at[k] = (P, q)
    forces, states = _law_from(gains, feed, A, B, w @ Bw.T, 0, x0)
    return _Sweep(forces=forces, states=states, gains=gains, feed=feed, value_at=value_at,
                  model=model)


class _SweepModel:
    """The data of one backward Riccati step of :func:`_unconstrained_optimum`: the run's
    rails ``w``, the weighted output rows and the force weight ``r``."""

    def __init__(self, A: np.ndarray, B: np.ndarray, Bw: np.ndarray, C: np.ndarray,
                 Df: np.ndarray, Dw: np.ndarray, w: np.ndarray, r: float) -> None:
        self.A, self.B, self.Bw, self.C, self.Df, self.Dw, self.w = A, B, Bw, C, Df, Dw, w
        self.Q, self.S = C.T @ C, C.T @ Df
        self.R = Df.T @ Df + r * np.eye(B.shape[1])

    def backward(self, P: np.ndarray, q: np.ndarray, k: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(P_k, q_k)`` and step ``k``'s law ``(K_k, v_k)`` from ``(P_{k+1}, q_{k+1})``."""
        A, B, C, Df, S = self.A, self.B, self.C, self.Df, self.S
        n = A.shape[0]
        e = self.Dw @ self.w[k]                      # output offset of the step
        c = self.Bw @ self.w[k]                      # state offset of the step
        PA, PB = P @ A, P @ B
        G = self.R + B.T @ PB
        H = S.T + PB.T @ A                           # (nf, n)
        h = Df.T @ e + PB.T @ c + B.T @ q            # (nf,)
        sol = np.linalg.solve(G, np.column_stack([H, h]))
        Kk, vk = sol[:, :n], sol[:, n]
        M = S + A.T @ PB                             # (n, nf)
        q = C.T @ e + A.T @ (P @ c + q) - M @ vk
        P = self.Q + A.T @ PA - M @ Kk
        return 0.5 * (P + P.T), q, Kk, vk


def _cost_to_go(sweep: _Sweep, step: int) -> tuple[np.ndarray, np.ndarray]:
    """``(P, q)`` of the unconstrained rest's cost to go at ``step``: the sweep's backward
    recursion resumed from the next checkpoint (the same numbers as one whole sweep)."""
    start = min(k for k in sweep.value_at if k >= step)
    P, q = sweep.value_at[start]
    for k in range(start - 1, step - 1, -1):
        P, q, _, _ = sweep.model.backward(P, q, k)
    return P, q


def _law_from(gains: np.ndarray, feed: np.ndarray, A: np.ndarray, B: np.ndarray,
              c: np.ndarray, start: int, x_start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sweep's law ``u_k = -gains_k x_k - feed_k`` from state ``x_start`` at step
    ``start`` to the end (``c``: the rails' state offset of each step): (forces, states) of
    steps ``start .. K-1``."""
    K = gains.shape[0]
    forces = np.empty((K - start, B.shape[1]))
    states = np.empty((K - start, A.shape[0]))
    x = x_start.copy()
    for i, k in enumerate(range(start, K)):
        states[i] = x
        forces[i] = -gains[k] @ x - feed[k]
        x = A @ x + B @ forces[i] + c[k]
    return forces, states
