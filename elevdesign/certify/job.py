"""``elevdesign certify``: guaranteed bounds over the whole load envelope, checked against truth.

:func:`run_certify` builds the car affine in the load (:mod:`elevdesign.model.descriptor`, the
enclosure checked at 41 loads), closes the loop with the chosen linear controller (or
synthesises the robust state feedback, :mod:`elevdesign.certify.robust_gain`), solves the stability,
H-infinity and H2 certificates (:mod:`elevdesign.certify.lmi`) and compares every bound with the true
norms python-control computes at 21 loads from the centre-of-mass plant (an independent
construction). :func:`elevdesign.report.certificate.write_certificate` writes ``certificate.json``,
``CERTIFICATE.md`` and ``certificate.png`` (and ``certificate_regional.png`` with a regional
certificate of the saturated loop, :mod:`elevdesign.certify.regional`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..control.factory import actuator_model, sensor_model
from ..errors import ModelError
from ..model.descriptor import load_descriptor
from ..problem.choices import CERTIFIED_CONTROLLERS, CERTIFIED_OUTPUTS
from ..problem.specs import Problem
from ..sim.excitation import pulse_energy_mm2_s
from .dynamic_loop import DYNAMIC_CONTROLLERS, dynamic_law, dynamic_sampled_system, dynamic_true_norms
from .interval_sdp import INTERVAL_SOLVERS
from .law_envelope import (
    DEFAULT_LOAD_INTERVALS,
    DEFAULT_TAYLOR_DEGREE,
    INTERVAL_KINDS,
    law_envelope_certificates,
)
from .lmi import Certificate, h2_certificate, hinf_certificate, stability_certificate
from .regional import regional_certificates
from .regional_truth import ENERGY_MULTIPLES, regional_truth
from .robust_gain import synthesize_robust_gain
from .robust_loop import (
    _FORCE_SCALE_N,
    LinearController,
    affine_system,
    controller_for,
    tolerance_closed_loops,
    true_norms,
)
from .sampled import (
    DEFAULT_PIECES,
    SATURATED_DYNAMIC_LAW,
    SATURATED_RAIL_FEEDTHROUGH,
    sampled_certificates,
)
from .sampled_loop import (
    SAMPLED_OUTPUTS,
    delay_samples_of,
    sampled_system,
    sampled_true_norms,
    saturated_gains,
)

__all__ = ["CertifyReport", "run_certify", "LOOPS"]

N_TRUTH = 21
#: the linear certificates of every run (``certificates=`` may leave out all but hinf)
LINEAR_KINDS = ("stability", "hinf", "h2")

#: the regional certificate's L2 level, times the linear loop's certified bound
REGIONAL_LEVEL_FACTOR = 1.2

#: what a certificate covers: the loop as simulated, or its continuous-time idealisation
LOOPS = {
    "sampled": "the loop as simulated: force command and rails held at the controller "
               "period, the motor lag, the sensors' delay (whole samples); norms of the "
               "discrete loop, sample by sample",
    "continuous": "the continuous-time idealisation: controller treated as continuous, no "
                  "delay",
}


@dataclass
class CertifyReport:
    """Everything ``elevdesign certify`` found (SI unless the field name says otherwise)."""

    problem: str
    source: str
    controller: str
    output: str
    solver: str
    lyapunov: str
    ke_tolerance: float
    ce_tolerance: float
    load_min_kg: float
    load_max_kg: float
    enclosure_error: float
    enclosure_loads: int
    certificates: dict[str, Certificate]
    truth_loads_kg: list[float]
    true_hinf: list[float]
    true_h2: list[float]
    synthesis: dict[str, Any] = field(default_factory=dict)
    gain: list[list[float]] | None = None
    wall_time_s: float = 0.0
    loop: str = "continuous"
    sample_time_s: float | None = None
    delay_samples: int = 0
    clock_pieces: int | None = None
    saturated_truth: dict[str, Any] | None = None
    regional_truth: dict[str, Any] | None = None
    roller_damping: dict[str, float] | None = None
    law: dict[str, Any] | None = None

    @property
    def truth_method(self) -> str:
        """How the truth check computes the true norms."""
        peak = ("; H-infinity: the larger of it and a refined frequency sweep (both lower "
                "bounds of the true norm)")
        if self.law is not None:
            return ("python-control norm(method='scipy') of the discrete loop of the law "
                    f"({self.law['states']} states) and the centre-of-mass plant (exact ZOH of "
                    f"command and rails at {self.sample_time_s:g} s, motor lag, the sensors "
                    f"{self.delay_samples} sample(s) old in a buffer) at each load" + peak
                    + "; H2: sqrt(trace(C P C')) with python-control's dlyap (its norm "
                    "refuses a Gramian with a round-off negative eigenvalue)")
        if self.loop == "sampled":
            return ("python-control norm(method='scipy') of the discrete loop built from the "
                    "centre-of-mass plant (exact ZOH of command and rails at "
                    f"{self.sample_time_s:g} s, motor lag, {self.delay_samples} sample(s) of "
                    "delay) at each load" + peak)
        return ("python-control norm(method='scipy') of the centre-of-mass closed loop at "
                "each load" + peak)

    def truth(self, kind: str) -> dict[str, Any]:
        """Bound vs the worst true norm: ``{"bound", "worst_true", "at_load_kg", "holds",
        "tightness"}`` (bound None unless certified).

        Parameters
        ----------
        kind : str
            ``"hinf"`` or ``"h2"``.
        """
        values = np.asarray(self.true_hinf if kind == "hinf" else self.true_h2)
        k = int(np.argmax(values))
        cert = self.certificates[kind]
        out = {"bound": cert.bound, "worst_true": float(values[k]),
               "at_load_kg": self.truth_loads_kg[k], "holds": None, "tightness": None}
        if cert.certified:
            out["holds"] = bool(cert.bound >= values.max() * (1 - 1e-9))
            out["tightness"] = float(cert.bound / values.max()) if values.max() > 0 else None
        return out

    def contradicted(self, kind: str) -> str:
        """Why the truth check contradicts certificate ``kind`` (``""`` if it does not).

        Parameters
        ----------
        kind : str
            ``"stability"``, ``"hinf"`` or ``"h2"``.
        """
        cert = self.certificates.get(kind)
        if cert is None or not cert.certified:
            return ""
        if kind in ("regional", "regional_stability"):
            return self._regional_contradiction(kind)
        if kind == "saturated":
            sim = self.saturated_truth or {}
            worst = sim.get("worst_gain_mm_per_mm")
            if worst is not None and not worst <= cert.bound * (1 + 1e-9):
                return (f"the saturated loop's simulated gain {worst:.5g} is above the bound "
                        f"{cert.bound:.5g}")
            return ""
        values = np.asarray(self.true_hinf, float)
        if kind == "stability":
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:
                return (f"the truth check finds an infinite H-infinity norm at "
                        f"{self.truth_loads_kg[bad[0]]:.0f} kg (a pole on or near the "
                        "imaginary axis)")
            return ""
        t = self.truth(kind)
        if t["holds"] is False:
            return (f"the truth check finds {t['worst_true']:.5g} at {t['at_load_kg']:.0f} kg, "
                    f"above the bound {t['bound']:.5g}")
        return ""

    def _regional_contradiction(self, kind: str) -> str:
        sim = self.regional_truth or {}
        if kind == "regional":
            return sim.get("contradicted", "")
        energy = self.certificates[kind].details.get("energy_bound_mm2_s")
        for r in sim.get("rows", []):
            if energy is not None and r["energy_mm2_s"] <= energy * (1 + 1e-9) and \
                    not all(r["settled"]):
                return (f"a run of energy {r['energy_mm2_s']:.4g} mm^2 s (certified "
                        f"{energy:.4g}) does not return to rest")
        return ""

    def label(self, kind: str) -> str:
        """``CERTIFIED``, ``CONTRADICTED``, ``NOT CERTIFIED`` or ``SOLVER FAILURE``: never
        CERTIFIED beside a truth check that disagrees.

        Parameters
        ----------
        kind : str
            ``"stability"``, ``"hinf"`` or ``"h2"``.
        """
        if self.contradicted(kind):
            return "CONTRADICTED"
        return self.certificates[kind].outcome.upper().replace("_", " ")

    def verdict(self) -> tuple[bool, str]:
        """``(True, ...)`` if every certificate holds and the truth check agrees, else
        ``(False, the first reason in one line)``."""
        regional = self.certificates.get("regional")
        for kind, cert in self.certificates.items():
            why = self.contradicted(kind)
            if why:
                return False, f"{kind}: {why}"
            if kind == "saturated" and regional is not None and regional.certified:
                continue            # the global sector failed; the regional one holds
            if cert.outcome == "not_requested":
                continue
            if not cert.certified:
                return False, f"{kind}: {cert.outcome.replace('_', ' ')} ({cert.status})"
        return True, "every certificate holds and the truth check agrees"

    @property
    def worst_vertex(self) -> str:
        """The envelope end with the larger true H-infinity norm."""
        return "empty (load.min_kg)" if self.true_hinf[0] >= self.true_hinf[-1] else \
            "full (load.rated_kg)"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (every non-finite number written as null)."""
        return _json_safe({
            "problem": self.problem, "source": self.source, "controller": self.controller,
            "output": self.output, "output_meaning": CERTIFIED_OUTPUTS[self.output],
            "input": "rail displacement at the 8 shoe/axis positions, mm",
            "solver": self.solver, "lyapunov": self.lyapunov,
            "loop": self.loop, "loop_meaning": LOOPS[self.loop],
            "sample_time_s": self.sample_time_s, "delay_samples": self.delay_samples,
            "clock_pieces": self.clock_pieces, "saturated_truth": self.saturated_truth,
            "regional_truth": self.regional_truth, "roller_damping": self.roller_damping,
            "dynamic_law": self.law,
            "ke_tolerance": self.ke_tolerance, "ce_tolerance": self.ce_tolerance,
            "envelope_kg": [self.load_min_kg, self.load_max_kg],
            "enclosure": {"kind": "exact two-vertex segment in body-fixed coordinates",
                          "max_relative_deviation": self.enclosure_error,
                          "checked_at_loads": self.enclosure_loads},
            "certificates": {k: c.to_dict() for k, c in self.certificates.items()},
            "truth_check": {"loads_kg": self.truth_loads_kg, "true_hinf": self.true_hinf,
                            "true_h2": self.true_h2,
                            "hinf": self.truth("hinf"), "h2": self.truth("h2"),
                            "method": self.truth_method},
            "worst_vertex": self.worst_vertex,
            "labels": {k: self.label(k) for k in self.certificates},
            "verdict": dict(zip(("certified", "reason"), self.verdict(), strict=True)),
            "synthesis": self.synthesis, "gain_N_per_state": self.gain,
            "wall_time_s": self.wall_time_s,
        })


def _json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float (anywhere in dicts and lists) as ``None``: JSON
    has no inf or nan."""
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, (float, np.floating)) and not np.isfinite(obj):
        return None
    return obj


def run_certify(problem: Problem, controller: str = "pd", output: str = "displacement",
                solver: str = "ipm", lyapunov: str = "affine",
                n_truth: int = N_TRUTH, ke_tolerance: float = 0.0,
                ce_tolerance: float = 0.0, loop: str | None = None,
                clock_pieces: int = DEFAULT_PIECES, workers: int = 1, saturated: bool = False,
                regional_level_factor: float = REGIONAL_LEVEL_FACTOR,
                progress: Callable[[str], None] | None = None,
                certificates: Sequence[str] = LINEAR_KINDS,
                load_intervals: int = DEFAULT_LOAD_INTERVALS,
                taylor_degree: int = DEFAULT_TAYLOR_DEGREE) -> CertifyReport:
    """Certificates of one controller over the load envelope, with the truth check.

    Parameters
    ----------
    problem : Problem
        The study (actuator, controller gains, load envelope).
    controller : str
        One of :data:`~elevdesign.problem.choices.CERTIFIED_CONTROLLERS`; ``"robust"`` synthesises the
        robust state feedback from the paper's PD.
    output : str
        Performance channel, one of :data:`~elevdesign.problem.choices.CERTIFIED_OUTPUTS`.
    solver : str
        ``"ipm"`` (the built-in normal-equations interior-point method for the sampled and
        regional SDPs, Clarabel where it cannot decide and for the continuous-time ones),
        ``"clarabel"`` or ``"scs"``.
    lyapunov : str
        ``"affine"`` (parameter-dependent) or ``"common"``.
    n_truth : int
        Loads of the truth check (>= 21 recommended; evenly spaced, vertices included).
    ke_tolerance, ce_tolerance : float
        Relative tolerance of every shoe's spring / damper (e.g. 0.1 for +/-10 %): the
        certificate then covers the whole box of ke, ce factors too (its corners as extra
        vertices; the Lyapunov matrix does not depend on them), and the truth check runs at
        each load for factors 1 - t, 1, 1 + t.
    loop : str, optional
        ``"sampled"`` (the default for the displacement channel): the loop as simulated,
        certified with a clock-dependent Lyapunov function
        (:mod:`elevdesign.certify.sampled`; displacement channel only);
        ``"continuous"`` (the default for the acceleration channel): the continuous-time
        idealisation (:mod:`elevdesign.certify.lmi`). See :data:`LOOPS`.
    clock_pieces : int
        Pieces of the sampled certificate's clock-dependent Lyapunov matrix per sample.
    workers : int
        Processes for the sampled certificate's SDPs (1: all here; same numbers).
    saturated : bool
        Also certify the loop with the force command saturated (sampled loop only): the L2
        gain for any rail input (global sector condition of the dead zone, so for any force
        limit; kind ``"saturated"``), checked against the saturated loop in the simulator
        (:func:`~elevdesign.certify.sampled_loop.saturated_gains`) at every truth load; and
        the regional certificates at the actual force limit (:mod:`.regional`): the largest
        rail energy with L2 gain at most ``regional_level_factor`` times the linear bound
        (kind ``"regional"``) and with stability alone (``"regional_stability"``), checked
        by :func:`~elevdesign.certify.regional_truth.regional_truth`.
    regional_level_factor : float
        The regional certificate's L2 level, times the linear loop's certified bound (> 1).
    progress : callable, optional
        Called with a short message as each SDP of the sampled certificate finishes.
    certificates : sequence of str
        Which of :data:`LINEAR_KINDS` to solve (``"hinf"`` always, except for a dynamic law,
        which may ask for any, e.g. stability alone; the others may be left out, e.g. H2
        where it is known to fail): the rest are reported as not requested and do not count
        in the verdict.
    load_intervals, taylor_degree : int
        A dynamic law's H-infinity and H2 certificates
        (:func:`~elevdesign.certify.law_envelope.law_envelope_certificates`): equal load
        intervals of the envelope and the Taylor polynomial's degree on each.
    """
    t0 = time.perf_counter()
    wanted = tuple(k for k in LINEAR_KINDS if k in set(certificates))
    unknown = sorted(set(certificates) - set(LINEAR_KINDS))
    dynamic = controller in DYNAMIC_CONTROLLERS
    # a dynamic law may ask for any (its stability alone takes minutes, its H-infinity and
    # H2 interval certificates about an hour each on the bundled car: docs/CERTIFICATES.md)
    if unknown or not wanted or ("hinf" not in wanted and not dynamic):
        raise ModelError(f"certificates {list(certificates)!r}: choose among "
                         f"{', '.join(LINEAR_KINDS)}, with hinf always (the truth check and "
                         "the saturated certificates build on it) except for the dynamic "
                         f"laws ({', '.join(DYNAMIC_CONTROLLERS)}), which may ask for any")
    if controller not in CERTIFIED_CONTROLLERS:
        raise ModelError(f"controller {controller!r}: choose one of {', '.join(CERTIFIED_CONTROLLERS)}")
    if output not in CERTIFIED_OUTPUTS:
        raise ModelError(f"output {output!r}: choose one of {', '.join(CERTIFIED_OUTPUTS)}")
    if loop is None:
        # comfort: its sampled certificate exists but its SDPs are slow and end inaccurate
        # on the bundled car (docs/CERTIFICATES.md), so the continuous loop is its default
        loop = "sampled" if output == "displacement" or dynamic else "continuous"
    if loop not in LOOPS:
        raise ModelError(f"loop {loop!r}: choose one of {', '.join(LOOPS)}")
    if dynamic and loop != "sampled":
        raise ModelError(f"controller {controller!r} is a discrete law (a Kalman filter, its "
                         "own Wd filter): it has no continuous-time form; use loop 'sampled'")
    if dynamic and saturated:
        raise ModelError(SATURATED_DYNAMIC_LAW)
    if dynamic and (ke_tolerance or ce_tolerance) and set(wanted) & set(INTERVAL_KINDS):
        raise ModelError("ke/ce tolerances with a dynamic law's H-infinity or H2 certificate: "
                         "not built (its interval certificate takes the nominal car); certify "
                         "stability alone with tolerances (--certificates stability), or drop "
                         "the tolerances")
    if dynamic and set(wanted) & set(INTERVAL_KINDS) and solver not in INTERVAL_SOLVERS:
        raise ModelError(f"solver {solver!r} with a dynamic law's H-infinity or H2 certificate: "
                         f"its interval SDPs are solved by {' or '.join(INTERVAL_SOLVERS)} "
                         "(--solver ipm, the default, or --solver clarabel)")
    if not dynamic and (load_intervals != DEFAULT_LOAD_INTERVALS
                        or taylor_degree != DEFAULT_TAYLOR_DEGREE):
        raise ModelError("load intervals and the Taylor degree are for the dynamic laws' "
                         f"interval certificates ({', '.join(DYNAMIC_CONTROLLERS)}); a static "
                         "law's certificate covers the envelope in one piece")
    if int(load_intervals) < 1 or not 1 <= int(taylor_degree) <= 20:
        raise ModelError(f"load intervals {load_intervals!r}, Taylor degree {taylor_degree!r}: "
                         "at least 1 interval, a degree from 1 to 20")
    if not (np.isfinite(regional_level_factor) and regional_level_factor > 1.0):
        raise ModelError(f"regional level factor {regional_level_factor!r}: must be a number "
                         "above 1 (the level is this times the linear loop's bound)")
    if saturated and loop != "sampled":
        raise ModelError("the saturated certificate is built on the sampled loop: use loop "
                         "'sampled' (the default for the displacement channel)")
    if loop == "sampled" and output not in SAMPLED_OUTPUTS:
        raise ModelError(f"output {output!r} with loop 'sampled': the sampled certificate has "
                         f"the {' and '.join(SAMPLED_OUTPUTS)} channels (the raw floor "
                         "acceleration at the samples depends on the load through M(s)^-1); "
                         "use loop 'continuous' for the acceleration channel")
    if saturated and output != "displacement":
        raise ModelError(f"the saturated certificates are for the displacement channel (their "
                         f"simulator truth measures it), not {output!r}")
    act = actuator_model(problem)
    desc = load_descriptor(problem, act)
    synthesis: dict[str, Any] = {}
    # the built-in IPM is for the sampled loop's SDPs and the regional searches (Clarabel where
    # it decides nothing); the continuous ones and the synthesis are Clarabel's (see
    # elevdesign.certify.normal_ipm)
    clarabel_if_ipm = "clarabel" if solver == "ipm" else solver
    if controller == "robust":
        pd = controller_for(problem, "pd", desc)
        energy = pulse_energy_mm2_s(problem)
        res = synthesize_robust_gain(desc, pd, output, act.force_limit_N, energy,
                                     solver=clarabel_if_ipm)
        law: LinearController = res.controller
        loads = problem.load.envelope(n_truth)
        pd_true = true_norms(problem, pd, desc, output, loads, act)[0]
        synthesis = {"start": "PD + compensation (problem gains) as state feedback",
                     "bound_history": res.history, "iterations": res.iterations,
                     "stopped_because": res.stopped_because, "time_s": res.time_s,
                     "force_bound_N": res.force_bound_N, "disturbance_energy_mm2_s": energy,
                     "force_bound_imposed": res.force_bound_imposed,
                     "force_bound_note": "Lyapunov-level bound on |u| for any rail input of "
                                         "that energy, at load fractions 0, .25, .5, .75, 1",
                     "pd_true_worst_hinf": float(pd_true.max())}
    elif not dynamic:
        law = controller_for(problem, controller, desc)
    loads = problem.load.envelope(n_truth)
    T = problem.actuator.sample_time_s
    delay = delay_samples_of(sensor_model(problem).delay_s, T)
    if dynamic:
        lin = dynamic_law(problem, controller)
        sd = dynamic_sampled_system(problem, desc, lin, act, T, delay, output, ke_tolerance,
                                    ce_tolerance)
        # stability: the hybrid SDPs (they solve on the car); H-infinity and H2: the discrete
        # loop interval by interval (the hybrid performance SDPs do not end, docs)
        certs = {}
        if "stability" in wanted:
            certs.update(sampled_certificates(sd, ("stability",), solver, pieces=clock_pieces,
                                              workers=workers, progress=progress))
        performance = tuple(k for k in wanted if k in INTERVAL_KINDS)
        if performance:
            certs.update(law_envelope_certificates(sd, performance, load_intervals,
                                                   taylor_degree, workers, progress,
                                                   solver=solver))
        certs = {k: certs[k] if k in certs else not_requested(k, solver) for k in LINEAR_KINDS}

        def truth(kf: float, cf: float) -> tuple[np.ndarray, np.ndarray]:
            return dynamic_true_norms(problem, lin, loads, act, T, delay, kf, cf, output)
    elif loop == "sampled":
        sd = sampled_system(problem, desc, law, act, T, delay, output, ke_tolerance,
                            ce_tolerance)
        if saturated and sd.has_rail_feedthrough:
            raise ModelError(SATURATED_RAIL_FEEDTHROUGH)
        kinds = wanted + (("saturated",) if saturated else ())
        certs = sampled_certificates(sd, tuple(reversed(kinds)), solver,
                                     pieces=clock_pieces, workers=workers, progress=progress)
        certs = {k: certs[k] if k in certs else not_requested(k, solver)
                 for k in LINEAR_KINDS + kinds[len(wanted):]}

        def truth(kf: float, cf: float) -> tuple[np.ndarray, np.ndarray]:
            return sampled_true_norms(problem, law, desc, loads, act, T, delay, kf, cf,
                                      output)
    else:
        corners = tolerance_closed_loops(problem, law, act, ke_tolerance, ce_tolerance) \
            if (ke_tolerance or ce_tolerance) else []
        sys = affine_system(desc, law.closed_loop_A(desc), output, tuple(corners),
                            law.closed_loop_B(desc))
        solve = {"stability": stability_certificate, "hinf": hinf_certificate,
                 "h2": h2_certificate}
        certs = {k: solve[k](sys, lyapunov, clarabel_if_ipm) if k in wanted else
                 not_requested(k, clarabel_if_ipm) for k in LINEAR_KINDS}

        def truth(kf: float, cf: float) -> tuple[np.ndarray, np.ndarray]:
            return true_norms(problem, law, desc, output, loads, act, kf, cf)
    t_inf, t_2 = truth(1.0, 1.0)
    sat_truth = reg_truth = None
    if saturated:
        sat_truth, reg_truth = _saturated(problem, law, desc, loads, act, delay, sd, certs,
                                          regional_level_factor, solver, clock_pieces, workers,
                                          progress)
    kes = (1 - ke_tolerance, 1.0, 1 + ke_tolerance) if ke_tolerance else (1.0,)
    ces = (1 - ce_tolerance, 1.0, 1 + ce_tolerance) if ce_tolerance else (1.0,)
    for kf in kes:                        # worst over the tolerance grid, load by load
        for cf in ces:
            if kf == 1.0 and cf == 1.0:
                continue
            a, b = truth(kf, cf)
            t_inf, t_2 = np.maximum(t_inf, a), np.maximum(t_2, b)
    if controller == "robust":
        synthesis["robust_true_worst_hinf"] = float(t_inf.max())
        synthesis["change_vs_pd_pct"] = float(100 * (t_inf.max() / synthesis["pd_true_worst_hinf"]
                                                     - 1))
    gain = None if dynamic or law.state_gain is None else law.state_gain.tolist()
    return CertifyReport(
        problem=problem.name, source=problem.source, controller=controller, output=output,
        solver=solver, ke_tolerance=ke_tolerance,
        lyapunov=_lyapunov_text(loop, lyapunov, clock_pieces, dynamic, wanted,
                                load_intervals, taylor_degree),
        ce_tolerance=ce_tolerance, load_min_kg=desc.load_min_kg,
        load_max_kg=desc.load_max_kg, enclosure_error=desc.enclosure_error,
        enclosure_loads=len(desc.check_loads_kg), certificates=certs,
        truth_loads_kg=[float(v) for v in loads], true_hinf=[float(v) for v in t_inf],
        true_h2=[float(v) for v in t_2], synthesis=synthesis, gain=gain,
        wall_time_s=time.perf_counter() - t0, loop=loop,
        sample_time_s=T if loop == "sampled" else None,
        delay_samples=delay if loop == "sampled" else 0,
        clock_pieces=clock_pieces if loop == "sampled" else None, saturated_truth=sat_truth,
        regional_truth=reg_truth,
        roller_damping=_roller_damping(desc, None if dynamic else law),
        law=_law_summary(controller, lin) if dynamic else None)


def _lyapunov_text(loop: str, lyapunov: str, pieces: int, dynamic: bool,
                   wanted: Sequence[str], intervals: int, degree: int) -> str:
    """What Lyapunov function the run's certificates use."""
    if loop != "sampled":
        return lyapunov
    hybrid = f"clock-dependent ({pieces} piece(s) per sample), affine in the load"
    if not dynamic:
        return hybrid
    parts = []
    if "stability" in wanted:
        parts.append(f"stability: {hybrid}")
    if set(wanted) & set(INTERVAL_KINDS):
        parts.append(f"H-infinity / H2: discrete, affine in the load on each of {intervals} "
                     f"load interval(s) (Taylor model of degree {degree})")
    return "; ".join(parts)


def not_requested(kind: str, solver: str) -> Certificate:
    """A certificate the user left out (``certificates=``): not solved, not in the verdict.

    Parameters
    ----------
    kind : str
        One of :data:`LINEAR_KINDS`.
    solver : str
        The run's SDP solver.
    """
    return Certificate(kind, "not_requested", None, solver,
                       "left out (--certificates)", 0.0, 0.0)


def _roller_damping(desc: Any, law: LinearController | None) -> dict[str, float] | None:
    """What tyre damping (cr > 0) puts in the loop: the rate shift ``H`` and the law's rail
    feed-through ``L`` (None without roller damping; a dynamic law, None: it reads none)."""
    if not desc.has_rail_rate:
        return None
    return {"rail_rate_shift_max_1_s": float(np.abs(desc.rail_rate_shift).max()),
            "law_rail_feedthrough_max_N_per_m":
                0.0 if law is None else float(np.abs(law.rail_feedthrough(desc)).max())}


def _law_summary(controller: str, lin: Any) -> dict[str, Any]:
    """What a dynamic law is: its meaning, states, sensors and commands."""
    return {"meaning": DYNAMIC_CONTROLLERS[controller], "states": int(lin.Ac.shape[0]),
            "sensors": list(lin.measurement_names), "commands": list(lin.force_names),
            "spectral_radius": float(np.abs(np.linalg.eigvals(lin.Ac)).max())
            if lin.Ac.size else 0.0}


def _saturated(problem: Problem, law: LinearController, desc: Any, loads: np.ndarray,
               act: Any, delay: int, sd: Any, certs: dict[str, Certificate], factor: float,
               solver: str, pieces: int, workers: int,
               progress: Callable[[str], None] | None) -> tuple[dict, dict | None]:
    """The saturated loop: the global certificate's simulator truth, the regional
    certificates (added to ``certs``) and theirs (None where the global one implies them)."""
    T = problem.actuator.sample_time_s
    if progress:
        progress("saturated loop: worst sinusoid of the linear loop in the simulator at "
                 f"{len(loads)} loads")
    sat_truth = saturated_gains(problem, law, desc, loads, act, delay).to_dict()
    certs.update(_regional(sd, certs["hinf"], certs["saturated"], factor, act.force_limit_N, T,
                           solver, pieces, workers, progress))
    level = certs["regional"].bound
    energy = certs["regional"].details.get("energy_bound")
    if not (certs["regional"].certified and energy is not None and np.isfinite(energy)):
        return sat_truth, None
    if progress:
        progress(f"regional certificate: the saturated loop in the simulator at {len(loads)} "
                 f"loads, 3 probes x {len(ENERGY_MULTIPLES) + 1} energies")
    stab_energy = certs["regional_stability"].details.get("energy_bound")
    multiples = ENERGY_MULTIPLES
    if stab_energy is not None and np.isfinite(stab_energy) and stab_energy > energy:
        multiples = tuple(sorted(set(multiples) | {float(stab_energy / energy)}))
    return sat_truth, regional_truth(problem, law, desc, loads, act, delay, level, energy,
                                     multiples).to_dict()


def _regional(sd: Any, linear: Certificate, global_: Certificate, factor: float,
              force_limit_N: float, sample_time_s: float, solver: str, pieces: int,
              workers: int, progress: Callable[[str], None] | None) -> dict[str, Certificate]:
    """The regional certificates of the saturated loop: L2 gain at ``factor`` times the
    linear bound, and stability alone; energies also in mm^2 s. Where the global sector
    certificate already proves as much (its bound at or below the level; stability), the
    regional one is that certificate for every energy (no SDP)."""
    out: dict[str, Certificate] = {}
    todo: dict[str, float | None] = {}
    for kind, level in (("regional", None if not linear.certified else factor * linear.bound),
                        ("regional_stability", None)):
        if global_.certified and (kind == "regional_stability" or global_.bound <= level):
            out[kind] = Certificate(
                kind, "certified", global_.bound if kind == "regional" else 0.0, solver,
                "implied by the global sector certificate (every rail energy)", 0.0,
                global_.margin, global_.check_max_eigenvalue, global_.lmi_condition_number,
                global_.data_condition_number,
                details={"energy_bound": float("inf"), "energy_bound_mm2_s": float("inf"),
                         "implied_by": "saturated",
                         "level_factor": factor if kind == "regional" else None})
        elif kind == "regional" and level is None:
            out[kind] = Certificate(kind, "not_certified", None, solver,
                                    "the linear loop has no H-infinity certificate: no level "
                                    "to certify", 0.0, 0.0,
                                    what_to_try="certify the linear loop first")
        else:
            todo[kind] = level
    certs = regional_certificates(sd, list(todo.values()), force_limit_N / _FORCE_SCALE_N,
                                  solver, pieces=pieces, workers=workers,
                                  progress=progress) if todo else []
    for kind, cert in zip(todo, certs, strict=True):
        energy = cert.details.get("energy_bound")
        if energy is not None:
            cert.details["energy_bound_mm2_s"] = float(energy * sample_time_s)
        cert.details["level_factor"] = factor if kind == "regional" else None
        out[kind] = cert
    out = {k: out[k] for k in ("regional", "regional_stability")}
    gain, stab = out["regional"], out["regional_stability"]
    if gain.certified and (not stab.certified or gain.details["energy_bound"]
                           > stab.details["energy_bound"]):
        # a gain certificate proves stability too: the larger energy of the two (both are
        # local searches)
        stab.details = dict(stab.details, energy_bound=gain.details["energy_bound"],
                            energy_bound_mm2_s=gain.details["energy_bound_mm2_s"],
                            energy_from="the regional L2-gain certificate",
                            own_energy_bound=stab.details.get("energy_bound"))
        if not stab.certified:
            stab.outcome, stab.status = "certified", f"{stab.status}; implied by 'regional'"
            stab.bound = 0.0
    return out
