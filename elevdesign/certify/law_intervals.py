"""H-infinity and H2 certificates of a dynamic law's sampled loop, one load interval at a time.

The hybrid certificate of :mod:`.sampled` keeps the flow continuous and affine in the load;
for the comfort LQG's loop on the bundled car its performance SDPs do not solve
(docs/CERTIFICATES.md, "Why (measured)"), while the plain discrete bounded-real LMI of the
same loop at a fixed load does, once every state is scaled to its peak gain from the rails.
This module certifies that discrete loop over a load interval ``[lo, hi]`` rigorously:

1. **A Taylor model of the loop in the load.** ``Psi(s) = [Phi(s), Gamma(s)]`` (the loop on
   ``chi`` at the samples, :meth:`SampledSystem.loop_matrices`) is analytic in ``s``: the
   flow ``exp(T M(s)^-1 R(s))`` and the jump's accelerations ``-N_a(s)^-1 N_r(s)`` with
   ``M``, ``R``, ``N`` affine. Its Taylor coefficients ``c_k`` at the centre ``s_c`` are taken
   by the trapezoidal rule on a complex circle (64 points); on ``|z - s_c| <= rho`` an
   analytic bound ``K >= ||Psi(z)||`` follows from the resolvent identities
   ``X(z) - X(s_c) = (z - s_c) (I + (z - s_c) Y)^-1 X'(s_c)`` and the log-norm bound
   ``||exp(T X)|| <= exp(T mu(X))``, so Cauchy's estimate ``||c_k|| <= K / rho^k`` bounds the
   aliasing of the computed coefficients and the series' tail: ``Psi(s) = sum_(k<=q) c_k
   (s - s_c)^k + R(s)`` with ``||R(s)||_2 <= eps`` for every ``s`` in the interval
   (:func:`loop_taylor_model`; every norm computed in floating point, the bound inflated by
   a round-off allowance).
2. **A Lyapunov matrix per interval.** The load is constant while the car runs, so a matrix
   ``P(s)`` that works for every load of the interval certifies the interval; it need not
   join the next interval's. ``P`` is affine in the load over the interval (its values at
   the ends). H-infinity: with ``Psi = Psi_q + R``, ``||R|| <= eps``, the bounded-real
   condition ``Psi' P Psi - diag(P - Cz' Cz, mu I) < 0`` is implied by ``(1 + lam) Psi_q'
   P Psi_q + (1 + 1/lam) eps^2 pbar I - diag(P - Cz' Cz, mu I) < 0`` with ``P <= pbar I``
   (Young's inequality, ``lam`` = :data:`YOUNG_PER_REMAINDER` ``eps``), a matrix polynomial
   of degree ``2 q + 1`` in the load, imposed on its Bernstein coefficients on the interval
   -- so it holds at *every* load of the interval. Summed from rest, ``sum |z_k|^2 <= mu
   sum |w_k|^2``: the discrete loop's H-infinity norm is at most ``sqrt(mu)`` at every load
   of ``[lo, hi]``. H2: ``Phi' P Phi - P + Cz' Cz < 0`` and ``Gamma' P Gamma <= W`` the same
   way, so ``||G||_2^2 = trace(Gamma' P_o Gamma) <= trace W`` (``P >= P_o``, the
   observability Gramian). (The same condition in Schur form, affine in ``Psi`` with the
   remainder by Petersen's lemma, is as tight on the one-mass case but its PSD cones of
   ``3 n`` rows took Clarabel 22 GB on the car's block of 49 states.)
   The SDP is built as a cone program directly and solved by the dense normal-equations
   IPM (Clarabel on the same data where it proves nothing): :mod:`.interval_sdp`.
3. **A-posteriori check**: the Bernstein matrices are recomputed from the solver's ``P``
   (``pbar`` its largest eigenvalue) and the bound is the smallest ``mu`` their eigenvalues
   prove (:func:`.lmi.smallest_proven_level`).

The state is scaled to each state's peak gain from the rails at the interval's centre
(:func:`rail_peak_gains`): the same loop and norm, and the scaling in which the SDP solves.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from math import comb
from typing import Any

import numpy as np
from scipy.linalg import expm

from ..errors import ModelError
from .interval_sdp import interval_cone_program, solve_interval_sdp
from .lmi import smallest_proven_level
from .sampled import SampledSystem, _Hybrid

__all__ = ["LoopTaylorModel", "IntervalCertificate", "loop_taylor_model",
           "interval_certificate", "rail_peak_gains", "FFT_POINTS",
           "YOUNG_PER_REMAINDER", "YOUNG_MAX", "YOUNG_MIN",
           "DECAY_MARGIN"]

#: points of the trapezoidal rule on the circle that gives the Taylor coefficients
FFT_POINTS = 64
#: Taylor coefficients computed (the tail beyond them is bounded by Cauchy's estimate)
_COMPUTED = 24
#: relative round-off allowance on every computed coefficient (of the largest value on the
#: circle): far above the 64-point sum's and the matrix exponential's errors
_ROUND_OFF = 1e-12
#: spectral norms are inflated by this factor (LAPACK's SVD is accurate to a few ulps)
_NORM_SAFETY = 1.0 + 1e-9
#: Young's ``lam`` in ``Psi' P Psi <= (1 + lam) Psi_q' P Psi_q + (1 + 1/lam) R' P R``: this
#: multiple of the remainder, at most :data:`YOUNG_MAX`. ``(1 + lam)`` eats into the loop's
#: slowest decay (the bundled car's 0.9 Hz mode loses 1.4e-3 of |z|^2 per sample: ``lam =
#: 1e-4`` cost 10 % of the bound), ``(1 + 1/lam) eps^2 pbar`` stays ~1e-8 for ``eps`` ~ 1e-8
YOUNG_PER_REMAINDER = 100.0
YOUNG_MAX = 1e-5
#: ... and at least this: a block with a remainder of 1e-11 keeps a penalty that the whole
#: loop's remainder on its rows (round-off allowance ~1e-10) does not multiply by 1e11
YOUNG_MIN = 1e-8
#: the Lyapunov function's decrease per sample, relative to it, that every interval SDP asks
#: beyond the bound's (the slack that absorbs a split loop's round-off coupling on the whole
#: loop; the bundled car's slowest mode decays by 1.4e-3 per sample)
DECAY_MARGIN = 1e-6
#: relative mismatch above which a map of the hybrid system is refused as not affine
_AFFINE_FIT = 1e-9


def _norm(M: np.ndarray) -> float:
    return float(np.linalg.norm(M, 2)) * _NORM_SAFETY


def rail_peak_gains(Phi: np.ndarray, G: np.ndarray, sample_time_s: float,
                    points: int = 400) -> np.ndarray:
    """Each state's largest gain from the rails over frequency (a log grid from 0.01 Hz to
    Nyquist and the modes' own frequencies), floored at 1e-3 of the largest: the diagonal
    scaling in which the dynamic law's discrete bounded-real LMI solves.

    Parameters
    ----------
    Phi, G : numpy.ndarray
        The discrete loop ``X+ = Phi X + G w``.
    sample_time_s : float
        Its sample time, s.
    points : int
        Points of the log grid.
    """
    T = float(sample_time_s)
    modes = np.angle(np.linalg.eigvals(Phi))
    theta = np.concatenate([2 * np.pi * T * np.logspace(-2, np.log10(0.5 / T), points),
                            np.abs(modes[np.abs(modes) > 0])])
    eye = np.eye(Phi.shape[0])
    peak = np.zeros(Phi.shape[0])
    for th in theta:
        peak = np.maximum(peak, np.linalg.norm(np.linalg.solve(np.exp(1j * th) * eye - Phi, G),
                                               axis=1))
    if not np.all(np.isfinite(peak)) or peak.max() <= 0:
        raise ModelError("the loop's gains from the rails are not finite (a mode on the unit "
                         "circle): no scaling for the interval certificate")
    return np.maximum(peak, 1e-3 * peak.max())


@dataclass(frozen=True)
class LoopTaylorModel:
    """``Psi(s) = [Phi(s), Gamma(s)]`` (scaled) on ``[lo, hi]``: ``sum_k c_k (s - centre)^k``
    for ``k <= degree`` plus a remainder of spectral norm at most ``remainder`` at every load
    of the interval.

    Attributes
    ----------
    lo, hi : float
        The load interval (fractions of the envelope).
    coefficients : tuple of numpy.ndarray
        ``c_0 .. c_degree``, in the scaled coordinates ``chi = scale * chi_scaled``.
    remainder : float
        The certified bound ``eps`` of ``||Psi(s) - sum_k c_k (s - centre)^k||_2``.
    scale : numpy.ndarray
        The state scaling (:func:`rail_peak_gains` at the centre).
    Cz : numpy.ndarray
        The output on the scaled state.
    radius : float
        The disc ``|z - centre| <= radius`` of Cauchy's estimate.
    analytic_bound : float
        ``K``, the bound of ``||Psi(z)||_2`` on that disc.
    group_remainders : tuple of float
        The remainder's bound on each of the ``sub_blocks`` asked for (a block of a split
        loop: its rows and its columns, or the other columns).
    """

    lo: float
    hi: float
    coefficients: tuple[np.ndarray, ...]
    remainder: float
    scale: np.ndarray
    Cz: np.ndarray
    radius: float
    analytic_bound: float
    group_remainders: tuple[float, ...] = ()

    @property
    def centre(self) -> float:
        """The interval's centre."""
        return 0.5 * (self.lo + self.hi)

    @property
    def half_width(self) -> float:
        """Half the interval's width."""
        return 0.5 * (self.hi - self.lo)

    @property
    def degree(self) -> int:
        """The polynomial's degree."""
        return len(self.coefficients) - 1

    def polynomial(self, s: float) -> np.ndarray:
        """The Taylor polynomial at load fraction ``s``.

        Parameters
        ----------
        s : float
            Load fraction.
        """
        t = s - self.centre
        return sum(c * t ** k for k, c in enumerate(self.coefficients))

    def bernstein(self) -> list[np.ndarray]:
        """The polynomial's Bernstein coefficients on the interval (``theta`` from 0 at
        ``lo`` to 1 at ``hi``): ``Psi_q = sum_i beta_i C(q, i) theta^i (1 - theta)^(q-i)``."""
        q, r = self.degree, self.half_width
        mono = [np.zeros_like(self.coefficients[0]) for _ in range(q + 1)]   # in theta
        for k, c in enumerate(self.coefficients):      # t = r (2 theta - 1)
            for j in range(k + 1):
                mono[j] = mono[j] + c * (r ** k * comb(k, j) * 2 ** j * (-1) ** (k - j))
        return [sum(comb(i, j) / comb(q, j) * mono[j] for j in range(i + 1))
                for i in range(q + 1)]


def _affine(fn: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(F0, F1)`` of a map affine in ``s`` (checked at the middle)."""
    F0, F1 = fn(0.0), fn(1.0) - fn(0.0)
    mid = fn(0.5)
    if np.abs(mid - F0 - 0.5 * F1).max() > _AFFINE_FIT * max(np.abs(F0).max(), 1.0):
        raise ModelError("the hybrid system's maps are not affine in the load")
    return F0, F1


def _resolvent(Y: np.ndarray) -> tuple[float, float]:
    """``(kappa, radius)`` with ``||(I + w Y)^-1||_2 <= kappa / (1 - |w| radius)`` for
    ``|w| radius < 1``: on the block of ``Y``'s nonzero rows and columns (the car body's
    rates: identity elsewhere) ``Y = V L V^-1``, ``kappa = max(1, cond(V))``, ``radius`` the
    spectral radius (a mass matrix's ``E^-1 E1`` is diagonalisable with real eigenvalues)."""
    idx = np.flatnonzero(np.any(Y != 0, axis=0) | np.any(Y != 0, axis=1))
    if idx.size == 0:
        return 1.0, 0.0
    lam, V = np.linalg.eig(Y[np.ix_(idx, idx)])
    sv = np.linalg.svd(V, compute_uv=False)
    if sv[-1] <= 1e-12 * sv[0]:
        raise ModelError("the load's effect on the mass matrix is not diagonalisable: no "
                         "resolvent bound for the interval certificate")
    return max(1.0, float(sv[0] / sv[-1]) * _NORM_SAFETY), float(np.abs(lam).max()) * _NORM_SAFETY


class _LoopFunction:
    """``Psi(z)`` of a dynamic law's sampled loop at a complex load fraction ``z``, scaled,
    with the pieces of its analytic bound."""

    def __init__(self, sys: SampledSystem) -> None:
        if sys.law is None:
            raise ModelError("the interval certificate is for a dynamic law's loop")
        if sys.n_tol:
            raise ModelError("the interval certificate takes no ke/ce tolerance")
        h = _Hybrid(sys, "hinf")
        self.h, self.T = h, sys.sample_time_s
        self.M0, self.M1 = _affine(h.M)
        self.R0, self.R1 = _affine(lambda s: h.rate(s, ()))
        A0, A1 = _affine(h.after)
        self.cw = slice(0, h.nchi + h.w_new)
        # the jump depends on the load only through the accelerations: M(s)^-1 after(s) is
        # the same at every load (E(s) x / E(s) and the law's rows)
        J0 = np.linalg.solve(self.M0, A0)
        z = 0.5 + 0.5j                          # and at a complex load: the Taylor model's
        J1 = np.linalg.solve(self.M0 + self.M1, A0 + A1)
        Jz = np.linalg.solve(self.M0 + z * self.M1, A0 + z * A1)
        if max(np.abs(J1 - J0).max(), np.abs(Jz - J0).max()) > _AFFINE_FIT * max(
                np.abs(J0).max(), 1.0):
            raise ModelError("the interval certificate needs a jump that depends on the load "
                             "only through the accelerometers")
        self.J_fixed = J0[:, self.cw]
        self.Q = J0[:, h.ia]
        if h.na:
            self.N0, self.N1 = _affine(lambda s: h.equality(s, ()))
        self.nchi, self.nw = h.nchi, h.w_new

    def accelerations(self, z: complex) -> np.ndarray:
        """``a(z) = -N_a(z)^-1 N_r(z)``, the rates' derivatives as a map of ``(chi, w)``."""
        N = self.N0 + z * self.N1
        return -np.linalg.solve(N[:, self.h.ia], N[:, self.cw])

    def flow(self, z: complex) -> np.ndarray:
        """``X(z) = M(z)^-1 R(z)``."""
        return np.linalg.solve(self.M0 + z * self.M1, self.R0 + z * self.R1)

    def jump(self, z: complex) -> np.ndarray:
        """The jump on ``(chi, w)``."""
        if not self.h.na:
            return self.J_fixed.astype(complex if np.iscomplexobj(z) else float)
        return self.J_fixed + self.Q @ self.accelerations(z)

    def value(self, z: complex, d: np.ndarray) -> np.ndarray:
        """``Psi(z)`` in the coordinates scaled by ``d``."""
        dw = np.concatenate([d, np.ones(self.nw)])
        return (expm(self.flow(z) * self.T) @ self.jump(z)) / d[:, None] * dw[None, :]

    def _resolvents(self, c: float, d: np.ndarray) -> tuple[tuple[float, float], ...]:
        """``(kappa, radius)`` of ``Y = M(c)^-1 M1`` (scaled) and of ``Y_a = N_a(c)^-1
        N_a1``: ``||(I + w Y)^-1|| <= kappa / (1 - |w| radius)`` (:func:`_resolvent`)."""
        Mc = self.M0 + c * self.M1
        out = [_resolvent(np.linalg.solve(Mc, self.M1) / d[:, None] * d[None, :])]
        if self.h.na:
            Na = (self.N0 + c * self.N1)[:, self.h.ia]
            out.append(_resolvent(np.linalg.solve(Na, self.N1[:, self.h.ia])))
        else:
            out.append((1.0, 0.0))
        return tuple(out)

    def disc_limit(self, c: float, d: np.ndarray) -> float:
        """The radius below which :meth:`bound_on_disc` is finite."""
        radius = max(r for _k, r in self._resolvents(c, d))
        return float("inf") if radius == 0 else 1.0 / radius

    def bound_on_disc(self, c: float, rho: float, d: np.ndarray) -> float:
        """``K >= ||Psi(z)||_2`` on ``|z - c| <= rho`` (inf where the resolvent bounds do
        not hold): ``||exp(T X(z))|| <= exp(T max(0, mu(X(c)) + rho ||X'(c)|| / (1 - rho
        ||Y||)))`` and ``||J(z)|| <= ||J(c)|| + rho ||Q|| ||a'(c)|| / (1 - rho ||Y_a||)``
        (``||(I + w Y)^-1||`` bounded by :func:`_resolvent`)."""
        (ky, ry), (ka, ra) = self._resolvents(c, d)
        if rho * max(ry, ra) >= 1.0:
            return float("inf")
        dw = np.concatenate([d, np.ones(self.nw)])
        Mc = self.M0 + c * self.M1
        Xc = np.linalg.solve(Mc, self.R0 + c * self.R1)
        dX = np.linalg.solve(Mc, self.R1 - self.M1 @ Xc)          # X'(c)
        Xs, dXs = Xc / d[:, None] * d[None, :], dX / d[:, None] * d[None, :]
        mu = float(np.linalg.eigvalsh(0.5 * (Xs + Xs.T)).max()) * _NORM_SAFETY
        mu_disc = mu + rho * ky * _norm(dXs) / (1.0 - rho * ry)
        flow_bound = float(np.exp(self.T * max(mu_disc, 0.0)))
        jump_bound = _norm(self.jump(c) / d[:, None] * dw[None, :])
        if self.h.na:
            Na = (self.N0 + c * self.N1)[:, self.h.ia]
            da = -np.linalg.solve(Na, self.N1[:, self.cw]
                                  + self.N1[:, self.h.ia] @ self.accelerations(c))   # a'(c)
            jump_bound += rho * ka * _norm(self.Q / d[:, None]) * _norm(da * dw[None, :]) / (
                1.0 - rho * ra)
        return flow_bound * jump_bound


def loop_taylor_model(sys: SampledSystem, lo: float, hi: float, degree: int = 3,
                      scale: np.ndarray | None = None,
                      sub_blocks: Sequence[tuple[np.ndarray, np.ndarray]] = ()
                      ) -> LoopTaylorModel:
    """The Taylor model of a dynamic law's sampled loop on the load interval ``[lo, hi]``.

    Parameters
    ----------
    sys : SampledSystem
        The loop (a dynamic law, no tolerance).
    lo, hi : float
        The interval, load fractions (``0 <= lo < hi <= 1``).
    degree : int
        The polynomial's degree ``q`` (the remainder falls like ``half_width^(q+1)``).
    scale : numpy.ndarray, optional
        The state scaling (default: :func:`rail_peak_gains` at the centre).
    sub_blocks : sequence of (numpy.ndarray, numpy.ndarray)
        ``(rows, columns)`` of ``Psi`` whose remainder is bounded apart
        (:attr:`LoopTaylorModel.group_remainders`).

    Returns
    -------
    LoopTaylorModel
    """
    if not (0.0 <= lo < hi <= 1.0) or degree < 0:
        raise ModelError(f"interval [{lo}, {hi}] of degree {degree}: need 0 <= lo < hi <= 1 "
                         "and degree >= 0")
    f = _LoopFunction(sys)
    c, r = 0.5 * (lo + hi), 0.5 * (hi - lo)
    if scale is None:
        Phi, G, _ = sys.loop_matrices(c)
        scale = rail_peak_gains(Phi, G, sys.sample_time_s)
    d = np.asarray(scale, float)
    # Cauchy's disc: the radius (of a few below the resolvent bounds' limit) that gives the
    # smallest remainder; the coefficients from a circle inside it, at least as wide as the
    # interval (so the round-off of c_k, ~ 1/rho0^k, does not grow in r^k)
    limit = f.disc_limit(c, d)
    if limit <= 2.0 * r:
        raise ModelError(f"load interval [{lo}, {hi}]: the loop is analytic only within "
                         f"{limit:.3g} of its centre (the mass matrix's inverse); take an "
                         f"interval narrower than {limit:.3g}")
    rho0 = min(1.5 * r, 0.5 * limit)
    th = 2 * np.pi * np.arange(FFT_POINTS) / FFT_POINTS
    vals = np.array([f.value(c + rho0 * np.exp(1j * t), d) for t in th])
    biggest = max(_norm(v) for v in vals)
    coeffs = [((vals * np.exp(-1j * k * th)[:, None, None]).mean(axis=0) / rho0 ** k).real
              for k in range(_COMPUTED)]
    norms = [_norm(ck) for ck in coeffs]
    best = None
    for share in (0.3, 0.5, 0.7, 0.85, 0.95):
        rho = rho0 + share * (limit - rho0)
        K = f.bound_on_disc(c, float(rho), d)
        if not np.isfinite(K):
            continue
        g = (rho0 / rho) ** FFT_POINTS
        alias = [K * rho ** -k * g / (1.0 - g) for k in range(_COMPUTED)]
        rounding = [_ROUND_OFF * biggest / rho0 ** k for k in range(_COMPUTED)]
        err = [a + b for a, b in zip(alias, rounding, strict=True)]
        eps = _remainder(norms, err, r, float(rho), K, degree)
        if best is None or eps < best[0]:
            best = (eps, float(rho), K, err)
    if best is None:
        raise ModelError(f"load interval [{lo}, {hi}]: no disc around it where the loop's "
                         "analytic bound holds (the mass matrix nearly singular); take a "
                         "narrower interval")
    eps, rho, K, err = best
    groups = tuple(float(_remainder([_norm(ck[np.ix_(np.asarray(rw, int), np.asarray(cl, int))])
                                     if len(rw) and len(cl) else 0.0 for ck in coeffs],
                                    err, r, rho, K, degree)) for rw, cl in sub_blocks)
    Cz = np.zeros((sys.C.shape[0], f.nchi))
    Cz[:, :sys.n] = sys.C
    return LoopTaylorModel(float(lo), float(hi), tuple(coeffs[:degree + 1]), float(eps), d,
                           Cz * d[None, :], rho, float(K), groups)


def _remainder(norms: list[float], err: list[float], r: float, rho: float, K: float,
               degree: int) -> float:
    """The remainder's bound: the computed coefficients' errors below the degree, the
    coefficients (and errors) above it, and Cauchy's tail beyond the computed ones."""
    eps = sum(err[k] * r ** k for k in range(degree + 1))
    eps += sum((norms[k] + err[k]) * r ** k for k in range(degree + 1, _COMPUTED))
    return eps + K * (r / rho) ** _COMPUTED / (1.0 - r / rho)


@dataclass(frozen=True)
class IntervalCertificate:
    """The H-infinity certificate of a dynamic law's discrete loop on one load interval.

    Attributes
    ----------
    lo, hi : float
        The interval (load fractions).
    certified : bool
        A bound was proven (``bound`` finite).
    bound : float
        The discrete loop's H-infinity norm is at most this at every load of the interval
        (the output's unit per rail unit; inf if not proven).
    status : str
        The solver's status.
    remainder : float
        The Taylor model's certified remainder.
    degree : int
        The Taylor polynomial's degree.
    solve_time_s : float
        Wall time of the SDP, s.
    details : dict
        ``young_lambda``, ``p_eigenvalues`` (the Lyapunov matrices' smallest and largest),
        ``check_max_eigenvalue`` (the a-posteriori check's largest eigenvalue at the
        bound: negative), ``cauchy_radius``, ``analytic_bound``, ``margin``.
    """

    lo: float
    hi: float
    certified: bool
    bound: float
    status: str
    remainder: float
    degree: int
    solve_time_s: float
    details: dict[str, Any] = field(default_factory=dict)
    matrices: dict[str, Any] = field(default_factory=dict, repr=False)


def _quadratic(beta: list[Any], Ps: list[Any], cols: slice) -> list[Any]:
    """The degree-``2q + 1`` Bernstein coefficients of ``Psi_q[:, cols]' P Psi_q[:, cols]``
    (``Psi_q`` of degree ``q``, ``P`` affine: ``Ps`` its values at the interval's ends;
    ``B_i^a B_j^b = C(a,i) C(b,j) / C(a+b,i+j) B_(i+j)^(a+b)``)."""
    q = len(beta) - 1
    K = 2 * q + 1
    out = []
    for k in range(K + 1):
        acc = 0
        for j in (0, 1):
            for i1 in range(max(0, k - j - q), min(q, k - j) + 1):
                i2 = k - j - i1
                w = comb(q, i1) * comb(q, i2) / comb(K, k)
                acc = acc + w * (beta[i1][:, cols].T @ Ps[j] @ beta[i2][:, cols])
        out.append(acc)
    return out


def _elevated(Ps: list[Any], degree: int) -> list[Any]:
    """``P``'s Bernstein coefficients (affine: its two ends) raised to ``degree``."""
    return [(1.0 - k / degree) * Ps[0] + (k / degree) * Ps[1] for k in range(degree + 1)]


def _young(tm: LoopTaylorModel) -> float:
    """Young's ``lam`` for the remainder's cross term (see :data:`YOUNG_PER_REMAINDER`)."""
    return float(min(YOUNG_MAX, max(YOUNG_PER_REMAINDER * tm.remainder, YOUNG_MIN)))


def _split(tm: LoopTaylorModel, Ps: list[Any], pbar: Any,
           young: tuple[list[Any], Any] | None) -> tuple[list[Any], Any]:
    """``(weighted, penalty)``: ``Psi' P Psi <= Psi_q' weighted Psi_q + diag(penalty)``. By
    default ``weighted = (1 + lam) P`` and ``penalty = (1 + 1/lam) eps^2 pbar`` (a scalar);
    ``young`` gives both (a block-diagonal ``P`` with a ``lam`` per block, a penalty per
    column)."""
    if young is not None:
        return young
    lam = _young(tm)
    return [(1.0 + lam) * P for P in Ps], (1.0 + 1.0 / lam) * tm.remainder ** 2 * pbar


def _hinf_matrices(tm: LoopTaylorModel, Ps: list[Any], mu: Any, pbar: Any,
                   young: tuple[list[Any], Any] | None = None) -> list[Any]:
    """The Bernstein matrices that must be negative definite for the H-infinity level
    ``mu``: ``(1 + lam) B_k + (1 + 1/lam) eps^2 pbar I - diag(P_k - Cz' Cz, mu I)``."""
    n = tm.coefficients[0].shape[0]
    m = tm.coefficients[0].shape[1] - n
    weighted, penalty = _split(tm, Ps, pbar, young)
    B = _quadratic(tm.bernstein(), weighted, slice(None))
    Pk = _elevated(Ps, len(B) - 1)
    Ex, Ew = np.zeros((n + m, n)), np.zeros((n + m, m))
    Ex[:n], Ew[n:] = np.eye(n), np.eye(m)
    Cbar = np.hstack([tm.Cz, np.zeros((tm.Cz.shape[0], m))])
    fixed = mu * (Ew @ Ew.T) - Cbar.T @ Cbar
    pen = _diagonal(penalty, slice(0, n + m), n + m)
    return [Bk + pen - Ex @ P @ Ex.T - fixed for Bk, P in zip(B, Pk, strict=True)]


def _h2_matrices(tm: LoopTaylorModel, Ps: list[Any], W: Any, pbar: Any,
                 young: tuple[list[Any], Any] | None = None) -> tuple[list[Any], list[Any]]:
    """The Bernstein matrices that must be negative definite for the H2 bound ``trace W``:
    the Lyapunov inequality ``(1 + lam) B_k(Phi) + pen - P_k + Cz' Cz`` and ``(1 + lam)
    B_k(Gamma) + pen - W``."""
    n = tm.coefficients[0].shape[0]
    m = tm.coefficients[0].shape[1] - n
    weighted, pen = _split(tm, Ps, pbar, young)
    beta = tm.bernstein()
    Bx = _quadratic(beta, weighted, slice(0, n))
    Bw = _quadratic(beta, weighted, slice(n, n + m))
    Pk = _elevated(Ps, len(Bx) - 1)
    CC = tm.Cz.T @ tm.Cz
    pen_x, pen_w = _diagonal(pen, slice(0, n), n), _diagonal(pen, slice(n, n + m), m)
    lyap = [Bk + pen_x - P + CC for Bk, P in zip(Bx, Pk, strict=True)]
    gram = [Bk + pen_w - W for Bk in Bw]
    return lyap, gram


def _diagonal(penalty: Any, cols: slice, size: int) -> Any:
    """``penalty I`` (a scalar) or ``diag(penalty[cols])`` (a vector per column)."""
    if isinstance(penalty, np.ndarray):
        return np.diag(penalty[cols])
    return penalty * np.eye(size)


def interval_certificate(sys: SampledSystem, lo: float, hi: float, kind: str = "hinf",
                         degree: int = 3, margin: float = 1e-7,
                         model: LoopTaylorModel | None = None,
                         affine_in_load: bool = True, solver: str = "ipm",
                         fallback: bool = True, threads: int = 1,
                         on_step: Any = None) -> IntervalCertificate:
    """Certify the H-infinity norm or the H2 norm of a dynamic law's discrete loop at every
    load of ``[lo, hi]`` (module docstring): the SDP of :mod:`.interval_sdp`, then the
    a-posteriori check of the solver's matrices.

    Parameters
    ----------
    sys : SampledSystem
        The loop (a dynamic law; one block of :func:`.sampled.split_sampled`).
    lo, hi : float
        The interval, load fractions.
    kind : str
        ``"hinf"`` or ``"h2"``.
    degree : int
        The Taylor polynomial's degree.
    margin : float
        Strictness of the matrix inequalities (the scaled loop's units).
    model : LoopTaylorModel, optional
        A Taylor model of the interval already built.
    affine_in_load : bool
        The Lyapunov matrix affine in the load over the interval (default; False: one
        matrix for the whole interval, half the unknowns, looser where the modes move).
    solver : str
        One of :data:`.interval_sdp.INTERVAL_SOLVERS`: ``"ipm"`` (the dense
        normal-equations IPM, 2-4x faster than Clarabel on the car's blocks with a third of
        its memory) or ``"clarabel"``.
    fallback : bool
        With the IPM: Clarabel on the same data when the IPM's point proves nothing.
    threads : int
        Threads of Clarabel's factorisation.
    on_step : callable, optional
        The IPM's per-step report (step, primal and dual residuals, relative gap).

    Returns
    -------
    IntervalCertificate
    """
    if kind not in ("hinf", "h2"):
        raise ModelError(f"kind {kind!r}: the interval certificate is 'hinf' or 'h2'")
    tm = model if model is not None else loop_taylor_model(sys, lo, hi, degree)
    sdp = interval_cone_program(tm, kind, margin, DECAY_MARGIN, _young(tm), affine_in_load)
    details: dict[str, Any] = {"cauchy_radius": tm.radius, "analytic_bound": tm.analytic_bound,
                               "margin": margin, "young_lambda": _young(tm)}
    tried = [solver] + (["clarabel"] if solver == "ipm" and fallback else [])
    statuses, elapsed = [], 0.0
    for name in tried:
        status, x, seconds = solve_interval_sdp(sdp, name, threads=threads, on_step=on_step)
        statuses.append(f"{name}: {status}")
        elapsed += seconds
        bound, matrices = _checked(tm, kind, sdp, x, details)
        details["solver"] = name
        if np.isfinite(bound):
            break
    return IntervalCertificate(float(lo), float(hi), bool(np.isfinite(bound)), bound,
                               "; ".join(statuses), tm.remainder, tm.degree, elapsed, details,
                               matrices)


def _checked(tm: LoopTaylorModel, kind: str, sdp: Any, x: np.ndarray | None,
             details: dict[str, Any]) -> tuple[float, dict[str, Any]]:
    """``(bound, matrices)`` the solver's point proves (inf and no matrices if none);
    ``details`` gets the Lyapunov matrices' eigenvalue range and the check's eigenvalue."""
    if x is None or not np.all(np.isfinite(x)):
        return float("inf"), {}
    Pv, level, _pbar = sdp.unpack(x)
    eigs = np.concatenate([np.linalg.eigvalsh(P) for P in Pv])
    details["p_eigenvalues"] = [float(eigs.min()), float(eigs.max())]
    bound = float("inf")
    if eigs.min() > 0:
        bound, details["check_max_eigenvalue"] = _proven(tm, kind, Pv, level,
                                                         float(eigs.max()))
    return bound, {"P": Pv, "level": level, "scale": tm.scale}


def _proven(tm: LoopTaylorModel, kind: str, Pv: list[np.ndarray], level: Any,
            pbar: float, young: tuple[list[Any], Any] | None = None) -> tuple[float, float]:
    """``(bound, largest eigenvalue there)`` fixed matrices prove (inf, and the eigenvalue at
    ``level``, if none): the smallest level from ``level`` up (H-infinity: ``mu``; H2: ``W +
    delta I``) at which every Bernstein matrix, recomputed with ``pbar`` (or the split
    ``young``, :func:`_split`), is negative definite."""
    def largest(mats: list[np.ndarray]) -> float:
        return max(float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1]) for M in mats)

    if kind == "hinf":
        def worst(lv: float) -> float:
            return largest(_hinf_matrices(tm, Pv, lv, pbar, young))
        start = max(float(level), 0.0)
        mu = smallest_proven_level(worst, start)
        return (float("inf"), worst(start)) if mu is None else (float(np.sqrt(mu)), worst(mu))
    m = level.shape[0]
    W = 0.5 * (level + level.T)
    lyap, _gram = _h2_matrices(tm, Pv, W, pbar, young)
    if largest(lyap) >= 0:
        return float("inf"), largest(lyap)

    def gram(dl: float) -> float:
        return largest(_h2_matrices(tm, Pv, W + dl * np.eye(m), pbar, young)[1])
    delta = smallest_proven_level(gram, 0.0)
    if delta is None:
        return float("inf"), gram(0.0)
    return (float(np.sqrt(max(np.trace(W) + m * delta, 0.0))),
            max(largest(lyap), gram(delta)))
