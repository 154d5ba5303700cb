"""Sampled-data certificates: the loop as simulated (hold, motor lag, measurement delay).

The simulator runs the car between controller samples ``t_k = k T`` with the force command
and the rail displacement held (zero-order hold at ``T``; the motor's first-order lag is a
state of the car); the controller reads the state ``d`` samples old. As a hybrid system with
the clock ``tau`` in ``[0, T]``, everything stays affine in the load fraction ``s``:

- flow:  ``E(s) x' = A(s) x + B_u u_h + B_w w_h``, with ``u_h, w_h`` and the command buffer
  ``p`` constant;
- jump at every sample: ``x`` continuous, ``u_h <- p_1`` (or ``K x`` with no delay),
  ``p_i <- p_(i+1)``, ``p_d <- K x``, ``w_h <- w_(k+1)`` (the next rail sample).

The Lyapunov function is clock- and load-dependent, ``W = zeta' Pi(tau, s) zeta`` with
``zeta = (E(s) x, u_h, w_h, p)`` (positions and momenta: ``(E x)' = A x + ...`` is affine in
``s``), ``Pi`` piecewise linear in ``tau`` on ``pieces`` equal pieces and affine in ``s``.
The certificate asks

- flow (each piece, both ends): ``dW/dt <= -margin |chi|^2``;
- jump: ``W(0, zeta+) - W(T, zeta-) + |z_(k+1)|^2 - mu |w_(k+1)|^2 <= -margin |.|^2``,
  with ``z_k = C x(t_k)`` (the output at the samples);
- ``Pi(tau, s) >= margin I`` at every knot and both load ends.

Summed over the samples from rest, ``sum |z_k|^2 <= mu sum |w_k|^2``: the H-infinity norm of
the *discrete* loop (what the simulator computes, sample by sample) is at most ``sqrt(mu)``
at every load of the envelope. H2: with no new rail sample at the jumps, ``sum |z_k|^2 <=
W(0, zeta_0)`` after a unit rail impulse, so ``||G||_2^2 <= max_s trace(Pi_ww(0, s))``.
Stability: the same without ``w`` and ``z``. Saturated (``kind="saturated"``): the new
command is ``K x - psi`` with ``psi`` the dead zone of the force limit, which obeys the global
sector condition ``psi' T (psi - K x) <= 0`` (``T >= 0`` diagonal, a variable) for every
``x`` and every limit; added to the jump condition by the S-procedure, it bounds the L2 gain
of the saturated loop for any rail input.

Every condition is a cubic in ``s`` (``E(s)`` twice and ``Pi(s)``, or ``E``, ``Pi``, ``A``),
multi-affine in one copy of ``s`` per factor: imposed on its four Bernstein coefficients on
[0, 1] (each the mean of the multi-affine matrix at the cube corners with k coordinates at 1),
so it holds at *every* load of the envelope, not only at sampled ones: nothing is gridded.
The clock dependence is piecewise linear (exact in ``tau`` for each piece, because the
condition is affine in ``tau``); more pieces can only tighten the bound. The a-posteriori
check recomputes every Bernstein matrix from the returned ``Pi`` and its eigenvalues; the
bound is the smallest ``mu`` those matrices prove. Outcomes as in :mod:`.lmi`.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import cvxpy as cp
import numpy as np
from scipy.linalg import expm

from ..errors import ModelError
from .lmi import _TRY, Certificate, _combined, _solve, _sym, _with_margin_retries, smallest_proven_level

__all__ = ["SampledSystem", "SampledLaw", "sampled_certificate", "sampled_certificates",
           "split_sampled", "KINDS", "DEFAULT_PIECES", "delayed_feedback", "delayed_input",
           "LAW_COUPLING_DUST"]

#: the certificates: robust stability, H-infinity and H2 of the linear loop, and the L2 gain
#: of the loop with the force command saturated (global sector condition of the dead zone)
KINDS = ("stability", "hinf", "h2", "saturated")

#: why the saturated certificates refuse a law with a rail feed-through
SATURATED_RAIL_FEEDTHROUGH = (
    "the saturated certificates of a law that reads the rail directly (a stroke rate fed back "
    "with roller damping cr > 0) are not built: their sector conditions and the simulator "
    "truth take the command as K x; certify the linear loop (no --saturated), or set cr = 0")

#: why the saturated certificates refuse a dynamic law
SATURATED_DYNAMIC_LAW = (
    "the saturated certificates of a dynamic law (the comfort LQG, an MPC's linear law) are "
    "not built: their sector condition takes the new command as K x; certify its linear loop "
    "(no --saturated)")

#: clock pieces of the Lyapunov matrix over one sample interval
DEFAULT_PIECES = 1


@dataclass(frozen=True)
class SampledLaw:
    """A dynamic discrete law on the car's sensors (the comfort LQG, an MPC's unconstrained
    first move: :func:`elevdesign.control.linear_map.linear_controller`), scaled::

        xi_(k+1) = Ac xi_k + Bc y_k,   new command = K x_k + Cc xi_k + Dc y_k,
        y_k = Cy x(t_k) + Ya r'(t_k),

    ``r = x[rate_rows]`` the rates whose derivatives the accelerometers read at the sample
    (taken before the new command, with the held command and rail). ``r'`` is not affine in
    the load (``M(s)^-1``); the certificate carries it as a jump variable bound by its own
    equations ``E_rr(s) r' = A_r(s) x + B_u,r u_h + B_w,r w_h`` (rows ``rate_rows`` of the
    flow; ``E`` has no other entry in them) through Finsler's lemma with a multiplier
    affine in ``s``, so every condition stays polynomial in ``s``.

    Attributes
    ----------
    Ac, Bc, Cc, Dc : numpy.ndarray
        The controller (states scaled; commands in the system's scaled units).
    Cy : numpy.ndarray
        (ny, n) measurement rows on the scaled state.
    Ya : numpy.ndarray
        (ny, len(rate_rows)) measurement rows on the scaled rates' derivatives.
    rate_rows : tuple of int
        The state rows ``r``.
    """

    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    Cy: np.ndarray
    Ya: np.ndarray
    rate_rows: tuple[int, ...]

    @property
    def nc(self) -> int:
        """Controller states."""
        return self.Ac.shape[0]

    @property
    def na(self) -> int:
        """Rate derivatives the sensors read (0: none, no equality constraint)."""
        return len(self.rate_rows) if np.any(self.Ya) else 0


@dataclass(frozen=True)
class SampledSystem:
    """The sampled loop (scaled, see :func:`elevdesign.certify.robust_loop.sampled_system`).

    ``E(s) x' = A(s) x + B_u u + B_w w`` between samples (``u``, ``w`` held), ``u_k =
    K x_(k-d) + L w_(k-d)`` (``L``: the rails the law reads directly, roller damping; None:
    none), ``z_k = C x_k``. Tolerances: ``A(s, k) = A + s A1 + sum_l k_l A_tol[l]`` and,
    where ``B_tol`` is given, ``B_w(k) = B_w + sum_l k_l B_tol[l]`` (with roller damping the
    rails drive the car through the shoe dampers), every ``k_l`` in [0, 1] (e.g. the ke
    factor from ``1 - t`` to ``1 + t``); the Lyapunov matrix is affine in each ``k_l`` too.
    """

    E0: np.ndarray
    E1: np.ndarray
    A: np.ndarray
    B_u: np.ndarray
    B_w: np.ndarray
    K: np.ndarray
    C: np.ndarray
    sample_time_s: float
    delay_samples: int = 0
    A1: np.ndarray | None = None
    A_tol: tuple[np.ndarray, ...] = ()
    L: np.ndarray | None = None
    B_tol: tuple[np.ndarray, ...] = ()
    law: SampledLaw | None = None

    def __post_init__(self) -> None:
        if self.law is None:
            return
        r = list(self.law.rate_rows)
        others = np.setdiff1d(np.arange(self.n), r)
        if (np.any(self.E0[np.ix_(r, others)]) or np.any(self.E1[np.ix_(r, others)])
                or self.has_rail_feedthrough):
            raise ModelError("a dynamic law's rate rows must be a block of E of their own, "
                             "and the law may not read the rail directly")

    @property
    def has_rail_feedthrough(self) -> bool:
        """The command reads the new rail sample directly (``L`` nonzero)."""
        return self.L is not None and bool(np.any(self.L))

    @property
    def n(self) -> int:
        """States of the car (with the motor lag)."""
        return self.A.shape[0]

    @property
    def n_tol(self) -> int:
        """Tolerance parameters."""
        return len(self.A_tol)

    def tolerance_corners(self) -> list[tuple[float, ...]]:
        """Every corner of the tolerance box (one empty corner without tolerances)."""
        return [tuple(c) for c in itertools.product((0.0, 1.0), repeat=self.n_tol)]

    def E(self, s: float) -> np.ndarray:
        """``E`` at load fraction ``s``.

        Parameters
        ----------
        s : float
            Load fraction, 0 (empty) to 1 (rated).
        """
        return self.E0 + s * self.E1

    def A_at(self, s: float, k: Sequence[float] = ()) -> np.ndarray:
        """``A`` at load fraction ``s`` and tolerance parameters ``k``.

        Parameters
        ----------
        s : float
            Load fraction.
        k : sequence of float
            Tolerance parameters, each in [0, 1] (default: all 0).
        """
        A = self.A if self.A1 is None else self.A + s * self.A1
        for kl, Al in zip(k, self.A_tol, strict=False):
            A = A + kl * Al
        return A

    def B_w_at(self, k: Sequence[float] = ()) -> np.ndarray:
        """``B_w`` at tolerance parameters ``k`` (``B_w + sum_l k_l B_tol[l]``).

        Parameters
        ----------
        k : sequence of float
            Tolerance parameters, each in [0, 1] (default: all 0).
        """
        B = self.B_w
        for kl, Bl in zip(k, self.B_tol, strict=False):
            B = B + kl * Bl
        return B

    def loop_matrices(self, s: float, k: Sequence[float] = ()
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The discrete loop at ``s`` by matrix exponential: ``(Phi, Gamma, Cz)`` with state
        ``[x; u_prev...]`` (``X+ = Phi X + Gamma w``, ``z = Cz X``). For the instability
        pre-check and the tests; the certificate itself never discretises.

        Parameters
        ----------
        s : float
            Load fraction.
        k : sequence of float
            Tolerance parameters (default: all 0).
        """
        if self.law is not None:
            return _hybrid_loop(self, s, k)
        E = self.E(s)
        Ac = np.linalg.solve(E, self.A_at(s, k))
        Bc = np.linalg.solve(E, np.hstack([self.B_u, self.B_w_at(k)]))
        n, nu, nw = self.n, self.B_u.shape[1], self.B_w.shape[1]
        blk = np.zeros((n + nu + nw, n + nu + nw))
        blk[:n, :n], blk[:n, n:] = Ac, Bc
        ph = expm(blk * self.sample_time_s)
        Ad, Bu, Bw = ph[:n, :n], ph[:n, n:n + nu], ph[:n, n + nu:]
        Phi = delayed_feedback(Ad, Bu, self.K, self.delay_samples)
        Gamma = delayed_input(Bw, Bu, self.L if self.has_rail_feedthrough else None,
                              self.delay_samples)
        N = Phi.shape[0]
        Cz = np.zeros((self.C.shape[0], N))
        Cz[:, :n] = self.C
        return Phi, Gamma, Cz


def delayed_feedback(Ad: np.ndarray, Bu: np.ndarray, K: np.ndarray, delay_samples: int
                     ) -> np.ndarray:
    """The discrete loop ``x+ = Ad x + Bu u_k``, ``u_k = K x_(k-d)``, as one matrix on
    ``[x; p_1 .. p_d]`` (the command buffer: ``p_1`` applied now, ``p_d`` the newest).

    Parameters
    ----------
    Ad, Bu : numpy.ndarray
        The plant over one sample.
    K : numpy.ndarray
        The gain.
    delay_samples : int
        ``d``, samples.
    """
    n, nu, d = Ad.shape[0], Bu.shape[1], int(delay_samples)
    N = n + d * nu
    Phi = np.zeros((N, N))
    Phi[:n, :n] = Ad
    if d == 0:
        Phi[:n, :n] += Bu @ K
        return Phi
    Phi[:n, n:n + nu] = Bu
    for i in range(d - 1):
        Phi[n + i * nu:n + (i + 1) * nu, n + (i + 1) * nu:n + (i + 2) * nu] = np.eye(nu)
    Phi[n + (d - 1) * nu:, :n] = K
    return Phi


def delayed_input(Bw: np.ndarray, Bu: np.ndarray, L: np.ndarray | None,
                  delay_samples: int) -> np.ndarray:
    """The rail input of the loop :func:`delayed_feedback` builds, on ``[x; p_1 .. p_d]``:
    ``Bw`` on ``x`` and, for a law that reads the rail (``u = K x + L w``), ``L`` into the
    newest command (through ``Bu`` when it is applied at once, ``d = 0``).

    Parameters
    ----------
    Bw, Bu : numpy.ndarray
        The plant's rail and command inputs over one sample.
    L : numpy.ndarray or None
        The law's rail feed-through (None: none).
    delay_samples : int
        ``d``, samples.
    """
    n, nu, d = Bw.shape[0], Bu.shape[1], int(delay_samples)
    Gamma = np.zeros((n + d * nu, Bw.shape[1]))
    Gamma[:n] = Bw
    if L is not None:
        if d == 0:
            Gamma[:n] += Bu @ L
        else:
            Gamma[n + (d - 1) * nu:] = L
    return Gamma


class _Hybrid:
    """Index bookkeeping and the (numeric) maps of the hybrid system for one ``kind``.

    ``chi = (x, u_h, w_h, p_1 .. p_d, xi)`` (``xi``: a dynamic law's states, held during the
    flow); the jump variables ``v = (chi-, w_new, psi, a)`` (``a``: the rates' derivatives a
    dynamic law's accelerometers read, bound by :meth:`equality`)."""

    def __init__(self, sys: SampledSystem, kind: str) -> None:
        self.sys, self.kind = sys, kind
        self.n, self.nu = sys.n, sys.B_u.shape[1]
        self.nw = sys.B_w.shape[1] if kind in ("hinf", "h2", "saturated") else 0
        self.d = sys.delay_samples
        law = sys.law
        self.nc = 0 if law is None else law.nc
        self.nchi = self.n + self.nu + self.nw + self.d * self.nu + self.nc
        self.nz = sys.C.shape[0] if kind in ("hinf", "h2", "saturated") else 0
        self.w_new = self.nw if kind in ("hinf", "saturated") else 0
        # saturated: the dead zone psi = K x - sat(K x) of the new command, a jump variable
        self.npsi = self.nu if kind == "saturated" else 0
        if self.npsi and sys.has_rail_feedthrough:
            raise ModelError(SATURATED_RAIL_FEEDTHROUGH)
        if self.npsi and law is not None:
            raise ModelError(SATURATED_DYNAMIC_LAW)
        self.na = 0 if law is None else law.na
        self.ipsi = slice(self.nchi + self.w_new, self.nchi + self.w_new + self.npsi)
        self.ia = slice(self.ipsi.stop, self.ipsi.stop + self.na)
        self.nv = self.ia.stop                 # jump variables: chi-, rail, psi, a
        self.iu = slice(self.n, self.n + self.nu)
        self.iw = slice(self.n + self.nu, self.n + self.nu + self.nw)
        self.ip = slice(self.n + self.nu + self.nw, self.nchi - self.nc)
        self.ixi = slice(self.nchi - self.nc, self.nchi)

    @property
    def newest(self) -> slice:
        """Where the newest command goes at a jump: the held command (no delay) or the last
        entry of the buffer."""
        return self.iu if self.d == 0 else slice(self.ip.stop - self.nu, self.ip.stop)

    def M(self, s: float) -> np.ndarray:
        """``zeta = M(s) chi``."""
        M = np.eye(self.nchi)
        M[:self.n, :self.n] = self.sys.E(s)
        return M

    def rate(self, s: float, k: Sequence[float]) -> np.ndarray:
        """``zeta' = R chi`` during the flow."""
        R = np.zeros((self.nchi, self.nchi))
        R[:self.n, :self.n] = self.sys.A_at(s, k)
        R[:self.n, self.iu] = self.sys.B_u
        if self.nw:
            R[:self.n, self.iw] = self.sys.B_w_at(k)
        return R

    def before(self, s: float) -> np.ndarray:
        """``zeta- = L(s) v`` at a jump."""
        L = np.zeros((self.nchi, self.nv))
        L[:, :self.nchi] = self.M(s)
        return L

    def after(self, s: float) -> np.ndarray:
        """``zeta+ = L(s) v`` at a jump."""
        n, nu, d = self.n, self.nu, self.d
        L = np.zeros((self.nchi, self.nv))
        L[:n, :n] = self.sys.E(s)
        p0 = self.ip.start
        newest = self.newest
        if d:
            L[self.iu, p0:p0 + nu] = np.eye(nu)
            for i in range(d - 1):
                L[p0 + i * nu:p0 + (i + 1) * nu, p0 + (i + 1) * nu:p0 + (i + 2) * nu] = \
                    np.eye(nu)
        L[newest, :n] = self.sys.K              # the new command: K x (- psi if saturated)
        if self.npsi:
            L[newest, self.ipsi] = -np.eye(nu)
        if self.w_new:
            L[self.iw, self.nchi:self.nchi + self.w_new] = np.eye(self.nw)
            if self.sys.has_rail_feedthrough:
                L[newest, self.nchi:self.nchi + self.w_new] = self.sys.L
        law = self.sys.law
        if law is not None:                     # y = Cy x + Ya a; xi+ and the command read it
            Y = np.zeros((law.Cy.shape[0], self.nv))
            Y[:, :n] = law.Cy
            if self.na:
                Y[:, self.ia] = law.Ya
            L[newest] += law.Dc @ Y
            L[newest, self.ixi] += law.Cc
            L[self.ixi] = law.Bc @ Y
            L[self.ixi, self.ixi] += law.Ac
        # h2: no new rail sample after the impulse (w_h <- 0)
        return L

    def equality(self, s: float, k: Sequence[float]) -> np.ndarray:
        """``N(s, k) v = 0`` at a jump: ``E_rr(s) a = A_r(s, k) x + B_u,r u_h + B_w,r(k)
        w_h``, the rates' derivatives before the new command (``(0, nv)`` without them)."""
        N = np.zeros((self.na, self.nv))
        if not self.na:
            return N
        r = list(self.sys.law.rate_rows)
        N[:, self.ia] = self.sys.E(s)[np.ix_(r, r)]
        N[:, :self.n] = -self.sys.A_at(s, k)[r]
        N[:, self.iu] = -self.sys.B_u[r]
        if self.nw:
            N[:, self.iw] = -self.sys.B_w_at(k)[r]
        return N

    def impulse(self) -> np.ndarray:
        """``chi_0 = B0 e`` (nchi, nw) just after a unit rail sample ``e`` from rest (H2):
        the held rail and, where the law reads the rail, the newest command (a dynamic law
        measured the car before the sample: nothing)."""
        B0 = np.zeros((self.nchi, self.nw))
        B0[self.iw] = np.eye(self.nw)
        if self.sys.has_rail_feedthrough:
            B0[self.newest] = self.sys.L
        return B0

    def z_rows(self) -> np.ndarray:
        """``z = Z v`` at the jump (the output at the sample)."""
        Z = np.zeros((self.nz, self.nv))
        Z[:, :self.n] = self.sys.C
        return Z


def _hybrid_loop(sys: SampledSystem, s: float, k: Sequence[float] = ()
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`SampledSystem.loop_matrices` of a dynamic law: the jump (the rates'
    derivatives solved from their equations) then the flow over one period, by matrix
    exponential, on ``chi`` at the samples (before the jump)."""
    h = _Hybrid(sys, "hinf")
    Minv = np.linalg.inv(h.M(s))
    J = h.after(s)[:, :h.nchi + h.w_new]             # v without a (no psi: linear law)
    if h.na:
        N = h.equality(s, k)
        a_of = -np.linalg.solve(N[:, h.ia], N[:, :h.nchi + h.w_new])   # a = a_of (chi, w)
        J = J + h.after(s)[:, h.ia] @ a_of
    J = Minv @ J
    F = expm(Minv @ h.rate(s, k) * sys.sample_time_s)
    Phi, Gamma = F @ J[:, :h.nchi], F @ J[:, h.nchi:]
    return Phi, Gamma, h.z_rows()[:, :h.nchi]


def _quad(L1: np.ndarray, P: Any, L2: np.ndarray) -> Any:
    return L1.T @ P @ L2


#: a knot of the Lyapunov matrix: (P0, P_s, P_k1, ...), Pi(s, k) = P0 + s P_s + sum k_l P_kl
Knot = tuple[Any, ...]


def _at(P: Knot, s: float, k: Sequence[float] = ()) -> Any:
    out = P[0] + s * P[1] if s else P[0]
    for kl, Pl in zip(k, P[2:], strict=False):
        if kl:
            out = out + kl * Pl
    return out


def _bernstein(f: Any, n_tol: int, k_copies: int) -> list[Any]:
    """Bernstein coefficients of the diagonal of a multi-affine ``f(s1, s2, s3, kP, kA)``
    (``kP``, ``kA``: a copy of the tolerance parameters for the Lyapunov matrix and for
    ``A``; ``k_copies`` = 1 when only the Lyapunov matrix depends on them): for each
    multi-index, the mean of ``f`` over the corners with those counts of coordinates at 1.
    All of them negative definite => ``f(s, s, s, k, k)`` negative definite on the box."""
    groups: dict[tuple[int, ...], list[Any]] = {}
    for sc in itertools.product((0.0, 1.0), repeat=3):
        for kc in itertools.product((0.0, 1.0), repeat=n_tol * k_copies):
            kP = kc[:n_tol]
            kA = kc[n_tol:] if k_copies == 2 else kP
            key = (int(sum(sc)),) + tuple(int(kP[i] + (kA[i] if k_copies == 2 else 0))
                                          for i in range(n_tol))
            groups.setdefault(key, []).append(_sym(f(*sc, kP, kA)))
    return [sum(g) / len(g) for _key, g in sorted(groups.items())]


def _flow(h: _Hybrid, knots: list[Knot], j: int, end: int) -> list[Any]:
    """Bernstein coefficients of ``T dW/dt`` on piece ``j`` at its end ``end`` (0/1), in
    normalised time (``N (Pi_(j+1) - Pi_j)`` + ``T He(M' Pi R)``)."""
    N = len(knots) - 1
    T = h.sys.sample_time_s
    lo, hi = knots[j], knots[j + 1]
    at = knots[j + end]

    def f(s1: float, s2: float, s3: float, kP: tuple, kA: tuple) -> Any:
        dP = _at(hi, s2, kP) - _at(lo, s2, kP)
        Pe = _at(at, s2, kP)
        R = h.rate(s3, kA)
        return (N * _quad(h.M(s1), dP, h.M(s3))
                + T * (_quad(h.M(s1), Pe, R) + _quad(R, Pe, h.M(s1))))
    return _bernstein(f, h.sys.n_tol, 2)


#: the dead zone's sector condition in the jump: ``(T, G)`` with ``psi' diag(T) (psi - G x)
#: <= 0`` (``G = K``: the global condition; another ``G``: the generalised, regional one,
#: valid where ``|(K - G) x| <= u0``); either may be a CVXPY expression, not both
Sector = tuple[Any, Any]


def _jump(h: _Hybrid, first: Knot, last: Knot, mu: Any, sector: Sector | None = None,
          multiplier: Any = None) -> list[Any]:
    """Bernstein coefficients of the jump condition (``|z|^2 = v' Z' Z v`` added as the
    constant matrix it is, not by a Schur complement: a smaller PSD block; saturated: minus
    the S-procedure term ``2 psi' T (psi - G x)`` of the dead zone's sector condition,
    ``sector = (T, G)``, ``T >= 0`` the diagonal; a dynamic law's accelerometers: plus
    Finsler's ``He(Y(s) N(s, k))`` with the equality :meth:`_Hybrid.equality` and the
    multiplier ``Y(s) = Y0 + s Y1``, ``multiplier = (Y0, Y1)`` (each (nv, na)), which makes
    the condition hold on the subspace ``N v = 0`` where the sampled rates' derivatives are
    what the car's equations say)."""
    Z = h.z_rows()
    ZZ = Z.T @ Z
    if h.npsi:
        Spsi = np.zeros((h.npsi, h.nv))
        Spsi[:, h.ipsi] = np.eye(h.npsi)
        Sx = np.zeros((h.n, h.nv))
        Sx[:, :h.n] = np.eye(h.n)
        t_diag, G = sector
        T = cp.diag(t_diag) if isinstance(t_diag, cp.Expression) else np.diag(t_diag)
        sector_term = 2 * (Spsi.T @ T @ (Spsi - G @ Sx))

    def f(s1: float, s2: float, s3: float, kP: tuple, kA: tuple) -> Any:
        core = (_quad(h.after(s1), _at(first, s2, kP), h.after(s3))
                - _quad(h.before(s1), _at(last, s2, kP), h.before(s3)))
        if h.w_new:
            sel = np.zeros((h.w_new, h.nv))
            sel[:, h.nchi:h.nchi + h.w_new] = np.eye(h.w_new)
            core = core - mu * (sel.T @ sel)
        if h.npsi:
            core = core - sector_term
        if h.na:
            Y = multiplier[0] + s1 * multiplier[1] if s1 else multiplier[0]
            YN = Y @ h.equality(s3, kA)
            core = core + YN + YN.T
        return core + ZZ if h.nz else core
    # the equality reads A(s, k): a second copy of the tolerance parameters
    return _bernstein(f, h.sys.n_tol, 2 if h.na and h.sys.n_tol else 1)


def _conditions(h: _Hybrid, knots: list[Knot], mu: Any, sector: Sector | None = None,
                multiplier: Any = None) -> list[Any]:
    """Every matrix that must be negative definite (flow and jump Bernstein coefficients;
    ``multiplier``: Finsler's ``Y`` of a dynamic law's accelerometers, :func:`_jump`)."""
    out = []
    for j in range(len(knots) - 1):
        for end in (0, 1):
            out += _flow(h, knots, j, end)
    out += _jump(h, knots[0], knots[-1], mu, sector, multiplier)
    return out


def _positivity(h: _Hybrid, knots: list[Knot], margin: float) -> list[Any]:
    """``Pi(tau_j, s, k) >= margin I`` at the given knots and the corners of the load x
    tolerance box (so on all of it: ``Pi`` is jointly affine in ``s`` and ``k``). The first
    knot's is enough in exact arithmetic: the jump condition restricted to ``(chi-, 0, 0)``
    (no new rail, no dead zone) gives ``M' Pi(T) M >= M+' Pi(0) M+ + margin I > 0``, and the
    flow condition integrated backwards over each piece gives every interior knot's. Without
    any, the conditions alone say only ``Pi(T) > L' Pi(T) L`` for the loop's monodromy ``L``,
    which proves ``Pi(T) > 0`` only where the loop is stable -- so the lean attempt of
    :func:`_attempt`, which poses none, leaves positivity to the a-posteriori check of every
    knot at every corner (exact, for the same affinity), and is followed by the full SDP if
    that check fails. Without the knots after the first, Clarabel crashed on an infeasible
    regional SDP instead of reporting it infeasible (measured; the regional steps pass every
    knot)."""
    return [_at(P, s, k) >> margin * np.eye(h.nchi) for P in knots for s, k in _box_corners(h.sys)]


def _box_corners(sys: SampledSystem) -> list[tuple[float, tuple[float, ...]]]:
    """``(s, k)`` at every corner of the load x tolerance box."""
    return [(s, k) for s in (0.0, 1.0) for k in sys.tolerance_corners()]


def _unstable_at(sys: SampledSystem, samples: int = 21) -> tuple[float, tuple] | None:
    for s in np.linspace(0.0, 1.0, samples):
        for k in sys.tolerance_corners():
            Phi = sys.loop_matrices(float(s), k)[0]
            if np.abs(np.linalg.eigvals(Phi)).max() >= 1.0:
                return float(s), k
    return None


def _numeric_worst(h: _Hybrid, knots: list[Knot], mu: float | None,
                   sector: Sector | None = None, multiplier: Any = None
                   ) -> tuple[float, float]:
    worst, cond = -np.inf, 1.0
    for M in _conditions(h, knots, mu, sector, multiplier):
        ev = np.linalg.eigvalsh(M)
        worst = max(worst, float(ev.max()))
        cond = max(cond, float(np.abs(ev).max() / max(np.abs(ev).min(), 1e-300)))
    return worst, cond


def _bound_of(h: _Hybrid, knots: list[Knot], kind: str,
              mu: float | None, sector: Sector | None = None, multiplier: Any = None
              ) -> tuple[float | None, float, float]:
    """The bound the returned matrices prove (None: they prove nothing), largest eigenvalue
    of the conditions, their condition number."""
    for P in knots:
        for s, k in _box_corners(h.sys):
            if np.linalg.eigvalsh(_sym(_at(P, s, k))).min() <= 0:
                return None, float("inf"), float("nan")
    worst, cond = _numeric_worst(h, knots, mu, sector, multiplier)
    if kind not in ("hinf", "saturated"):
        if worst >= 0:
            return None, worst, cond
        if kind == "h2":
            B0 = h.impulse()
            trace = max(float(np.trace(B0.T @ _at(knots[0], s, k) @ B0))
                        for s, k in _box_corners(h.sys))
            return float(np.sqrt(trace)), worst, cond
        return 0.0, worst, cond
    if worst >= 0:              # mu a hair short: the smallest mu these matrices prove
        mu = smallest_proven_level(
            lambda m: _numeric_worst(h, knots, m, sector, multiplier)[0], mu)
        if mu is None:
            return None, worst, cond
        worst, cond = _numeric_worst(h, knots, mu, sector, multiplier)
    return float(np.sqrt(mu)), worst, cond


def _one(sys: SampledSystem, kind: str, solver: str, margin: float, pieces: int,
         on_step: Callable[[int, float, float, float], None] | None = None) -> Certificate:
    details: dict[str, Any] = {"lyapunov": f"clock-dependent ({pieces} pieces), affine in load",
                               "delay_samples": sys.delay_samples,
                               "sample_time_s": sys.sample_time_s}
    data_cond = float(max(np.linalg.cond(sys.E(s)) for s in (0.0, 1.0))
                      * max(np.abs(A).max() for A in (sys.A, *sys.A_tol)))
    bad = _unstable_at(sys)
    if bad is not None:
        s_bad, corner = bad
        where = "" if not corner else \
            f", tolerance corner {tuple(int(c) for c in corner)} (0: low end, 1: high end)"
        return Certificate(kind, "not_certified", None, solver,
                           f"sampled loop unstable at load fraction s = {s_bad:g}{where} "
                           "(eigenvalue of modulus >= 1): no LMI posed", 0.0, margin,
                           data_condition_number=data_cond,
                           what_to_try="stabilise the sampled loop first (another gain, a "
                                       "shorter delay or a faster controller)",
                           details=dict(details, unstable_at_s=s_bad,
                                        unstable_corner=list(corner)))
    h = _Hybrid(sys, kind)
    if solver == "ipm":     # the built-in method's lean SDP alone (Clarabel: _solve_job)
        return _attempt(h, "ipm", margin, pieces, details, data_cond, lean=True,
                        on_step=on_step)
    if solver != "clarabel":
        return _attempt(h, solver, margin, pieces, details, data_cond, lean=False)
    lean = _attempt(h, solver, margin, pieces, details, data_cond, lean=True)
    if lean.certified or lean.status == "infeasible":   # the lean SDP is a relaxation: a
        return lean                                       # proof it is infeasible is final
    full = _attempt(h, solver, margin, pieces, details, data_cond, lean=False)
    full.solve_time_s += lean.solve_time_s
    full.details["lean_attempt"] = lean.status
    return full


def _attempt(h: _Hybrid, solver: str, margin: float, pieces: int, details: dict[str, Any],
             data_cond: float, lean: bool,
             on_step: Callable[[int, float, float, float], None] | None = None
             ) -> Certificate:
    """One SDP of :func:`_one`. ``lean``: no positivity constraint on ``Pi`` with one clock
    piece (the default), the first knot's with more (the a-posteriori check of
    :func:`_bound_of` tests every knot at every corner of the load x tolerance box, which is
    exact: ``Pi`` is affine there; see :func:`_positivity`) and,
    except for H2, :data:`.lmi.FAST_CLARABEL`. On the car the positivity blocks were a
    seventh of the SDP and slowed Clarabel's convergence: without them the bundled PD's
    H-infinity blocks took 23 / 31 iterations instead of 24 / 29 and 14.1 s of solver time
    instead of 18.2 s; the sky-hook's 12 / 28 instead of 25 / 32 (12.0 s, was 24.1 s), and the
    H2 bounds came out tighter (PD 0.333 / 0.540 against 0.352 / 0.574 per block). The lean
    SDP has fewer constraints, so a certificate from it that passes the check is one of the
    full SDP and an infeasibility proof of it one for the full SDP too; any other outcome
    (inaccurate, a crash, a failed check) is followed by the full attempt (every knot,
    Clarabel's defaults), whose outcome is reported (``details["lean_attempt"]``: how the
    lean one ended)."""
    sys, kind = h.sys, h.kind
    knots = [tuple(cp.Variable((h.nchi, h.nchi), symmetric=True)
                   for _ in range(2 + sys.n_tol)) for _ in range(pieces + 1)]
    mu = cp.Variable(nonneg=True) if kind in ("hinf", "saturated") else None
    nu = cp.Variable(nonneg=True) if kind == "h2" else None
    sector = cp.Variable(h.npsi, nonneg=True) if h.npsi else None
    Y = (cp.Variable((h.nv, h.na)), cp.Variable((h.nv, h.na))) if h.na else None
    cons = [M + margin * np.eye(M.shape[0]) << 0
            for M in _conditions(h, knots, mu, None if sector is None else (sector, sys.K),
                                 Y)]
    positive = knots
    if lean:    # none with one clock piece; with more, the first knot's (without it Clarabel
        positive = knots[:1] if pieces > 1 else []   # crashed on the tests' two-state loop)
    cons += _positivity(h, positive, margin)
    if kind == "h2":
        B0 = h.impulse()
        for s, k in _box_corners(sys):
            cons.append(cp.trace(B0.T @ _at(knots[0], s, k) @ B0) <= nu)
    objective = mu if mu is not None else (nu if kind == "h2" else cp.Constant(0.0))
    prob = cp.Problem(cp.Minimize(objective), cons)
    # H2: the fast settings took more iterations and ended 1-3 % looser (measured)
    status, elapsed, info = _solve(prob, solver, fast=lean and kind != "h2", use_ipm=True,
                                   on_step=on_step)
    details = dict(details, **info, lean=lean)
    if status == "infeasible":
        return Certificate(kind, "not_certified", None, solver, status, elapsed, margin,
                           data_condition_number=data_cond,
                           what_to_try="no certificate with this Lyapunov structure (not a "
                                       "proof of instability): try more clock pieces",
                           details=details)
    if status != "optimal":
        return Certificate(kind, "solver_failure", None, solver, status, elapsed, margin,
                           data_condition_number=data_cond,
                           what_to_try=_TRY.get(solver, ""), details=details)
    values = [tuple(np.asarray(P.value) for P in knot) for knot in knots]
    sector_v = None if sector is None else np.asarray(sector.value, float)
    Y_v = None if Y is None else tuple(np.asarray(y.value, float) for y in Y)
    mu_v = None if mu is None else float(mu.value)
    bound, worst, cond = _bound_of(h, values, kind, mu_v,
                                   None if sector_v is None else (sector_v, sys.K), Y_v)
    if sector_v is not None:
        details["sector_multiplier"] = sector_v.tolist()
    if bound is None:
        return Certificate(kind, "solver_failure", None, solver,
                           f"{status}, but the a-posteriori check failed (largest eigenvalue "
                           f"{worst:.3g})", elapsed, margin, worst, cond, data_cond,
                           what_to_try=_TRY.get(solver, ""), details=details)
    if mu is not None:
        details["solver_bound"] = float(np.sqrt(max(float(mu.value), 0.0)))
    # what a check of a larger system built from this block needs (_checked_whole)
    matrices = {"knots": values, "multiplier": Y_v, "mu": None if bound is None or kind !=
                "hinf" else bound ** 2} if sys.law is not None else {}
    return Certificate(kind, "certified", bound, solver, status, elapsed, margin, worst, cond,
                       data_cond, details=details, matrices=matrices)


#: a dynamic law's entries below this fraction of the geometric mean of their row's and
#: column's largest do not join its subsystems: the Riccati solutions' round-off couples the
#: comfort LQG's x and y families at ~5e-8 of that. The certificate is then checked on the
#: whole loop (:func:`_checked_whole`), so nothing dropped is assumed away
LAW_COUPLING_DUST = 1e-6

#: one subsystem: indices of its states, commands, rails, outputs, law states, measurements
_Block = tuple[np.ndarray, ...]


def _relative(M: np.ndarray) -> np.ndarray:
    """Each entry of a law matrix over the geometric mean of its row's and column's largest
    (0 where both are zero)."""
    a = np.abs(M)
    if a.size == 0:
        return a
    scale = np.sqrt(np.outer(a.max(axis=1), a.max(axis=0)))
    return np.divide(a, scale, out=np.zeros_like(a), where=scale > 0)


def _split_indices(sys: SampledSystem) -> tuple[list[_Block], float]:
    """The subsystems no matrix couples (exact zeros; a dynamic law's entries: above
    :data:`LAW_COUPLING_DUST`) and the largest law entry dropped, relative to its scale."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    n, nu, nw = sys.n, sys.B_u.shape[1], sys.B_w.shape[1]
    law = sys.law
    nc, ny = (0, 0) if law is None else (law.nc, law.Cy.shape[0])
    ic, iy = n + nu + nw, n + nu + nw + nc
    link = np.zeros((iy + ny, iy + ny), bool)
    blk = (sys.E0 != 0) | (sys.E1 != 0)
    for A in (sys.A, *sys.A_tol):
        blk |= A != 0
    if sys.A1 is not None:
        blk |= sys.A1 != 0
    link[:n, :n] = blk
    link[:n, n:n + nu] = sys.B_u != 0
    link[n:n + nu, :n] = sys.K != 0
    link[:n, n + nu:ic] = sys.B_w != 0
    for B in sys.B_tol:
        link[:n, n + nu:ic] |= B != 0
    if sys.L is not None:
        link[n:n + nu, n + nu:ic] = sys.L != 0
    for row in sys.C != 0:                         # an output joins the states it reads
        for a, b in itertools.pairwise(np.flatnonzero(row)):
            link[a, b] = True
    law_blocks = []
    if law is not None:
        link[iy:, :n] = law.Cy != 0
        rr = np.asarray(law.rate_rows, int)
        for j in range(ny):
            link[iy + j, rr[law.Ya[j] != 0]] = True
        law_blocks = [(law.Ac, slice(ic, iy), slice(ic, iy)),
                      (law.Bc, slice(ic, iy), slice(iy, None)),
                      (law.Cc, slice(n, n + nu), slice(ic, iy)),
                      (law.Dc, slice(n, n + nu), slice(iy, None))]
        for M, rows, cols in law_blocks:
            link[rows, cols] |= _relative(M) > LAW_COUPLING_DUST
    link |= link.T
    count, labels = connected_components(csr_matrix(link), directed=False)
    dropped = 0.0           # the largest law entry between two subsystems, relative
    for M, rows, cols in law_blocks:
        across = (labels[rows][:, None] != labels[cols][None, :]) & (M != 0)
        if np.any(across):
            dropped = max(dropped, float(_relative(M)[across].max()))
    out = []
    for b in range(count):
        st = np.flatnonzero(labels[:n] == b)
        if st.size == 0:
            continue
        out.append((st, np.flatnonzero(labels[n:n + nu] == b),
                    np.flatnonzero(labels[n + nu:ic] == b),
                    np.asarray([i for i, row in enumerate(sys.C != 0) if np.any(row[st])], int),
                    np.flatnonzero(labels[ic:iy] == b), np.flatnonzero(labels[iy:] == b)))
    return out, dropped


def _subsystem(sys: SampledSystem, block: _Block) -> SampledSystem:
    st, us, ws, zs, cs, ys = block
    ix = np.ix_(st, st)
    law = None
    if sys.law is not None:
        lw = sys.law
        mine = [i for i, r in enumerate(lw.rate_rows) if r in set(st.tolist())]
        where = {int(r): i for i, r in enumerate(st)}
        law = SampledLaw(lw.Ac[np.ix_(cs, cs)], lw.Bc[np.ix_(cs, ys)], lw.Cc[np.ix_(us, cs)],
                         lw.Dc[np.ix_(us, ys)], lw.Cy[np.ix_(ys, st)],
                         lw.Ya[np.ix_(ys, mine)],
                         tuple(where[int(lw.rate_rows[i])] for i in mine))
    return SampledSystem(
        sys.E0[ix], sys.E1[ix], sys.A[ix], sys.B_u[np.ix_(st, us)],
        sys.B_w[np.ix_(st, ws)], sys.K[np.ix_(us, st)], sys.C[np.ix_(zs, st)],
        sys.sample_time_s, sys.delay_samples,
        None if sys.A1 is None else sys.A1[ix], tuple(A[ix] for A in sys.A_tol),
        None if sys.L is None else sys.L[np.ix_(us, ws)],
        tuple(B[np.ix_(st, ws)] for B in sys.B_tol), law)


def split_sampled(sys: SampledSystem) -> list[SampledSystem]:
    """The sampled loop as independent subsystems (states, commands and rails no matrix
    couples; exact zeros only, and a dynamic law's entries above
    :data:`LAW_COUPLING_DUST` of their scale), e.g. the x and y families of a symmetric car.

    Parameters
    ----------
    sys : SampledSystem
        The loop.
    """
    blocks, _dropped = _split_indices(sys)
    if len(blocks) == 1:
        return [sys]
    return [_subsystem(sys, b) for b in blocks]


def _for_kind(sys: SampledSystem, kind: str) -> SampledSystem:
    """The system a kind's SDP sees (stability: no rails, no output)."""
    if kind != "stability":
        return sys
    return replace(sys, B_w=np.zeros((sys.n, 0)), C=np.zeros((0, sys.n)), L=None, B_tol=())


def block_chi(h: _Hybrid, block: _Block) -> np.ndarray:
    """Where a block's ``chi = (x, u_h, w_h, p, xi)`` sits in the whole loop's (``h``: the
    whole loop's hybrid system; its rails only if ``h`` has any)."""
    st, us, ws, _zs, cs, _ys = block
    ws = ws if h.nw else np.zeros(0, int)
    return np.concatenate([st, h.n + us, h.n + h.nu + ws]
                          + [h.ip.start + i * h.nu + us for i in range(h.d)]
                          + [h.ixi.start + cs]).astype(int)


def _checked_whole(sys: SampledSystem, kind: str, blocks: list[_Block], parts: list[Certificate],
                   combined: Certificate, dropped: float) -> Certificate:
    """The blocks' certificates of a dynamic law split at :data:`LAW_COUPLING_DUST`, checked
    on the whole loop: the block-diagonal Lyapunov matrices and multipliers in the whole
    loop's conditions (the law's dropped cross terms included), the bound the check proves
    (H-infinity: from the largest block level up)."""
    h = _Hybrid(_for_kind(sys, kind), kind)
    n_knots = len(parts[0].matrices["knots"])
    n_comp = len(parts[0].matrices["knots"][0])
    knots = [[np.zeros((h.nchi, h.nchi)) for _ in range(n_comp)] for _ in range(n_knots)]
    Y = (np.zeros((h.nv, h.na)), np.zeros((h.nv, h.na))) if h.na else None
    for block, part, sub in zip(blocks, parts, [_subsystem(sys, b) for b in blocks],
                                strict=True):
        st, ws = block[0], block[2] if h.nw else np.zeros(0, int)
        chi = block_chi(h, block)
        for j, knot in enumerate(part.matrices["knots"]):
            for c, P in enumerate(knot):
                knots[j][c][np.ix_(chi, chi)] = P
        if Y is not None:
            hb = _Hybrid(_for_kind(sub, kind), kind)
            rr_full = {int(r): i for i, r in enumerate(sys.law.rate_rows)}
            a_idx = np.asarray([rr_full[int(st[r])] for r in sub.law.rate_rows], int)
            v = np.concatenate([chi, h.nchi + ws if h.w_new else np.zeros(0, int),
                                h.ia.start + a_idx])
            rows = np.r_[np.arange(hb.nchi + hb.w_new), np.arange(hb.ia.start, hb.ia.stop)]
            for whole, mine in zip(Y, part.matrices["multiplier"], strict=True):
                whole[np.ix_(v, a_idx)] = mine[rows]
    mu = max(p.matrices["mu"] for p in parts) if kind == "hinf" else None
    bound, worst, cond = _bound_of(h, [tuple(k) for k in knots], kind, mu, None, Y)
    details = dict(combined.details, whole_loop_check={
        "max_eigenvalue": worst, "law_coupling_dropped_relative": dropped,
        "blocks_bound": combined.bound})
    if bound is None:
        return Certificate(kind, "solver_failure", None, combined.solver,
                           "the blocks' certificates fail on the whole loop (the law's cross "
                           f"terms up to {dropped:.1e} of their scale; largest eigenvalue "
                           f"{worst:.3g})", combined.solve_time_s, combined.margin, worst, cond,
                           combined.data_condition_number,
                           what_to_try="certify without splitting (split=False; slow)",
                           details=details)
    return replace(combined, bound=max(bound, combined.bound) if kind != "stability" else 0.0,
                   check_max_eigenvalue=worst, lmi_condition_number=cond, details=details)


def sampled_certificate(sys: SampledSystem, kind: str, solver: str = "clarabel",
                        margin: float = 1e-6, pieces: int = DEFAULT_PIECES,
                        split: bool = True) -> Certificate:
    """Stability, H-infinity or H2 certificate of the sampled loop over the whole envelope.

    Parameters
    ----------
    sys : SampledSystem
        The loop (scaled), affine in the load.
    kind : str
        One of :data:`KINDS`: ``"stability"``, ``"hinf"``, ``"h2"`` or ``"saturated"``.
    solver : str
        SDP solver: ``"ipm"`` (the built-in normal-equations method of
        :mod:`.normal_ipm` at every margin, then Clarabel's path if it gave no certificate
        or proof; the default of ``elevdesign certify``), ``"clarabel"`` or ``"scs"``.
    margin : float
        Strictness margin of every condition (scaled units).
    pieces : int
        Pieces of the clock-dependent Lyapunov matrix over one sample interval (>= 1).
    split : bool
        Certify decoupled subsystems apart (H-infinity: the largest bound; H2: root of the
        sum of squares).

    Returns
    -------
    Certificate
    """
    return sampled_certificates(sys, (kind,), solver, margin, pieces, split, workers=1)[kind]


def _jobs(sys: SampledSystem, kinds: Sequence[str], split: bool
          ) -> list[tuple[str, SampledSystem]]:
    for kind in kinds:
        if kind not in KINDS:
            raise ValueError(f"kind {kind!r}: choose one of {', '.join(KINDS)}")
    blocks = split_sampled(sys) if split else [sys]
    return [(kind, _for_kind(b, kind)) for kind in kinds for b in blocks]


def _expected_cost(kind: str, block: SampledSystem) -> float:
    """A rough relative solve time of one SDP: ``nchi^6`` (unknowns ~ ``nchi^2``, PSD blocks
    ~ ``nchi^2`` entries each; an interior-point step costs about unknowns^2 x entries),
    H2 first among equals (it took the most iterations)."""
    return _Hybrid(block, kind).nchi ** 6 * (1.2 if kind == "h2" else 1.0)


#: seconds between two step reports of one block's SDPs (none for a block that ends sooner)
STEP_REPORT_EVERY_S = 20.0


class _StepReport:
    """The built-in IPM's per-step report of one block's SDPs, through a job's ``progress``:
    a line every :data:`STEP_REPORT_EVERY_S` seconds at most, the first that long after the
    block started (a short SDP says nothing more than that it ended). Picklable when
    ``progress`` is, so a worker process reports through the same callable."""

    def __init__(self, progress: Callable[[str], None], label: str) -> None:
        self.progress, self.label, self.every_s = progress, label, STEP_REPORT_EVERY_S
        self.t0 = self.last = time.perf_counter()      # made where the job runs

    def __call__(self, step: int, pres: float, dres: float, gap: float) -> None:
        now = time.perf_counter()
        if now - self.last < self.every_s:
            return
        self.last = now
        self.progress(f"{self.label}: IPM step {step} ({now - self.t0:.0f} s into the "
                      f"block), primal residual {pres:.1e}, dual {dres:.1e}, objectives' "
                      f"gap {gap:.1e}")


#: why a dynamic law's block does not go on to Clarabel after the built-in IPM
DYNAMIC_NO_CLARABEL = ("Clarabel not tried: it failed every dynamic-law SDP measured (the "
                       "one-mass tests' laws in two state scalings, the bundled car's x "
                       "block after 24 min)")


def _solve_job(args: tuple[str, SampledSystem, str, float, int, Any]) -> Certificate:
    """One block's certificate, with the margin retries. ``solver="ipm"``: the built-in
    method at every margin first, Clarabel's lean-then-full path (with its own retries) only
    if none gave a certificate or a proof of infeasibility -- the sky-hook's sampled comfort
    channel needed the IPM's third margin, and Clarabel's two failed margins in between had
    cost 10 min (``details.ipm_attempt``: how the IPM ended) -- and never for a dynamic
    law's block (:data:`DYNAMIC_NO_CLARABEL`). ``progress`` (the sixth entry, or None):
    the IPM's steps, :class:`_StepReport`."""
    kind, block, solver, margin, pieces, progress = args
    on_step = None if progress is None else _StepReport(
        progress, f"{kind} SDP on {_Hybrid(block, kind).nchi} states")
    cert = _with_margin_retries(lambda m: _one(block, kind, solver, m, pieces, on_step),
                                margin)
    if solver != "ipm" or cert.certified or cert.outcome == "not_certified":
        return cert
    if block.law is not None:
        cert.details = dict(cert.details, clarabel=DYNAMIC_NO_CLARABEL)
        cert.what_to_try = ("no solver here solves this dynamic law's SDP yet "
                            "(docs/CERTIFICATES.md, 'Dynamic laws on the car's sensors'): "
                            "the report's true norms at 21 loads are computed, not certified")
        return cert
    fallback = _with_margin_retries(lambda m: _one(block, kind, "clarabel", m, pieces), margin)
    fallback.details = dict(fallback.details, ipm_attempt=cert.status)
    fallback.solve_time_s += cert.solve_time_s
    return fallback


def _picklable(obj: Any) -> bool:
    import pickle

    try:
        pickle.dumps(obj)
    except Exception:          # lambdas, closures: no step reports from worker processes
        return False
    return True


def sampled_certificates(sys: SampledSystem, kinds: Sequence[str] = ("stability", "hinf", "h2"),
                         solver: str = "clarabel", margin: float = 1e-6,
                         pieces: int = DEFAULT_PIECES, split: bool = True, workers: int = 1,
                         progress: Callable[[str], None] | None = None
                         ) -> dict[str, Certificate]:
    """Several certificates of one sampled loop, each block's SDP on its own worker process
    (``workers > 1``; the same numbers as one process with Clarabel; with the built-in IPM
    to about 1e-6 relative: a worker's BLAS runs one thread, the main process's several, and
    their sums round differently -- the bundled PD's H-infinity bound 24.8487937 on 2
    workers, 24.8488047 in one process).

    Parameters
    ----------
    sys : SampledSystem
        The loop (scaled), affine in the load.
    kinds : sequence of str
        Any of :data:`KINDS` (``"saturated"``: the L2 gain with the command saturated).
    solver : str
        SDP solver: ``"ipm"`` (the built-in normal-equations method of
        :mod:`.normal_ipm` at every margin, then Clarabel's path if it gave no certificate
        or proof; the default of ``elevdesign certify``), ``"clarabel"`` or ``"scs"``.
    margin : float
        Strictness margin of every condition (scaled units).
    pieces : int
        Pieces of the clock-dependent Lyapunov matrix over one sample interval (>= 1).
    split : bool
        Certify decoupled subsystems apart (H-infinity: the largest bound; H2: root of the
        sum of squares).
    workers : int
        Processes for the SDPs (1: all here).
    progress : callable, optional
        Called with a short message as each SDP finishes and, with the built-in IPM, every
        :data:`STEP_REPORT_EVERY_S` of a long one (from worker processes only if
        ``progress`` can be pickled: a module-level function or an instance of a
        module-level class).

    Returns
    -------
    dict of str to Certificate
    """
    if int(pieces) < 1:
        raise ValueError(f"pieces {pieces!r}: must be >= 1")
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    jobs = _jobs(sys, kinds, split)
    steps = progress if progress is not None and (workers <= 1 or _picklable(progress)) \
        else None
    args = [(kind, block, solver, margin, int(pieces), steps) for kind, block in jobs]
    from ..process_pool import map_in_pool

    # the largest SDPs first, so that two workers end together
    order = sorted(range(len(jobs)), key=lambda i: _expected_cost(*jobs[i]), reverse=True)
    largest = _Hybrid(jobs[order[0]][1], jobs[order[0]][0]).nchi
    say(f"sampled certificate: {len(jobs)} SDPs on {max(1, int(workers))} worker(s), the "
        f"largest on {largest} states" + (" (a dynamic law: minutes per SDP)"
                                          if sys.law is not None else ""))
    solved = map_in_pool(_solve_job, [args[i] for i in order], workers,
                         lambda k, n: say(f"sampled certificate: {k} of {n} SDPs solved"))
    parts = [cert for _i, cert in sorted(zip(order, solved, strict=True), key=lambda t: t[0])]
    out = {}
    for kind in kinds:
        mine = [c for (k, _b), c in zip(jobs, parts, strict=True) if k == kind]
        cert = mine[0] if len(mine) == 1 else _combined(kind, mine)
        if split and cert.certified and len(mine) > 1:
            blocks, dropped = _split_indices(sys)
            if dropped:
                cert = _checked_whole(sys, kind, blocks, mine, cert, dropped)
        # lean: every block's answer came from its lean SDP; lean_attempt: how the lean SDP
        # ended in the blocks where the full one decided; ipm_attempt: how the built-in IPM
        # ended in the blocks where Clarabel decided (every block's, not the binding one's)
        attempts = {key: [c.details[key] for c in mine if key in c.details]
                    for key in ("lean_attempt", "ipm_attempt")}
        cert.details = {k: v for k, v in cert.details.items() if k not in attempts}
        cert.details.update(wall_time_s=time.perf_counter() - t0,
                            lean=all(c.details.get("lean", False) for c in mine))
        cert.details.update({key: "; ".join(found) for key, found in attempts.items() if found})
        out[kind] = cert
    return out
