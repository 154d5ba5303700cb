"""Modal analysis of a plant: natural frequency, damping ratio, dominant coordinate.

Each complex pair of eigenvalues ``lambda = -zeta w_n +/- j w_n sqrt(1 - zeta^2)`` of
A is one mode with ``f_n = |lambda| / 2 pi`` and ``zeta = -Re(lambda) / |lambda|``; a
real eigenvalue (an over-damped, first-order motion) is reported with
``f_n = |lambda| / 2 pi`` and ``zeta = 1``. The dominant coordinate is the one that
carries the largest share of the mode's kinetic energy (mass-weighted eigenvector).
Where modes share a frequency (e.g. x and y translation of a symmetric car), the
basis of that eigenspace is rotated so each vector is localised on its own
coordinates, as the physics of a decoupled car would have it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import casadi as ca
import numpy as np
import scipy.linalg

from ..model.car_model import COORDINATES, PARAMETER_NAMES, build_car_model
from ..model.plant import Plant
from ..model.signals import Signal, coordinate

__all__ = ["Mode", "modal_analysis"]

_CLUSTER_RTOL = 1e-6


@dataclass(frozen=True)
class Mode:
    """One mode of the car."""

    frequency_hz: float
    damping_ratio: float
    dominant: str
    energy_share: float

    def to_dict(self) -> dict[str, float | str]:
        """JSON-ready dict."""
        return asdict(self)


def _energy_matrix(plant: Plant) -> np.ndarray:
    """The matrix that weighs a mode shape: the mass matrix (kinetic energy), or with
    massless rollers the stiffness matrix (their modes carry no kinetic energy)."""
    params = ca.DM([plant.parameters[name] for name in PARAMETER_NAMES])
    M, _, K, *_ = build_car_model(rollers=plant.rollers).matrices_function(params)
    return np.asarray(M if plant.rollers == "inertial" else K)


def _localise(vectors: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Rotate a basis of one eigenspace so that each vector peaks on its own coordinate."""
    if vectors.shape[1] == 1:
        return vectors
    scaled = weights[:, None] * vectors
    _, _, piv = scipy.linalg.qr(scaled.conj().T, pivoting=True)
    rows = piv[: vectors.shape[1]]
    return vectors @ np.linalg.inv(scaled[rows])


def _coordinate_label(c: Signal) -> str:
    """``x``, ``yaw``, ``roller_x1``: the coordinate without its unit."""
    return c.kind if c.shoe is None else f"{c.kind}_{c.location}"


def modal_analysis(plant: Plant) -> list[Mode]:
    """Every mode of ``plant`` (a car plant), sorted by frequency.

    Parameters
    ----------
    plant : Plant
        Made by :func:`~elevdesign.model.plant.build_plant`; its ``parameters`` give the
        mass matrix used to weigh the eigenvectors.
    """
    lam, vec = np.linalg.eig(plant.A)
    n = len(COORDINATES)
    mass = _energy_matrix(plant)
    weights = np.sqrt(np.clip(np.diag(mass), 0, None))
    keep = [k for k in range(lam.size) if lam[k].imag > 0 or abs(lam[k].imag) <= 1e-12 * abs(lam[k])]
    lam, shapes = lam[keep], vec[:n, keep]
    order = np.lexsort((lam.real, np.abs(lam)))
    lam, shapes = lam[order], shapes[:, order]
    modes: list[Mode] = []
    k = 0
    while k < lam.size:
        j = k + 1
        while j < lam.size and abs(lam[j] - lam[k]) <= _CLUSTER_RTOL * abs(lam[k]):
            j += 1
        basis = _localise(shapes[:, k:j], weights)
        for col in range(basis.shape[1]):
            phi = basis[:, col]
            energy = np.abs(np.conj(phi) * (mass @ phi))
            share = energy / energy.sum()
            dom = int(np.argmax(share))
            lam_k = lam[k + col]
            wn = abs(lam_k)
            zeta = 1.0 if abs(lam_k.imag) <= 1e-12 * wn else -lam_k.real / wn
            modes.append(Mode(frequency_hz=float(wn / (2 * np.pi)), damping_ratio=float(zeta),
                              dominant=_coordinate_label(coordinate(dom)),
                              energy_share=float(share[dom])))
        k = j
    return sorted(modes, key=lambda m: (m.frequency_hz, m.dominant))
