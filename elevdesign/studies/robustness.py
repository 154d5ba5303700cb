"""Robustness of every controller: the sampled closed loop at many loads and spring/damper
tolerance corners (``compare``'s robustness table).

Each controller is built once, at the nominal load, as a real one would be; its linear form
(:mod:`elevdesign.control.linear_map`: no limit binding) closes the loop with the car at
``loads`` loads from empty to rated, each at the nominal shoes and at the four corners of
``ke`` and ``ce`` (every shoe and axis) scaled by ``1 +/- tolerance``. Reported per controller:
the largest spectral radius (< 1: stable everywhere), the smallest damping ratio of any loop
mode, its frequency, and the load and corner where each occurs.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..control.factory import actuator_model, sensor_model
from ..control.linear_map import closed_loop_matrix, linear_controller, loop_modes
from ..errors import ModelError
from ..model.descriptor import shoe_scaled_parameters
from ..model.plant import build_plants
from ..problem.specs import Problem

__all__ = ["LoopRobustness", "loop_robustness", "TOLERANCE_CORNERS", "corner_label",
           "corner_parameters"]

#: (ke factor sign, ce factor sign) of the nominal shoe and the four corners
TOLERANCE_CORNERS = ((0, 0), (1, 1), (1, -1), (-1, 1), (-1, -1))


@dataclass(frozen=True)
class LoopRobustness:
    """One controller's sampled loop over loads x tolerance corners.

    Attributes
    ----------
    controller : str
        Controller key.
    cases : int
        Loops checked (loads x corners); 0 when the controller has no linear form.
    stable_cases : int
        Loops with spectral radius < 1.
    worst_spectral_radius : float
        Largest spectral radius.
    worst_at : str
        Load and corner of it.
    min_damping_ratio : float
        Smallest damping ratio of any loop mode (negative: unstable).
    min_damping_hz : float
        Frequency of that mode, Hz.
    min_damping_at : str
        Load and corner of it.
    note : str
        Why a controller was not analysed (empty otherwise).
    """

    controller: str
    cases: int
    stable_cases: int
    worst_spectral_radius: float
    worst_at: str
    min_damping_ratio: float
    min_damping_hz: float
    min_damping_at: str
    note: str = ""

    @property
    def stable(self) -> bool:
        """Analysed and stable at every load and corner."""
        return self.cases > 0 and self.stable_cases == self.cases


def corner_label(ke: int, ce: int, tolerance: float) -> str:
    """``"nominal shoes"`` or e.g. ``"ke +25 %, ce -25 %"`` for a corner of
    :data:`TOLERANCE_CORNERS`.

    Parameters
    ----------
    ke, ce : int
        Signs of the corner (-1, 0, 1).
    tolerance : float
        Relative tolerance.
    """
    if ke == ce == 0:
        return "nominal shoes"
    pct = 100 * tolerance
    return f"ke {ke * pct:+.0f} %, ce {ce * pct:+.0f} %"


def corner_parameters(problem: Problem, load_kg: float, ke: int, ce: int, tolerance: float
                      ) -> dict[str, float]:
    """The car's parameters at ``load_kg`` with every shoe's ``ke`` scaled by
    ``1 + ke * tolerance`` and ``ce`` by ``1 + ce * tolerance`` (every shoe and axis).

    Parameters
    ----------
    problem : Problem
        The study.
    load_kg : float
        Load, kg.
    ke, ce : int
        Signs of the corner (-1, 0, 1).
    tolerance : float
        Relative tolerance (0 <= t < 1).
    """
    return shoe_scaled_parameters(problem, float(load_kg), 1 + ke * tolerance,
                                  1 + ce * tolerance)


def loop_robustness(problem: Problem, controllers: Mapping[str, object], *, loads: int = 21,
                    tolerance: float = 0.25) -> list[LoopRobustness]:
    """The sampled loop of every controller at ``loads`` loads x the tolerance corners.

    Parameters
    ----------
    problem : Problem
        The study (the car, its actuator, the sensors' delay).
    controllers : mapping of str to Controller, callable, str or None
        Built once (at the nominal load), or a function of the car returning the controller
        designed for it (a controller designed at the weighed load: called with each load's
        nominal car, its loop checked at that load's corners); any without a linear form gets
        a row with a note (a string: the reason it is not analysed; None: not built).
    loads : int
        Loads from ``load.min_kg`` to ``load.rated_kg`` (>= 2).
    tolerance : float
        Relative tolerance of every ``ke`` and ``ce`` (0 <= t < 1).

    Returns
    -------
    list of LoopRobustness
        One per controller, in the mapping's order.
    """
    if loads < 2 or not 0 <= tolerance < 1:
        raise ModelError(f"loop_robustness: loads {loads!r} (>= 2), tolerance {tolerance!r} "
                         "(0 <= t < 1)")
    act = actuator_model(problem)
    grid = np.linspace(problem.load.min_kg, problem.load.rated_kg, loads)
    sets, labels = [], []
    for load in grid:
        for ke, ce in TOLERANCE_CORNERS:
            sets.append(corner_parameters(problem, float(load), ke, ce, tolerance))
            labels.append(f"{load:.0f} kg, {corner_label(ke, ce, tolerance)}")
    plants = build_plants(sets, act.locations, load_kg=[float(v) for v in np.repeat(
        grid, len(TOLERANCE_CORNERS))])
    delay_s = sensor_model(problem).delay_s
    rows = []
    for key, ctrl in controllers.items():
        if ctrl is None or isinstance(ctrl, str):
            rows.append(LoopRobustness(key, 0, 0, float("nan"), "", float("nan"),
                                       float("nan"), "", f"not analysed: {ctrl or 'not built'}"))
            continue
        n_corners, nominal = len(TOLERANCE_CORNERS), TOLERANCE_CORNERS.index((0, 0))
        per_load = callable(ctrl) and not hasattr(ctrl, "step")
        try:                        # per load: the design for that load's nominal car
            lins = [linear_controller(ctrl(plants[g * n_corners + nominal]) if per_load
                                      else ctrl)
                    for g in range(len(grid) if per_load else 1)]
        except ModelError as exc:
            rows.append(LoopRobustness(key, 0, 0, float("nan"), "", float("nan"),
                                       float("nan"), "", f"not analysed: {exc}"))
            continue
        modes = []
        for i, p in enumerate(plants):
            lin = lins[i // n_corners if per_load else 0]
            delay = int(round(delay_s / lin.sample_time_s))
            modes.append(loop_modes(closed_loop_matrix(p, act, lin, delay), lin.sample_time_s))
        rho = np.array([m.spectral_radius for m in modes])
        zeta = np.array([m.min_damping_ratio for m in modes])
        i, j = int(np.argmax(rho)), int(np.argmin(zeta))
        rows.append(LoopRobustness(
            controller=key, cases=len(modes), stable_cases=int(np.sum(rho < 1.0)),
            worst_spectral_radius=float(rho[i]), worst_at=labels[i],
            min_damping_ratio=float(zeta[j]), min_damping_hz=modes[j].at_frequency_hz,
            min_damping_at=labels[j]))
    return rows
