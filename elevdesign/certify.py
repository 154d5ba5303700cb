"""``elevdesign certify``: guaranteed bounds over the whole load envelope, checked against truth.

:func:`run_certify` builds the car affine in the load (:mod:`elevdesign.descriptor`, the
enclosure checked at 41 loads), closes the loop with the chosen linear controller (or
synthesises the robust state feedback, :mod:`elevdesign.robust_gain`), solves the stability,
H-infinity and H2 certificates (:mod:`elevdesign.lmi`) and compares every bound with the true
norms python-control computes at 21 loads from the centre-of-mass plant (an independent
construction). :func:`write_certificate` writes ``certificate.json`` and ``CERTIFICATE.md``.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .active import actuator_model
from .atomic_io import write_json_atomic, write_text_atomic
from .descriptor import load_descriptor
from .errors import ModelError
from .lmi import Certificate, h2_certificate, hinf_certificate, stability_certificate
from .plotting import plot_certificate
from .problem import Problem, PulseScenario, check_design_scenarios
from .robust_gain import synthesize_robust_gain
from .robust_loop import (
    CONTROLLER_KINDS,
    OUTPUT_CHANNELS,
    LinearController,
    affine_system,
    controller_for,
    tolerance_closed_loops,
    true_norms,
)

__all__ = ["CertifyReport", "run_certify", "write_certificate", "render_certificate",
           "pulse_energy_mm2_s"]

N_TRUTH = 21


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

    def truth(self, kind: str) -> dict[str, Any]:
        """Bound vs the worst true norm: ``{"bound", "worst_true", "at_load_kg", "holds",
        "tightness"}`` (bound None unless certified)."""
        values = np.asarray(self.true_hinf if kind == "hinf" else self.true_h2)
        k = int(np.argmax(values))
        cert = self.certificates[kind]
        out = {"bound": cert.bound, "worst_true": float(values[k]),
               "at_load_kg": self.truth_loads_kg[k], "holds": None, "tightness": None}
        if cert.certified:
            out["holds"] = bool(cert.bound >= values.max() * (1 - 1e-9))
            out["tightness"] = float(cert.bound / values.max()) if values.max() > 0 else None
        return out

    @property
    def worst_vertex(self) -> str:
        """The envelope end with the larger true H-infinity norm."""
        return "empty (load.min_kg)" if self.true_hinf[0] >= self.true_hinf[-1] else \
            "full (load.rated_kg)"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "problem": self.problem, "source": self.source, "controller": self.controller,
            "output": self.output, "output_meaning": OUTPUT_CHANNELS[self.output],
            "input": "rail displacement at the 8 shoe/axis positions, mm",
            "solver": self.solver, "lyapunov": self.lyapunov,
            "ke_tolerance": self.ke_tolerance, "ce_tolerance": self.ce_tolerance,
            "envelope_kg": [self.load_min_kg, self.load_max_kg],
            "enclosure": {"kind": "exact two-vertex segment in body-fixed coordinates",
                          "max_relative_deviation": self.enclosure_error,
                          "checked_at_loads": self.enclosure_loads},
            "certificates": {k: c.to_dict() for k, c in self.certificates.items()},
            "truth_check": {"loads_kg": self.truth_loads_kg, "true_hinf": self.true_hinf,
                            "true_h2": [v if np.isfinite(v) else None for v in self.true_h2],
                            "hinf": self.truth("hinf"), "h2": self.truth("h2"),
                            "method": "python-control norm(method='scipy') of the "
                                      "centre-of-mass closed loop at each load"},
            "worst_vertex": self.worst_vertex,
            "synthesis": self.synthesis, "gain_N_per_state": self.gain,
            "wall_time_s": self.wall_time_s,
        }


def pulse_energy_mm2_s(problem: Problem) -> float:
    """Energy ``integral |w|^2 dt`` (mm^2 s) of the design pulse (``design.pulse_scenario``)."""
    check_design_scenarios(problem)
    sc = problem.scenario(problem.design.pulse_scenario)
    if not isinstance(sc, PulseScenario):  # pragma: no cover - guarded by the problem checks
        raise ModelError("design.pulse_scenario is not a pulse")
    shape = 1.0 if sc.shape == "rectangular" else 0.5        # mean of sin^2 over a half period
    channels = len(sc.shoes) * len(sc.axis)
    return float(channels * (sc.amplitude_m * 1e3) ** 2 * sc.duration_s * shape)


def run_certify(problem: Problem, controller: str = "pd", output: str = "displacement",
                solver: str = "clarabel", lyapunov: str = "affine",
                n_truth: int = N_TRUTH, ke_tolerance: float = 0.0,
                ce_tolerance: float = 0.0) -> CertifyReport:
    """Certificates of one controller over the load envelope, with the truth check.

    Parameters
    ----------
    problem : Problem
        The study (actuator, controller gains, load envelope).
    controller : str
        One of :data:`~elevdesign.robust_loop.CONTROLLER_KINDS`; ``"robust"`` synthesises the
        robust state feedback from the paper's PD.
    output : str
        Performance channel, one of :data:`~elevdesign.robust_loop.OUTPUT_CHANNELS`.
    solver : str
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
    """
    t0 = time.perf_counter()
    if controller not in CONTROLLER_KINDS:
        raise ModelError(f"controller {controller!r}: choose one of {', '.join(CONTROLLER_KINDS)}")
    if output not in OUTPUT_CHANNELS:
        raise ModelError(f"output {output!r}: choose one of {', '.join(OUTPUT_CHANNELS)}")
    act = actuator_model(problem)
    desc = load_descriptor(problem, act)
    synthesis: dict[str, Any] = {}
    if controller == "robust":
        pd = controller_for(problem, "pd", desc)
        energy = pulse_energy_mm2_s(problem)
        res = synthesize_robust_gain(desc, pd, output, act.force_limit_N, energy, solver=solver)
        law: LinearController = res.controller
        loads = np.linspace(desc.load_min_kg, desc.load_max_kg, n_truth)
        pd_true = true_norms(problem, pd, desc, output, loads, act)[0]
        synthesis = {"start": "PD + compensation (problem gains) as state feedback",
                     "bound_history": res.history, "iterations": res.iterations,
                     "stopped_because": res.stopped_because, "time_s": res.time_s,
                     "force_bound_N": res.force_bound_N, "disturbance_energy_mm2_s": energy,
                     "force_bound_imposed": res.force_bound_imposed,
                     "force_bound_note": "Lyapunov-level bound on |u| for any rail input of "
                                         "that energy, at load fractions 0, .25, .5, .75, 1",
                     "pd_true_worst_hinf": float(pd_true.max())}
    else:
        law = controller_for(problem, controller, desc)
    corners = tolerance_closed_loops(problem, law, act, ke_tolerance, ce_tolerance) \
        if (ke_tolerance or ce_tolerance) else []
    sys = affine_system(desc, law.closed_loop_A(desc), output, tuple(corners))
    certs = {"stability": stability_certificate(sys, lyapunov, solver),
             "hinf": hinf_certificate(sys, lyapunov, solver),
             "h2": h2_certificate(sys, lyapunov, solver)}
    loads = np.linspace(desc.load_min_kg, desc.load_max_kg, n_truth)
    t_inf, t_2 = true_norms(problem, law, desc, output, loads, act)
    kes = (1 - ke_tolerance, 1.0, 1 + ke_tolerance) if ke_tolerance else (1.0,)
    ces = (1 - ce_tolerance, 1.0, 1 + ce_tolerance) if ce_tolerance else (1.0,)
    for kf in kes:                        # worst over the tolerance grid, load by load
        for cf in ces:
            if kf == 1.0 and cf == 1.0:
                continue
            a, b = true_norms(problem, law, desc, output, loads, act, kf, cf)
            t_inf, t_2 = np.maximum(t_inf, a), np.maximum(t_2, b)
    if controller == "robust":
        synthesis["robust_true_worst_hinf"] = float(t_inf.max())
        synthesis["change_vs_pd_pct"] = float(100 * (t_inf.max() / synthesis["pd_true_worst_hinf"]
                                                     - 1))
    gain = None if law.state_gain is None else law.state_gain.tolist()
    return CertifyReport(
        problem=problem.name, source=problem.source, controller=controller, output=output,
        solver=solver, lyapunov=lyapunov, ke_tolerance=ke_tolerance,
        ce_tolerance=ce_tolerance, load_min_kg=desc.load_min_kg,
        load_max_kg=desc.load_max_kg, enclosure_error=desc.enclosure_error,
        enclosure_loads=len(desc.check_loads_kg), certificates=certs,
        truth_loads_kg=[float(v) for v in loads], true_hinf=[float(v) for v in t_inf],
        true_h2=[float(v) for v in t_2], synthesis=synthesis, gain=gain,
        wall_time_s=time.perf_counter() - t0)


def _outcome_line(name: str, c: Certificate, unit: str) -> str:
    if c.certified:
        what = "robustly stable" if c.kind == "stability" else f"bound {c.bound:.5g} {unit}"
        return f"- **{name}: CERTIFIED** -- {what} ({c.solver}, {c.solve_time_s:.1f} s)"
    if c.outcome == "not_certified":
        return (f"- **{name}: NOT CERTIFIED** -- {c.status} (not a proof of instability unless "
                f"it says unstable). {c.what_to_try}")
    return f"- **{name}: SOLVER FAILURE** -- {c.status}. What to try: {c.what_to_try}"


def render_certificate(r: CertifyReport) -> str:
    """CERTIFICATE.md text."""
    unit = "mm/mm" if r.output == "displacement" else "(m/s^2)/mm"
    lines = [f"# Certificate: {r.controller} on {r.problem}", "",
             f"From `{r.source}`; {r.wall_time_s:.1f} s. Every fixed load from "
             f"{r.load_min_kg:g} to {r.load_max_kg:g} kg; input: rail displacement at the 8 "
             f"shoe/axis positions (mm); output: {OUTPUT_CHANNELS[r.output]}. Linear model: "
             "no force limit, controller treated as continuous."
             + (f" Every shoe's ke within +/-{100 * r.ke_tolerance:g} % and ce within "
                f"+/-{100 * r.ce_tolerance:g} % of the problem's (the truth check takes the "
                "worst of the factors 1 - t, 1, 1 + t at each load)."
                if (r.ke_tolerance or r.ce_tolerance) else ""), "",
             "## Outcome", ""]
    names = {"stability": "Robust stability", "hinf": "H-infinity", "h2": "H2"}
    for key in ("stability", "hinf", "h2"):
        lines.append(_outcome_line(names[key], r.certificates[key], unit))
    lines += ["", "## Truth check (python-control, "
              f"{len(r.truth_loads_kg)} loads incl. between the vertices)", "",
              "| norm | certified bound | worst true norm | at load [kg] | bound >= truth | "
              "tightness (bound / truth) |", "|---|---|---|---|---|---|"]
    for key in ("hinf", "h2"):
        t = r.truth(key)
        b = "--" if t["bound"] is None else f"{t['bound']:.5g}"
        holds = "--" if t["holds"] is None else ("yes" if t["holds"] else "**NO**")
        tight = "--" if t["tightness"] is None else f"{t['tightness']:.4f}"
        lines.append(f"| {names[key]} [{unit}] | {b} | {t['worst_true']:.5g} | "
                     f"{t['at_load_kg']:.0f} | {holds} | {tight} |")
    worst_load = r.truth_loads_kg[int(np.argmax(r.true_hinf))]
    lines += ["", f"Worst vertex: the {r.worst_vertex} car (true H-infinity "
              f"{r.true_hinf[0]:.4g} empty, {r.true_hinf[-1]:.4g} full); worst load overall "
              f"{worst_load:.0f} kg"
              + (" -- between the vertices, which the certificate covers too." if
                 r.load_min_kg < worst_load < r.load_max_kg else "."), "",
              "## Enclosure of the load", "",
              "In body-fixed coordinates the model is affine in the load (only the mass matrix "
              "changes), so the envelope is exactly the segment between its two ends: "
              f"checked at {r.enclosure_loads} loads, largest relative deviation "
              f"{r.enclosure_error:.1e}.", "", "![bound and truth against load](certificate.png)",
             "", "## Solver", "",
              "| certificate | outcome | solver status | time [s] | a-posteriori largest "
              "eigenvalue | LMI condition number | data condition number |",
              "|---|---|---|---|---|---|---|"]
    for key, c in r.certificates.items():
        ev = "--" if c.check_max_eigenvalue is None else f"{c.check_max_eigenvalue:.3g}"
        lc = "--" if c.lmi_condition_number is None else f"{c.lmi_condition_number:.3g}"
        lines.append(f"| {key} | {c.outcome} | {c.status} | {c.solve_time_s:.2f} | {ev} | {lc} | "
                     f"{c.data_condition_number:.3g} |")
    lines += ["", f"Lyapunov function: {r.lyapunov} in the load (V = (E x)' P(s) (E x)); strict "
              "LMIs with margin 1e-6 (scaled units); a certificate is reported only if the "
              "solver says optimal and the eigenvalues of the returned matrices confirm it.", ""]
    if r.synthesis:
        s = r.synthesis
        lines += ["## Robust gain synthesis", "",
                  f"P-K iteration from {s['start']}: guaranteed bound "
                  + " -> ".join(f"{v:.5g}" for v in s["bound_history"])
                  + f" ({s['iterations']} rounds, {s['time_s']:.1f} s, stopped: "
                  f"{s['stopped_because']}).",
                  f"True worst-case H-infinity over the truth loads: robust "
                  f"{s['robust_true_worst_hinf']:.5g} vs the paper's PD "
                  f"{s['pd_true_worst_hinf']:.5g} ({s['change_vs_pd_pct']:+.2f} %).",
                  f"Force bound: {s['force_bound_N']:.4g} N for any rail input of energy "
                  f"{s['disturbance_energy_mm2_s']:.3g} mm^2 s (the design pulse's) -- "
                  f"{s['force_bound_note']}; "
                  + ("imposed during the synthesis" if s["force_bound_imposed"] else
                     "NOT imposed: the starting gain's own bound already exceeds the "
                     "force limit (the Lyapunov-level bound is very conservative)")
                  + ". The gain is in certificate.json "
                  "(`gain_N_per_state`, on the body-fixed state).", ""]
    return "\n".join(lines) + "\n"


def write_certificate(report: CertifyReport, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write certificate.json, CERTIFICATE.md and certificate.png (atomically); returns the
    paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "certificate.json", report.to_dict())
    write_text_atomic(out / "CERTIFICATE.md", render_certificate(report))
    unit = "mm/mm" if report.output == "displacement" else "(m/s^2)/mm"
    panels = [("H-infinity norm", report.true_hinf, report.certificates["hinf"].bound, unit),
              ("H2 norm", report.true_h2, report.certificates["h2"].bound, unit)]
    plot_certificate(report.truth_loads_kg, panels, out / "certificate.png",
                     title=f"{report.controller} on {report.problem}: {report.output} channel -- "
                           "bound for every load vs the true norm at 21 loads")
    return [out / "certificate.json", out / "CERTIFICATE.md", out / "certificate.png"]
