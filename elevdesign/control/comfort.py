"""Ride comfort as a control cost: the ISO 2631-1 Wd weighting as states of the controller's model.

A cost output named ``wd_<output>`` (e.g. ``wd_acc_floor_x_m_s2``) is the Wd-weighted
``<output>``: *the same discrete filter* the ride metric uses
(:func:`elevdesign.analysis.ride_quality.wd_filter`, the bilinear transform of ISO 2631-1's
Wd at the sample rate, as second-order sections), here written as states. The controller's
prediction model is the car discretised exactly (ZOH) at the controller's step with those
filter states appended::

    x[k+1]  = A x[k] + B u[k]                     (the car, actuator lag included)
    a[k]    = Ca x[k] + Da u[k]                    (floor accelerations, sampled)
    xw[k+1] = Aw xw[k] + Bw a[k]                   (the metric's Wd filter)
    aw[k]   = Cw xw[k] + Dw a[k]                   (the weighted acceleration)

so with the controller's step equal to the simulation step the controller minimises exactly
the signal the A95 metric is computed from, and a cost evaluated on a simulation
(:meth:`~elevdesign.control.cost.ControlCost.evaluate`) filters the simulated acceleration
with that same filter, from rest. A controller that weights ``wd_*`` outputs runs the filter
itself (:meth:`WeightedModel.filter_step`), fed with its own estimate of the acceleration.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy import signal as sps

from ..analysis.ride_quality import wd_filter_sections
from ..errors import ModelError
from ..model.discretize import discretize_zoh
from ..model.plant import Plant

__all__ = ["WD_PREFIX", "wd_weighted", "unweighted", "wd_discrete_state_space",
           "WeightedModel", "weighted_model", "COMFORT_OUTPUTS"]

#: prefix of a Wd-weighted cost output
WD_PREFIX = "wd_"
#: the outputs a comfort cost weights (Wd-weighted floor accelerations, the A95 signals)
COMFORT_OUTPUTS = ("wd_acc_floor_x_m_s2", "wd_acc_floor_y_m_s2")


def wd_weighted(name: str) -> str:
    """The name of the Wd-weighted output ``name`` (``acc_floor_x_m_s2`` ->
    ``wd_acc_floor_x_m_s2``).

    Parameters
    ----------
    name : str
        An acceleration output, m/s^2.
    """
    return WD_PREFIX + name


def unweighted(name: str) -> str | None:
    """The output a ``wd_`` name weights, or None for an ordinary output name.

    Parameters
    ----------
    name : str
        A cost output name.
    """
    return name[len(WD_PREFIX):] if name.startswith(WD_PREFIX) else None


def wd_discrete_state_space(dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray]:
    """The metric's discrete Wd filter at sample time ``dt_s`` as a state space
    ``(Aw, Bw, Cw, Dw)`` (6 states, one input, one output).

    The second-order sections of :func:`~elevdesign.analysis.ride_quality.wd_filter` in
    series, then balanced (equal diagonal gramians): the same transfer function, so from
    rest the same output to round-off.

    Parameters
    ----------
    dt_s : float
        Sample time, s (the Wd filter needs a sample rate above 200 Hz).
    """
    sos = wd_filter_sections(dt_s)
    A = np.zeros((0, 0))
    B = np.zeros((0, 1))
    C = np.zeros((1, 0))
    D = np.ones((1, 1))
    for section in sos:
        a2, b2, c2, d2 = sps.tf2ss(section[:3], section[3:])
        # series: this section is fed by the output so far, y = C x + D u
        n = A.shape[0]
        A = np.block([[A, np.zeros((n, 2))], [b2 @ C, a2]])
        B = np.vstack([B, b2 @ D])
        C = np.hstack([d2 @ C, c2])
        D = d2 @ D
    return _balanced(A, B, C, D)


def _balanced(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A balanced realisation (equal, diagonal gramians) of a stable minimal discrete
    system: the canonical forms of the high-pass sections carry states ~1e5 x the output,
    which an optimiser sees as ill-conditioning; balanced states are of the output's size."""
    Wc = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
    Wo = scipy.linalg.solve_discrete_lyapunov(A.T, C.T @ C)
    Lc = np.linalg.cholesky(0.5 * (Wc + Wc.T))
    U, sv, _ = np.linalg.svd(Lc.T @ Wo @ Lc)
    T = Lc @ U @ np.diag(sv ** -0.25)             # x = T xb
    Ti = np.linalg.solve(T, np.eye(T.shape[0]))
    return Ti @ A @ T, Ti @ B, C @ T, D


@dataclass(frozen=True)
class WeightedModel:
    """A plant discretised at a controller's step with Wd filters on the ``wd_*`` outputs.

    Attributes
    ----------
    A : numpy.ndarray
        Discrete state matrix of ``[x; xw]``.
    B : numpy.ndarray
        Discrete input matrix (every input of the plant, in its order).
    state_names : tuple of str
        The plant's states, then ``wd_<output>_<k>`` filter states.
    n_plant : int
        Number of plant states (the filter states follow).
    step_s : float
        Sample time, s.
    channels : tuple of str
        The outputs weighted by Wd, one filter each, in the filter states' order.
    plant : Plant
        The continuous plant.
    """

    A: np.ndarray
    B: np.ndarray
    state_names: tuple[str, ...]
    n_plant: int
    step_s: float
    channels: tuple[str, ...]
    plant: Plant
    _filter: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    _Ca: np.ndarray
    _Da: np.ndarray

    @property
    def n_states(self) -> int:
        """Plant and filter states."""
        return self.A.shape[0]

    def rows(self, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """``(C, D)`` rows of plant outputs, plant states or ``wd_*`` outputs on ``[x; xw]``.

        Parameters
        ----------
        names : sequence of str
            Output, state or Wd-weighted output names.
        """
        n, nw = self.n_plant, self.n_states - self.n_plant
        Aw, _, Cw, Dw = self._filter
        m = Aw.shape[0]
        rows_c, rows_d = [], []
        for name in names:
            base = unweighted(name)
            if base is None:
                c, d = self.plant.signal_matrices([name])
                rows_c.append(np.r_[c[0], np.zeros(nw)])
                rows_d.append(d[0])
                continue
            if base not in self.channels:
                raise ModelError(f"{name!r}: {base!r} has no Wd filter in this model "
                                 f"(filtered: {', '.join(self.channels)})")
            j = self.channels.index(base)
            c = np.zeros(n + nw)
            c[:n] = Dw[0, 0] * self._Ca[j]
            c[n + j * m:n + (j + 1) * m] = Cw[0]
            rows_c.append(c)
            rows_d.append(Dw[0, 0] * self._Da[j])
        return np.array(rows_c).reshape(len(names), -1), np.array(rows_d).reshape(len(names), -1)

    def quadratic_cost(self, output_weights: Mapping[str, float], force_weight: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Q, S, R)`` of the stage cost ``sum_j w_j y_j^2 + r |f|^2`` on ``[x; xw]`` and the
        plant's force inputs: ``z'Qz + 2 z'Sf + f'Rf``.

        Parameters
        ----------
        output_weights : mapping of str to float
            ``w_j`` per output (``wd_*``: Wd-weighted), per unit^2.
        force_weight : float
            ``r`` per N^2.

        Raises
        ------
        ModelError
            If a weighted output depends directly on the rail.
        """
        names = list(output_weights)
        Cy, Dy = self.rows(names)
        if np.any(Dy[:, self.plant.rail_input_indices]):
            raise ModelError("a weighted output depends directly on the rail; not supported")
        f_idx = self.plant.force_input_indices
        Dy = Dy[:, f_idx]
        W = np.diag([output_weights[n] for n in names])
        return (Cy.T @ W @ Cy, Cy.T @ W @ Dy,
                Dy.T @ W @ Dy + force_weight * np.eye(f_idx.size))

    def filter_step(self, xw: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The filter states one step on: ``Aw xw + Bw (Ca x + Da u)`` for every channel.

        Parameters
        ----------
        xw : numpy.ndarray
            Filter states now (channels x 6).
        x : numpy.ndarray
            Plant state now.
        u : numpy.ndarray
            Every plant input now (held over the step).
        """
        n = self.n_plant
        return self.A[n:, n:] @ xw + self.A[n:, :n] @ x + self.B[n:] @ u


def weighted_model(plant: Plant, step_s: float, names: Sequence[str]) -> WeightedModel:
    """``plant`` discretised (ZOH) at ``step_s`` with the metric's Wd filter on every output
    that a ``wd_*`` name in ``names`` weights.

    Parameters
    ----------
    plant : Plant
        Continuous plant (e.g. :func:`~elevdesign.model.actuator.actuated_plant`).
    step_s : float
        Sample time of the model, s.
    names : sequence of str
        Cost outputs; the ``wd_*`` ones get filter states.

    Raises
    ------
    ModelError
        If a weighted output is unknown or depends directly on the rail.
    """
    d = discretize_zoh(plant.A, plant.B, plant.C, plant.D, step_s)
    channels = tuple(dict.fromkeys(b for b in map(unweighted, names) if b is not None))
    n = plant.n_states
    # the filter is made only when a channel needs it (it needs a sample rate > 200 Hz)
    Aw, Bw, Cw, Dw = wd_discrete_state_space(step_s) if channels else \
        (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1)))
    m = Aw.shape[0]
    if channels:
        Ca, Da = plant.signal_matrices(list(channels))
        if np.any(Da[:, plant.rail_input_indices]):
            raise ModelError(f"{channels}: a Wd-weighted output depends directly on the rail; "
                             "not supported")
    else:
        Ca, Da = np.zeros((0, n)), np.zeros((0, len(plant.input_names)))
    nc = len(channels)
    A = np.zeros((n + nc * m, n + nc * m))
    A[:n, :n] = d.Ad
    B = np.zeros((n + nc * m, len(plant.input_names)))
    B[:n] = d.Bd
    for j in range(nc):
        s = slice(n + j * m, n + (j + 1) * m)
        A[s, s] = Aw
        A[s, :n] = Bw @ Ca[j:j + 1]
        B[s] = Bw @ Da[j:j + 1]
    names_w = tuple(f"{WD_PREFIX}{c}_{k}" for c in channels for k in range(m))
    return WeightedModel(A=A, B=B, state_names=plant.state_names + names_w, n_plant=n,
                         step_s=float(step_s), channels=channels, plant=plant,
                         _filter=(Aw, Bw, Cw, Dw), _Ca=Ca, _Da=Da)
