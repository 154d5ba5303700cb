"""A primal-dual interior-point method for the certificates' SDPs, by normal equations.

The certificates' SDPs have a few hundred to a thousand unknowns (the Lyapunov matrices'
entries) and a dozen dense PSD blocks of size 20-30 whose constraint matrix is sparse (each
LMI entry reads a few unknowns: 1.5 % of the PD's H-infinity y block is nonzero). An
interior-point step needs the Schur complement ``M = G' H G`` (``H`` the block-diagonal
Nesterov-Todd scaling); formed from the sparse ``G`` and the dense blocks of ``H``, it costs
about ``nnz(G) x unknowns`` flops -- 4e7 for that block -- and one dense Cholesky
factorisation of order ``unknowns``, where Clarabel factorises the whole KKT matrix with the
fill-in of the dense PSD blocks: 0.34 s per step on the PD's y block, this solver 0.18 s
(most of it numpy overhead, the Kronecker matrices and the Cholesky factorisation), and 21
steps against 23.

The method (textbook, e.g. L. Vandenberghe, "The CVXOPT linear and quadratic cone program
solvers", 2010, sections 4-5; M. J. Todd, K. C. Toh, R. H. Tutuncu, "On the Nesterov-Todd
direction in semidefinite programming", SIAM J. Optim. 8, 1998): the problem

    minimise c' x  subject to  G x + s = h,  s in K = R+^l x S+^(n_1) x ... x S+^(n_k)

(cvxpy's conic form for Clarabel: PSD blocks as the upper triangle, column by column, with
the off-diagonal entries times sqrt(2)); infeasible start from the least-norm points,
Nesterov-Todd scaling recomputed at every step, Mehrotra's predictor-corrector with the
second-order correction, separate primal and dual step lengths (0.99 of the way to the
boundary). Stops as Clarabel does by default: primal and dual residuals below ``tol``
relative to the data, duality gap below ``tol`` (absolute or relative). On the certificates'
SDPs the dual residual stalls first (see ``almost_gap`` in :func:`solve_cone_program`): the
best primal-feasible iterate is then returned as ``AlmostSolved`` (or, when the iteration
cannot go on before that, ``FeasiblePoint``: see ``feasible_gap``). A primal infeasibility
certificate is reported when the dual iterate ``z`` (in the cone) has ``h' z < 0`` and
``|G' z| <= tol |h' z|``; an iteration whose primal residual stops falling (less than 10 %
in 20 steps) ends ``InsufficientProgress`` -- an infeasible SDP whose Farkas certificate
it does not reach.

Nothing here is trusted by the certificates: every matrix they prove is checked again from the
returned Lyapunov matrices (eigenvalues, :mod:`.sampled`), and a result this solver cannot
give (no convergence, a point the check refuses) sends the caller to Clarabel.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.linalg import LinAlgError, cho_factor, cho_solve, solve_triangular

__all__ = ["ConeProgram", "IPMResult", "solve_cone_program", "solve_cvxpy_problem", "IPM_STATUSES",
           "svec", "svec_order", "svec_scale"]

#: outcomes, named as Clarabel names them (so cvxpy's Clarabel interface reads them), and
#: ``FeasiblePoint`` (see :func:`solve_cone_program`)
IPM_STATUSES = ("Solved", "AlmostSolved", "FeasiblePoint", "PrimalInfeasible",
                "MaxIterations", "NumericalError", "InsufficientProgress")

_SQRT2 = np.sqrt(2.0)


@dataclass(frozen=True)
class ConeProgram:
    """``minimise c' x`` subject to ``G x + s = h``, ``s`` in ``R+^n_nonneg x S+^(psd_dims)``.

    Attributes
    ----------
    c : numpy.ndarray
        Objective, (n,).
    G : scipy.sparse.csr_matrix or numpy.ndarray
        Constraint matrix, (m, n): the nonnegative rows first, then each PSD block's svec
        (dense where every entry of the blocks reads every unknown: the interval
        certificates of :mod:`.interval_sdp`; the products are then BLAS's).
    h : numpy.ndarray
        Right-hand side, (m,).
    n_nonneg : int
        Rows in the nonnegative orthant.
    psd_dims : tuple of int
        Order of each PSD block.
    """

    c: np.ndarray
    G: sp.csr_matrix | np.ndarray
    h: np.ndarray
    n_nonneg: int
    psd_dims: tuple[int, ...]

    def __post_init__(self) -> None:
        m = self.n_nonneg + sum(n * (n + 1) // 2 for n in self.psd_dims)
        if self.G.shape != (m, self.c.size) or self.h.shape != (m,):
            raise ValueError(f"cone program: G is {self.G.shape}, h {self.h.shape}, c "
                             f"{self.c.shape}, cones need {m} rows")


@dataclass
class IPMResult:
    """The solver's answer: status (one of :data:`IPM_STATUSES`), the last iterate, and
    what it took.

    Attributes
    ----------
    status : str
    x, s, z : numpy.ndarray
        Primal variable, primal slack and dual variable (``z``: the infeasibility
        certificate, normalised to ``h' z = -1``, when primal infeasible).
    iterations : int
    primal_objective, dual_objective : float
    primal_residual, dual_residual, gap : float
        Relative residuals and the duality gap ``s' z`` at the last iterate.
    solve_time_s : float
    history : list of tuple
        ``(primal residual, dual residual, gap, primal step, dual step)`` per iteration.
    """

    status: str
    x: np.ndarray
    s: np.ndarray
    z: np.ndarray
    iterations: int
    primal_objective: float
    dual_objective: float
    primal_residual: float
    dual_residual: float
    gap: float
    solve_time_s: float
    history: list[tuple[float, float, float, float, float]] = field(default_factory=list)


def svec_order(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column of each svec entry of an ``n x n`` block: the upper triangle, column
    by column (the PSD cones' order, CVXPY's and Clarabel's).

    Parameters
    ----------
    n : int
        The block's order.
    """
    iu, ju = zip(*[(i, j) for j in range(n) for i in range(j + 1)], strict=True)
    return np.asarray(iu), np.asarray(ju)


def svec_scale(n: int) -> np.ndarray:
    """Each svec entry's factor: 1 on the diagonal, sqrt(2) off it.

    Parameters
    ----------
    n : int
        The block's order.
    """
    iu, ju = svec_order(n)
    return np.where(iu == ju, 1.0, _SQRT2)


def svec(X: np.ndarray) -> np.ndarray:
    """The svec of a block (of its symmetric part): the upper triangle column by column,
    off-diagonal entries times sqrt(2).

    Parameters
    ----------
    X : numpy.ndarray
        A square matrix.
    """
    iu, ju = svec_order(X.shape[0])
    return 0.5 * (X + X.T)[iu, ju] * svec_scale(X.shape[0])


class _PSDBlock:
    """One PSD block: its rows of ``G``, svec <-> matrix maps, and the scaling at an iterate
    (:meth:`scaling`, returned, not stored)."""

    def __init__(self, n: int, rows: slice, G: sp.csr_matrix) -> None:
        self.n, self.rows = n, rows
        self.iu, self.ju = svec_order(n)
        self.scale = svec_scale(n)
        if isinstance(G, np.ndarray):
            self.G = G[rows]
            self.GT = self.G.T
        else:
            self.G = G[rows].tocsc()
            self.GT = self.G.T.tocsr()

    def mat(self, v: np.ndarray) -> np.ndarray:
        X = np.zeros((self.n, self.n))
        X[self.iu, self.ju] = v / self.scale
        X[self.ju, self.iu] = v / self.scale
        return X

    def vec(self, X: np.ndarray) -> np.ndarray:
        return X[self.iu, self.ju] * self.scale

    def kron(self, Q: np.ndarray) -> np.ndarray:
        """The map ``v -> svec(Q mat(v) Q)`` as a matrix (the symmetric Kronecker product)."""
        i, j = self.iu, self.ju
        H = Q[np.ix_(i, i)] * Q[np.ix_(j, j)] + Q[np.ix_(i, j)] * Q[np.ix_(j, i)]
        return 0.5 * np.outer(self.scale, self.scale) * H

    def scaling(self, s: np.ndarray, z: np.ndarray) -> _BlockScaling:
        """Nesterov-Todd scaling ``R`` at ``(s, z)``: ``R^-1 s R^-T = R' z R = diag(lam)``."""
        Ls = np.linalg.cholesky(self.mat(s))
        Lz = np.linalg.cholesky(self.mat(z))
        _U, lam, Vt = np.linalg.svd(Lz.T @ Ls)
        Rinv = (np.sqrt(lam)[:, None] * Vt) @ solve_triangular(Ls, np.eye(self.n), lower=True)
        # (W'W)^-1 : y -> Q y Q, with Q = R^-T R^-1, as a matrix on svec
        return _BlockScaling(lam, Ls @ Vt.T / np.sqrt(lam), Rinv, self.kron(Rinv.T @ Rinv))


@dataclass(frozen=True)
class _BlockScaling:
    """One PSD block's Nesterov-Todd scaling at an iterate: ``R^-1 s R^-T = R' z R =
    diag(lam)``, and ``H`` the map ``(W'W)^-1`` on svec."""

    lam: np.ndarray
    R: np.ndarray
    Rinv: np.ndarray
    H: np.ndarray


def _cone_blocks(prog: ConeProgram) -> list[_PSDBlock]:
    out, r = [], prog.n_nonneg
    for n in prog.psd_dims:
        d = n * (n + 1) // 2
        out.append(_PSDBlock(n, slice(r, r + d), prog.G))
        r += d
    return out


def _orthant_step(lam: np.ndarray, dbar: np.ndarray) -> float:
    """Largest ``a`` with ``lam + a dbar >= 0`` (``a`` up to 1e30)."""
    neg = dbar < 0
    return float((-lam[neg] / dbar[neg]).min()) if neg.any() else 1e30


def _max_step(lam: np.ndarray, dbar: np.ndarray) -> float:
    """Largest ``a`` with ``diag(lam) + a dbar`` PSD (``a`` up to 1e30)."""
    r = 1.0 / np.sqrt(lam)
    ev = np.linalg.eigvalsh(r[:, None] * dbar * r[None, :]).min()
    return 1e30 if ev >= 0 else -1.0 / ev


def solve_cone_program(prog: ConeProgram, tol: float = 1e-8, max_iterations: int = 100,
                       step_fraction: float = 0.99, almost_gap: float = 1e-6,
                       almost_estimate: float = 1e-2, feasible_gap: float = 1e-4,
                       on_step: Callable[[int, float, float, float], None] | None = None
                       ) -> IPMResult:
    """Solve a linear / semidefinite cone program (see the module's text).

    Parameters
    ----------
    prog : ConeProgram
        The problem.
    tol : float
        Feasibility and gap tolerance (relative, as Clarabel's ``tol_feas`` and
        ``tol_gap_rel``).
    max_iterations : int
        Iteration limit (status ``MaxIterations`` past it).
    step_fraction : float
        Fraction of the way to the cone's boundary of each step.
    almost_gap, almost_estimate : float
        When the iteration stops short of ``tol`` (the normal equations lose accuracy near
        the optimum of the certificates' SDPs: the dual residual stalls near 1e-7..1e-6),
        the primal-feasible iterate (to ``tol``) of least objective among those with a
        complementarity gap ``s' z`` below ``almost_gap |c' x|`` or a dual objective within
        ``almost_estimate |c' x|`` of the primal one is returned as ``AlmostSolved``: a
        primal point for the caller's own check. How near the SDP's optimum it is, is *not*
        proven: the dual iterate is not feasible enough for its objective to bound the
        optimum. Measured on the sampled-loop H-infinity / H2 SDPs: the car's PD below
        Clarabel's objective (0.02-4 %), a two-state tolerance box 4.7e-4 above; the PD's
        regional steps (with the level in the output, :mod:`.regional`) within 0.1 % of
        Clarabel's; on the continuous-time SDPs sometimes looser, sometimes where Clarabel
        fails: those use Clarabel.
    feasible_gap : float
        When the iteration cannot go on (a numerical failure, no progress, the iteration
        limit) and no iterate met those tests, the primal-feasible iterate of least objective
        with ``s' z`` below ``feasible_gap |c' x|`` is returned as ``FeasiblePoint`` -- again
        for the caller's check, with less said about its optimality (the car PD's sampled
        comfort H-infinity SDP: the NT scaling's factorisation failed at step 19 with
        ``s' z = 7e-6 |c' x|`` and the dual objective 15 % below the primal).
    on_step : callable, optional
        Called after every step with the step's number, the primal and dual residuals and
        the relative gap between the objectives (the caller's progress report).

    Returns
    -------
    IPMResult
    """
    t0 = time.perf_counter()
    dense = isinstance(prog.G, np.ndarray)
    c, h, nl = prog.c.astype(float), prog.h.astype(float), prog.n_nonneg
    G = np.asarray(prog.G, float) if dense else prog.G.tocsr()
    n = c.size
    blocks = _cone_blocks(prog)
    Gl = G[:nl] if dense else G[:nl].tocsr()
    GT = G.T if dense else G.T.tocsr()
    degree = nl + sum(prog.psd_dims)
    nh, nc = max(1.0, float(np.linalg.norm(h))), max(1.0, float(np.linalg.norm(c)))
    history: list[tuple[float, float, float, float, float]] = []

    def result(status: str, x, s, z, it, pres, dres, gap) -> IPMResult:
        return IPMResult(status, x, s, z, it, float(c @ x), float(-h @ z), pres, dres, gap,
                         time.perf_counter() - t0, history)

    # least-norm start (CVXOPT's): x = argmin |G x - h|, z = argmin |z| with G' z + c = 0
    GtG = GT @ G if dense else (GT @ G).toarray()
    try:
        f0 = cho_factor(GtG + 1e-12 * np.trace(GtG) / n * np.eye(n))
    except LinAlgError:
        z0 = np.zeros(G.shape[0])
        return result("NumericalError", np.zeros(n), z0, z0, 0, np.inf, np.inf, np.inf)
    x = cho_solve(f0, GT @ h)
    s = h - G @ x
    z = -(G @ cho_solve(f0, c))
    s, z = _shift_into_cone(s, nl, blocks), _shift_into_cone(z, nl, blocks)

    it = 0
    best = None          # the primal-feasible iterate of least objective
    feasible = None      # ... by the looser test of ``feasible_gap``

    def stopped(status: str, *state) -> IPMResult:
        if best is not None:
            return result("AlmostSolved", *best[1:])
        if feasible is not None:
            return result("FeasiblePoint", *feasible[1:])
        return result(status, *state)

    for it in range(1, max_iterations + 1):
        rp = h - G @ x - s
        rd = -c - GT @ z
        gap = float(s @ z)
        pres, dres = float(np.linalg.norm(rp)) / nh, float(np.linalg.norm(rd)) / nc
        pobj, dobj = float(c @ x), float(-h @ z)
        relgap = abs(pobj - dobj) / max(1.0, min(abs(pobj), abs(dobj)))
        if pres <= tol and (not c.any() or (dres <= tol and (gap <= tol or relgap <= tol
                                                             or abs(pobj - dobj) <= tol))):
            return result("Solved", x, s, z, it - 1, pres, dres, gap)   # (c = 0: feasible)
        if pres <= tol:                 # primal feasible: a candidate for stopped()
            state = (pobj, x, s, z, it - 1, pres, dres, gap)
            if (best is None or pobj < best[0]) and (
                    gap <= almost_gap * abs(pobj)
                    or abs(pobj - dobj) <= almost_estimate * abs(pobj)):
                best = state
            if gap <= feasible_gap * abs(pobj) and (feasible is None or pobj < feasible[0]):
                feasible = state
        hz = float(h @ z)
        if hz < 0 and float(np.linalg.norm(GT @ z)) <= tol * -hz * nc:
            return result("PrimalInfeasible", x, s, z / -hz, it - 1, pres, dres, gap)
        mu = gap / degree
        try:
            sc = _Scaling(G, GT, Gl, blocks, nl, s, z)
        except (LinAlgError, np.linalg.LinAlgError):
            return stopped("NumericalError", x, s, z, it - 1, pres, dres, gap)
        # predictor (affine scaling)
        rc_l = -sc.lam_l * sc.lam_l
        rc_b = [-np.diag(w.lam ** 2) for w in sc.scalings]
        dx, ds, dz, dsl, dzl, dsb, dzb = sc.newton(rp, rd, rc_l, rc_b)
        ap, ad = sc.steps(dsl, dzl, dsb, dzb)
        ap, ad = min(1.0, ap), min(1.0, ad)
        gap_aff = float((s + ap * ds) @ (z + ad * dz))
        sigma = min(1.0, max(0.0, gap_aff / gap)) ** 3
        # corrector: centring and the second-order term
        rc_l = rc_l + sigma * mu - dsl * dzl
        rc_b = [rc + sigma * mu * np.eye(b.n) - 0.5 * (a @ d + d @ a)
                for rc, b, a, d in zip(rc_b, blocks, dsb, dzb, strict=True)]
        dx, ds, dz, dsl, dzl, dsb, dzb = sc.newton(rp, rd, rc_l, rc_b)
        ap, ad = sc.steps(dsl, dzl, dsb, dzb)
        ap, ad = min(1.0, step_fraction * ap), min(1.0, step_fraction * ad)
        history.append((pres, dres, gap, ap, ad))
        if max(ap, ad) < 1e-8 or _primal_stalled(history, tol):
            return stopped("InsufficientProgress", x, s, z, it, pres, dres, gap)
        x, s, z = x + ap * dx, s + ap * ds, z + ad * dz
        if on_step is not None:
            on_step(it, pres, dres, relgap)
    rp = h - G @ x - s
    rd = -c - GT @ z
    return stopped("MaxIterations", x, s, z, it, float(np.linalg.norm(rp)) / nh,
                   float(np.linalg.norm(rd)) / nc, float(s @ z))


#: iterations over which the primal residual must fall by :data:`STALL_FACTOR` while it
#: is above the tolerance (else ``InsufficientProgress``)
STALL_WINDOW = 20
STALL_FACTOR = 0.9


def _primal_stalled(history: list[tuple[float, ...]], tol: float) -> bool:
    """The primal residual above ``tol`` and down by less than 10 % over the last
    :data:`STALL_WINDOW` iterations: the mark of an infeasible SDP whose Farkas certificate
    the method does not reach (the car's PD, global sector condition: residual 0.49 -> 0.45
    over 80 iterations, the gap growing to 1e20; the feasible SDPs of the certificates
    reach a feasible point within 8-20 iterations)."""
    if len(history) <= STALL_WINDOW or history[-1][0] <= tol:
        return False
    return history[-1][0] > STALL_FACTOR * history[-1 - STALL_WINDOW][0]


class _Scaling:
    """The Nesterov-Todd scaling ``W`` at one iterate and the Newton systems it defines."""

    def __init__(self, G, GT, Gl, blocks: list[_PSDBlock], nl: int, s: np.ndarray,
                 z: np.ndarray) -> None:
        self.G, self.GT, self.blocks, self.nl, self.m = G, GT, blocks, nl, z.size
        sl, zl = s[:nl], z[:nl]
        self.lam_l = np.sqrt(sl * zl)
        self.dl = np.sqrt(sl / zl)                     # W = diag(dl) on the orthant
        self.scalings = [b.scaling(s[b.rows], z[b.rows]) for b in blocks]
        n = G.shape[1]
        if not nl:
            M = np.zeros((n, n))
        elif isinstance(Gl, np.ndarray):
            M = (Gl.T * (zl / sl)) @ Gl
        else:
            M = (Gl.T @ sp.diags(zl / sl) @ Gl).toarray()
        for b, w in zip(blocks, self.scalings, strict=True):
            GH = np.asarray(b.GT @ w.H)                # (n, d): G_b' H_b
            M += np.asarray(b.GT @ GH.T)               # G_b' H_b G_b (H_b symmetric)
        M = 0.5 * (M + M.T)
        self.fac = cho_factor(M + 1e-14 * max(float(np.abs(np.diag(M)).max()), 1.0)
                              * np.eye(n))

    def scaled(self, v: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """``W^-T v`` (s-space to the scaled space): the orthant's part, each block's matrix."""
        return v[:self.nl] / self.dl, [w.Rinv @ b.mat(v[b.rows]) @ w.Rinv.T
                                       for b, w in zip(self.blocks, self.scalings, strict=True)]

    def unscaled_dual(self, vl: np.ndarray, vb: list[np.ndarray]) -> np.ndarray:
        """``W^-1 v`` (the scaled space to z-space), as one vector."""
        out = np.empty(self.m)
        out[:self.nl] = vl / self.dl
        for b, w, V in zip(self.blocks, self.scalings, vb, strict=True):
            out[b.rows] = b.vec(w.Rinv.T @ V @ w.Rinv)
        return out

    def newton(self, rp: np.ndarray, rd: np.ndarray, rc_l: np.ndarray,
               rc_b: list[np.ndarray]) -> tuple:
        """Solve ``G dx + ds = rp``, ``G' dz = rd``, ``lam o (W^-T ds + W dz) = rc``
        (``rc`` in the scaled space: the orthant's vector, each block's matrix). With ``Gs =
        W^-T G`` and ``rs = W^-T rp - q`` (``q = lam \\ rc``): ``Gs' Gs dx = rd + Gs' rs``,
        ``W dz = Gs dx - rs``, ``W^-T ds = q - W dz``. ``Gs' Gs`` is the factorised ``M``; the
        residual is refined on the operators (not on ``M``), and ``ds = rp - G dx``
        exactly. Returns ``dx, ds, dz`` and the scaled ``ds, dz`` (orthant, blocks)."""
        q_l = rc_l / self.lam_l
        q_b = [rc / (0.5 * (w.lam[:, None] + w.lam[None, :]))
               for rc, w in zip(rc_b, self.scalings, strict=True)]
        rpl, rpb = self.scaled(rp)
        rs_l, rs_b = rpl - q_l, [R - q for R, q in zip(rpb, q_b, strict=True)]
        rhs = rd + self.GT @ self.unscaled_dual(rs_l, rs_b)
        dx = cho_solve(self.fac, rhs)
        for refinements in range(5):                   # up to 4 refinement steps
            Gdx = self.G @ dx
            gl, gb = self.scaled(Gdx)                  # W^-T G dx, of the dx returned
            if refinements == 4:
                break
            e = rhs - self.GT @ self.unscaled_dual(gl, gb)
            if np.linalg.norm(e) <= 1e-13 * np.linalg.norm(rhs):
                break
            dx = dx + cho_solve(self.fac, e)
        dzl_bar = gl - rs_l
        dzbar = [g - r for g, r in zip(gb, rs_b, strict=True)]
        dsl_bar = q_l - dzl_bar
        dsbar = [q - d for q, d in zip(q_b, dzbar, strict=True)]
        dz = self.unscaled_dual(dzl_bar, dzbar)
        return dx, rp - Gdx, dz, dsl_bar, dzl_bar, dsbar, dzbar

    def steps(self, dsl_bar: np.ndarray, dzl_bar: np.ndarray, dsbar: list[np.ndarray],
              dzbar: list[np.ndarray]) -> tuple[float, float]:
        """The largest primal and dual steps that stay in the cone."""
        ap = min([_orthant_step(self.lam_l, dsl_bar)]
                 + [_max_step(w.lam, d) for w, d in zip(self.scalings, dsbar, strict=True)])
        ad = min([_orthant_step(self.lam_l, dzl_bar)]
                 + [_max_step(w.lam, d) for w, d in zip(self.scalings, dzbar, strict=True)])
        return ap, ad


def _shift_into_cone(v: np.ndarray, nl: int, blocks: list[_PSDBlock]) -> np.ndarray:
    """``v + (1 + t) e`` when ``v`` is not safely inside the cone (``t``: the most negative
    eigenvalue; CVXOPT's rule), else ``v``."""
    worst = [-v[:nl].min()] if nl else []
    worst += [-np.linalg.eigvalsh(b.mat(v[b.rows])).min() for b in blocks]
    t = max(worst) if worst else -1.0
    if t < -1e-8 * max(1.0, float(np.linalg.norm(v))):
        return v
    out = v.copy()
    out[:nl] += 1.0 + t
    for b in blocks:
        out[b.rows] += (1.0 + t) * b.vec(np.eye(b.n))
    return out


def solve_cvxpy_problem(prob: Any, **options: Any) -> tuple[str, dict[str, Any]]:
    """Solve a cvxpy problem with :func:`solve_cone_program` and load its variables' values.

    The problem is compiled as for Clarabel (same conic form); one with cones other than the
    nonnegative orthant and PSD blocks (equalities, second-order cones...) is not solved.

    Parameters
    ----------
    prob : cvxpy.Problem
        The problem (a minimisation of a linear objective).
    **options
        Passed to :func:`solve_cone_program`.

    Returns
    -------
    status : str
        ``"optimal"`` (``Solved``, ``AlmostSolved`` or ``FeasiblePoint``: the variables hold
        the point),
        ``"infeasible"`` (a certificate of primal infeasibility was found), or ``"ipm: "``
        and the solver's status (``unsupported cones`` when not solved).
    info : dict
        ``ipm`` (the solver's status), ``iterations``, ``ipm_gap_estimate`` (primal against
        dual objective, relative), ``ipm_dual_residual``.
    """
    import cvxpy as cp

    data, chain, inverse = prob.get_problem_data(cp.CLARABEL)
    dims = data["dims"]
    if dims.zero or dims.soc or dims.exp or getattr(dims, "p3d", None) or \
            getattr(dims, "pnd", None) or \
            (data.get("P") is not None and data["P"].nnz):
        return "ipm: unsupported cones", {"ipm": "unsupported cones"}
    prog = ConeProgram(np.asarray(data["c"], float), sp.csr_matrix(data["A"]),
                       np.asarray(data["b"], float), int(dims.nonneg), tuple(dims.psd))
    res = solve_cone_program(prog, **options)
    info = {"ipm": res.status, "iterations": res.iterations,
            "ipm_gap_estimate": abs(res.primal_objective - res.dual_objective)
            / max(abs(res.primal_objective), 1e-300),
            "ipm_dual_residual": res.dual_residual}
    if res.status == "PrimalInfeasible":
        return "infeasible", info
    if res.status not in ("Solved", "AlmostSolved", "FeasiblePoint"):
        return f"ipm: {res.status}", info
    solution = SimpleNamespace(x=res.x, z=res.z, s=res.s, status="Solved",
                               obj_val=res.primal_objective, solve_time=res.solve_time_s,
                               iterations=res.iterations)
    solver_inverse = inverse[-1]
    if getattr(solver_inverse, "solver_options", {}) is None:
        solver_inverse.solver_options = {}
    prob.unpack_results(solution, chain, inverse)
    return "optimal", info
