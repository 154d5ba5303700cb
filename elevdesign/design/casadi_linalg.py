"""Differentiable linear algebra in CasADi: matrix exponential, exact discretisation,
stationary covariance (H2 norms).

CasADi's wheel has no ``expm`` plugin, so :func:`expm` is a Taylor series with scaling and
squaring, written with matrix products only (exact derivatives by AD). The number of
squarings is chosen from a numeric estimate of ``||M||`` by the caller
(:func:`squarings_for`), so the expression graph is fixed while the optimiser moves.

H2 norms use the exact sampled noise covariance (Van Loan) and the doubling iteration
``P <- P + A P A^T, A <- A^2`` for the stationary covariance of the sampled system, which
equals the continuous-time stationary covariance for *any* sample time: no Lyapunov
solver is needed and everything stays differentiable.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = ["expm", "squarings_for", "zoh", "sampled_noise", "stationary_covariance",
           "matrix_power_of_two", "TAYLOR_ORDER"]

#: Taylor order; with ||M / 2^s|| <= 1/2 the truncation error is below 2e-14
TAYLOR_ORDER = 12


def squarings_for(norm_estimate: float, margin: int = 2) -> int:
    """Squarings so that ``norm / 2^s <= 1/2``, plus ``margin`` for parameters that move."""
    if not np.isfinite(norm_estimate) or norm_estimate <= 0:
        return margin
    return max(0, math.ceil(math.log2(2.0 * norm_estimate))) + margin


def expm(M: ca.MX, squarings: int, order: int = TAYLOR_ORDER) -> ca.MX:
    """``e^M`` by a degree-``order`` Taylor polynomial of ``M / 2^s``, squared ``s`` times."""
    n = M.shape[0]
    X = M / (2.0 ** squarings)
    eye = ca.MX.eye(n) if isinstance(M, ca.MX) else ca.DM.eye(n)
    E = eye + X / order
    for k in range(order - 1, 0, -1):   # Horner: I + X/1 (I + X/2 (I + ...))
        E = eye + (X @ E) / k
    return matrix_power_of_two(E, squarings)


def zoh(A: ca.MX, B: ca.MX, dt: float, squarings: int) -> tuple[ca.MX, ca.MX]:
    """Exact zero-order-hold ``(Ad, Bd)`` from ``e^{[[A, B], [0, 0]] dt}``."""
    n, m = A.shape[0], B.shape[1]
    block = ca.vertcat(ca.horzcat(A, B), ca.MX.zeros(m, n + m))
    E = expm(block * dt, squarings)
    return E[:n, :n], E[:n, n:]


def sampled_noise(A: ca.MX, G: ca.MX, dt: float, squarings: int) -> tuple[ca.MX, ca.MX]:
    """``(Ad, Qd)`` of ``x' = A x + w``, ``E[w w^T] = G delta``, sampled at ``dt`` (Van Loan):
    ``Qd = integral_0^dt e^{A s} G e^{A^T s} ds``."""
    n = A.shape[0]
    block = ca.vertcat(ca.horzcat(-A, G), ca.horzcat(ca.MX.zeros(n, n), A.T)) * dt
    E = expm(block, squarings)
    Ad = E[n:, n:].T
    return Ad, Ad @ E[:n, n:]


def stationary_covariance(Ad: ca.MX, Qd: ca.MX, doublings: int, symmetric: bool = True
                          ) -> ca.MX:
    """``sum_{k < 2^doublings} Ad^k Qd Ad^kT`` (the stationary covariance once converged).

    With ``symmetric=False`` ``Qd`` may be a cross term (``integral e^{As} G e^{A's} ds`` of a
    non-symmetric ``G``) and the sum is returned as it is.
    """
    P, F = Qd, Ad
    for _ in range(doublings):
        P = P + F @ P @ F.T
        F = F @ F
    return 0.5 * (P + P.T) if symmetric else P


def matrix_power_of_two(F: ca.MX, squarings: int) -> ca.MX:
    """``F^(2^squarings)`` by repeated squaring (``e^{A T}`` from ``e^{A T / 2^s}``)."""
    for _ in range(squarings):
        F = F @ F
    return F
