"""Linear MPC of the active shoe: a condensed QP solved by DAQP (its own interface, the
workspace set up once) or through CasADi's conic interface.

Prediction model: the plant with the actuator's current loop, discretised exactly (ZOH) at
the controller's sample time; with ``wd_*`` outputs weighted (a comfort cost), the ride
metric's Wd filter appended as states (:mod:`elevdesign.control.comfort`), which the
controller runs itself on its estimate of the floor acceleration. Stage cost
``sum_j w_j y_j^2 + r |u|^2`` on weighted outputs ``y = C x + D u`` (floor accelerations, car
displacements ...), terminal cost ``x' P x`` with ``P`` the discrete algebraic Riccati
solution of the same stage cost, so that with no active constraint the first move *is* the
infinite-horizon LQR move. Hard force limits; soft stroke limits ``|delta_i| <= limit + s_k``
with slacks ``s_k >= 0`` and an exact (L1) penalty plus a tiny quadratic term, so the QP is
always feasible.

The QP's matrices are built once; each step only its linear term and constraint bounds
change (parameters: the state). Each step first tries the QP's unconstrained minimiser (one
product with the pre-inverted Hessian): when it keeps every force and stroke constraint it
*is* the optimum of the convex QP, and the solver is not called (on a ride, most steps).
Decision variables are forces scaled by the force limit.
A solver failure never crashes the loop: the step falls back to the previous plan's next
move (or zero force), and is counted.

Measurements: either the full state of the prediction model (``measurement_names`` are
its state names; the closed-loop simulator supplies states by name), or the car's sensors
through a :class:`~elevdesign.control.estimator.DisturbanceKalmanFilter`, whose estimated rail
offsets the prediction then holds over the horizon.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import casadi as ca
import daqp
import numpy as np
import scipy.linalg

from ..errors import ModelError
from ..model.actuator import ActuatorModel, actuated_plant
from ..model.plant import Plant
from ..model.signals import signal
from ..native_output import silenced_native_stdout
from ..problem.choices import QP_SOLVERS
from ..problem.specs import MPCSpec
from ..solver_stats import SolverStats
from .comfort import weighted_model
from .kinematic_rails import KinematicRailPreview
from .mpc_sparse import SparseMPCQP
from .rail_map import MappedRails
from .rail_preview import RailPreview, top_rail_sources
from .riccati import solve_dare

__all__ = ["MPCController", "lqr_gain", "merged_timing"]


def lqr_gain(Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray, S: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """``(K, P)`` of the infinite-horizon discrete LQR with cross term (u = -K x).

    Parameters
    ----------
    Ad : numpy.ndarray
        Discrete state matrix.
    Bd : numpy.ndarray
        Discrete input matrix.
    Q : numpy.ndarray
        State weight.
    R : numpy.ndarray
        Input weight (positive definite).
    S : numpy.ndarray
        State-input cross weight.
    """
    P = solve_dare(Ad, Bd, Q, R, S, what="the LQR gain")
    K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad + S.T)
    return K, P


@dataclass
class MPCController:
    """Condensed linear MPC behind the :class:`~elevdesign.control.open_loop.Controller` interface.

    Parameters
    ----------
    plant : Plant
        Passive plant whose force inputs are the actuator's locations (the prediction
        model: usually the car at the nominal load).
    actuator : ActuatorModel
        Force limit (hard constraint) and lag (part of the prediction model).
    output_weights : mapping of str to float
        ``w_j`` per output name (SI units; weight per unit^2).
    settings : MPCSpec
        Horizon, prediction step, force weight, stroke penalty and checks, force-rate limit
        and QP solver: the problem's ``[control.mpc]`` (its defaults are the only ones; see
        :class:`~elevdesign.problem.specs.MPCSpec` for each field). ``hpipm`` solves the same
        QP in sparse form (:mod:`elevdesign.control.mpc_sparse`; no force-rate limit there).
        The stroke limit is imposed at ``stroke_check_steps`` evenly spaced prediction steps
        (the last included), each carrying the penalty of ``horizon / stroke_check_steps``
        steps: the stroke moves with the car's ~1 Hz modes, so a few checks lose little.
    sample_time_s : float
        Controller period, s (the problem's ``actuator.sample_time_s``).
    stroke_limit_m : float
        Soft limit on every shoe's ``|delta|``, m (``actuator.stroke_limit_m``).
    estimator : DisturbanceKalmanFilter, optional
        Estimate state and rail offsets from the car's sensors (default: read the full
        state, no rail knowledge).
    use_disturbance : bool
        With an estimator: predict with the estimated rail offsets held over the horizon
        (False: the no-disturbance-model variant, for comparison).
    preview_delay_s : float, optional
        With an estimator: the bottom shoes (2, 4) meet what the top shoes (1, 3) on the same
        rail met this long ago (``(a + b) / v`` on a run at speed ``v``): their rail over the
        horizon is their own estimate now plus the change the top shoes' estimate went through
        over the matching stretch (preview). None: hold every estimate.
    rail_preview : RailPreview, KinematicRailPreview or MappedRails, optional
        With an estimator: the rail every shoe is expected to meet over the next ``L + 1``
        samples (``rail_names``, ``span``, ``decay``, ``start()``, ``rails_ahead()``): from a
        persistent-rail filter and a fixed-lag smoother of the top shoes' rail
        (:mod:`elevdesign.control.rail_preview`) or from each shoe's sensors and the roller's
        equation (:mod:`elevdesign.control.kinematic_rails`); the feedback keeps
        ``estimator``. The horizon takes its first ``N`` rows; the rest, and the walk's decay
        past its last row, enter as the exact linear term ``2 s_N' x_N`` of the infinite-horizon
        cost to go (``s_N = sum_j (A - B K)'^(j+1) P B_w w(N + j)``), so that with no constraint
        active the first move *is* the infinite-horizon LQ preview law (Tomizuka), whatever
        the horizon (tested). Needs the prediction step equal to the sample time. A preview
        with ``known_rails = True`` (a rail map, :class:`~elevdesign.control.rail_map.
        MappedRails`) also hands its row 0 to ``estimator`` at the next step, as the rail
        held over that sample (a known input of the filter's prediction). Stepping one run at
        a time, the MPC keeps a preview state per run with its index as ``state["run"]`` (a
        preview holding every run's rails, a map or the truth, reads that run's).
    vectorised : bool
        Step every run of a batch at once where the plan is unconstrained (default True; no
        force-rate limit, dense solver): the same forces as one run at a time (tested to
        1e-12). The solve-time statistics are then those of the batch's first run, solved
        alone at every step as one car's controller would be, plus every QP solve.
    """

    plant: Plant
    actuator: ActuatorModel
    output_weights: Mapping[str, float]
    settings: MPCSpec
    sample_time_s: float
    stroke_limit_m: float
    estimator: object | None = None
    use_disturbance: bool = True
    preview_delay_s: float | None = None
    rail_preview: RailPreview | KinematicRailPreview | MappedRails | None = None
    vectorised: bool = True
    solve_times_s: list[float] = field(default_factory=list, init=False, repr=False)
    failures: int = field(default=0, init=False)
    #: steps of every run since the last reset (a batch of R runs: R per call)
    run_steps: int = field(default=0, init=False)
    unconstrained_steps: int = field(default=0, init=False)
    #: largest force of any unconstrained plan (whole horizon) since reset_statistics, N: when
    #: every step was unconstrained, any force limit at or above it gives the same run
    max_unconstrained_force_N: float = field(default=0.0, init=False)
    setup_time_s: float = field(default=0.0, init=False)
    #: QP conditioning: stroke rows in mm, stroke slack in units of 10 um
    _STROKE_ROW_SCALE: ClassVar[float] = 1e3
    _SLACK_UNIT_M: ClassVar[float] = 1e-5

    @property
    def horizon(self) -> int:
        """Prediction steps."""
        return self.settings.horizon

    @property
    def force_weight(self) -> float:
        """Weight of each motor force squared, 1/N^2."""
        return self.settings.force_weight

    @property
    def stroke_penalty(self) -> float:
        """L1 penalty per metre of stroke excess per prediction step, 1/m."""
        return self.settings.stroke_penalty

    @property
    def stroke_check_steps(self) -> int:
        """Prediction steps at which the soft stroke limit is imposed."""
        return self.settings.stroke_check_steps

    @property
    def force_rate_limit_N_s(self) -> float:
        """Hard limit on the force rate, N/s (``inf``: none)."""
        return self.settings.force_rate_limit_N_s or float("inf")

    @property
    def solver(self) -> str:
        """The QP solver."""
        return self.settings.solver

    @property
    def prediction_step_s(self) -> float | None:
        """Step of the prediction model, s (None: the sample time)."""
        return self.settings.prediction_step_s or None

    @property
    def solver_stats(self) -> SolverStats:
        """All per-step solves so far as one :class:`~elevdesign.solver_stats.SolverStats`
        (success: no step failed; time: their sum)."""
        return SolverStats(solver=self.solver, status=f"{self.failures} of "
                           f"{self.run_steps} steps failed", success=self.failures == 0,
                           iterations=None, solve_time_s=float(np.sum(self.solve_times_s)))

    def __post_init__(self) -> None:
        t_setup = time.perf_counter()
        if self.solver not in QP_SOLVERS:
            raise ModelError(f"QP solver {self.solver!r}: choose one of {QP_SOLVERS}")
        if self.horizon < 1 or not 1 <= self.stroke_check_steps <= self.horizon:
            raise ModelError(f"horizon {self.horizon!r} and stroke_check_steps "
                             f"{self.stroke_check_steps!r}: need 1 <= checks <= horizon")
        if self.preview_delay_s is not None and (self.estimator is None
                                                 or not self.use_disturbance):
            raise ModelError("preview needs the estimator with its disturbance model")
        if self.rail_preview is not None and (self.estimator is None
                                              or self.preview_delay_s is not None):
            raise ModelError("rail_preview needs the estimator (for the feedback) and replaces "
                             "preview_delay_s: give one of them")
        model = actuated_plant(self.plant, self.actuator)
        f_idx, r_idx = model.force_input_indices, model.rail_input_indices
        self.force_names = tuple(model.input_names[k] for k in f_idx)
        self._force_columns = f_idx
        self._rail_names = tuple(model.input_names[k] for k in r_idx)
        self.measurement_names = (model.state_names if self.estimator is None
                                  else tuple(self.estimator.sensors))
        step = self.prediction_step_s or self.sample_time_s
        if step < self.sample_time_s * (1 - 1e-9):
            raise ModelError(f"prediction_step_s {step!r} is shorter than the sample time")
        self._step = step
        names = list(self.output_weights)
        wm = weighted_model(model, step, names)
        if wm.channels and abs(step - self.sample_time_s) > 1e-9 * self.sample_time_s:
            raise ModelError(f"a Wd-weighted (comfort) cost needs the prediction step equal to "
                             f"the sample time (the filter runs at the controller's rate); got "
                             f"prediction_step_s = {step!r} s, sample time "
                             f"{self.sample_time_s!r} s: set prediction_step_s = 0")
        self._weighted = wm
        A, B, Bw = wm.A, wm.B[:, f_idx], wm.B[:, r_idx]
        self._A, self._B = A, B
        nu, nw, n, N = f_idx.size, r_idx.size, A.shape[0], self.horizon
        Q, S, R = wm.quadratic_cost(self.output_weights, self.force_weight)
        K, P = lqr_gain(A, B, Q, R, S)
        self._Q, self._S, self._R, self._P = Q, S, R, P
        self.lqr_K = K
        self.lqr_state_names = wm.state_names
        # condensed prediction X = Psi x0 + Omega U + OmegaW Wseq, X = [x_0; ...; x_N]
        Psi = np.zeros(((N + 1) * n, n))
        Omega = np.zeros(((N + 1) * n, N * nu))
        OmegaW = np.zeros(((N + 1) * n, N * nw))
        Ak = np.eye(n)
        powers = []
        for k in range(N + 1):
            Psi[k * n:(k + 1) * n] = Ak
            powers.append(Ak)
            Ak = A @ Ak
        for k in range(1, N + 1):
            for j in range(k):
                Omega[k * n:(k + 1) * n, j * nu:(j + 1) * nu] = powers[k - 1 - j] @ B
                OmegaW[k * n:(k + 1) * n, j * nw:(j + 1) * nw] = powers[k - 1 - j] @ Bw
        Qbar = scipy.linalg.block_diag(*([Q] * N + [P]))
        Sbar = np.zeros(((N + 1) * n, N * nu))
        for k in range(N):
            Sbar[k * n:(k + 1) * n, k * nu:(k + 1) * nu] = S
        Rbar = scipy.linalg.block_diag(*([R] * N))
        scale = np.tile(np.full(nu, self.actuator.force_limit_N
                                if np.isfinite(self.actuator.force_limit_N) else 1e3), N)
        Hu = 2 * (Omega.T @ Qbar @ Omega + Omega.T @ Sbar + Sbar.T @ Omega + Rbar)
        Gu = 2 * (Omega.T @ Qbar @ Psi + Sbar.T @ Psi)            # g_u = Gu x0
        Gw = 2 * (Omega.T @ Qbar @ OmegaW + Sbar.T @ OmegaW)      # + Gw Wseq
        Hu = scale[:, None] * Hu * scale[None, :]
        self._Gu, self._Gw = scale[:, None] * Gu, scale[:, None] * Gw
        self._hold = np.kron(np.ones((N, 1)), np.eye(nw))        # rail held: Wseq = hold w
        # soft stroke constraints |C_d x_k| <= limit + s_c at the check steps (slack in 10 um)
        checks = np.unique(np.round(np.linspace(N / self.stroke_check_steps, N,
                                                self.stroke_check_steps)).astype(int))
        Cd, _ = wm.rows([f"delta_{ax}{i}_m" for ax in "xy" for i in range(1, 5)])
        nd, nc = Cd.shape[0], checks.size
        self._Cd = Cd
        self._Au = np.vstack([Cd @ Omega[k * n:(k + 1) * n] * scale[None, :] for k in checks])
        self._Ax = np.vstack([Cd @ Psi[k * n:(k + 1) * n] for k in checks])
        self._Aw = np.vstack([Cd @ OmegaW[k * n:(k + 1) * n] for k in checks])
        row = self._STROKE_ROW_SCALE
        slack_map = np.kron(np.eye(nc), np.ones((nd, 1))) * self._SLACK_UNIT_M * row
        zeros_s = np.zeros((0, nc))
        blocks = [np.hstack([self._Au * row, -slack_map]), np.hstack([-self._Au * row, -slack_map])]
        rate = self.force_rate_limit_N_s
        if np.isfinite(rate):          # |u_j - u_{j-1}| <= rate * step, u_{-1}: last applied
            Dd = np.eye(N * nu) - np.eye(N * nu, k=-nu)
            Dd = Dd * scale[None, :]
            blocks += [np.hstack([Dd, np.zeros((N * nu, nc))]),
                       np.hstack([-Dd, np.zeros((N * nu, nc))])]
        A_qp = np.vstack(blocks) if blocks else zeros_s
        nz = N * nu + nc
        H = np.zeros((nz, nz))
        H[:N * nu, :N * nu] = Hu
        H[N * nu:, N * nu:] = 1e-6 * np.abs(Hu).max() * np.eye(nc)
        self._H = 0.5 * (H + H.T)
        factor = scipy.linalg.cho_factor(self._H[:N * nu, :N * nu])     # refuses a non-PD H
        self._hu_inverse = scipy.linalg.cho_solve(factor, np.eye(N * nu))
        self._g_slack = np.full(nc, self.stroke_penalty * N / nc * self._SLACK_UNIT_M)
        self._A_qp = A_qp
        # the unconstrained minimiser and the strokes it predicts, as maps of the state and
        # the rails (one product per step): zu = -Hu^-1 (Gu x0 + Gw W), strokes Au zu + dx
        kx, kw = -self._hu_inverse @ self._Gu, -self._hu_inverse @ self._Gw
        self._free_x = np.vstack([kx, self._Au @ kx + self._Ax])
        self._free_w = np.vstack([kw, self._Au @ kw + self._Aw])
        self._free_held = self._free_w @ self._hold
        self._nu, self._nw, self._N, self._nd, self._nc = nu, nw, N, nd, nc
        self._scale = scale
        self._lbx = np.r_[-np.ones(N * nu), np.zeros(nc)]
        self._ubx = np.r_[np.ones(N * nu), np.full(nc, np.inf)]
        opts: dict = {"error_on_fail": False}
        # the conic solver of the CasADi function (DAQP also behind "daqp" and "hpipm")
        dense_solver = self.solver.removesuffix("_casadi")
        if self.solver == "hpipm":
            dense_solver = "daqp"
        if dense_solver == "qpoases":
            opts["printLevel"] = "none"
        elif dense_solver == "osqp":
            opts["osqp"] = {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9,
                            "max_iter": 20000, "polish": True,
                            "eps_prim_inf": 1e-15, "eps_dual_inf": 1e-15}
            opts["warm_start_primal"] = True
        with silenced_native_stdout():          # qpOASES's banner (printLevel comes later)
            self._qp = ca.conic("mpc", dense_solver, {"h": ca.DM(self._H).sparsity(),
                                                      "a": ca.DM(A_qp).sparsity()}, opts)
        self._lba = -np.inf * np.ones(A_qp.shape[0])
        # H, A and the simple bounds are constants of one CasADi function: only the vectors
        # that change (g, uba, warm start) cross from numpy at each step
        g_sym, uba_sym, warm_sym = (ca.MX.sym(k, m) for k, m in
                                    (("g", nz), ("uba", A_qp.shape[0]), ("warm", nz)))
        sol = self._qp(h=ca.DM(self._H), a=ca.DM(A_qp), g=g_sym, lba=ca.DM(self._lba),
                       uba=uba_sym, lbx=ca.DM(self._lbx), ubx=ca.DM(self._ubx), x0=warm_sym)
        self._qp_fn = ca.Function("mpc_step", [g_sym, uba_sym, warm_sym], [sol["x"]])
        if dense_solver == "qpoases":
            # qpOASES prints its banner when its first memory is made (the first call), before
            # printLevel applies: make that memory now, silenced (the result is discarded)
            with silenced_native_stdout():
                self._qp_fn(np.zeros(nz), np.zeros(A_qp.shape[0]), np.zeros(nz))
        self._zero_warm = np.zeros(nz)
        # "daqp": DAQP's own interface, its workspace (H factorised) set up once; each step
        # updates the linear term and the stroke bounds only (simple bounds first; 1e30 is
        # DAQP's infinity)
        self._daqp = None
        if self.solver == "daqp":
            self._daqp_upper_x = np.minimum(self._ubx, 1e30)
            self._daqp = daqp.Model()
            self._daqp.setup(self._H, np.zeros(nz), A_qp,
                             np.r_[self._daqp_upper_x, np.full(A_qp.shape[0], 1e30)],
                             np.r_[self._lbx, np.full(A_qp.shape[0], -1e30)])
        self._sparse = None
        if self.solver == "hpipm":       # the same QP in sparse form (module mpc_sparse)
            if np.isfinite(self.force_rate_limit_N_s):
                raise ModelError("the force-rate limit couples stages: not available with "
                                 "hpipm (use daqp, qpoases or osqp)")
            self._sparse = SparseMPCQP(A, B, Bw, Q, S, R, P, Cd, checks, N,
                                       self.actuator.force_limit_N, self.stroke_limit_m,
                                       float(self._g_slack[0]), self._SLACK_UNIT_M,
                                       wm.state_names)
        self._preview_maps = None
        if self.rail_preview is not None:
            self._preview_maps = self._rail_preview_maps(A, B, Bw, K, P, Omega[N * n:], scale)
        #: a rail map's rails ahead through the unconstrained plan, every sample of every run
        #: (computed at the first batch step: MappedRails.through)
        self._map_free: np.ndarray | None = None
        self._preview_map = top_rail_sources(self._rail_names) if self.preview_delay_s is not None else None
        if self._preview_map is not None:    # (lag, lag of each prediction step 1..N-1, ...)
            lag = int(round(self.preview_delay_s / self.sample_time_s))
            backs = np.array([max(int(round((self.preview_delay_s - j * self._step)
                                            / self.sample_time_s)), 0) for j in range(1, N)])
            take = self._preview_map >= 0
            self._preview_lags = (lag, backs, take, self._preview_map[take])
        self.reset_statistics()
        self.reset()
        self.setup_time_s = time.perf_counter() - t_setup

    def _rail_preview_maps(self, A: np.ndarray, B: np.ndarray, Bw: np.ndarray, K: np.ndarray,
                           P: np.ndarray, omega_N: np.ndarray, scale: np.ndarray
                           ) -> dict[str, Any]:
        """The rails ahead ``W`` ((L + 1) x n_rails, flattened) as the QP's linear term and
        as the unconstrained plan and strokes: ``g_u += Mg W``, ``v += Mv W``; ``s_N = Ms W``."""
        prev, N, nw = self.rail_preview, self.horizon, Bw.shape[1]
        if abs(self._step - self.sample_time_s) > 1e-9 * self.sample_time_s:
            raise ModelError("rail_preview needs the prediction step equal to the sample time "
                             f"(prediction_step_s = 0); got {self._step!r} s")
        if tuple(prev.rail_names) != self._rail_names:
            raise ModelError(f"rail_preview's rails {prev.rail_names} are not the MPC's "
                             f"{self._rail_names}")
        span = prev.span
        if span <= N:
            raise ModelError(f"rail preview of {span} samples is not longer than the horizon "
                             f"({N} steps): shorten the horizon or use the held rails")
        acl_t = (A - B @ K).T
        n = A.shape[0]
        # s_N = sum_{m < span - N} (Acl')^(m+1) P Bw W[N + m]  +  tail on W[span - 1]
        Ms = np.zeros((n, span * nw))
        T = acl_t @ (P @ Bw)
        for m in range(span - N):
            Ms[:, (N + m) * nw:(N + m + 1) * nw] = T
            T = acl_t @ T
        a = prev.decay                     # past the last row the rails decay by a per sample
        tail = np.linalg.matrix_power(acl_t, span - N) @ np.linalg.solve(
            np.eye(n) - a * acl_t, a * acl_t @ (P @ Bw))
        Ms[:, (span - 1) * nw:] += tail
        Gs = 2 * scale[:, None] * omega_N.T                # g_u += Gs s_N (x_N's linear term)
        Mg = Gs @ Ms
        Mg[:, :N * nw] += self._Gw
        kw = -self._hu_inverse @ Mg
        Mv = np.vstack([kw, self._Au @ kw])
        Mv[kw.shape[0]:, :N * nw] += self._Aw
        return {"Mg": Mg, "Mv": Mv, "Ms": Ms, "span": span}

    def reset(self) -> None:
        """Forget warm starts, the previous plans, the filters' states: a new batch of runs
        starts. The solve statistics (:meth:`timing`) carry on over every run since the
        controller was made or :meth:`reset_statistics` was called: a study that runs one
        controller over several loads (one batch each) reports all of them."""
        self._plans: dict[int, np.ndarray] = {}
        self._wd_states: dict[int, np.ndarray] = {}
        self._applied: dict[int, np.ndarray] = {}
        self._rail_history: dict[int, dict[str, Any]] = {}
        self._batch: dict[str, Any] | None = None
        if self.estimator is not None:
            self.estimator.reset()

    def reset_statistics(self) -> None:
        """Forget the solve times, step and failure counts and the largest unconstrained
        force."""
        self.solve_times_s = []
        self.run_steps = 0
        self.failures = 0
        self.unconstrained_steps = 0
        self.max_unconstrained_force_N = 0.0

    def qp_data(self, x0: np.ndarray, rail_m: np.ndarray | None = None,
                last_force_N: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The QP at state ``x0``: ``min 1/2 z'Hz + g'z, lba <= A z <= uba, lbx <= z <= ubx``
        (``z``: forces / limit, then stroke slacks), as arrays (see :meth:`solve`).

        Parameters
        ----------
        x0 : numpy.ndarray
            State of the prediction model now.
        rail_m : numpy.ndarray, optional
            Rail inputs over the horizon: (n_rails,) held, or (N, n_rails) per prediction step,
            m (default 0); with ``rail_preview``, also its rails ahead ((L + 1, n_rails): the
            horizon's rows and the terminal term).
        last_force_N : numpy.ndarray, optional
            The force applied at the previous sample, N (for the rate limit; default 0).
        """
        N, nu = self._N, self._nu
        gu = self._Gu @ x0
        dx = self._Ax @ x0
        if rail_m is not None:
            rail_m = np.asarray(rail_m, float)
            if self._is_preview(rail_m):          # the rails ahead of a rail preview
                gu = gu + self._preview_maps["Mg"] @ rail_m.ravel()
                dx = dx + self._Aw @ rail_m[:N].ravel()
            else:
                seq = self._hold @ rail_m if rail_m.ndim == 1 else rail_m.ravel()
                gu = gu + self._Gw @ seq
                dx = dx + self._Aw @ seq
        lim, row = self.stroke_limit_m, self._STROKE_ROW_SCALE
        uba = [row * (lim - dx), row * (lim + dx)]
        if np.isfinite(self.force_rate_limit_N_s):
            step_max = self.force_rate_limit_N_s * np.r_[self.sample_time_s,
                                                         np.full(N - 1, self._step)]
            room = np.repeat(step_max, nu) / self._scale
            first = np.zeros(N * nu)
            if last_force_N is not None:
                first[:nu] = np.asarray(last_force_N) / self._scale[:nu]
            uba += [room + first, room - first]
        return {"h": self._H, "g": np.concatenate([gu, self._g_slack]), "a": self._A_qp,
                "lba": self._lba, "uba": np.concatenate(uba), "lbx": self._lbx,
                "ubx": self._ubx}

    def first_move_gains(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The first move with no constraint active, as gains: ``f = -(Kx x + Kw w + Kxw xw)``
        with ``x`` the plant state, ``w`` the rail offsets held over the horizon and ``xw``
        the controller's Wd filter states (empty without a Wd cost); N per unit.

        Returns
        -------
        tuple of numpy.ndarray
            ``(Kx, Kw, Kxw)``.
        """
        nu, n = self._nu, self._weighted.n_plant
        first = self._hu_inverse[:nu]
        scale = self._scale[:nu, None]
        k_all = scale * (first @ self._Gu)
        return k_all[:, :n], scale * (first @ self._Gw @ self._hold), k_all[:, n:]

    def forces_of(self, z: np.ndarray) -> np.ndarray:
        """The force plan (N, n_forces), N, in a QP solution ``z``.

        Parameters
        ----------
        z : numpy.ndarray
            A solution of the QP of :meth:`qp_data`.
        """
        return (np.asarray(z).ravel()[:self._N * self._nu] * self._scale).reshape(self._N, -1)

    def solve(self, x0: np.ndarray, warm: np.ndarray | None = None,
              rail_m: np.ndarray | None = None, last_force_N: np.ndarray | None = None,
              rail_free: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """The QP at state ``x0``: (plan of forces (N, n_forces) in N, success).

        ``rail_m``: rail inputs over the horizon, (n_rails,) held or (N, n_rails) per
        prediction step (default 0). ``last_force_N``: the force applied before (for the
        rate limit; default 0).

        Parameters
        ----------
        x0 : numpy.ndarray
            State of the prediction model now.
        warm : numpy.ndarray, optional
            Warm start of the QP (scaled forces then slacks; default zero).
        rail_m : numpy.ndarray, optional
            Rail inputs over the horizon: (n_rails,) held, or (N, n_rails) per prediction step,
            m (default 0).
        last_force_N : numpy.ndarray, optional
            The force applied at the previous sample, N (for the rate limit; default 0).
        rail_free : numpy.ndarray, optional
            What ``rail_m`` adds to the unconstrained plan and strokes, if already known
            (a rail map's precomputed feedforward); ``rail_m`` still sets the QP.
        """
        if self._sparse is not None:
            seq = None
            if rail_m is not None:
                rail_m = np.asarray(rail_m, float)
                if self._is_preview(rail_m):
                    raise ModelError("rail_preview's terminal term is not in the sparse QP "
                                     "(hpipm): use daqp")
                seq = np.tile(rail_m, (self._N, 1)) if rail_m.ndim == 1 else rail_m
            return self._sparse.solve(x0, seq)
        # the unconstrained minimiser, when it keeps every constraint, is the QP's optimum
        # (convex QP; the stroke slacks cost > 0 and are zero there): one pre-factored map
        if np.isfinite(self.force_rate_limit_N_s):
            d = self.qp_data(x0, rail_m, last_force_N)
            zu = -(self._hu_inverse @ d["g"][:self._N * self._nu])
            free = np.abs(zu).max() <= 1.0 and bool(np.all(self._A_qp[:, :zu.size] @ zu
                                                           <= d["uba"]))
        else:
            v = self._free_x @ x0
            if rail_free is not None:
                v = v + rail_free
            elif rail_m is not None:
                rail_m = np.asarray(rail_m, float)
                v = v + self._free_rail_map(rail_m) @ rail_m.ravel()
            nz = self._N * self._nu
            zu = v[:nz]
            free = np.abs(zu).max() <= 1.0 and np.abs(v[nz:]).max() <= self.stroke_limit_m
            d = None
        if free:
            self.unconstrained_steps += 1
            plan = self.forces_of(zu)
            self.max_unconstrained_force_N = max(self.max_unconstrained_force_N,
                                                 float(np.abs(plan).max()))
            return plan, True
        if d is None:
            d = self.qp_data(x0, rail_m, last_force_N)
        if self._daqp is not None:
            self._daqp.update(f=d["g"], bupper=np.r_[self._daqp_upper_x,
                                                     np.minimum(d["uba"], 1e30)])
            z, _fval, exitflag, _info = self._daqp.solve()
            return self.forces_of(z), bool(exitflag > 0)
        z = self._qp_fn(d["g"], d["uba"], self._zero_warm if warm is None else warm)
        ok = bool(self._qp_fn.stats().get("success", False))
        return self.forces_of(z), ok

    def _free_rail_map(self, rail_m: np.ndarray) -> np.ndarray:
        """What one run's rails (flattened) add to the unconstrained plan and strokes: held
        (n_rails,), per prediction step (N, n_rails), or a rail preview's rails ahead."""
        if rail_m.ndim == 1:
            return self._free_held
        return self._preview_maps["Mv"] if self._is_preview(rail_m) else self._free_w

    def _is_preview(self, rail_m: np.ndarray) -> bool:
        """Whether ``rail_m`` is a rail preview's rails ahead (more rows than the horizon)."""
        if rail_m.ndim == 2 and rail_m.shape[0] > self._N:
            if self._preview_maps is None or rail_m.shape[0] != self._preview_maps["span"]:
                raise ModelError(f"rails over {rail_m.shape[0]} steps for a horizon of "
                                 f"{self._N} (only a rail_preview's span is allowed)")
            return True
        return False

    def step(self, measurement: np.ndarray) -> np.ndarray:
        """First move of the plan for each run (n_runs, n_forces), N.

        Parameters
        ----------
        measurement : numpy.ndarray
            Measurements of every run, (n_runs, n_measurements), in the order of
            ``measurement_names``.
        """
        m = np.atleast_2d(measurement)
        self.run_steps += m.shape[0]
        if self.vectorised and m.shape[0] > 1 and self._sparse is None and \
                not np.isfinite(self.force_rate_limit_N_s) and (
                    self.estimator is None or hasattr(self.estimator, "next_estimate")):
            return self._step_batch(m)
        out = np.zeros((m.shape[0], self._nu))
        wm = self._weighted
        for r in range(m.shape[0]):
            x_plant, rail = self._state_of(r, m[r])
            xw = self._wd_states.get(r)
            if xw is None:
                xw = np.zeros(wm.n_states - wm.n_plant)
            x0 = np.concatenate([x_plant, xw])
            prev = self._plans.get(r)
            warm = None
            if prev is not None and self._daqp is None and self._sparse is None:
                shifted = np.vstack([prev[1:], prev[-1:]]) / self._scale.reshape(self._N, -1)
                warm = np.concatenate([shifted.ravel(), np.zeros(self._nc)])
            plan = self._timed_plan(x0, warm, rail, self._applied.get(r), prev)
            self._plans[r] = plan
            out[r] = np.clip(plan[0], -self.actuator.force_limit_N, self.actuator.force_limit_N)
            self._applied[r] = out[r].copy()
            if wm.channels:         # the controller's own Wd filter, fed its acceleration
                u = np.zeros(wm.B.shape[1])
                u[self._force_columns] = out[r]
                self._wd_states[r] = wm.filter_step(xw, x_plant, u)
        return out

    def _timed_plan(self, x0: np.ndarray, warm: np.ndarray | None, rails: np.ndarray | None,
                    applied: np.ndarray | None, prev: np.ndarray | None,
                    rail_free: np.ndarray | None = None) -> np.ndarray:
        """One run's plan through :meth:`solve`, timed; a failed solve is counted and falls
        back to the previous plan's next moves (or zero)."""
        t0 = time.perf_counter()
        try:
            plan, ok = self.solve(x0, warm, rails, applied, rail_free)
        except RuntimeError:
            plan, ok = None, False
        self.solve_times_s.append(time.perf_counter() - t0)
        if not ok or plan is None or not np.all(np.isfinite(plan)):
            self.failures += 1
            plan = np.vstack([prev[1:], np.zeros((1, self._nu))]) if prev is not None \
                else np.zeros((self._N, self._nu))
        return plan

    def _step_batch(self, m: np.ndarray) -> np.ndarray:
        """:meth:`step` for every run at once: the estimator, the unconstrained plans and the
        Wd filters as products over the run axis; runs whose unconstrained plan breaks a
        constraint, and the first run (timed: the one-car figure), through :meth:`solve`."""
        n_runs, nu, N = m.shape[0], self._nu, self._N
        wm = self._weighted
        b = self._batch
        if b is None:
            b = self._batch = {"z": None, "applied": np.zeros((n_runs, nu)),
                               "xw": np.zeros((n_runs, wm.n_states - wm.n_plant)),
                               "plans": None, "ring": None, "count": 0}
        if b["applied"].shape[0] != n_runs:
            raise ModelError(f"MPC step: {n_runs} runs after {b['applied'].shape[0]}; "
                             "reset() between batches")
        rails = None
        if self.estimator is None:
            x_plant = m
        else:
            known = b.get("rail_prev")             # a rail map's rails (known_rails)
            z = self.estimator.next_estimate(b["z"], m, b["applied"]) if known is None \
                else self.estimator.next_estimate(b["z"], m, b["applied"], known)
            b["z"] = z
            x_plant, w = z[:, :self.estimator.n_plant], z[:, self.estimator.n_plant:]
            if self.rail_preview is not None:
                if "preview" not in b:
                    b["preview"] = self.rail_preview.start()
                rails = self.rail_preview.rails_ahead(b["preview"], m, b["applied"])
                if getattr(self.rail_preview, "known_rails", False):
                    b["rail_prev"] = rails[:, 0].copy()
            elif self.use_disturbance:
                rails = w if self._preview_map is None else self._preview_batch(b, w)
        x0 = np.hstack([x_plant, b["xw"]])
        v = x0 @ self._free_x.T
        rail_free = None
        if rails is not None and hasattr(self.rail_preview, "through"):
            # a map known before the trip: its feedforward precomputed for every sample
            if self._map_free is None:
                self._map_free = self.rail_preview.through(self._preview_maps["Mv"])
            k = b["preview"]["count"] - 1          # the sample rails_ahead just served
            rail_free = self._map_free[:n_runs, k] if k < self._map_free.shape[1] else \
                np.zeros((n_runs, self._map_free.shape[2]))
            v = v + rail_free
        elif rails is not None:
            v = v + rails.reshape(n_runs, -1) @ self._free_rail_map(rails[0]).T
        nz = N * nu
        free = (np.abs(v[:, :nz]).max(axis=1) <= 1.0) & \
            (np.abs(v[:, nz:]).max(axis=1) <= self.stroke_limit_m)
        plans = v[:, :nz].reshape(n_runs, N, nu) * self._scale.reshape(N, nu)
        rest = free.copy()
        rest[0] = False                    # the first run is solved alone below (timed)
        self.unconstrained_steps += int(rest.sum())
        if rest.any():
            self.max_unconstrained_force_N = max(self.max_unconstrained_force_N,
                                                 float(np.abs(plans[rest]).max()))
        prev = b["plans"]
        for r in np.flatnonzero(~rest):
            plans[r] = self._timed_plan(x0[r], None, None if rails is None else rails[r],
                                        b["applied"][r], None if prev is None else prev[r],
                                        None if rail_free is None else rail_free[r])
        b["plans"] = plans
        out = np.clip(plans[:, 0], -self.actuator.force_limit_N, self.actuator.force_limit_N)
        b["applied"] = out
        if wm.channels:             # the controller's own Wd filters, fed their accelerations
            n = wm.n_plant
            b["xw"] = b["xw"] @ wm.A[n:, n:].T + x_plant @ wm.A[n:, :n].T + \
                out @ wm.B[n:, self._force_columns].T
        return out

    def _preview_batch(self, b: dict[str, Any], w: np.ndarray) -> np.ndarray:
        """The rails over the horizon under preview, (n_runs, N, n_rails), for the runs whose
        rail estimates now are ``w`` (n_runs, n_rails); ``b`` holds their ring buffer of the
        last lag + 1 estimates and the samples seen (one run at a time: a batch of one)."""
        lag, backs, take, src = self._preview_lags
        if b["ring"] is None:
            b["ring"] = np.zeros((w.shape[0], lag + 1, w.shape[1]))
        ring, now = b["ring"], b["count"]          # now: samples seen before this one
        ring[:, now % (lag + 1)] = w
        b["count"] = now + 1
        seq = np.repeat(w[:, None, :], self._N, axis=1)
        # what the top shoe met as the bottom's now, and at each later prediction step
        # (beyond what the top shoes have met: the latest); an index before the first sample
        # takes the first
        base = ring[:, max(now - lag, 0) % (lag + 1)][:, src]
        rows = np.maximum(now - backs, 0) % (lag + 1)
        # the bottom shoe's own estimate now, plus the change the top shoe has met since
        seq[:, 1:, take] = w[:, None, take] + ring[:, rows][:, :, src] - base[:, None, :]
        return seq

    def _state_of(self, run: int, measurement: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(state, rail over the horizon) from the measurement: the measurement itself (full
        state, no rail knowledge), or the estimator's answer (held, or with preview)."""
        if self.estimator is None:
            return measurement, None
        f_prev = self._applied.get(run, np.zeros(self._nu))
        if self.rail_preview is not None:
            state = self._rail_history.get(run)
            if state is None:      # one run at a time: a preview that holds every run's
                state = self._rail_history[run] = self.rail_preview.start()
                state["run"] = run                 # rails (a map) reads this run's
            known = state.get("rail_prev")         # a rail map's rails (known_rails)
            x, w = self.estimator.update(run, measurement, f_prev) if known is None else \
                self.estimator.update(run, measurement, f_prev, known)
            rails = self.rail_preview.rails_ahead(state, measurement[None], f_prev[None])[0]
            if getattr(self.rail_preview, "known_rails", False):
                state["rail_prev"] = rails[0].copy()
            return x, rails
        x, w = self.estimator.update(run, measurement, f_prev)
        if not self.use_disturbance:
            return x, None
        if self._preview_map is None:
            return x, w
        history = self._rail_history.setdefault(run, {"ring": None, "count": 0})
        return x, self._preview_batch(history, w[None])[0]

    def timing(self) -> dict[str, float]:
        """Per-step solve time statistics, s (median, p99, max, over the timed steps: every
        step, or with the vectorised batch step each batch's first run's and every QP's),
        setup time, run-steps and failures, over every run since the controller was made (or
        :meth:`reset_statistics`)."""
        t = np.asarray(self.solve_times_s)
        stats = {"setup_s": self.setup_time_s, "steps": self.run_steps,
                 "timed_steps": int(t.size), "failures": self.failures,
                 "unconstrained_steps": self.unconstrained_steps,
                 "max_unconstrained_force_N": self.max_unconstrained_force_N}
        if t.size == 0:
            return stats | {"median_s": float("nan"), "p99_s": float("nan"),
                            "max_s": float("nan")}
        return stats | {"median_s": float(np.median(t)), "p99_s": float(np.percentile(t, 99)),
                        "max_s": float(t.max())}


def merged_timing(controllers: Sequence[MPCController]) -> dict[str, float]:
    """One :meth:`MPCController.timing` of several controllers run in turn (one per load,
    each designed for its load): counts summed, the largest unconstrained force, the median,
    p99 and max of every timed step pooled, the mean setup time.

    Parameters
    ----------
    controllers : sequence of MPCController
        The controllers, after their runs.
    """
    if not controllers:
        raise ModelError("merged_timing: no controller")
    pooled = MPCController.timing(controllers[0])
    times = np.concatenate([np.asarray(c.solve_times_s, float) for c in controllers])
    rows = [c.timing() for c in controllers]
    pooled.update(setup_s=float(np.mean([r["setup_s"] for r in rows])),
                  max_unconstrained_force_N=float(max(r["max_unconstrained_force_N"]
                                                      for r in rows)),
                  **{k: int(sum(r[k] for r in rows)) for k in
                     ("steps", "timed_steps", "failures", "unconstrained_steps")})
    if times.size:
        pooled.update(median_s=float(np.median(times)), p99_s=float(np.percentile(times, 99)),
                      max_s=float(times.max()))
    return pooled


def default_weights(outputs: Sequence[str] = ("acc_floor_x_m_s2", "acc_floor_y_m_s2", "x_m",
                                              "y_m")) -> dict[str, float]:
    """This project's default weights (docs/ACTIVE_SHOE.md): 1 mm of car displacement costs
    as much as 0.32 m/s^2 of floor acceleration (``w_acc = 1e3 s^4/m^2``, ``w_x = 1e8 /m^2``).

    The guide clearance is what a large pulse threatens; an acceleration-heavy cost lets the
    displacement grow (on the far-shoe pulse even the clairvoyant optimum of the 1e4/1e6
    weighting cuts the peak by only 6 %, against 67 % with these).
    """
    return {n: (1e3 if signal(n).unit == "m_s2" else 1e8) for n in outputs}
