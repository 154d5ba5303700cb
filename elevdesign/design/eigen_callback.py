"""Damping ratios and natural frequencies of a matrix as a CasADi function with exact
first derivatives.

For a simple eigenvalue ``lambda`` with right and left eigenvectors ``v``, ``w``,
``d lambda / d A_ij = conj(w_i) v_j / (w^H v)`` (first-order perturbation theory). From it,
``|lambda|`` (natural frequency ``|lambda| / 2 pi``) and ``zeta = -Re(lambda) / |lambda|``
follow by the chain rule. Outputs are ordered by ``|lambda|`` (each conjugate pair appears
twice); as modes cross the ordering changes, which keeps every element-wise constraint
valid. Repeated eigenvalues (exactly symmetric cars have them) are handled by a tiny
regularisation of the denominator; their derivatives are then those of one basis choice.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.linalg

__all__ = ["ModalCallback", "modal_values"]


def modal_values(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(zeta, f_n [Hz], jacobian (2n x n^2, column-major vec(A))) of a real matrix."""
    n = A.shape[0]
    lam, W, V = scipy.linalg.eig(A, left=True, right=True)
    order = np.argsort(np.abs(lam), kind="stable")
    lam, W, V = lam[order], W[:, order], V[:, order]
    mag = np.abs(lam) + 1e-300
    zeta = -lam.real / mag
    freq = mag / (2 * np.pi)
    jac = np.zeros((2 * n, n * n))
    for k in range(n):
        denom = np.vdot(W[:, k], V[:, k])
        if abs(denom) < 1e-14:
            denom = 1e-14
        dlam = np.outer(np.conj(W[:, k]), V[:, k]) / denom        # d lambda / d A_ij
        dmag = (np.conj(lam[k]) * dlam).real / mag[k]
        dsig = dlam.real
        dz = -dsig / mag[k] + lam[k].real * dmag / mag[k] ** 2
        jac[k] = dz.reshape(-1, order="F")
        jac[n + k] = (dmag / (2 * np.pi)).reshape(-1, order="F")
    return zeta, freq, jac


class _ModalJacobian(ca.Callback):
    def __init__(self, name: str, n: int, opts: dict | None = None) -> None:
        ca.Callback.__init__(self)
        self.n = n
        self.construct(name, opts or {})

    def get_n_in(self) -> int:
        return 2

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.n * self.n, 1) if i == 0 else ca.Sparsity.dense(2 * self.n, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(2 * self.n, self.n * self.n)

    def eval(self, arg: list) -> list:
        A = np.asarray(arg[0]).reshape((self.n, self.n), order="F")
        return [modal_values(A)[2]]


class ModalCallback(ca.Callback):
    """``vec(A) -> [zeta (n); f_n (n)]`` with an exact Jacobian (for IPOPT constraints)."""

    def __init__(self, name: str, n: int, opts: dict | None = None) -> None:
        ca.Callback.__init__(self)
        self.n = n
        self._jac: _ModalJacobian | None = None
        self.construct(name, opts or {})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.n * self.n, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(2 * self.n, 1)

    def eval(self, arg: list) -> list:
        A = np.asarray(arg[0]).reshape((self.n, self.n), order="F")
        zeta, freq, _ = modal_values(A)
        return [np.concatenate([zeta, freq])]

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(self, name: str, inames: list, onames: list, opts: dict) -> ca.Function:
        self._jac = _ModalJacobian(name, self.n, {})
        return self._jac
