"""One chunk of Monte Carlo samples: build each sample's car and rails, simulate its ride,
reduce it to one row of figures.

The figures of a sample (one row):

- ``a95_x_mg``, ``a95_y_mg``, ``max_pp_x_mg``, ``max_pp_y_mg``, ``rms_x_mg``, ``rms_y_mg``:
  ISO 2631-1 Wd-weighted floor acceleration over the whole ride, its ISO 18738-style A95 and
  largest peak-to-peak and its RMS (:mod:`elevdesign.analysis.ride_quality`);
- ``peak_stroke_{x,y}{1..4}_m`` and ``peak_stroke_m``: the largest car-to-roller travel at each
  shoe and axis (and over all): the ride's dynamic stroke, starting from the equilibrium on the
  sample's misaligned rails, plus the static stroke of its eccentric load on the passive
  suspension (a simplification: the active shoe's action on a static load is not modelled
  here; ``elevdesign static`` and the design's stroke budget treat the static cases in full);
- active shoes: ``peak_force_{x,y}{i}_N`` (applied, after the limit) and
  ``saturated_fraction`` (share of the ride with any command beyond the sample's limit).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import casadi as ca
import numpy as np

from ..analysis.ride_quality import ride_quality
from ..control.factory import actuator_model, pd_controller, sensor_model, skyhook_controller
from ..errors import ModelError
from ..model.actuator import motor_force_names
from ..model.car_model import AXES, COORDINATES, PARAMETER_NAMES, RAIL_INPUTS, SHOES, build_car_model
from ..model.plant import build_plants, car_parameters
from ..model.signals import at_shoe
from ..problem.choices import MONTECARLO_CONTROLLERS
from ..problem.specs import Problem
from ..sim.excitation import Excitation, ride, time_grid
from ..sim.paired import paired_runs
from ..sim.paired_closed_loop import closed_loop_paired_runs
from ..units import MG_M_S2
from .population import SHOE_COLUMNS, Population, draw_samples, population, sample_ride

__all__ = ["evaluate_samples", "MONTECARLO_CONTROLLERS", "metric_columns"]


_STROKES = tuple(at_shoe("delta", ax, i).name for ax in AXES for i in SHOES)
_ACC = ("acc_floor_x_m_s2", "acc_floor_y_m_s2")
_RAIL_OF = {"left": (1, 2), "right": (3, 4)}


def metric_columns(problem: Problem, controller: str) -> tuple[str, ...]:
    """Names of the figures each sample's row holds, for ``controller``.

    Parameters
    ----------
    problem : Problem
        The study (its active shoe names the force columns).
    controller : str
        One of :data:`MONTECARLO_CONTROLLERS`.
    """
    cols = [f"{k}_{ax}_mg" for k in ("a95", "max_pp", "rms") for ax in AXES]
    cols += [f"peak_stroke_{ax}{i}_m" for ax in AXES for i in SHOES] + ["peak_stroke_m"]
    if controller != "passive":
        cols += [f"peak_force_{ax}{i}_N" for ax, i in problem.actuator.locations]
        cols += ["saturated_fraction"]
    return tuple(cols)


def _sample_excitation(problem: Problem, pop: Population, draws: dict[str, np.ndarray], j: int,
                       time_s: np.ndarray) -> Excitation:
    """The sample's ride with its static rail misalignment added to every shoe on that rail."""
    exc = ride(time_s, sample_ride(pop, draws, j), problem.car.shoe_spacing_m,
               name=f"sample_{int(draws['sample'][j])}")
    rail = exc.rail_m                  # this excitation's own array: offset in place
    for side, shoes in _RAIL_OF.items():
        for ax in AXES:
            offset = float(draws[f"misalignment_{side}_{ax}_m"][j])
            for i in shoes:
                rail[:, RAIL_INPUTS.index(at_shoe("rail", ax, i).name)] += offset
    return exc


def _parameters(problem: Problem, draws: dict[str, np.ndarray], j: int) -> dict[str, float]:
    shoe_values = {n: float(draws[n][j]) for n in SHOE_COLUMNS}
    return car_parameters(problem, float(draws["load_kg"][j]),
                          offset_x_m=float(draws["load_offset_x_m"][j]),
                          offset_y_m=float(draws["load_offset_y_m"][j]), **shoe_values)


def _static_strokes(params: Sequence[dict[str, float]], delta_rows: np.ndarray) -> np.ndarray:
    """Static stroke (n, 8) of each sample's own gravity load (eccentric load) on the passive
    suspension: ``K q = F_0``, strokes from the plants' stroke rows (positions part)."""
    pmat = ca.DM(np.array([[p[n] for n in PARAMETER_NAMES] for p in params]).T)
    fmap = build_car_model().static_function.map(len(params))
    K, _, _, F0 = (np.asarray(ca.DM(m)) for m in fmap(pmat))
    nq = len(COORDINATES)
    out = np.empty((len(params), len(_STROKES)))
    for j in range(len(params)):
        q = np.linalg.solve(K[:, j * nq:(j + 1) * nq], F0[:, j])
        out[j] = delta_rows[j][:, :nq] @ q
    return out


def _ride_figures(y: np.ndarray, dt: float) -> list[float]:
    figures = []
    rq = [ride_quality(y[:, k], dt) for k in range(len(_ACC))]
    for attr in ("a95_peak_to_peak_m_s2", "max_peak_to_peak_m_s2", "weighted_rms_m_s2"):
        figures += [getattr(q, attr) / MG_M_S2 for q in rq]
    return figures


def evaluate_samples(problem: Problem, controller: str, indices: Sequence[int], seed: int
                     ) -> dict[str, np.ndarray]:
    """Draw, simulate and reduce the samples ``indices`` of the study.

    Parameters
    ----------
    problem : Problem
        The study; ``[montecarlo]`` gives the population and the ride length.
    controller : str
        One of :data:`MONTECARLO_CONTROLLERS`.
    indices : sequence of int
        Sample indices.
    seed : int
        The study's seed.

    Returns
    -------
    dict of str to numpy.ndarray
        One row per sample: ``sample``, the draws (:data:`~.population.DRAW_COLUMNS`) and the
        figures (:func:`metric_columns`), SI units and mg as named.
    """
    if controller not in MONTECARLO_CONTROLLERS:
        raise ModelError(f"controller {controller!r}: a Monte Carlo study runs one of "
                         f"{', '.join(MONTECARLO_CONTROLLERS)}")
    pop = population(problem)
    draws = draw_samples(pop, seed, indices)
    n = len(indices)
    time_s = time_grid(replace(problem.simulation, duration_s=problem.montecarlo.duration_s))
    dt = float(time_s[1] - time_s[0])
    params = [_parameters(problem, draws, j) for j in range(n)]
    active = controller != "passive"
    locations = problem.actuator.locations if active else ()
    plants = build_plants(params, actuators=locations, load_kg=draws["load_kg"])
    delta_rows = [p.signal_matrices(_STROKES)[0] for p in plants]
    static = _static_strokes(params, delta_rows)
    outputs = list(_ACC + _STROKES)
    if active:
        outputs += list(motor_force_names(tuple(f"force_{ax}{i}_N" for ax, i in locations)))
        ctrl = pd_controller(problem) if controller == "pd" else skyhook_controller(problem)
        sensors, actuator = sensor_model(problem), actuator_model(problem)

    def run(j: int) -> np.ndarray:
        # one sample at a time, its rails made just before its run: the ride's arrays stay
        # in the core's cache (a chunk's rails made up front went through memory, twice)
        exc = _sample_excitation(problem, pop, draws, j, time_s)
        if not active:
            return next(paired_runs(plants[j:j + 1], [exc], outputs=outputs))[1]
        return next(closed_loop_paired_runs(
            plants[j:j + 1], [exc], ctrl, actuator=actuator, sensors=sensors, outputs=outputs,
            noise_seeds=[int(draws["noise_seed"][j])],
            noise_scales=draws["sensor_noise_scale"][j:j + 1],
            force_limits_N=draws["force_limit_N"][j:j + 1]))[1]

    rows = np.empty((n, len(metric_columns(problem, controller))))
    ns = len(_STROKES)
    for j in range(n):
        y = run(j)
        strokes = np.abs(y[:, 2:2 + ns] + static[j]).max(axis=0)
        row = _ride_figures(y[:, :2], dt) + list(strokes) + [float(strokes.max())]
        if active:
            nf = len(locations)
            forces = y[:, 2 + ns:2 + ns + nf]
            commands = y[:, 2 + ns + nf:2 + ns + 2 * nf]
            row += list(np.abs(forces).max(axis=0))
            row.append(float(np.mean(np.any(np.abs(commands) > draws["force_limit_N"][j],
                                            axis=1))))
        rows[j] = row
    result = dict(draws)
    for k, name in enumerate(metric_columns(problem, controller)):
        result[name] = rows[:, k]
    return result
