"""Frequency-shaped LQR / LQG of the active shoe: the infinite-horizon optimum of a cost whose
outputs may be Wd-weighted (:mod:`elevdesign.control.comfort`).

:func:`lq_design` solves the discrete LQR of ``sum_j w_j y_j^2 + r |f|^2`` on the plant (with
the actuator's lag) discretised at the controller's sample time, the Wd filter states of any
``wd_*`` output appended: for a comfort cost this is the H2-optimal state feedback of the
weighted floor acceleration. :class:`ShapedLQGController` applies it: ``f = -K [x; xw]``,
with ``x`` the full state or the Kalman filter's estimate from the car's sensors (LQG) and
``xw`` the controller's own Wd filter, fed with its estimate of the floor acceleration;
the simulator's force limit saturates ``f``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import ModelError
from ..model.plant import Plant
from .comfort import WeightedModel, weighted_model
from .estimator import DisturbanceKalmanFilter
from .mpc import lqr_gain

__all__ = ["LQDesign", "lq_design", "ShapedLQGController"]


@dataclass(frozen=True)
class LQDesign:
    """An infinite-horizon LQ design.

    Attributes
    ----------
    gain : numpy.ndarray
        ``K`` (n_forces, n_states of ``model``), ``f = -K z``.
    riccati : numpy.ndarray
        The DARE solution ``P`` (the cost to go ``z' P z``).
    model : WeightedModel
        The discrete design model (plant states, then Wd filter states).
    force_columns : numpy.ndarray
        Columns of the plant's inputs that are the forces.
    closed_loop_spectral_radius : float
        Largest ``|eig(A - B K)|`` (< 1: the nominal sampled loop is stable).
    """

    gain: np.ndarray
    riccati: np.ndarray
    model: WeightedModel
    force_columns: np.ndarray
    closed_loop_spectral_radius: float


def lq_design(plant: Plant, sample_time_s: float, output_weights: Mapping[str, float],
              force_weight: float) -> LQDesign:
    """The discrete LQR of a (possibly Wd-weighted) output cost.

    Parameters
    ----------
    plant : Plant
        The plant the controller drives (with the actuator's lag:
        :func:`~elevdesign.model.actuator.actuated_plant`).
    sample_time_s : float
        Controller sample time, s (forces held over it).
    output_weights : mapping of str to float
        ``w_j`` per output (``wd_*``: Wd-weighted), per unit^2.
    force_weight : float
        ``r`` per N^2 (> 0).

    Raises
    ------
    ModelError
        If the force weight is not positive or the Riccati equation has no stabilising
        solution.
    """
    if not force_weight > 0:
        raise ModelError(f"force_weight {force_weight!r}: the LQ design needs r > 0")
    wm = weighted_model(plant, sample_time_s, list(output_weights))
    f_idx = plant.force_input_indices
    Q, S, R = wm.quadratic_cost(output_weights, force_weight)
    B = wm.B[:, f_idx]
    K, P = lqr_gain(wm.A, B, Q, R, S)          # checked: stabilising, residual (riccati)
    rho = float(np.abs(np.linalg.eigvals(wm.A - B @ K)).max())
    return LQDesign(gain=K, riccati=P, model=wm, force_columns=f_idx,
                    closed_loop_spectral_radius=rho)


@dataclass
class ShapedLQGController:
    """``f = -K [x; xw]``: an :class:`LQDesign` on the full state or a Kalman estimate.

    Parameters
    ----------
    design : LQDesign
        Gain and design model.
    sample_time_s : float
        Controller period, s (the design's).
    force_limit_N : float
        The motor's limit, N: the force the controller's own filter assumes applied is the
        clipped one (the simulator clips the same way).
    estimator : DisturbanceKalmanFilter, optional
        Estimate the plant state from the car's sensors (LQG); default: read the full state.
    """

    design: LQDesign
    sample_time_s: float
    force_limit_N: float = float("inf")
    estimator: DisturbanceKalmanFilter | None = None
    _wd_states: dict[int, np.ndarray] = field(default_factory=dict, init=False, repr=False)
    _applied: dict[int, np.ndarray] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        if abs(self.design.model.step_s - self.sample_time_s) > 1e-9 * self.sample_time_s:
            raise ModelError(f"the design's step {self.design.model.step_s!r} s is not the "
                             f"controller's sample time {self.sample_time_s!r} s")
        plant = self.design.model.plant
        self.force_names = tuple(plant.input_names[k] for k in self.design.force_columns)
        self.measurement_names = (plant.state_names if self.estimator is None
                                  else tuple(self.estimator.sensors))

    def reset(self) -> None:
        """Forget the filter states, the estimator's states and the last forces."""
        self._wd_states = {}
        self._applied = {}
        if self.estimator is not None:
            self.estimator.reset()

    def step(self, measurement: np.ndarray) -> np.ndarray:
        """Force for each run (n_runs, n_forces), N.

        Parameters
        ----------
        measurement : numpy.ndarray
            Measurements of every run, (n_runs, n_measurements), in the order of
            ``measurement_names``.
        """
        m = np.atleast_2d(measurement)
        wm, K = self.design.model, self.design.gain
        nf = K.shape[0]
        out = np.zeros((m.shape[0], nf))
        u = np.zeros(wm.B.shape[1])
        for r in range(m.shape[0]):
            f_prev = self._applied.get(r, np.zeros(nf))
            x = m[r] if self.estimator is None else self.estimator.update(r, m[r], f_prev)[0]
            xw = self._wd_states.get(r)
            if xw is None:
                xw = np.zeros(wm.n_states - wm.n_plant)
            f = np.clip(-K @ np.concatenate([x, xw]), -self.force_limit_N, self.force_limit_N)
            out[r] = f
            self._applied[r] = f
            if wm.channels:
                u[self.design.force_columns] = f
                self._wd_states[r] = wm.filter_step(xw, x, u)
        return out
