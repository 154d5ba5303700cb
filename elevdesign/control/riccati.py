"""The discrete algebraic Riccati equation, solved so that a badly conditioned car still gets
its gain: scipy's generalised-Schur solver first, then the structure-preserving doubling
algorithm when the Schur reordering fails (it does for some loads of the paper's car, whose
Kalman filter has modes within 1e-5 of the unit circle), each answer checked.

    X = A'XA - (A'XB + S)(R + B'XB)^-1 (B'XA + S') + Q
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..errors import ModelError

__all__ = ["solve_dare", "dare_residual"]


def dare_residual(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, X: np.ndarray,
                  S: np.ndarray | None = None) -> float:
    """Relative residual of ``X`` in the DARE (Frobenius norms, relative to ``|Q| + |X|``).

    Parameters
    ----------
    A, B, Q, R : numpy.ndarray
        The equation's matrices.
    X : numpy.ndarray
        A candidate solution.
    S : numpy.ndarray, optional
        Cross weight (default zero).
    """
    S = np.zeros(B.shape) if S is None else S
    M = A.T @ X @ B + S
    lhs = A.T @ X @ A - M @ np.linalg.solve(R + B.T @ X @ B, M.T) + Q - X
    return float(np.linalg.norm(lhs) / (np.linalg.norm(Q) + np.linalg.norm(X) + 1e-300))


def _doubling(A: np.ndarray, G: np.ndarray, H: np.ndarray, max_iter: int = 100,
              tol: float = 1e-13) -> np.ndarray:
    """Structure-preserving doubling for ``X = H + A' X (I + G X)^-1 A`` with
    ``G = B R^-1 B'`` (the DARE without cross term; Chu, Fan and Lin, 2005): quadratic
    convergence to the stabilising solution when (A, B) is stabilisable and (H, A)
    detectable."""
    n = A.shape[0]
    eye = np.eye(n)
    Ak, Gk, Hk = A.copy(), G.copy(), H.copy()
    for _ in range(max_iter):
        W = eye + Gk @ Hk
        V1 = np.linalg.solve(W, Ak)                 # (I + G H)^-1 A
        V2 = np.linalg.solve(W, Gk)                 # (I + G H)^-1 G
        H_next = Hk + Ak.T @ Hk @ V1
        Gk = Gk + Ak @ V2 @ Ak.T
        Ak = Ak @ V1
        H_next = 0.5 * (H_next + H_next.T)
        Gk = 0.5 * (Gk + Gk.T)
        done = np.linalg.norm(H_next - Hk) <= tol * max(np.linalg.norm(H_next), 1e-300)
        Hk = H_next
        if done:
            break
    return Hk


def solve_dare(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
               S: np.ndarray | None = None, *, what: str = "the Riccati equation",
               tolerance: float = 1e-8) -> np.ndarray:
    """The stabilising solution of the DARE, checked (residual and stability).

    Parameters
    ----------
    A, B, Q, R : numpy.ndarray
        The equation's matrices (``R`` positive definite).
    S : numpy.ndarray, optional
        State-input cross weight (default zero).
    what : str
        What is being designed, for the error message.
    tolerance : float
        Largest relative residual accepted.

    Raises
    ------
    ModelError
        If neither solver gives a stabilising solution within the tolerance.
    """
    S = np.zeros(B.shape) if S is None else np.asarray(S, float)
    attempts = []

    def healthy(X: np.ndarray) -> bool:
        if not np.all(np.isfinite(X)):
            return False
        K = np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A + S.T)
        rho = np.abs(np.linalg.eigvals(A - B @ K)).max()
        return bool(rho < 1.0 and dare_residual(A, B, Q, R, X, S) <= tolerance)

    for balanced in (True, False):
        try:
            X = scipy.linalg.solve_discrete_are(A, B, Q, R, s=S, balanced=balanced)
        except (ValueError, np.linalg.LinAlgError) as exc:
            attempts.append(f"scipy (balanced={balanced}): {str(exc)[:80]}")
            continue
        if healthy(X):
            return X
        attempts.append(f"scipy (balanced={balanced}): residual "
                        f"{dare_residual(A, B, Q, R, X, S):.1e}")
    # doubling on the equivalent problem without cross term: A - B R^-1 S', Q - S R^-1 S'
    Ri_St = np.linalg.solve(R, S.T)
    A0 = A - B @ Ri_St
    Q0 = Q - S @ Ri_St
    G0 = B @ np.linalg.solve(R, B.T)
    with np.errstate(all="ignore"):           # a diverging sweep is judged, not printed
        try:
            X = _doubling(A0, 0.5 * (G0 + G0.T), 0.5 * (Q0 + Q0.T))
        except np.linalg.LinAlgError as exc:
            attempts.append(f"doubling: {exc}")
        else:
            if healthy(X):
                return X
            attempts.append("doubling: no finite stabilising solution" if not
                            np.all(np.isfinite(X)) else
                            f"doubling: residual {dare_residual(A, B, Q, R, X, S):.1e}")
    raise ModelError(f"{what}: no stabilising solution of the discrete Riccati equation "
                     f"({'; '.join(attempts)}); check that the plant is stabilisable and "
                     "detectable and the weights are positive")
