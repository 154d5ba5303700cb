"""The interval certificate's SDP (:mod:`.law_intervals`) as a cone program, built directly.

Every Bernstein matrix of the interval certificate depends on every entry of the Lyapunov
matrices, so the SDP's constraint matrix is dense: on the bundled car's y block (53 states,
4 rails, Taylor degree 8) 18 blocks of 57 rows against 2 864 unknowns (35 480 x 2 864, a
quarter of it nonzero). Through CVXPY, Clarabel took 42-47 min and 10 GB for it. Here the
conic form is written straight from the Kronecker structure ``svec(beta_i' E_ab beta_j)``
(one dense block per LMI, no modelling layer) and solved by the normal-equations
interior-point method of :mod:`.normal_ipm` with dense blocks (the Schur complement ``G_b'
H_b G_b`` is two BLAS products per block), after Ruiz's equilibration (a scale per unknown
and per cone block), or by Clarabel on the same data (``solver="clarabel"``, its
multithreaded ``faer`` factorisation). Measured on 2 cores: the x block on [0.45, 0.55] at
degree 3, IPM 112 s / 1.5 GB (bound 0.10951), Clarabel 205 s / 3.2 GB (0.10939; through
CVXPY 381 s / 3.4 GB), truth 0.10902; the y block on [0, 0.5] at degree 8, IPM 9 min / 3.1 GB
(bound 0.40508, 36 steps), Clarabel about 25 min / 9.3 GB (one minute per step; through
CVXPY 0.40291), truth 0.39765; on [0.5, 1] IPM 7 min (0.40959; Clarabel 0.40161; truth
0.39926). The IPM's dual residual stalls near 1e-4..1e-3 on these SDPs: its best
primal-feasible point with the objectives within 10 % is returned (``almost_estimate =
0.1``), else, when it cannot go on, the primal-feasible point of least objective whatever
its gap (``feasible_gap = inf``: on the y block's [0.5, 1] the iteration broke down one
step after reaching primal feasibility) -- which is why its bound is 0.5-2 % looser than
Clarabel's -- and the a-posteriori check decides.

The problem (``n`` states, ``m`` rails, ``P`` affine in the load over the interval, its values
``P_0``, ``P_1`` at the ends, ``K = 2 q + 1``)::

    minimise   mu  (H-infinity)  or  trace W  (H2)
    subject to P_j >= margin I,  P_j <= pbar I                         (j = 0, 1)
               B_k(P) + DECAY_MARGIN diag(P_k, 0) <= -margin I          (k = 0 .. K)
               [H2: G_k(P) - W <= -margin I]

with ``B_k``, ``G_k`` the Bernstein matrices of :func:`.law_intervals._hinf_matrices` and
:func:`.law_intervals._h2_matrices` (Young's split of the remainder included). The matrices
are checked again, independently of this construction, by :func:`.law_intervals._proven`
from the solution's ``P``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from math import comb
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..errors import ModelError
from .normal_ipm import ConeProgram, solve_cone_program, svec, svec_order, svec_scale

__all__ = ["IntervalSDP", "interval_cone_program", "solve_interval_sdp", "INTERVAL_SOLVERS",
           "interval_sdp_shape", "svec"]

#: solvers of the interval SDP: the dense normal-equations IPM, or Clarabel on the same data
INTERVAL_SOLVERS = ("ipm", "clarabel")


def interval_sdp_shape(states: int, rails: int, degree: int, kind: str = "hinf"
                       ) -> tuple[int, int]:
    """``(rows, unknowns)`` of the interval SDP's dense constraint matrix.

    Parameters
    ----------
    states, rails : int
        The block's ``chi`` states and rail inputs.
    degree : int
        The Taylor polynomial's degree ``q``.
    kind : str
        ``"hinf"`` or ``"h2"``.
    """
    n, m, K = states, rails, 2 * degree + 1
    nP = n * (n + 1) // 2
    if kind == "hinf":
        rows = 4 * nP + (K + 1) * (n + m) * (n + m + 1) // 2 + 2
        return rows, 2 * nP + 2
    rows = 4 * nP + (K + 1) * (nP + m * (m + 1) // 2) + 1
    return rows, 2 * nP + m * (m + 1) // 2 + 1


@dataclass(frozen=True)
class IntervalSDP:
    """The interval SDP and the map from its solution to the certificate's matrices.

    Attributes
    ----------
    program : ConeProgram
        ``minimise c' x`` s.t. ``G x + s = h``, ``s`` in the cones (``G`` dense).
    kind : str
        ``"hinf"`` or ``"h2"``.
    n, m : int
        States and rails.
    affine_in_load : bool
        Two Lyapunov matrices (the interval's ends) or one.
    """

    program: ConeProgram
    kind: str
    n: int
    m: int
    affine_in_load: bool

    def unpack(self, x: np.ndarray) -> tuple[list[np.ndarray], Any, float]:
        """``(P at the two ends, level, pbar)`` of a solution ``x`` (``level``: ``mu`` or
        the matrix ``W``)."""
        n, m = self.n, self.m
        nP = n * (n + 1) // 2
        iu, ju = svec_order(n)

        def mat(v: np.ndarray, k: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
            X = np.zeros((k, k))
            X[a, b] = v
            X[b, a] = v
            return X
        Ps = [mat(x[:nP], n, iu, ju)]
        Ps.append(mat(x[nP:2 * nP], n, iu, ju) if self.affine_in_load else Ps[0])
        off = (2 if self.affine_in_load else 1) * nP
        if self.kind == "hinf":
            level: Any = float(x[off])
            off += 1
        else:
            im, jm = svec_order(m)
            nW = m * (m + 1) // 2
            level = mat(x[off:off + nW], m, im, jm)
            off += nW
        return Ps, level, float(x[off])


def _quadratic_columns(beta: list[np.ndarray], k: int, j: int, cols: slice,
                       weight: float) -> np.ndarray:
    """The columns (one per upper entry of ``P_j``) of the svec of the Bernstein coefficient
    ``k`` of ``weight Psi_q[:, cols]' P_j Psi_q[:, cols]`` (:func:`.law_intervals._quadratic`):
    ``svec(sum_i w_i beta_i1' E_ab beta_i2)`` with ``E_ab`` the symmetric unit matrix."""
    q = len(beta) - 1
    K = 2 * q + 1
    n = beta[0].shape[0]
    N = beta[0][:, cols].shape[1]
    ir, jr = svec_order(N)
    T = np.zeros((ir.size, n, n))
    for i1 in range(max(0, k - j - q), min(q, k - j) + 1):
        i2 = k - j - i1
        w = weight * comb(q, i1) * comb(q, i2) / comb(K, k)
        b1, b2 = beta[i1][:, cols], beta[i2][:, cols]
        # (beta1' e_a e_b' beta2)[r, c] = b1[a, r] b2[b, c], symmetrised over (r, c)
        T += (0.5 * w) * (np.einsum("ap,bp->pab", b1[:, ir], b2[:, jr])
                          + np.einsum("ap,bp->pab", b1[:, jr], b2[:, ir]))
    iu, ju = svec_order(n)
    out = T[:, iu, ju] + np.where(iu != ju, 1.0, 0.0)[None, :] * T[:, ju, iu]
    return out * svec_scale(N)[:, None]


def _placed_columns(N: int, n: int) -> np.ndarray:
    """svec of ``diag(E_ab, 0)`` (``N`` rows, ``E_ab`` the symmetric unit matrix of ``n``
    rows) for every upper entry ``(a, b)``: column by column, the upper triangle of the
    leading ``n`` columns comes first in the svec order of either size."""
    nP = n * (n + 1) // 2
    out = np.zeros((N * (N + 1) // 2, nP))
    out[:nP] = np.diag(svec_scale(n))
    return out


def interval_cone_program(tm: Any, kind: str, margin: float, decay_margin: float,
                          young: float, affine_in_load: bool = True) -> IntervalSDP:
    """The interval certificate's SDP on a Taylor model (module docstring).

    Parameters
    ----------
    tm : LoopTaylorModel
        The loop's Taylor model on the interval.
    kind : str
        ``"hinf"`` or ``"h2"``.
    margin : float
        Strictness of the matrix inequalities.
    decay_margin : float
        The Lyapunov function's extra decrease per sample, relative to it.
    young : float
        Young's ``lam`` (the remainder's split).
    affine_in_load : bool
        ``P`` affine in the load over the interval (else one matrix).

    Returns
    -------
    IntervalSDP
    """
    if kind not in ("hinf", "h2"):
        raise ModelError(f"kind {kind!r}: the interval certificate is 'hinf' or 'h2'")
    beta = tm.bernstein()
    n = tm.coefficients[0].shape[0]
    m = tm.coefficients[0].shape[1] - n
    q = len(beta) - 1
    K = 2 * q + 1
    nP = n * (n + 1) // 2
    nW = 1 if kind == "hinf" else m * (m + 1) // 2
    n_var = 2 * nP + nW + 1                  # P_0, P_1, the level, pbar
    i_lvl, i_pbar = 2 * nP, 2 * nP + nW
    pen = (1.0 + 1.0 / young) * tm.remainder ** 2
    Gs, hs = [], []
    # nonnegative: the level (H-infinity) and pbar
    nonneg = np.zeros((2 if kind == "hinf" else 1, n_var))
    nonneg[-1, i_pbar] = -1.0
    if kind == "hinf":
        nonneg[0, i_lvl] = -1.0
    Gs.append(nonneg)
    hs.append(np.zeros(nonneg.shape[0]))
    eye_n = svec(np.eye(n))
    scale_n = svec_scale(n)
    dims = []
    for j in (0, 1):                          # margin I <= P_j <= pbar I
        block = np.zeros((nP, n_var))
        block[:, j * nP:(j + 1) * nP] = -np.diag(scale_n)
        Gs.append(block)
        hs.append(-margin * eye_n)
        upper = -block
        upper[:, i_pbar] = -eye_n
        Gs.append(upper)
        hs.append(np.zeros(nP))
        dims += [n, n]
    groups = [("lmi", slice(None), n + m)] if kind == "hinf" else \
        [("lyap", slice(0, n), n), ("gram", slice(n, n + m), m)]
    for name, cols, N in groups:
        place = _placed_columns(N, n) if name != "gram" else None
        eye_N = svec(np.eye(N))
        for k in range(K + 1):
            block = np.zeros((N * (N + 1) // 2, n_var))
            const = np.zeros((N, N))
            for j in (0, 1):
                block[:, j * nP:(j + 1) * nP] += _quadratic_columns(beta, k, j, cols,
                                                                    1.0 + young)
            if name != "gram":                # - (1 - decay) diag(P_k, 0)
                wk = (1.0 - k / K, k / K)
                for j in (0, 1):
                    block[:, j * nP:(j + 1) * nP] -= (1.0 - decay_margin) * wk[j] * place
                const[:n, :n] = tm.Cz.T @ tm.Cz
            if name == "lmi":                 # - mu diag(0, I)
                Ew = np.zeros((N, N))
                Ew[n:, n:] = np.eye(m)
                block[:, i_lvl] = -svec(Ew)
            if name == "gram":                # - W
                block[:, i_lvl:i_lvl + nW] = -np.diag(svec_scale(m))
            block[:, i_pbar] = pen * eye_N
            # block x + const <= -margin I  <=>  s = -(const + margin I) - block x >= 0
            Gs.append(block)
            hs.append(-svec(const) - margin * eye_N)
            dims.append(N)
    G = np.vstack(Gs)
    if not affine_in_load:                    # P_1 = P_0: fold the columns
        G[:, :nP] += G[:, nP:2 * nP]
        G = np.delete(G, np.s_[nP:2 * nP], axis=1)
        n_var -= nP
        i_lvl -= nP
        i_pbar -= nP
    c = np.zeros(n_var)
    if kind == "hinf":
        c[i_lvl] = 1.0
    else:
        im, jm = svec_order(m)
        c[i_lvl:i_lvl + nW] = im == jm                  # trace W: its diagonal entries
    prog = ConeProgram(c, G, np.concatenate(hs), nonneg.shape[0], tuple(dims))
    return IntervalSDP(prog, kind, n, m, affine_in_load)


def solve_interval_sdp(sdp: IntervalSDP, solver: str = "ipm", threads: int = 1,
                       on_step: Callable[[int, float, float, float], None] | None = None
                       ) -> tuple[str, np.ndarray | None, float]:
    """Solve the interval SDP: ``(status, x or None, seconds)``.

    Parameters
    ----------
    sdp : IntervalSDP
        The problem.
    solver : str
        ``"ipm"`` (:func:`.normal_ipm.solve_cone_program`, dense blocks) or ``"clarabel"``
        (Clarabel's own interface on the same data).
    threads : int
        Clarabel's factorisation threads.
    on_step : callable, optional
        The IPM's per-step report (step, primal and dual residuals, relative gap).

    Returns
    -------
    status : str
        The solver's own status (``Solved``, ``AlmostSolved``, ... for either solver).
    x : numpy.ndarray or None
        The point (None when the solver gives none); the caller checks it.
    seconds : float
        Wall time.
    """
    if solver not in INTERVAL_SOLVERS:
        raise ModelError(f"solver {solver!r} for the interval certificate: choose one of "
                         f"{', '.join(INTERVAL_SOLVERS)}")
    prog = sdp.program
    t0 = time.perf_counter()
    if solver == "ipm":
        scaled, col = _equilibrated(prog)
        res = solve_cone_program(scaled, on_step=on_step, almost_estimate=0.1,
                                 feasible_gap=np.inf)
        x = res.x * col if res.status in ("Solved", "AlmostSolved", "FeasiblePoint") else None
        return res.status, x, time.perf_counter() - t0
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    # faer: the supernodal (multithreaded) factorisation; 2x faster than the default QDLDL
    # on the car's x-block SDP (205 s against 381 s)
    settings.direct_solve_method = "faer"
    settings.max_threads = max(1, int(threads))
    cones = ([clarabel.NonnegativeConeT(prog.n_nonneg)] if prog.n_nonneg else []) + [
        clarabel.PSDTriangleConeT(d) for d in prog.psd_dims]
    n = prog.c.size
    solver_ = clarabel.DefaultSolver(sp.csc_matrix((n, n)), prog.c, sp.csc_matrix(prog.G),
                                     prog.h, cones, settings)
    sol = solver_.solve()
    status = str(sol.status)
    x = np.asarray(sol.x, float) if status in ("Solved", "AlmostSolved") else None
    return status, x, time.perf_counter() - t0


def _equilibrated(prog: ConeProgram, passes: int = 8) -> tuple[ConeProgram, np.ndarray]:
    """Ruiz's equilibration that keeps the cones: a scale per unknown (column) and one per
    cone block (the orthant's rows one by one), each pass dividing by the square root of
    the largest entry. Returns the scaled program and the column scale ``d`` (``x = d *
    x_scaled``)."""
    G = np.array(prog.G, float)
    h = prog.h.astype(float).copy()
    c = prog.c.astype(float).copy()
    col = np.ones(G.shape[1])
    bounds = [(i, i + 1) for i in range(prog.n_nonneg)]
    r = prog.n_nonneg
    for n in prog.psd_dims:
        bounds.append((r, r + n * (n + 1) // 2))
        r += n * (n + 1) // 2
    for _ in range(passes):
        for a, b in bounds:
            big = np.abs(G[a:b]).max()
            if big > 0:
                t = 1.0 / np.sqrt(big)
                G[a:b] *= t
                h[a:b] *= t
        big = np.abs(G).max(axis=0)
        d = np.where(big > 0, 1.0 / np.sqrt(np.where(big > 0, big, 1.0)), 1.0)
        G *= d[None, :]
        c *= d
        col *= d
    return ConeProgram(c, G, h, prog.n_nonneg, prog.psd_dims), col
