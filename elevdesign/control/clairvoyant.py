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
passive response's size and forces by the limit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp

from ..errors import ModelError, SolverError
from ..model.actuator import ActuatorModel, actuated_plant
from ..model.discretize import discretize_zoh
from ..model.plant import Plant
from ..sim.excitation import Excitation
from ..sim.simulator import input_array, simulate, starting_states
from ..solver_stats import SolverStats
from .cost import STROKE_SIGNALS, ControlCost
from .open_loop import ForcePlayback

__all__ = ["ClairvoyantBound", "clairvoyant_bound"]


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
    """

    cost: float
    forces_N: np.ndarray
    force_names: tuple[str, ...]
    sample_time_s: float
    status: str
    iterations: int
    solve_time_s: float
    n_variables: int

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
        return {"cost": self.cost, "status": self.status, "iterations": self.iterations,
                "solve_time_s": self.solve_time_s, "n_variables": self.n_variables,
                "peak_force_N": float(np.abs(self.forces_N).max()) if self.forces_N.size else 0.0}


def _state_scale(plant: Plant, excitation: Excitation, n_aug: int, force_limit: float
                 ) -> np.ndarray:
    """Per-state scale: the passive response's largest magnitude (motor states: the limit)."""
    passive = simulate(plant, excitation, store_states=True)
    size = np.abs(passive.states[0, 0]).max(axis=0)
    size = np.maximum(size, 1e-3 * size.max() + 1e-12)
    motor = force_limit if np.isfinite(force_limit) else 1e3
    return np.r_[size, np.full(n_aug - size.size, motor)]


def clairvoyant_bound(plant: Plant, actuator: ActuatorModel, excitation: Excitation,
                      cost: ControlCost, sample_time_s: float, *,
                      tolerance: float = 1e-9) -> ClairvoyantBound:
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
    M = -(-K // hold)
    f_idx, r_idx = model.force_input_indices, model.rail_input_indices
    nf, n = f_idx.size, model.n_states
    d = discretize_zoh(model.A, model.B, model.C, model.D, dt)
    A, Bf, Bw = d.Ad, d.Bd[:, f_idx], d.Bd[:, r_idx]
    u_all = input_array(plant, [excitation], None)[0]                 # (K, nu) of the plant
    w = u_all[:, r_idx]
    x0 = np.zeros(n)
    x0[:plant.n_states] = starting_states(plant, u_all[None], [excitation.start_at_equilibrium])[0]

    names = cost.output_names
    Cy, Dy = model.signal_matrices(list(names))
    sw = np.sqrt(np.array([cost.output_weights[k] for k in names]))
    Cy, Dyf, Dyw = sw[:, None] * Cy, sw[:, None] * Dy[:, f_idx], sw[:, None] * Dy[:, r_idx]
    Cd, Dd = model.signal_matrices(list(STROKE_SIGNALS))
    Ddw = Dd[:, r_idx]
    if np.any(Dd[:, f_idx]):
        raise ModelError("a stroke signal depends directly on the force; not supported")
    nd = Cd.shape[0]

    E = sp.csr_matrix((np.ones(K), (np.arange(K), np.arange(K) // hold)), shape=(K, M))
    IK = sp.identity(K, format="csr")
    Lx = sp.kron(IK, sp.csr_matrix(Cy))
    Lu = sp.kron(E, sp.csr_matrix(Dyf))
    yw = (w @ Dyw.T).ravel()
    nx, nu_, ns = K * n, M * nf, K
    L = sp.hstack([Lx, Lu, sp.csr_matrix((Lx.shape[0], ns))]).tocsc()
    Ru = sp.kron(E, sp.identity(nf))
    R = sp.hstack([sp.csr_matrix((Ru.shape[0], nx)), Ru, sp.csr_matrix((Ru.shape[0], ns))])
    P = 2 * dt * (L.T @ L + cost.force_weight * (R.T @ R))
    q = 2 * dt * (L.T @ yw)
    q[nx + nu_:] = dt * cost.stroke_penalty
    const = dt * float(yw @ yw)

    # dynamics: X_0 = x0; X_k - A X_{k-1} - Bf U_{(k-1)//hold} = Bw w_{k-1}
    sub = sp.diags(np.ones(K - 1), -1, shape=(K, K), format="csr")
    G = sp.csr_matrix((np.ones(K - 1), (np.arange(1, K), np.arange(K - 1) // hold)),
                      shape=(K, M))
    A_eq = sp.hstack([sp.kron(IK, sp.identity(n)) - sp.kron(sub, sp.csr_matrix(A)),
                      -sp.kron(G, sp.csr_matrix(Bf)), sp.csr_matrix((K * n, ns))])
    b_eq = np.r_[x0, (w[:-1] @ Bw.T).ravel()]
    # stroke: |Cd X_k + Ddw w_k| - S_k <= limit; S >= 0; |U| <= limit
    Cdk = sp.kron(IK, sp.csr_matrix(Cd))
    slack = sp.kron(IK, sp.csr_matrix(np.ones((nd, 1))))
    def zeros(r: int, c: int) -> sp.csr_matrix:
        return sp.csr_matrix((r, c))

    dw = (w @ Ddw.T).ravel()
    lim = cost.stroke_limit_m
    F = actuator.force_limit_N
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
    sx = _state_scale(plant, excitation, n, F)
    Dz = np.r_[np.tile(sx, K), np.full(nu_, F if np.isfinite(F) else 1e3), np.full(ns, 1e-3)]
    row_eq = 1.0 / np.tile(sx, K)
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
    cones = [clarabel.ZeroConeT(K * n), clarabel.NonnegativeConeT(A_in.shape[0])]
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
    return ClairvoyantBound(cost=value, forces_N=forces,
                            force_names=tuple(model.input_names[k] for k in f_idx),
                            sample_time_s=float(sample_time_s), status=status,
                            iterations=int(sol.iterations), solve_time_s=elapsed,
                            n_variables=int(P.shape[0]))
