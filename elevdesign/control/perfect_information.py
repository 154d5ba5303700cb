"""The comfort MPC with perfect information: a reference for the comfort bound, not a controller.

The comfort bound (:mod:`.clairvoyant`) knows the whole rail, the top shoes' future included,
which no car can know. How much of a controller's distance to it is the controller's fault and
how much is information no causal controller has? This module answers with a *reference*:
the comfort MPC with rail preview (:func:`~elevdesign.control.factory.preview_comfort_mpc`,
the same cost, horizon, force limit and terminal preview term) fed

- the car's **true state** (every plant state, read from the simulator: no sensor noise, no
  filter), and
- the **rails a car could know**: every shoe's rail up to now, and the bottom shoes' rail for
  the next ``L = round((a + b) / (v T))`` samples, which the top shoes on the same rails have
  already met (:meth:`~elevdesign.problem.specs.Problem.preview_delay_s`). The top shoes'
  future and the bottom shoes' beyond ``L`` are the walk's conditional mean, the rail now
  decaying by ``a = exp(-T / tau)`` per sample (the ride's :func:`~.rail_preview.rail_walk`),
  exactly as the realistic preview MPC assumes.

It is the best this controller could do with perfect sensing and a perfect rail estimate: its
comfort cost is at least the bound's on every run (a causal controller is a feasible point of
the bound's QP; tested), and, since with no constraint active the MPC's move is the
infinite-horizon LQ preview law (Tomizuka), it is the comfort cost's optimal causal law for a
rail that *is* the walk. The synthesised rails are not exactly a walk (their spectrum matches
it to about 20 % per point, :func:`~.rail_preview.rail_walk`), so a predictor of the top shoes'
rail built on the rail's true spectrum could do somewhat better: a reference, **not a bound**.
A car cannot run it (it reads signals no sensor has); ``elevdesign compare`` runs it only on
rides, labelled as such, with ideal sensors.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ModelError
from ..model.actuator import ActuatorModel, actuated_plant
from ..model.car_model import RAIL_INPUTS
from ..model.plant import Plant
from ..sim.excitation import Excitation
from .mpc import MPCController
from .rail_preview import rows_ahead

__all__ = ["TrueState", "KnownRails", "perfect_information_mpc"]


@dataclass
class TrueState:
    """Stands in for the Kalman filter: the plant state itself, read from the simulator, and
    zero rail offsets (the rails come from :class:`KnownRails`).

    Parameters
    ----------
    state_names : sequence of str
        The actuated plant's states, in its order (what is measured).
    n_rail : int
        Rail inputs of the plant (the filter's rail states, here zero).
    """

    state_names: Sequence[str]
    n_rail: int

    def __post_init__(self) -> None:
        self.sensors = tuple(self.state_names)
        self.n_plant = len(self.sensors)

    def reset(self) -> None:
        """Nothing to forget."""

    def next_estimate(self, z_prev: np.ndarray | None, y: np.ndarray, f_prev: np.ndarray
                      ) -> np.ndarray:
        """The measured state and zero rails, ``(n_runs, n_plant + n_rail)`` (or one run)."""
        y = np.asarray(y, float)
        return np.concatenate([y, np.zeros(y.shape[:-1] + (self.n_rail,))], axis=-1)

    def update(self, run: int, y: np.ndarray, f_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(state, rails) of one run."""
        return np.asarray(y, float), np.zeros(self.n_rail)


@dataclass
class KnownRails:
    """The rails a car could know, taken from the runs' own excitations: the interface of
    :class:`~elevdesign.control.rail_preview.RailPreview` (``rail_names``, ``span``,
    ``decay``, ``start``, ``rails_ahead``) with the estimates replaced by the truth.

    Parameters
    ----------
    rail_names : sequence of str
        The MPC's rail inputs, in its order.
    rails_m : numpy.ndarray
        The true rail at every controller sample of every run, (n_runs, n_samples, n_rails), m,
        in the order the simulator runs them (one batch).
    lag : int
        Preview ``L`` in samples (the top-to-bottom delay).
    decay : float
        The walk's leak per sample (its conditional mean beyond what is known).
    source : numpy.ndarray
        For each rail, the index of the top-shoe rail it meets ``L`` samples later (-1: a top
        shoe's rail).
    """

    rail_names: Sequence[str]
    rails_m: np.ndarray
    lag: int
    decay: float
    source: np.ndarray
    _bottom: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.lag < 1:
            raise ModelError(f"perfect-information preview of {self.lag!r} samples: need >= 1")
        self.rails_m = np.asarray(self.rails_m, float)
        self.source = np.asarray(self.source, int)
        self._bottom = np.flatnonzero(self.source >= 0)
        # padded with the last sample so every row of every step exists
        self._padded = np.concatenate(
            [self.rails_m, np.repeat(self.rails_m[:, -1:], self.lag + 2, axis=1)], axis=1)

    @property
    def span(self) -> int:
        """Rows of :meth:`rails_ahead`: samples ``0 .. L`` from now."""
        return self.lag + 1

    def start(self) -> dict[str, Any]:
        """A new batch of runs (sample 0 next)."""
        return {"count": 0}

    def rails_ahead(self, state: dict[str, Any], y: np.ndarray, f_prev: np.ndarray
                    ) -> np.ndarray:
        """The rails every shoe is known to meet at samples ``0 .. L`` from now,
        (n_runs, L + 1, n_rails), m: the true rail now at every shoe decaying as the walk,
        the bottom shoes' true rail for ``j < L`` and the top shoes' now at ``j = L`` (of runs
        ``0 ..`` of the batch, or from run ``state["run"]`` when the MPC steps one run at a
        time)."""
        n_runs = np.atleast_2d(y).shape[0]
        if state.get("run", 0) + n_runs > self.rails_m.shape[0]:
            raise ModelError(f"perfect-information preview: {n_runs} runs from run "
                             f"{state.get('run', 0)}, rails of "
                             f"{self.rails_m.shape[0]} given")
        k = state["count"]
        state["count"] = k + 1
        first = state.get("run", 0)      # stepped one run at a time: that run's rails
        true = self._padded[first:first + n_runs, k:k + self.lag + 1]
        return rows_ahead(true[:, 0], true[:, :self.lag, self._bottom], self.source,
                          self.decay)


def perfect_information_mpc(design: MPCController, plant: Plant, actuator: ActuatorModel,
                            excitations: Sequence[Excitation]) -> MPCController:
    """The perfect-information reference of the comfort MPC with rail preview ``design``
    (built for ``plant``), for a batch of runs on ``excitations`` (in the simulator's order).

    Parameters
    ----------
    design : MPCController
        A comfort MPC with a :class:`~elevdesign.control.rail_preview.RailPreview`
        (:func:`~elevdesign.control.factory.preview_comfort_mpc`): its cost, horizon, force
        limit, preview length and walk leak are kept.
    plant : Plant
        The car the runs ride (the design's), with the actuator's force inputs.
    actuator : ActuatorModel
        The motors.
    excitations : sequence of Excitation
        The runs' rails (their time step must divide the controller's sample time).

    Returns
    -------
    MPCController
        Reads every plant state (run it with ideal sensors) and the rails it is given.
    """
    preview = design.rail_preview
    if preview is None:
        raise ModelError("perfect_information_mpc needs an MPC with a rail preview")
    dt = float(excitations[0].time_s[1] - excitations[0].time_s[0])
    hold = int(round(design.sample_time_s / dt))
    if hold < 1 or abs(hold * dt - design.sample_time_s) > 1e-9 * design.sample_time_s:
        raise ModelError(f"sample time {design.sample_time_s!r} s is not a whole multiple of "
                         f"the simulation step {dt!r} s")
    cols = [RAIL_INPUTS.index(n) for n in preview.rail_names]
    rails = np.stack([np.asarray(e.rail_m, float)[::hold, cols] for e in excitations])
    known = KnownRails(rail_names=preview.rail_names, rails_m=rails, lag=preview.lag,
                       decay=preview.decay, source=preview.source)
    model = actuated_plant(plant, actuator)
    return dataclasses.replace(design, rail_preview=known,
                               estimator=TrueState(model.state_names, len(cols)))
