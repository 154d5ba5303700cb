"""Exact zero-order-hold discretisation of a continuous linear system."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

__all__ = ["DiscreteSystem", "discretize_zoh"]


@dataclass(frozen=True)
class DiscreteSystem:
    """``x[k+1] = Ad x[k] + Bd u[k]``, ``y[k] = C x[k] + D u[k]`` at sample time ``dt_s``."""

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt_s: float


def discretize_zoh(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                   dt_s: float) -> DiscreteSystem:
    """Exact discretisation with the input held between samples.

    Uses one matrix exponential of the block matrix ``[[A, B], [0, 0]] * dt``
    (Van Loan), whose top blocks are ``Ad = e^{A dt}`` and
    ``Bd = integral_0^dt e^{A s} ds B``.

    Parameters
    ----------
    A : numpy.ndarray
        State matrix (n, n).
    B : numpy.ndarray
        Input matrix (n, m).
    C : numpy.ndarray
        Output matrix (p, n).
    D : numpy.ndarray
        Feedthrough matrix (p, m).
    dt_s : float
        Sample time of the zero-order hold, s.
    """
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A
    block[:n, n:] = B
    phi = expm(block * dt_s)
    return DiscreteSystem(Ad=phi[:n, :n], Bd=phi[:n, n:], C=np.asarray(C), D=np.asarray(D),
                          dt_s=float(dt_s))
