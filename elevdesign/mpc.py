"""Linear MPC of the active shoe: a condensed QP solved through CasADi's conic interface.

Prediction model: the plant with the actuator's current loop, discretised exactly (ZOH) at
the controller's sample time. Stage cost ``sum_j w_j y_j^2 + r |u|^2`` on weighted outputs
``y = C x + D u`` (floor accelerations, car displacements ...), terminal cost ``x' P x`` with
``P`` the discrete algebraic Riccati solution of the same stage cost, so that with no active
constraint the first move *is* the infinite-horizon LQR move. Hard force limits; soft stroke
limits ``|delta_i| <= limit + s_k`` with slacks ``s_k >= 0`` and an exact (L1) penalty plus a
tiny quadratic term, so the QP is always feasible.

The QP's matrices are built once; each step only its linear term and constraint bounds
change (parameters: the state). Decision variables are forces scaled by the force limit.
A solver failure never crashes the loop: the step falls back to the previous plan's next
move (or zero force), and is counted.

Measurements: either the full state of the prediction model (``measurement_names`` are
its state names; the closed-loop simulator supplies states by name), or the car's sensors
through a :class:`~elevdesign.estimator.DisturbanceKalmanFilter`, whose estimated rail
offsets the prediction then holds over the horizon.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg

from .actuator import ActuatorModel, actuated_plant
from .discretize import discretize_zoh
from .errors import ModelError
from .plant import Plant

__all__ = ["MPCController", "lqr_gain", "QP_SOLVERS"]

#: conic solvers offered (each tested against a reference solution)
QP_SOLVERS = ("qpoases", "osqp", "daqp")


def lqr_gain(Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray, S: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """``(K, P)`` of the infinite-horizon discrete LQR with cross term (u = -K x)."""
    P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R, s=S)
    K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad + S.T)
    return K, P


@dataclass
class MPCController:
    """Condensed linear MPC behind the :class:`~elevdesign.controllers.Controller` interface.

    Parameters
    ----------
    plant : Plant
        Passive plant whose force inputs are the actuator's locations.
    actuator : ActuatorModel
        Force limit (hard constraint) and lag (part of the prediction model).
    output_weights : mapping of str to float
        ``w_j`` per output name (SI units; weight per unit^2).
    force_weight : float
        ``r``, per N^2.
    horizon : int
        Prediction steps.
    sample_time_s : float
        Controller period, s.
    stroke_limit_m : float
        Soft limit on every shoe's ``|delta|``, m.
    stroke_penalty : float
        L1 penalty per metre of stroke excess (per step).
    solver : str
        One of :data:`QP_SOLVERS`.
    estimator : DisturbanceKalmanFilter, optional
        Estimate state and rail offsets from the car's sensors (default: read the full
        state, no rail knowledge).
    use_disturbance : bool
        With an estimator: predict with the estimated rail offsets held over the horizon
        (False: the no-disturbance-model variant, for comparison).
    prediction_step_s : float, optional
        Step of the prediction model (default: ``sample_time_s``). A longer step (move
        blocking: each planned force held for it) stretches the horizon in time at the same
        QP size; the controller still re-plans every ``sample_time_s``.
    """

    plant: Plant
    actuator: ActuatorModel
    output_weights: Mapping[str, float]
    force_weight: float = 1e-4
    horizon: int = 20
    sample_time_s: float = 1e-3
    stroke_limit_m: float = 0.01
    stroke_penalty: float = 1e4
    solver: str = "daqp"
    estimator: object | None = None
    use_disturbance: bool = True
    prediction_step_s: float | None = None
    solve_times_s: list[float] = field(default_factory=list, init=False, repr=False)
    failures: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if self.solver not in QP_SOLVERS:
            raise ModelError(f"QP solver {self.solver!r}: choose one of {QP_SOLVERS}")
        model = actuated_plant(self.plant, self.actuator)
        f_idx = model.force_input_indices
        self.force_names = tuple(model.input_names[k] for k in f_idx)
        self.measurement_names = (model.state_names if self.estimator is None
                                  else tuple(self.estimator.sensors))
        step = self.prediction_step_s or self.sample_time_s
        if step < self.sample_time_s:
            raise ModelError(f"prediction_step_s {step!r} is shorter than the sample time")
        sysd = discretize_zoh(model.A, model.B, model.C, model.D, step)
        A, B = sysd.Ad, sysd.Bd[:, f_idx]
        Bw = sysd.Bd[:, model.rail_input_indices]
        self._A, self._B = A, B
        names = list(self.output_weights)
        Cy, Dy = model.signal_matrices(names)
        Dy = Dy[:, f_idx]
        W = np.diag([self.output_weights[n] for n in names])
        nu, n, N = f_idx.size, A.shape[0], self.horizon
        Q = Cy.T @ W @ Cy
        S = Cy.T @ W @ Dy
        R = Dy.T @ W @ Dy + self.force_weight * np.eye(nu)
        K, P = lqr_gain(A, B, Q, R, S)
        self.lqr_K = K
        # condensed prediction X = Psi x0 + Omega U, X = [x_0; ...; x_N]
        Psi = np.zeros(((N + 1) * n, n))
        Omega = np.zeros(((N + 1) * n, N * nu))
        Ak = np.eye(n)
        for k in range(N + 1):
            Psi[k * n:(k + 1) * n] = Ak
            Ak = A @ Ak
        for k in range(1, N + 1):
            for j in range(k):
                Omega[k * n:(k + 1) * n, j * nu:(j + 1) * nu] = (
                    np.linalg.matrix_power(A, k - 1 - j) @ B)
        Theta = np.zeros(((N + 1) * n, Bw.shape[1]))        # response to rails held at w
        acc = np.zeros((n, Bw.shape[1]))
        for k in range(1, N + 1):
            acc = A @ acc + Bw
            Theta[k * n:(k + 1) * n] = acc
        Qbar = scipy.linalg.block_diag(*([Q] * N + [P]))
        Sbar = np.zeros(((N + 1) * n, N * nu))
        for k in range(N):
            Sbar[k * n:(k + 1) * n, k * nu:(k + 1) * nu] = S
        Rbar = scipy.linalg.block_diag(*([R] * N))
        scale = np.tile(np.full(nu, self.actuator.force_limit_N
                                if np.isfinite(self.actuator.force_limit_N) else 1e3), N)
        Hu = 2 * (Omega.T @ Qbar @ Omega + Omega.T @ Sbar + Sbar.T @ Omega + Rbar)
        Gu = 2 * (Omega.T @ Qbar @ Psi + Sbar.T @ Psi)            # g_u = Gu x0
        Gw = 2 * (Omega.T @ Qbar @ Theta + Sbar.T @ Theta)        # + Gw w
        Hu = scale[:, None] * Hu * scale[None, :]
        Gu = scale[:, None] * Gu
        Gw = scale[:, None] * Gw
        # soft stroke constraints |C_d x_k| <= limit + s_k, k = 1..N
        Cd, _ = model.signal_matrices([f"delta_{ax}{i}_m" for ax in "xy" for i in range(1, 5)])
        nd = Cd.shape[0]
        rows_u, rows_x, rows_w = [], [], []
        for k in range(1, N + 1):
            rows_u.append(Cd @ Omega[k * n:(k + 1) * n] * scale[None, :])
            rows_x.append(Cd @ Psi[k * n:(k + 1) * n])
            rows_w.append(Cd @ Theta[k * n:(k + 1) * n])
        self._Aw = np.vstack(rows_w)
        Au = np.vstack(rows_u)                                   # (N nd, N nu)
        self._Ax = np.vstack(rows_x)                             # (N nd, n)
        slack_map = np.kron(np.eye(N), np.ones((nd, 1)))         # (N nd, N)
        A_qp = np.vstack([np.hstack([Au, -slack_map]), np.hstack([-Au, -slack_map])])
        nz = N * nu + N
        H = np.zeros((nz, nz))
        H[:N * nu, :N * nu] = Hu
        H[N * nu:, N * nu:] = 1e-6 * np.eye(N)
        self._H = 0.5 * (H + H.T)
        self._Gu = Gu
        self._Gw = Gw
        self._g_slack = np.full(N, self.stroke_penalty)   # per metre of excess, per step
        self._A_qp = A_qp
        self._nu, self._N, self._nd = nu, N, nd
        self._scale = scale
        self._lbx = np.r_[-np.ones(N * nu), np.zeros(N)]
        self._ubx = np.r_[np.ones(N * nu), np.full(N, np.inf)]
        opts: dict = {"error_on_fail": False}
        if self.solver == "qpoases":
            opts["printLevel"] = "none"
        elif self.solver == "osqp":
            opts["osqp"] = {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9,
                            "max_iter": 20000, "polish": True}
            opts["warm_start_primal"] = True
        self._qp = ca.conic("mpc", self.solver, {"h": ca.DM(self._H).sparsity(),
                                                  "a": ca.DM(A_qp).sparsity()}, opts)
        self._H_dm, self._A_dm = ca.DM(self._H), ca.DM(A_qp)
        self.reset()

    def reset(self) -> None:
        """Forget warm starts, the previous plan, timing and failure counts."""
        self._plans: dict[int, np.ndarray] = {}
        self._applied: dict[int, np.ndarray] = {}
        if self.estimator is not None:
            self.estimator.reset()
        self.solve_times_s = []
        self.failures = 0

    def solve(self, x0: np.ndarray, warm: np.ndarray | None = None,
              rail_m: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """The QP at state ``x0`` (rails held at ``rail_m`` over the horizon, default 0):
        (plan of forces (N, n_forces) in N, success)."""
        N, nu, nd = self._N, self._nu, self._nd
        gu = self._Gu @ x0
        dx = self._Ax @ x0
        if rail_m is not None:
            gu = gu + self._Gw @ rail_m
            dx = dx + self._Aw @ rail_m
        g = np.r_[gu, self._g_slack]
        lim = self.stroke_limit_m
        uba = np.r_[lim - dx, lim + dx]
        args = {"h": self._H_dm, "a": self._A_dm, "g": g, "lba": -np.inf * np.ones(2 * N * nd),
                "uba": uba, "lbx": self._lbx, "ubx": self._ubx}
        if warm is not None:
            args["x0"] = warm
        sol = self._qp(**args)
        ok = bool(self._qp.stats().get("success", False))
        z = np.asarray(sol["x"]).ravel()
        return (z[:N * nu] * self._scale).reshape(N, nu), ok

    def step(self, measurement: np.ndarray) -> np.ndarray:
        """First move of the plan for each run (n_runs, n_forces), N."""
        m = np.atleast_2d(measurement)
        out = np.zeros((m.shape[0], self._nu))
        for r in range(m.shape[0]):
            x0, rail = self._state_of(r, m[r])
            prev = self._plans.get(r)
            warm = None
            if prev is not None:
                shifted = np.vstack([prev[1:], prev[-1:]]) / self._scale.reshape(self._N, -1)
                warm = np.r_[shifted.ravel(), np.zeros(self._N)]
            t0 = time.perf_counter()
            try:
                plan, ok = self.solve(x0, warm, rail)
            except RuntimeError:
                plan, ok = None, False
            self.solve_times_s.append(time.perf_counter() - t0)
            if not ok or plan is None or not np.all(np.isfinite(plan)):
                self.failures += 1
                plan = np.vstack([prev[1:], np.zeros((1, self._nu))]) if prev is not None \
                    else np.zeros((self._N, self._nu))
            self._plans[r] = plan
            out[r] = np.clip(plan[0], -self.actuator.force_limit_N, self.actuator.force_limit_N)
            self._applied[r] = out[r].copy()
        return out

    def _state_of(self, run: int, measurement: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(state, rail offsets) from the measurement: the measurement itself (full state),
        or the estimator's answer."""
        if self.estimator is None:
            return measurement, None
        f_prev = self._applied.get(run, np.zeros(self._nu))
        x, w = self.estimator.update(run, measurement, f_prev)
        return x, (w if self.use_disturbance else None)

    def timing(self) -> dict[str, float]:
        """Per-step solve time statistics, s (median, p99, max) and the failure count."""
        t = np.asarray(self.solve_times_s)
        if t.size == 0:
            return {"median_s": float("nan"), "p99_s": float("nan"), "max_s": float("nan"),
                    "failures": self.failures}
        return {"median_s": float(np.median(t)), "p99_s": float(np.percentile(t, 99)),
                "max_s": float(t.max()), "failures": self.failures}


def default_weights(outputs: Sequence[str] = ("acc_floor_x_m_s2", "acc_floor_y_m_s2", "x_m",
                                              "y_m")) -> dict[str, float]:
    """Weights that make 0.01 m/s^2 of floor acceleration cost as much as 1 mm of displacement."""
    return {n: (1e4 if n.startswith("acc") else 1e6) for n in outputs}
