"""Parameter sweeps over shoe stiffness or damping and passenger load (paper Figs 7-8, 11-12).

Each point of a sweep is one car (a load and a value of ``ke`` or ``ce``, the same at
every shoe and axis, as the paper varies "the stiffness of the damping system"),
simulated under one excitation, passive or with the problem's PD + compensation shoe
(whose compensation uses that car's own ke/ce). All points run in one batched call.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..analysis.metrics import signal_metrics
from ..control.factory import active_axes, actuator_model, pd_controller, sensor_model
from ..errors import ModelError
from ..model.car_model import AXES
from ..model.plant import build_plants, car_parameters, uniform_shoe_parameters
from ..problem.specs import Problem
from ..sim.closed_loop import simulate_closed_loop
from ..sim.excitation import excitation_for
from ..sim.simulator import simulate

__all__ = ["SweepResult", "sweep", "SWEEP_METRICS", "SWEEP_PARAMETERS"]

#: metric name -> (output, which metric); accelerations are at the car's centre of mass
SWEEP_METRICS: dict[str, tuple[str, str]] = {
    "max_x_m": ("x_m", "max_abs"), "max_y_m": ("y_m", "max_abs"),
    "max_acc_x_m_s2": ("acc_cg_x_m_s2", "max_abs"), "max_acc_y_m_s2": ("acc_cg_y_m_s2", "max_abs"),
    "iae_x_m_s": ("x_m", "iae"), "iae_y_m_s": ("y_m", "iae"),
}
#: sweepable parameter -> its per-shoe model parameter kind
SWEEP_PARAMETERS = {"ke_N_m": "ke", "ce_N_s_m": "ce"}


@dataclass(frozen=True)
class SweepResult:
    """Metrics over a grid of loads x parameter values.

    Attributes
    ----------
    parameter : str
        ``"ke_N_m"`` or ``"ce_N_s_m"``.
    values : numpy.ndarray
        Parameter values (n_values,), SI.
    loads_kg : numpy.ndarray
        Loads (n_loads,), kg.
    controller : str
        ``"passive"`` or ``"pd"``.
    scenario : str
        Excitation scenario name.
    metrics : dict of str to numpy.ndarray
        Each (n_loads, n_values), keyed as :data:`SWEEP_METRICS`.
    """

    parameter: str
    values: np.ndarray
    loads_kg: np.ndarray
    controller: str
    scenario: str
    metrics: dict[str, np.ndarray]

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {"parameter": self.parameter, "values": self.values.tolist(),
                "loads_kg": self.loads_kg.tolist(), "controller": self.controller,
                "scenario": self.scenario,
                "metrics": {k: v.tolist() for k, v in self.metrics.items()}}


def sweep(problem: Problem, parameter: str, values: Sequence[float], loads_kg: Sequence[float],
          scenario: str, controller: str = "passive") -> SweepResult:
    """Sweep ``parameter`` over ``values`` at each load, under ``scenario``.

    Parameters
    ----------
    problem : Problem
        The study.
    parameter : str
        ``"ke_N_m"`` (spring) or ``"ce_N_s_m"`` (damper), set at every shoe and axis.
    values : sequence of float
        Parameter values, SI.
    loads_kg : sequence of float
        Passenger loads, kg.
    scenario : str
        Scenario name in the problem.
    controller : str
        ``"passive"`` or ``"pd"`` (the problem's active shoe with PD + compensation).
    """
    if parameter not in SWEEP_PARAMETERS:
        raise ModelError(f"cannot sweep {parameter!r}; choose one of {list(SWEEP_PARAMETERS)}")
    if controller not in ("passive", "pd"):
        raise ModelError(f"controller {controller!r}: choose 'passive' or 'pd'")
    kind = SWEEP_PARAMETERS[parameter]
    values = np.asarray(values, float)
    loads = np.asarray(loads_kg, float)
    params, loads_flat, value_flat = [], [], []
    for load in loads:
        for v in values:
            replace = uniform_shoe_parameters({f"{kind}_{ax}": v for ax in AXES})
            params.append(car_parameters(problem, load, **replace))
            loads_flat.append(load)
            value_flat.append(v)
    exc = excitation_for(problem, scenario)
    wanted = sorted({out for out, _ in SWEEP_METRICS.values()})
    if controller == "passive":
        plants = build_plants(params, outputs=wanted, load_kg=loads_flat)
        res = simulate(plants, exc, store_states=False)
    else:
        axes = active_axes(problem)
        shoe = problem.actuator.shoe
        per_run = {k: np.array([[p[f"{k}_{ax}{shoe}_{u}"] for ax in axes] for p in params])
                   for k, u in (("ke", "N_m"), ("ce", "N_s_m"))}
        ctrl = pd_controller(problem, ke_N_m=per_run["ke"], ce_N_s_m=per_run["ce"])
        outputs = sorted(set(wanted) | set(ctrl.measurement_names))
        plants = build_plants(params, actuators=problem.actuator.locations, outputs=outputs,
                              load_kg=loads_flat)
        res = simulate_closed_loop(plants, exc, ctrl, actuator=actuator_model(problem),
                                   sensors=sensor_model(problem), outputs=wanted)
    metrics = {}
    for key, (out, which) in SWEEP_METRICS.items():
        flat = [getattr(signal_metrics(res.time_s, res.signal(out, c, 0), out), which)
                for c in range(len(params))]
        metrics[key] = np.array(flat).reshape(loads.size, values.size)
    return SweepResult(parameter=parameter, values=values, loads_kg=loads, controller=controller,
                       scenario=scenario, metrics=metrics)
