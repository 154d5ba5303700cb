"""The population a Monte Carlo study samples: installations (rails, shoes) and trips
(load, speed), drawn per sample from ``(seed, i)`` only.

Sample ``i`` uses ``numpy.random.default_rng([seed, i])`` and always draws the same sequence
of numbers in the same order, whatever the problem's spreads (a zero spread still consumes
its draw), so a sample's values depend on nothing but the seed, its index and the spreads:
not on the chunking, the worker, the number of samples or a resume.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..model.car_model import AXES, SHOES, per_shoe_parameter
from ..problem.loader import check_montecarlo
from ..problem.specs import MonteCarloSpec, Problem, RideScenario

__all__ = ["Population", "population", "draw_samples", "sample_ride", "DRAW_COLUMNS",
           "FACTOR_COLUMNS", "SHOE_COLUMNS"]

_RAILS = ("left_x", "left_y", "right_x", "right_y")
_TOLERANCED = ("ke", "ce", "kr")
_KIND_UNIT = {"ke": "N_m", "ce": "N_s_m", "kr": "N_m"}


def _shoe_columns(kind: str) -> tuple[str, ...]:
    return tuple(per_shoe_parameter(f"{kind}_{_KIND_UNIT[kind]}", i, ax)
                 for ax in AXES for i in SHOES)


#: the toleranced shoe parameters (model names: ``ke_x1_N_m``, ``ce_y3_N_s_m``, ``kr_x2_N_m``...)
SHOE_COLUMNS: tuple[str, ...] = _shoe_columns("ke") + _shoe_columns("ce") + _shoe_columns("kr")

#: the drawn values, one column each (SI units in the names)
DRAW_COLUMNS: tuple[str, ...] = (
    ("rail_seed", "psd_level_m3", "joint_offset_rms_m")
    + tuple(f"misalignment_{r}_m" for r in _RAILS)
    + ("load_kg", "load_offset_x_m", "load_offset_y_m", "speed_m_s")
    + SHOE_COLUMNS
    + ("sensor_noise_scale", "force_limit_N", "noise_seed"))

#: the drawn values that are physical factors (the sensitivity analysis ranks these)
FACTOR_COLUMNS: tuple[str, ...] = tuple(c for c in DRAW_COLUMNS
                                        if c not in ("rail_seed", "noise_seed"))


@dataclass(frozen=True)
class Population:
    """Centre and spreads of the population (from the problem's ``[montecarlo]``).

    Attributes
    ----------
    spec : MonteCarloSpec
        The spreads.
    ride : RideScenario
        The ride at the centre (rated speed, median spectrum and joints).
    scenario_name : str
        Its name in the problem file.
    load_min_kg, load_max_kg : float
        The load envelope.
    floor_x_m, floor_y_m : float
        Floor width and depth (the load centroid's spread scales with them).
    nominal : dict of str to float
        Nominal shoe parameters by model name (``ke_x1_N_m``...).
    force_limit_N : float
        Nominal motor force limit.
    """

    spec: MonteCarloSpec
    ride: RideScenario
    scenario_name: str
    load_min_kg: float
    load_max_kg: float
    floor_x_m: float
    floor_y_m: float
    nominal: dict[str, float]
    force_limit_N: float


def population(problem: Problem) -> Population:
    """The population of ``problem``'s ``[montecarlo]`` section.

    Parameters
    ----------
    problem : Problem
        A validated problem; ``montecarlo.scenario`` must be a ride.

    Returns
    -------
    Population
    """
    check_montecarlo(problem)
    mc = problem.montecarlo
    sc = problem.scenarios[mc.scenario]
    nominal = {}
    for kind in _TOLERANCED:
        for ax in AXES:
            for i in SHOES:
                nominal[per_shoe_parameter(f"{kind}_{_KIND_UNIT[kind]}", i, ax)] = \
                    problem.shoes.value(f"{kind}_{ax}", i)
    return Population(spec=mc, ride=sc, scenario_name=mc.scenario,
                      load_min_kg=problem.load.min_kg, load_max_kg=problem.load.rated_kg,
                      floor_x_m=problem.load.floor_width_x_m, floor_y_m=problem.load.floor_depth_y_m,
                      nominal=nominal, force_limit_N=problem.actuator.force_limit_N)


def _draw_one(pop: Population, seed: int, i: int) -> list[float]:
    """Sample ``i``'s values in the order of :data:`DRAW_COLUMNS`."""
    mc, ride = pop.spec, pop.ride
    rng = np.random.default_rng([int(seed), int(i)])
    row: list[float] = [float(rng.integers(0, 2**32))]
    row.append(ride.psd_level_m3 * float(np.exp(mc.psd_level_log_sigma * rng.standard_normal())))
    row.append(ride.joint_offset_rms_m
               * float(np.exp(mc.joint_offset_log_sigma * rng.standard_normal())))
    row.extend(mc.misalignment_rms_m * rng.standard_normal(len(_RAILS)))
    lo, hi = pop.load_min_kg, pop.load_max_kg
    u_load = float(rng.random())
    if mc.load_distribution == "uniform" or hi == lo:
        row.append(lo + u_load * (hi - lo))
    else:   # triangular by inverse CDF (one uniform either way)
        c = mc.load_mode_fraction
        f = np.sqrt(u_load * c) if u_load < c else 1 - np.sqrt((1 - u_load) * (1 - c))
        row.append(lo + float(f) * (hi - lo))
    for dim in (pop.floor_x_m, pop.floor_y_m):
        row.append(float(np.clip(mc.load_offset_sigma_fraction * dim * rng.standard_normal(),
                                 -dim / 8, dim / 8)))
    row.append(ride.speed_m_s * (mc.speed_min_fraction
                                 + (1 - mc.speed_min_fraction) * float(rng.random())))
    for kind, tol in (("ke", mc.ke_tolerance), ("ce", mc.ce_tolerance), ("kr", mc.kr_tolerance)):
        factors = 1 + tol * rng.uniform(-1.0, 1.0, len(AXES) * len(SHOES))
        row.extend(pop.nominal[c] * f for c, f in zip(_shoe_columns(kind), factors, strict=True))
    row.append(mc.sensor_noise_scale_max * float(rng.random()))
    row.append(pop.force_limit_N * (1 - mc.force_derating * float(rng.random())))
    row.append(float(rng.integers(0, 2**53)))
    return row


def draw_samples(pop: Population, seed: int, indices: Sequence[int]) -> dict[str, np.ndarray]:
    """The drawn values of samples ``indices``.

    Parameters
    ----------
    pop : Population
        Centre and spreads.
    seed : int
        The study's seed.
    indices : sequence of int
        Sample indices (each draws from ``(seed, i)`` alone).

    Returns
    -------
    dict of str to numpy.ndarray
        One array per :data:`DRAW_COLUMNS` entry, plus ``sample`` (the indices).
    """
    rows = np.array([_draw_one(pop, seed, i) for i in indices], float).reshape(len(indices), -1)
    out = {"sample": np.asarray(indices, np.int64)}
    for k, name in enumerate(DRAW_COLUMNS):
        out[name] = rows[:, k].astype(np.int64) if name.endswith("seed") else rows[:, k]
    return out


def sample_ride(pop: Population, draws: dict[str, np.ndarray], j: int) -> RideScenario:
    """The ride scenario of the ``j``-th sample in ``draws`` (its own rails and speed).

    Parameters
    ----------
    pop : Population
        Centre and spreads.
    draws : dict
        As returned by :func:`draw_samples`.
    j : int
        Position in ``draws``.
    """
    return replace(pop.ride, seed=int(draws["rail_seed"][j]),
                   psd_level_m3=float(draws["psd_level_m3"][j]),
                   joint_offset_rms_m=float(draws["joint_offset_rms_m"][j]),
                   speed_m_s=float(draws["speed_m_s"][j]))
