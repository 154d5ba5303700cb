"""Rail-displacement and body-load excitations sampled on the simulation grid.

An :class:`Excitation` holds the rail displacement at every shoe and axis (the 8
inputs :data:`~elevdesign.model.car_model.RAIL_INPUTS`) at each sample time, and optionally
forces and moments on the car body (the aerodynamic pulse of passing the counterweight). The
simulator holds each sample constant until the next one (zero-order hold), so a
rectangular pulse whose edges fall on samples is represented exactly; other edges
are rounded to the nearest sample.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..errors import ModelError, ProblemError
from ..model.car_model import BODY_INPUTS, RAIL_INPUTS
from ..model.signals import BELOW, RAIL_SIDE, SHOES
from ..problem.loader import check_design_scenarios
from ..problem.specs import (
    STATIC_KINDS,
    CounterweightPassScenario,
    Problem,
    PulseScenario,
    RideScenario,
    Scenario,
    SimulationSpec,
    StepScenario,
)
from ..resources import check_memory
from .rail_profile import PowerLawPSD, RailProfile, synthesize_profile

__all__ = ["Excitation", "time_grid", "pulse", "step", "ride", "counterweight_pass",
           "excitation_for", "pulse_energy_mm2_s", "ride_realisations"]


@dataclass(frozen=True)
class Excitation:
    """Rail displacements over time.

    Attributes
    ----------
    name : str
        Scenario name.
    time_s : numpy.ndarray
        Sample times (nt,), s, uniformly spaced from 0.
    rail_m : numpy.ndarray
        Rail displacement (nt, 8), m, columns as :data:`~elevdesign.model.car_model.RAIL_INPUTS`.
    start_at_equilibrium : bool
        Whether a simulation should start in static equilibrium with the first
        sample (running rides) rather than at rest at zero (pulses, steps).
    body_N : numpy.ndarray, optional
        Body loads on the car (nt, 5): forces x, y (N) and moments about x, y, z (N m) at
        the car's reference point (its centre line at the bottom-shoe level), columns as
        :data:`~elevdesign.model.car_model.BODY_INPUTS`
        (aerodynamic scenarios); None for none. A plant simulated under them needs its
        body-load inputs (``build_plant(..., body_loads=True)``).
    """

    name: str
    time_s: np.ndarray
    rail_m: np.ndarray
    start_at_equilibrium: bool = False
    body_N: np.ndarray | None = None

    @property
    def has_body_loads(self) -> bool:
        """Whether any body load is nonzero."""
        return self.body_N is not None and bool(np.any(self.body_N != 0))

    @property
    def dt_s(self) -> float:
        """Sample interval, s."""
        return float(self.time_s[1] - self.time_s[0])

    def rail(self, name: str) -> np.ndarray:
        """Column ``name`` (e.g. ``"rail_x1_m"``).

        Parameters
        ----------
        name : str
            Rail input name, e.g. ``"rail_x1_m"``.
        """
        return self.rail_m[:, RAIL_INPUTS.index(name)]


def time_grid(simulation: SimulationSpec) -> np.ndarray:
    """Sample times ``0, dt, ..., duration`` (n_steps + 1 samples), s.

    Parameters
    ----------
    simulation : SimulationSpec
        Duration and step of the simulation.
    """
    return np.arange(simulation.n_steps + 1) * simulation.dt_s


def _columns(axis: str, shoes: Sequence[int]) -> list[int]:
    axes = ("x", "y") if axis == "xy" else (axis,)
    return [RAIL_INPUTS.index(f"rail_{ax}{i}_m") for ax in axes for i in shoes]


def pulse(time_s: np.ndarray, shoes: Sequence[int], axis: str, amplitude_m: float,
          start_s: float, duration_s: float, shape: str = "rectangular",
          name: str = "pulse") -> Excitation:
    """A rail pulse at ``shoes`` in ``axis`` ("x", "y" or "xy").

    ``shape="rectangular"``: ``amplitude_m`` for ``start_s <= t < start_s + duration_s``
    (edges rounded to samples). ``shape="half_sine"``:
    ``amplitude_m * sin(pi (t - start_s) / duration_s)`` over the same interval.

    Parameters
    ----------
    time_s : numpy.ndarray
        Time grid, s.
    shoes : sequence of int
        Excited shoes (1-4).
    axis : str
        ``"x"``, ``"y"`` or ``"xy"`` (both).
    amplitude_m : float
        Rail displacement, m.
    start_s : float
        Start time, s.
    duration_s : float
        Pulse length, s.
    shape : str
        ``"rectangular"`` or ``"half_sine"``.
    name : str
        Name of the excitation.
    """
    dt = time_s[1] - time_s[0]
    k_on, k_off = int(round(start_s / dt)), int(round((start_s + duration_s) / dt))
    signal = np.zeros(time_s.size)
    if shape == "rectangular":
        signal[k_on:k_off] = amplitude_m
    elif shape == "half_sine":
        t = time_s[k_on:k_off] - k_on * dt
        signal[k_on:k_off] = amplitude_m * np.sin(np.pi * t / ((k_off - k_on) * dt))
    else:
        raise ValueError(f"unknown pulse shape {shape!r}; use 'rectangular' or 'half_sine'")
    rail = np.zeros((time_s.size, len(RAIL_INPUTS)))
    rail[:, _columns(axis, shoes)] = signal[:, None]
    return Excitation(name=name, time_s=time_s, rail_m=rail)


def step(time_s: np.ndarray, shoes: Sequence[int], axis: str, amplitude_m: float,
         start_s: float, name: str = "step") -> Excitation:
    """A rail step of ``amplitude_m`` at ``shoes`` in ``axis`` from ``start_s`` on.

    Parameters
    ----------
    time_s : numpy.ndarray
        Time grid, s.
    shoes : sequence of int
        Excited shoes (1-4).
    axis : str
        ``"x"``, ``"y"`` or ``"xy"`` (both).
    amplitude_m : float
        Rail displacement, m.
    start_s : float
        Start time, s.
    name : str
        Name of the excitation.
    """
    dt = time_s[1] - time_s[0]
    signal = np.zeros(time_s.size)
    signal[int(round(start_s / dt)):] = amplitude_m
    rail = np.zeros((time_s.size, len(RAIL_INPUTS)))
    rail[:, _columns(axis, shoes)] = signal[:, None]
    return Excitation(name=name, time_s=time_s, rail_m=rail)


def ride_profiles(scenario: RideScenario, duration_s: float, shoe_spacing_m: float,
                  spacing_m: float) -> dict[str, RailProfile]:
    """The four independent rail profiles (left/right rail, x/y) of a running ride.

    Drawn in the fixed order left-x, left-y, right-x, right-y from
    ``numpy.random.default_rng(scenario.seed)``, so a seed always gives the same rails.
    """
    psd = PowerLawPSD(level_m3=scenario.psd_level_m3,
                      reference_cycles_per_m=scenario.psd_reference_cycles_per_m,
                      exponent=scenario.psd_exponent,
                      min_cycles_per_m=1.0 / scenario.max_wavelength_m,
                      max_cycles_per_m=1.0 / scenario.min_wavelength_m)
    rng = np.random.default_rng(scenario.seed)
    start = -shoe_spacing_m
    length = scenario.speed_m_s * duration_s + shoe_spacing_m
    return {key: synthesize_profile(start, length, spacing_m, psd, scenario.section_length_m,
                                    scenario.joint_offset_rms_m, rng)
            for key in ("left_x", "left_y", "right_x", "right_y")}


def ride(time_s: np.ndarray, scenario: RideScenario, shoe_spacing_m: float,
         name: str = "ride") -> Excitation:
    """Rail displacements seen by the four shoes on a run at ``scenario.speed_m_s``.

    The top shoes (1 left, 3 right) are at hoistway position ``s = v t``; the bottom
    shoes (2, 4) trail them by ``shoe_spacing_m`` (= a + b), so they see the same
    profile ``shoe_spacing_m / v`` later.

    Parameters
    ----------
    time_s : numpy.ndarray
        Time grid, s.
    scenario : RideScenario
        The rail spectrum, joints, speed and seed.
    shoe_spacing_m : float
        Height between top and bottom shoes ``a + b``, m (the bottom shoes meet the rail ``(a +
        b) / v`` later).
    name : str
        Name of the excitation.
    """
    v = scenario.speed_m_s
    spacing = min(scenario.min_wavelength_m / 20.0, max(v * (time_s[1] - time_s[0]), 1e-3))
    span = max(v * float(time_s[-1]) + 2 * shoe_spacing_m, 2.0 * scenario.max_wavelength_m)
    # four profiles of span / spacing points, each synthesised by an FFT (~8 arrays' worth)
    check_memory(4 * 8 * 8.0 * (span / spacing + 1), f"the rail profiles of ride {name!r}",
                 f"scenarios.{name}.min_wavelength_m (the grid is 1/20 of it), "
                 f"max_wavelength_m, speed_m_s, simulation.duration_s")
    profiles = ride_profiles(scenario, float(time_s[-1]), shoe_spacing_m, spacing)
    s_top = v * time_s
    s_bottom = s_top - shoe_spacing_m
    rail = np.zeros((time_s.size, len(RAIL_INPUTS)))
    for ax in ("x", "y"):
        for shoe in SHOES:
            s = s_top if shoe in BELOW else s_bottom
            profiles[f"{RAIL_SIDE[shoe]}_{ax}"](s, out=rail[:, RAIL_INPUTS.index(
                f"rail_{ax}{shoe}_m")])
    return Excitation(name=name, time_s=time_s, rail_m=rail, start_at_equilibrium=True)


def counterweight_pass(time_s: np.ndarray, scenario: CounterweightPassScenario,
                       face_bottom_above_reference_m: float, name: str = "counterweight_pass"
                       ) -> Excitation:
    """The aerodynamic pulse of passing the counterweight, as body loads on the car.

    The counterweight's face (length ``L``) sweeps down the car's face (height ``H``, its
    bottom ``face_bottom_above_reference_m`` above the car's reference point) at ``2 v``; the
    force is the pressure difference times the overlap area, towards
    ``scenario.counterweight_side``, acting at the centre of the overlap on the car's centre
    line (model and assumption: :class:`~elevdesign.problem.specs.CounterweightPassScenario`).
    The wrench is taken about the car's reference point (its centre line at the bottom-shoe
    level), so the same excitation holds at every load.

    Parameters
    ----------
    time_s : numpy.ndarray
        Time grid, s (uniform).
    scenario : CounterweightPassScenario
        Speed, geometry, pressure coefficient and start time.
    face_bottom_above_reference_m : float
        Height of the bottom of the car's facing wall above the bottom-shoe level, m.
    name : str
        Name of the excitation.

    Returns
    -------
    Excitation
        Zero rails; ``body_N`` with the force and its moment, sampled at the centre of each
        step (the simulator holds each sample for one step).
    """
    t = np.asarray(time_s, float)
    dt = float(t[1] - t[0])
    H, L = scenario.car_face_height_m, scenario.counterweight_length_m
    dp = (scenario.pressure_coefficient * 0.5 * scenario.air_density_kg_m3
          * (2 * scenario.speed_m_s) ** 2)
    # mid-step sampling: the held value is the step's average to second order
    swept = 2 * scenario.speed_m_s * np.clip(t + 0.5 * dt - scenario.start_s, 0.0, None)
    lo = np.maximum(0.0, H - swept)
    hi = np.minimum(H, H - swept + L)
    overlap = np.clip(hi - lo, 0.0, None)
    force = dp * scenario.face_width_m * overlap                         # N, towards the side
    height = face_bottom_above_reference_m + 0.5 * (lo + hi)             # line of action, m
    sign = 1.0 if scenario.counterweight_side[0] == "+" else -1.0
    body = np.zeros((t.size, len(BODY_INPUTS)))
    if scenario.counterweight_side[1] == "x":
        body[:, 0] = sign * force
        body[:, 3] = height * body[:, 0]          # (0, 0, z) x (F, 0, 0) = (0, z F, 0)
    else:
        body[:, 1] = sign * force
        body[:, 2] = -height * body[:, 1]         # (0, 0, z) x (0, F, 0) = (-z F, 0, 0)
    return Excitation(name=name, time_s=t, rail_m=np.zeros((t.size, len(RAIL_INPUTS))),
                      body_N=body)


def excitation_for(problem: Problem, name: str) -> Excitation:
    """The excitation of scenario ``name`` on the problem's time grid.

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    name : str
        Scenario name in the problem file.
    """
    scenario: Scenario = problem.scenario(name)
    if isinstance(scenario, STATIC_KINDS):
        raise ProblemError(problem.source, f"scenarios.{name}.kind",
                           f"value {scenario.kind!r} is a quasi-static load case, not an "
                           "excitation in time: use `elevdesign static` (or the design's "
                           "stroke budget); choose a pulse, step or ride scenario here")
    n_steps = problem.simulation.n_steps + 1
    check_memory(8.0 * n_steps * (len(RAIL_INPUTS) + len(BODY_INPUTS) + 2),
                 f"the excitation {name!r}", "simulation.duration_s, simulation.dt_s")
    t = time_grid(problem.simulation)
    if isinstance(scenario, PulseScenario):
        return pulse(t, scenario.shoes, scenario.axis, scenario.amplitude_m, scenario.start_s,
                     scenario.duration_s, scenario.shape, name=name)
    if isinstance(scenario, StepScenario):
        return step(t, scenario.shoes, scenario.axis, scenario.amplitude_m, scenario.start_s,
                    name=name)
    if isinstance(scenario, CounterweightPassScenario):
        return counterweight_pass(t, scenario, problem.load.floor_height_above_bottom_shoes_m
                                  + scenario.car_face_bottom_above_floor_m, name=name)
    return ride(t, scenario, problem.car.shoe_spacing_m, name=name)


def ride_realisations(problem: Problem, name: str, seeds: Sequence[int]) -> list[Excitation]:
    """Ride scenario ``name`` on the problem's time grid, once per rail seed.

    Parameters
    ----------
    problem : Problem
        The study.
    name : str
        A ride scenario of the file.
    seeds : sequence of int
        Rail seeds (each a different realisation of the same spectrum and joints).

    Returns
    -------
    list of Excitation
        One per seed, named ``"<name>@<seed>"``.
    """
    sc = problem.scenario(name)
    if not isinstance(sc, RideScenario):
        raise ProblemError(problem.source, f"scenarios.{name}.kind",
                           f"value {sc.kind!r}: realisations are drawn of ride scenarios only")
    t = time_grid(problem.simulation)
    return [ride(t, replace(sc, seed=int(s)), problem.car.shoe_spacing_m,
                 name=f"{name}@{int(s)}") for s in seeds]


def pulse_energy_mm2_s(problem: Problem) -> float:
    """Energy ``integral |w|^2 dt`` (mm^2 s) of the design pulse (``design.pulse_scenario``).

    Parameters
    ----------
    problem : Problem
        The study (a validated problem file).
    """
    check_design_scenarios(problem)
    sc = problem.scenario(problem.design.pulse_scenario)
    if not isinstance(sc, PulseScenario):  # pragma: no cover - guarded by the problem checks
        raise ModelError("design.pulse_scenario is not a pulse")
    shape = 1.0 if sc.shape == "rectangular" else 0.5        # mean of sin^2 over a half period
    channels = len(sc.shoes) * len(sc.axis)
    return float(channels * (sc.amplitude_m * 1e3) ** 2 * sc.duration_s * shape)
