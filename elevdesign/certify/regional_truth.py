"""Truth check of the regional certificate: the saturated loop in the simulator at the
certified rail energy and above it.

The regional certificate (:mod:`.regional`) covers every rail input of energy at most
``delta``. Two probe inputs are scaled to energies ``m * delta`` (``m`` = 1, 10, 100, ...):

- the **least-energy saturating input**: the time-reversed impulse response from the rails to
  the force command of the *linear* loop (at the load and motor where it is largest). Of all
  rail inputs of a given energy it drives the linear command furthest: the linear loop first
  reaches the force limit at energy ``E_sat = (u0 / |h|)^2`` under it, and no input of less
  energy reaches it;
- the **design pulse** (``design.pulse_scenario``), the shape the user knows, in amplitude;
- the **linear loop's worst sinusoid** (its H-infinity peak frequency and direction, 30
  periods): the input whose energy gain comes nearest the L2 level, so where saturation
  makes the loop worse than the level it shows first.

Each runs in the closed-loop simulator (the law as a state feedback, the force limit and the
motor lag, measurements ``delay`` samples old, no noise) from rest at every truth load, with
10 s of rest after the input so that the output's energy is counted. The energy gain
``sqrt(sum |z_k|^2 / sum |w_k|^2)`` must stay at or below the certified level wherever the
energy is at most ``delta`` (else the certificate is contradicted); the smallest multiple at
which a run exceeds the level (or diverges) is where the saturated loop first loses the bound,
and the ratio to the certified energy says how conservative the certificate is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ModelError
from ..model.actuator import ActuatorModel
from ..model.descriptor import LoadDescriptor
from ..problem.specs import Problem
from .robust_loop import _RAIL_MM, LinearController
from .sampled_loop import (
    loop_of,
    plant_and_gain,
    saturated_runs,
    worst_sinusoid_over_loads,
)

__all__ = ["RegionalTruth", "regional_truth", "least_energy_saturating_input",
           "ENERGY_MULTIPLES"]

#: energies simulated, as multiples of the certified one (rail amplitude: the square root)
ENERGY_MULTIPLES = (1.0, 10.0, 100.0, 1e3, 1e4, 1e5, 1e6, 1e7)

#: length of the sinusoid probe, periods (at least 10 s)
_SINE_PERIODS = 30

#: rest after each probe input, s (the output's energy must be counted)
_TAIL_S = 10.0


@dataclass(frozen=True)
class RegionalTruth:
    """The saturated loop in simulation against a regional certificate.

    Attributes
    ----------
    level_mm_per_mm : float
        The certified L2 gain.
    energy_mm2_s : float
        The certified rail energy ``integral |w|^2 dt`` (``T sum |w_k|^2``), mm^2 s.
    saturation_energy_mm2_s : float
        The least rail energy with which any input drives the *linear* loop's command to the
        force limit (at the most sensitive load and motor), mm^2 s.
    probes : list of str
        What each probe is.
    rows : list of dict
        One per probe and energy: ``probe``, ``energy_multiple``, ``energy_mm2_s``,
        ``peak_rail_mm``, ``peak_command_N`` (largest asked, over loads),
        ``gain_mm_per_mm`` (one per load; None where the run diverged; the JSON adds
        ``within_level``: every load's gain at or below the level), ``settled`` (one per
        load: returning to rest after the input -- its tail decays, the last second's peak
        below 80 % of the peak 5 s earlier).
    loads_kg : list of float
        Loads simulated, kg.
    force_limit_N : float
        The motor's limit.
    design_pulse_energy_mm2_s : float
        Energy of the design pulse at its problem-file amplitude, mm^2 s.
    """

    level_mm_per_mm: float
    energy_mm2_s: float
    saturation_energy_mm2_s: float
    probes: list[str]
    rows: list[dict]
    loads_kg: list[float]
    force_limit_N: float
    design_pulse_energy_mm2_s: float

    def _exceeds(self, row: dict) -> bool:
        return any(g is None or g > self.level_mm_per_mm * (1 + 1e-9)
                   for g in row["gain_mm_per_mm"])

    def contradicted(self) -> str:
        """Why the runs at or below the certified energy contradict it (``""``: they do not)."""
        for r in self.rows:
            if r["energy_multiple"] <= 1.0 and self._exceeds(r):
                gains = [g for g in r["gain_mm_per_mm"] if g is not None]
                worst = "a diverging run" if len(gains) < len(r["gain_mm_per_mm"]) else \
                    f"gain {max(gains):.5g}"
                return (f"{self.probes[r['probe']]} at the certified energy: {worst}, above "
                        f"the level {self.level_mm_per_mm:.5g}")
        return ""

    def first_lost(self) -> dict | None:
        """The smallest energy multiple at which a run exceeds the level or diverges
        (``{"probe", "energy_multiple", "energy_mm2_s", "peak_rail_mm"}``), None if none."""
        lost = [r for r in self.rows if self._exceeds(r)]
        if not lost:
            return None
        r = min(lost, key=lambda r: r["energy_multiple"])
        return {k: r[k] for k in ("probe", "energy_multiple", "energy_mm2_s", "peak_rail_mm")}

    def certified_pulse_amplitude_mm(self, pulse_amplitude_mm: float) -> float:
        """The design pulse's amplitude at the certified energy, mm.

        Parameters
        ----------
        pulse_amplitude_mm : float
            Its amplitude in the problem file, mm.
        """
        return float(pulse_amplitude_mm * np.sqrt(self.energy_mm2_s
                                                  / self.design_pulse_energy_mm2_s))

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        lost = self.first_lost()
        return {"level_mm_per_mm": self.level_mm_per_mm, "energy_mm2_s": self.energy_mm2_s,
                "saturation_energy_mm2_s": self.saturation_energy_mm2_s,
                "certified_over_saturation_energy": self.energy_mm2_s
                / self.saturation_energy_mm2_s,
                "design_pulse_energy_mm2_s": self.design_pulse_energy_mm2_s,
                "probes": self.probes,
                "rows": [dict(r, within_level=not self._exceeds(r)) for r in self.rows],
                "loads_kg": self.loads_kg,
                "force_limit_N": self.force_limit_N, "first_lost": lost,
                "lost_over_certified_energy": None if lost is None else lost["energy_multiple"],
                "not_lost_up_to_multiple": None if lost is not None
                else max(r["energy_multiple"] for r in self.rows),
                "contradicted": self.contradicted()}


def least_energy_saturating_input(problem: Problem, law: LinearController, desc: LoadDescriptor,
                                  loads_kg: np.ndarray, actuator: ActuatorModel,
                                  delay_samples: int, max_length_s: float = 20.0
                                  ) -> tuple[np.ndarray, float, float, int]:
    """The unit-energy rail input (per sample, mm) that drives the linear loop's force
    command furthest: the time-reversed impulse response of the command, at the load and
    motor where its energy ``|h|^2`` is largest; and the least energy (mm^2 per sample) with
    which any rail input reaches the force limit, ``(u0 / |h|)^2``.

    Parameters
    ----------
    problem : Problem
        The study.
    law : LinearController
        The linear law.
    desc : LoadDescriptor
        The car in body-fixed coordinates.
    loads_kg : numpy.ndarray
        Loads searched, kg.
    actuator : ActuatorModel
        Motors: limit and lag.
    delay_samples : int
        Measurement delay in controller samples.
    max_length_s : float
        Longest impulse response kept, s (all but 1e-8 of its energy, or this).

    Returns
    -------
    tuple
        ``(shape (N, 8) mm with unit sum of squares, E_sat mm^2 per sample, load kg,
        motor index)``.
    """
    T = problem.actuator.sample_time_s
    n_max = int(round(max_length_s / T))
    best: tuple[float, np.ndarray, float, int] | None = None
    for load in loads_kg:
        model, Kx = plant_and_gain(problem, law, desc, float(load), actuator)
        A, B, _C = loop_of(model, Kx, T, delay_samples)
        R = np.zeros((Kx.shape[0], A.shape[0]))
        R[:, :Kx.shape[1]] = Kx
        h = np.empty((n_max, Kx.shape[0], B.shape[1]))
        X = B.copy()
        for k in range(n_max):
            h[k] = R @ X
            X = A @ X
        energy = np.sum(h ** 2, axis=(0, 2))
        j = int(np.argmax(energy))
        if best is None or energy[j] > best[0]:
            best = (float(energy[j]), h[:, j, :], float(load), j)
    assert best is not None
    e_total, hj, load, motor = best
    cum = np.cumsum(np.sum(hj ** 2, axis=1))
    n = min(int(np.searchsorted(cum, (1 - 1e-8) * cum[-1])) + 1, cum.size)
    shape = hj[:n][::-1] / np.sqrt(cum[n - 1])
    u0 = actuator.force_limit_N
    return shape, float(u0 ** 2 / e_total), load, motor


def regional_truth(problem: Problem, law: LinearController, desc: LoadDescriptor,
                   loads_kg: np.ndarray, actuator: ActuatorModel, delay_samples: int,
                   level: float, energy_per_sample_mm2: float,
                   multiples: tuple[float, ...] = ENERGY_MULTIPLES) -> RegionalTruth:
    """Simulate the saturated loop under the two probes at ``multiples`` of the certified
    energy, at every load.

    Parameters
    ----------
    problem : Problem
        The study (its design pulse).
    law : LinearController
        The linear law (saturated by the simulator).
    desc : LoadDescriptor
        The car in body-fixed coordinates.
    loads_kg : numpy.ndarray
        Loads, kg (>= 21 for the acceptance check).
    actuator : ActuatorModel
        Motors: limit and lag.
    delay_samples : int
        Measurement delay in controller samples.
    level : float
        The certified L2 gain, mm/mm.
    energy_per_sample_mm2 : float
        The certified rail energy ``sum |w_k|^2``, mm^2 (per sample).
    multiples : tuple of float
        Energies simulated, times the certified one.
    """
    from ..model.plant import build_plant
    from ..sim.excitation import Excitation, pulse, pulse_energy_mm2_s

    if not (np.isfinite(energy_per_sample_mm2) and energy_per_sample_mm2 > 0):
        raise ModelError(f"certified energy {energy_per_sample_mm2!r}: the truth check needs a "
                         "finite positive one")
    T = problem.actuator.sample_time_s
    shape, e_sat, at_load, motor = least_energy_saturating_input(
        problem, law, desc, loads_kg, actuator, delay_samples)
    sc = problem.scenario(problem.design.pulse_scenario)
    t_pulse = np.arange(0.0, sc.start_s + sc.duration_s + _TAIL_S, T)
    unit_pulse = pulse(t_pulse, sc.shoes, sc.axis, 1e-3, sc.start_s, sc.duration_s, sc.shape,
                       name="pulse").rail_m * 1e3                  # 1 mm amplitude, in mm
    pulse_e = float(np.sum(unit_pulse ** 2))                        # mm^2 per sample at 1 mm
    t_probe = np.arange(0.0, shape.shape[0] * T + _TAIL_S, T)
    probe = np.zeros((t_probe.size, shape.shape[1]))
    probe[1:shape.shape[0] + 1] = shape                 # from rest; sample 0 is the start
    probes = [f"least-energy saturating input ({shape.shape[0] * T:.2f} s, command of motor "
              f"{motor + 1} at {at_load:.0f} kg; the linear loop reaches {actuator.force_limit_N:.0f}"
              f" N at {e_sat * T:.4g} mm^2 s)",
              f"design pulse {problem.design.pulse_scenario!r} ({sc.shape}, {sc.duration_s:g} s,"
              f" shoe(s) {', '.join(map(str, sc.shoes))}, {sc.axis})"]
    freq, direction, k_sine, _gains = worst_sinusoid_over_loads(
        problem, law, desc, loads_kg, actuator, delay_samples)
    t_sine = np.arange(0.0, max(10.0, _SINE_PERIODS / freq) + _TAIL_S, T)
    on = t_sine < t_sine[-1] - _TAIL_S
    sine = np.real(np.outer(np.exp(2j * np.pi * freq * t_sine), direction)) * on[:, None]
    sine_e = float(np.sum(sine ** 2))
    probes.append(f"worst sinusoid of the linear loop ({freq:.3f} Hz, direction at "
                  f"{float(loads_kg[k_sine]):.0f} kg, {t_sine[-1] - _TAIL_S:.0f} s)")
    plants = [build_plant(problem, float(load), actuators=actuator.locations)
              for load in loads_kg]
    rows = []
    for p_idx, (t, unit, unit_e) in enumerate(((t_probe, probe, 1.0),
                                                (t_pulse, unit_pulse, pulse_e),
                                                (t_sine, sine, sine_e))):
        scales = [float(np.sqrt(m * energy_per_sample_mm2 / unit_e)) for m in multiples]
        excs = [Excitation(f"regional{p_idx}@{m:g}", t, unit * (a * _RAIL_MM))
                for m, a in zip(multiples, scales, strict=True)]
        z, cmd, finite = saturated_runs(plants, law, desc, actuator, delay_samples, T, excs)
        w2 = np.array([float(np.sum((e.rail_m / _RAIL_MM) ** 2)) for e in excs])
        gain = np.sqrt(np.sum(np.where(finite[..., None, None], z, 0.0) ** 2, axis=(2, 3))
                       / w2[None, :])
        settled = finite & _settled(z, int(round(1.0 / T)))
        peak_cmd = np.nanmax(np.where(finite[..., None, None], np.abs(cmd), np.nan),
                             axis=(0, 2, 3))
        for j, m in enumerate(multiples):
            rows.append({"probe": p_idx, "energy_multiple": float(m),
                         "energy_mm2_s": float(m * energy_per_sample_mm2 * T),
                         "peak_rail_mm": float(np.abs(excs[j].rail_m).max() / _RAIL_MM),
                         "peak_command_N": float(peak_cmd[j]),
                         "gain_mm_per_mm": [float(g) if f else None
                                            for g, f in zip(gain[:, j], finite[:, j],
                                                            strict=True)],
                         "settled": [bool(v) for v in settled[:, j]]})
    return RegionalTruth(level_mm_per_mm=float(level),
                         energy_mm2_s=float(energy_per_sample_mm2 * T),
                         saturation_energy_mm2_s=float(e_sat * T), probes=probes, rows=rows,
                         loads_kg=[float(v) for v in loads_kg],
                         force_limit_N=float(actuator.force_limit_N),
                         design_pulse_energy_mm2_s=float(pulse_energy_mm2_s(problem)))


#: a run is returning to rest when, in the rest after its input, its peak over the last
#: second is below this share of its peak over the second 5 s earlier (a decaying tail; a
#: limit cycle or a divergence keeps it near or above 1), or below 1e-6 of the run's peak
_DECAY_SHARE = 0.8


def _settled(z: np.ndarray, second: int) -> np.ndarray:
    """``(case, exc)``: whether the tail decays (:data:`_DECAY_SHARE`)."""
    with np.errstate(invalid="ignore"):
        peak = np.abs(z).max(axis=(2, 3))
        end = np.abs(z[:, :, -second:]).max(axis=(2, 3))
        before = np.abs(z[:, :, -6 * second:-5 * second]).max(axis=(2, 3))
        return (end <= _DECAY_SHARE * before) | (end <= 1e-6 * peak)
