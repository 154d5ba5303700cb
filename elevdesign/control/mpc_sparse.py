"""The MPC's QP in sparse (multiple-shooting) form, for HPIPM's Riccati-based interior point.

The same problem as the condensed QP of :class:`~elevdesign.control.mpc.MPCController` -- same
prediction model, stage and terminal cost, force bounds, soft stroke limits at the same check
steps with the same exact penalty -- but with the predicted states as variables, laid out the
way CasADi's HPIPM interface needs: stage ``k`` holds ``[x_k, u_k]`` (``u_k`` = forces / limit
and, at a check step, the stroke slack); its rows are the dynamics
``A x_k + B u_k - x_{k+1} = -B_w w_k`` followed by its stroke rows. A last stage
``x_{N+1} = x_N`` without inputs carries the terminal cost, so that the slack of ``x_N`` can be
an input of stage ``N`` (the interface needs the last stage to have no inputs; with an input
there its structure check fails). The structure is passed explicitly (``N``, ``nx``, ``nu``,
``ng``) and the matrices sparse (a dense numpy array declares every zero structural). States
are scaled (positions and angles by 1 mm / 1 mrad, rates by 10 mm/s, motor forces by the
limit), dynamics rows by the same scales so the identity blocks stay exact; stroke rows in mm.
No force-rate limit (it couples stages).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp

from ..errors import ModelError
from ..model.signals import signal

__all__ = ["SparseMPCQP"]


def _state_scale(state_names: tuple[str, ...], force_limit: float) -> np.ndarray:
    units = [signal(s).unit for s in state_names]
    return np.array([1e-2 if u in ("m_s", "rad_s") else (force_limit if u == "N" else 1e-3)
                     for u in units])


class SparseMPCQP:
    """Build once; :meth:`solve` per step (arguments as :class:`MPCController` computes them).

    Parameters
    ----------
    A, B, Bw : numpy.ndarray
        Prediction model at the prediction step.
    Q, S, R, P : numpy.ndarray
        Stage cost ``x'Qx + 2 x'S u + u'R u`` (forces in N) and terminal cost ``x'Px``.
    Cd : numpy.ndarray
        Stroke rows (m).
    checks : sequence of int
        Prediction steps (1..N) with the soft stroke limit.
    horizon : int
        ``N``.
    force_limit : float
        N.
    stroke_limit : float
        m.
    penalty_per_slack : float
        Linear cost per slack unit (the condensed QP's).
    slack_unit_m : float
        Metres of stroke per slack unit.
    state_names : tuple of str
        For the state scaling.
    """

    def __init__(self, A, B, Bw, Q, S, R, P, Cd, checks, horizon, force_limit, stroke_limit,
                 penalty_per_slack, slack_unit_m, state_names) -> None:
        n, nf = B.shape
        N = horizon
        F = force_limit if np.isfinite(force_limit) else 1e3
        d = _state_scale(tuple(state_names), F)
        As = (1 / d)[:, None] * A * d[None, :]
        Bs = (1 / d)[:, None] * B * F
        self._Bw_s = (1 / d)[:, None] * Bw
        Qs, Ss, Rs = d[:, None] * Q * d[None, :], d[:, None] * S * F, F * R * F
        Ps = d[:, None] * P * d[None, :]
        Cds = Cd * d[None, :] * 1e3
        checks = {int(k) for k in checks}
        M = N + 1
        nu = [nf + (1 if k in checks else 0) for k in range(N)] + [1 if N in checks else 0, 0]
        nd = Cd.shape[0]
        ng = [2 * nd if k in checks else 0 for k in range(N + 1)] + [0]
        offs, col = [], 0
        for k in range(M + 1):
            offs.append(col)
            col += n + nu[k]
        nz = col
        H = sp.lil_matrix((nz, nz))
        g = np.zeros(nz)
        rows, lba, uba = [], [], []
        self._rail_rows: list[int] = []
        r = 0
        for k in range(M + 1):
            c = offs[k]
            if k < N:
                H[c:c + n, c:c + n] = 2 * Qs
                H[c:c + n, c + n:c + n + nf] = 2 * Ss
                H[c + n:c + n + nf, c:c + n] = 2 * Ss.T
                H[c + n:c + n + nf, c + n:c + n + nf] = 2 * Rs
            elif k == M:
                H[c:c + n, c:c + n] = 2 * Ps
            if k in checks:
                js = c + n + nu[k] - 1
                H[js, js] = 1e-6 * max(np.abs(Rs).max(), 1e-12)
                g[js] = penalty_per_slack
            if k < M:
                blk = sp.lil_matrix((n, nz))
                if k < N:
                    blk[:, c:c + n] = As
                    blk[:, c + n:c + n + nf] = Bs
                    self._rail_rows.append(r)
                else:
                    blk[:, c:c + n] = sp.identity(n)
                blk[:, offs[k + 1]:offs[k + 1] + n] = -sp.identity(n)
                rows.append(blk.tocsr())
                lba.append(np.zeros(n))
                uba.append(np.zeros(n))
                r += n
            if ng[k]:
                js = c + n + nu[k] - 1
                blk = sp.lil_matrix((ng[k], nz))
                blk[:nd, c:c + n] = Cds
                blk[nd:, c:c + n] = -Cds
                blk[:, js] = -slack_unit_m * 1e3
                rows.append(blk.tocsr())
                lba.append(np.full(ng[k], -np.inf))
                uba.append(np.full(ng[k], stroke_limit * 1e3))
                r += ng[k]
        A_qp = sp.vstack(rows).tocsc()
        H = sp.csc_matrix(0.5 * (H + H.T))
        lbx, ubx = np.full(nz, -np.inf), np.full(nz, np.inf)
        for k in range(N):
            lbx[offs[k] + n:offs[k] + n + nf] = -1.0
            ubx[offs[k] + n:offs[k] + n + nf] = 1.0
        for k in checks:
            lbx[offs[k] + n + nu[k] - 1] = 0.0
        self.n, self.nf, self.N, self.offs, self.d, self.F = n, nf, N, offs, d, F
        self._H, self._A = ca.DM(H), ca.DM(A_qp)
        self._g = g
        self._lbx, self._ubx = lbx, ubx
        self._lba, self._uba = np.concatenate(lba), np.concatenate(uba)
        try:
            self._qp = ca.conic("mpc_hpipm", "hpipm",
                                {"h": self._H.sparsity(), "a": self._A.sparsity()},
                                {"error_on_fail": False, "inf": 1e4, "N": M,
                                 "nx": [n] * (M + 1), "nu": nu, "ng": ng})
        except RuntimeError as exc:  # pragma: no cover - the layout is built to fit
            raise ModelError(f"HPIPM rejected the MPC's structure: {exc}") from exc

    def solve(self, x0: np.ndarray, rail_seq: np.ndarray | None) -> tuple[np.ndarray, bool]:
        """(forces (N, n_forces) in N, success) at state ``x0``; ``rail_seq`` (N, n_rails)."""
        n = self.n
        lbx, ubx = self._lbx.copy(), self._ubx.copy()
        lbx[:n] = ubx[:n] = x0 / self.d
        lba, uba = self._lba.copy(), self._uba.copy()
        if rail_seq is not None:
            for k, r in enumerate(self._rail_rows):
                rhs = -self._Bw_s @ rail_seq[k]
                lba[r:r + n] = rhs
                uba[r:r + n] = rhs
        # called directly: wrapping this conic in an MX function (as the condensed solvers
        # are) crashed the process with casadi 3.8.2
        sol = self._qp(h=self._H, a=self._A, g=self._g, lbx=lbx, ubx=ubx, lba=lba, uba=uba)
        ok = bool(self._qp.stats().get("success", False))
        z = np.asarray(sol["x"]).ravel()
        forces = np.array([z[self.offs[k] + n:self.offs[k] + n + self.nf]
                           for k in range(self.N)]) * self.F
        return forces, ok
