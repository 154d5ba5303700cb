"""The certificate's files: ``certificate.json``, ``CERTIFICATE.md`` and ``certificate.png``."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..atomic_io import write_json_atomic, write_text_atomic
from ..certify.job import LOOPS, CertifyReport
from ..certify.lmi import Certificate
from ..problem.choices import CERTIFIED_OUTPUTS
from .plotting import plot_certificate, plot_regional

__all__ = ["write_certificate", "render_certificate"]


def _outcome_line(name: str, c: Certificate, unit: str, contradicted: str = "") -> str:
    if contradicted:
        return (f"- **{name}: CONTRADICTED** -- the solver returned a certificate, but "
                f"{contradicted}: not a guarantee (numerical trouble or a model mismatch)")
    if c.certified:
        what = "robustly stable" if c.kind == "stability" else f"bound {c.bound:.5g} {unit}"
        if c.kind in ("regional", "regional_stability"):
            e = c.details.get("energy_bound_mm2_s", float("nan"))
            reach = "every rail energy" if not np.isfinite(e) else \
                f"every rail input of energy up to {e:.4g} mm^2 s"
            what = (f"bound {c.bound:.5g} {unit} for {reach}" if c.kind == "regional" else
                    f"returns to rest after {reach}")
        return f"- **{name}: CERTIFIED** -- {what} ({c.solver}, {c.solve_time_s:.1f} s)"
    if c.outcome == "not_requested":
        return f"- **{name}: NOT REQUESTED** -- left out of this run (--certificates)"
    if c.outcome == "not_certified":
        return (f"- **{name}: NOT CERTIFIED** -- {c.status} (not a proof of instability unless "
                f"it says unstable). {c.what_to_try}")
    return f"- **{name}: SOLVER FAILURE** -- {c.status}. What to try: {c.what_to_try}"


def _saturated_lines(r: CertifyReport) -> list[str]:
    """The saturated loop: its certificate against the simulator, amplitude by amplitude."""
    st = r.saturated_truth
    cert = r.certificates.get("saturated")
    linear = r.certificates["hinf"].bound if r.certificates["hinf"].certified else None
    bound = cert.bound if cert is not None and cert.certified else None
    lines = ["", "## Saturated loop (force limit "
             f"{st['force_limit_N']:.0f} N)", "",
             "Certificate: the dead zone of the new command obeys the global sector condition "
             "psi (psi - K x) <= 0, taken into the jump condition by the S-procedure: an L2 "
             "gain of the saturated loop for *any* rail input and *any* force limit, at every "
             "load. "
             + (f"Certified bound {bound:.5g} mm/mm." if bound is not None else
                f"Not certified ({cert.status if cert else 'not run'}): the global sector "
                "condition asks for stability with every gain between 0 and K at once, which "
                "a law with positive feedback (the paper's compensation cancels the spring) "
                "need not have; see the regional certificate (bounded rail energy) below."),
             "",
             f"Simulator (no noise, the sensors' delay), at {len(st['loads_kg'])} loads; "
             "energy gain sqrt(sum |z_k|^2 / sum |w_k|^2), a lower bound on the saturated "
             "loop's L2 gain. Probes: "
             + "; ".join(f"({i + 1}) {p}" for i, p in enumerate(st["probes"])) + ".", "",
             "| probe | rail amplitude [mm] | peak command [N] | worst gain [mm/mm] | "
             "below the saturated bound | below the linear bound |", "|---|---|---|---|---|---|"]
    for row in st["rows"]:
        g = max(row["gain_mm_per_mm"])
        sat_ok = "--" if bound is None else ("yes" if g <= bound * (1 + 1e-9) else "**NO**")
        lin_ok = "--" if linear is None else ("yes" if g <= linear * (1 + 1e-9) else "no")
        lines.append(f"| {row['probe'] + 1} | {row['amplitude_mm']:g} | "
                     f"{row['peak_command_N']:.0f} | {g:.5g} | {sat_ok} | {lin_ok} |")
    if linear is not None:
        above = [row["amplitude_mm"] for row in st["rows"]
                 if max(row["gain_mm_per_mm"]) > linear * (1 + 1e-9)]
        lines += ["", (f"The saturated loop first exceeds the linear bound {linear:.5g} at "
                       f"{min(above):g} mm: the linear certificate holds only while the motor "
                       "stays below its limit." if above else
                       f"No run exceeds the linear bound {linear:.5g}.")]
    if bound is not None:
        lines += ["", f"Tightness (saturated bound / worst simulated gain): "
                  f"{bound / st['worst_gain_mm_per_mm']:.4f}."]
    return lines


def _regional_lines(r: CertifyReport) -> list[str]:
    """The regional certificates at the actual force limit, against the simulator."""
    gain = r.certificates.get("regional")
    stab = r.certificates.get("regional_stability")
    rt = r.regional_truth
    lines = ["", "## Saturated loop, regional (the actual force limit)", "",
             "Certificate: the dead zone obeys the generalised sector condition psi (psi - G x) "
             "<= 0 wherever |(K - G) x| <= u0 (Gomes da Silva and Tarbouriech 2005); the "
             "Lyapunov level set W <= gamma^2 E must lie in that region at every load, so "
             "every rail input of energy at most E keeps the state in it: the saturated "
             "loop's L2 gain is at most gamma and it returns to rest. Each SDP fixes G or the "
             "multiplier and frees the other, from G = 0 (a local search: E is a certified "
             "lower bound on the largest energy)."]
    for c, what in ((gain, "L2 gain"), (stab, "stability alone")):
        if c is None:
            continue
        if c.certified and c.details.get("implied_by"):
            lvl = f" at level {c.bound:.5g} mm/mm" if c.kind == "regional" else ""
            lines.append(f"- **{what}{lvl}: CERTIFIED for every rail input** -- implied by the "
                         "global sector certificate above (no SDP posed; its simulator check "
                         "is the saturated loop's above)")
        elif c.certified:
            e = c.details.get("energy_bound_mm2_s")
            lvl = f" at level {c.bound:.5g} mm/mm" if c.kind == "regional" else ""
            src = f"; from {c.details['energy_from']}" if c.details.get("energy_from") else ""
            lines.append(f"- **{what}{lvl}: CERTIFIED** for every rail input of energy up to "
                         f"**{e:.4g} mm^2 s** ({c.details.get('solves', '?')} SDPs, "
                         f"{c.solve_time_s:.0f} s{src})")
        else:
            lines.append(f"- **{what}: {c.outcome.replace('_', ' ').upper()}** -- {c.status}. "
                         f"{c.what_to_try}")
    if not rt:
        return lines
    lines += ["", f"The linear loop first reaches {rt['force_limit_N']:.0f} N with a rail "
              f"energy of {rt['saturation_energy_mm2_s']:.4g} mm^2 s (the least any input "
              "needs: the least-energy saturating input below); the gain certificate covers "
              f"{rt['certified_over_saturation_energy']:.3g} x that. The design pulse has "
              f"{rt['design_pulse_energy_mm2_s']:.4g} mm^2 s at its problem-file amplitude.", "",
              f"Simulator (no noise, the sensors' delay, {len(rt['loads_kg'])} loads, from "
              "rest, 10 s of rest after the input): energy gain at multiples of the "
              "certified energy. Probes: "
              + "; ".join(f"({i + 1}) {p}" for i, p in enumerate(rt["probes"])) + ".", "",
              "| probe | energy [x certified] | energy [mm^2 s] | peak rail [mm] | peak command "
              "[N] | worst gain [mm/mm] | within the level | back to rest |",
              "|---|---|---|---|---|---|---|---|"]
    for row in rt["rows"]:
        gs = [g for g in row["gain_mm_per_mm"] if g is not None]
        g = f"{max(gs):.4g}" if len(gs) == len(row["gain_mm_per_mm"]) else "diverged"
        ok = row["within_level"]
        lines.append(f"| {row['probe'] + 1} | {row['energy_multiple']:g} | "
                     f"{row['energy_mm2_s']:.4g} | {row['peak_rail_mm']:.3g} | "
                     f"{row['peak_command_N']:.0f} | {g} | {'yes' if ok else '**no**'} | "
                     f"{'yes' if all(row['settled']) else '**no**'} |")
    lost = rt["first_lost"]
    lines += ["", ("At the certified energy every run stays within the level and returns to "
                   "rest." if not rt["contradicted"] else
                   f"**CONTRADICTED**: {rt['contradicted']}."),
              (f"The saturated loop first exceeds the level at {lost['energy_multiple']:g} x "
               f"the certified energy (probe {lost['probe'] + 1}, rail peak "
               f"{lost['peak_rail_mm']:.3g} mm): ratio of losing to certified energy "
               f"{lost['energy_multiple']:g} (amplitude ratio "
               f"{np.sqrt(lost['energy_multiple']):.3g})." if lost else
               f"No run exceeds the level up to {rt['not_lost_up_to_multiple']:g} x the "
               "certified energy: the ratio of losing to certified energy is above that -- "
               "the certificate is conservative by at least this factor for these inputs "
               "(the L2 level is set by long resonant inputs, which reach saturation only at "
               "energies far above the certified one).")]
    if gain is not None and gain.certified:        # the truth runs only then
        share = np.sqrt(rt["energy_mm2_s"] / rt["design_pulse_energy_mm2_s"])
        lines.append(f"In design-pulse terms the certified energy is that pulse at "
                     f"{share:.3g} x its problem-file amplitude (energy is a worst-case "
                     "measure: the least-energy input saturates the motor with "
                     f"{rt['design_pulse_energy_mm2_s'] / rt['saturation_energy_mm2_s']:.3g} x "
                     "less energy than the design pulse has).")
    gained = []
    for c in (gain, stab):
        if c is None or not c.certified or "iterations" not in c.details:
            continue
        runs = c.details.get("block_iterations") or [c.details["iterations"]]
        for b, it in enumerate(runs):
            lin = it[0]["energy"]
            best = max(s["energy"] for s in it if s["energy"] is not None)
            if lin:
                gained.append(f"{c.kind} block {b + 1}: {100 * (best / lin - 1):+.1f} %")
    if gained:
        lines.append("Energy the generalised sector gain G buys over the linear region (G = 0, "
                     "the first SDP): " + "; ".join(gained) + ".")
    lines += ["", "![regional certificate against the simulator](certificate_regional.png)"]
    return lines


def render_certificate(r: CertifyReport) -> str:
    """CERTIFICATE.md text.

    Parameters
    ----------
    r : CertifyReport
        The job's result.
    """
    unit = "mm/mm" if r.output == "displacement" else "(m/s^2)/mm"
    lines = [f"# Certificate: {r.controller} on {r.problem}", "",
             f"From `{r.source}`; {r.wall_time_s:.1f} s. Every fixed load from "
             f"{r.load_min_kg:g} to {r.load_max_kg:g} kg; input: rail displacement at the 8 "
             f"shoe/axis positions (mm); output: {CERTIFIED_OUTPUTS[r.output]}. Loop certified: "
             f"{r.loop} -- {LOOPS[r.loop]}. Linear: no force limit."
             + (f" Every shoe's ke within +/-{100 * r.ke_tolerance:g} % and ce within "
                f"+/-{100 * r.ce_tolerance:g} % of the problem's (the truth check takes the "
                "worst of the factors 1 - t, 1, 1 + t at each load)."
                if (r.ke_tolerance or r.ce_tolerance) else ""), "",
             "## Outcome", ""]
    names = {"stability": "Robust stability", "hinf": "H-infinity", "h2": "H2",
             "saturated": "L2 gain, force saturated (global)",
             "regional": "L2 gain, force saturated (regional)",
             "regional_stability": "Stability, force saturated (regional)"}
    for key in r.certificates:
        lines.append(_outcome_line(names[key], r.certificates[key], unit, r.contradicted(key)))
    lines += ["", "## Truth check (python-control, "
              f"{len(r.truth_loads_kg)} loads incl. between the vertices)", "",
              f"Method: {r.truth_method}."
              + (" The H2 norm of the discrete loop is the root of the sum over samples of "
                 "|z_k|^2 after a one-sample rail impulse (mm/mm)." if r.loop == "sampled"
                 else ""), "",
              "| norm | certified bound | worst true norm | at load [kg] | bound >= truth | "
              "tightness (bound / truth) |", "|---|---|---|---|---|---|"]
    for key in ("hinf", "h2"):
        t = r.truth(key)
        b = "--" if t["bound"] is None else f"{t['bound']:.5g}"
        holds = "--" if t["holds"] is None else ("yes" if t["holds"] else "**NO**")
        tight = "--" if t["tightness"] is None else f"{t['tightness']:.4f}"
        lines.append(f"| {names[key]} [{unit}] | {b} | {t['worst_true']:.5g} | "
                     f"{t['at_load_kg']:.0f} | {holds} | {tight} |")
    if r.saturated_truth:
        lines += _saturated_lines(r)
    if "regional" in r.certificates:
        lines += _regional_lines(r)
    worst_load = r.truth_loads_kg[int(np.argmax(r.true_hinf))]
    lines += ["", f"Worst vertex: the {r.worst_vertex} car (true H-infinity "
              f"{r.true_hinf[0]:.4g} empty, {r.true_hinf[-1]:.4g} full); worst load overall "
              f"{worst_load:.0f} kg"
              + (" -- between the vertices, which the certificate covers too." if
                 r.load_min_kg < worst_load < r.load_max_kg else "."), "",
              "## Enclosure of the load", "",
              "In body-fixed coordinates the model is affine in the load (the mass matrix and, "
              "with gravity, the stiffness change), so the envelope is exactly the segment "
              "between its two ends: "
              f"checked at {r.enclosure_loads} loads, largest relative deviation "
              f"{r.enclosure_error:.1e}." + _roller_sentence(r), "",
              "![bound and truth against load](certificate.png)",
             "", "## Solver", "",
              "| certificate | outcome | solver status | time [s] | a-posteriori largest "
              "eigenvalue | LMI condition number | data condition number |",
              "|---|---|---|---|---|---|---|"]
    for key, c in r.certificates.items():
        ev = "--" if c.check_max_eigenvalue is None else f"{c.check_max_eigenvalue:.3g}"
        lc = "--" if c.lmi_condition_number is None else f"{c.lmi_condition_number:.3g}"
        lines.append(f"| {key} | {c.outcome} | {c.status} | {c.solve_time_s:.2f} | {ev} | {lc} | "
                     f"{c.data_condition_number:.3g} |")
    if r.law is not None:
        lines += _law_lines(r)
        lines += _interval_lines(r)
    form = ("W = zeta' Pi(tau, s) zeta, zeta = (E x, held command, held rails, command "
            "buffer" + (", the law's states" if r.law is not None else "")
            + "), Pi piecewise linear in the clock tau and affine in the load s; every "
            "condition imposed on its Bernstein coefficients in s, so it holds at every load"
            if r.loop == "sampled" else "V = (E x)' P(s) (E x)")
    hybrid = [k for k, c in r.certificates.items()
              if c.outcome != "not_requested" and "intervals" not in c.details]
    if hybrid:
        kind_text = r.lyapunov if r.law is None else (
            f"clock-dependent ({r.clock_pieces} piece(s) per sample), affine in the load")
        lines += ["", f"Lyapunov function{' (' + ', '.join(hybrid) + ')' if r.law else ''}: "
                  f"{kind_text} ({form}); strict LMIs with margin 1e-6 (scaled units); a "
                  "certificate is reported only if the solver says optimal and the "
                  "eigenvalues of the returned matrices confirm it."
                  + _lean_sentence(r) + _ipm_sentence(r), ""]
    if any("intervals" in c.details for c in r.certificates.values()):
        lines += ["", "Interval certificates: V = X' P(s) X on the discrete loop's state at the "
                  "samples (scaled to each state's peak gain from the rails), P affine in the "
                  "load on each interval; strict LMIs with margin 1e-7 and a decay of 1e-6 of "
                  "V per sample; each interval SDP built as a cone program directly "
                  "(elevdesign.certify.interval_sdp) and solved by the built-in IPM with dense "
                  "blocks (Clarabel on the same data where its point proves nothing) or by "
                  "Clarabel (--solver clarabel); the solver's status is reported but the bound "
                  "is the smallest level at which the eigenvalues of the recomputed Bernstein "
                  "matrices prove it (the 'a-posteriori largest eigenvalue' is the worst over "
                  "the intervals and the whole-loop checks).", ""]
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


def interval_rows_kg(r: CertifyReport, kind: str) -> list[dict]:
    """A dynamic law's interval certificate of ``kind``, each interval in kg with the worst
    true norm of the truth loads inside it (empty for any other certificate)."""
    cert = r.certificates.get(kind)
    if cert is None or "intervals" not in cert.details:
        return []
    span = r.load_max_kg - r.load_min_kg
    loads = np.asarray(r.truth_loads_kg)
    truth = np.asarray(r.true_hinf if kind == "hinf" else r.true_h2)
    out = []
    for row in cert.details["intervals"]:
        lo, hi = r.load_min_kg + row["lo"] * span, r.load_min_kg + row["hi"] * span
        inside = (loads >= lo - 1e-9) & (loads <= hi + 1e-9)
        worst = float(truth[inside].max()) if inside.any() else float("nan")
        out.append(dict(row, lo_kg=lo, hi_kg=hi, worst_true=worst))
    return out


def _interval_lines(r: CertifyReport) -> list[str]:
    """The dynamic law's H-infinity / H2 certificates, interval by interval."""
    unit = "mm/mm" if r.output == "displacement" else "(m/s^2)/mm"
    out: list[str] = []
    for kind, name in (("hinf", "H-infinity"), ("h2", "H2")):
        rows = interval_rows_kg(r, kind)
        if not rows:
            continue
        d = r.certificates[kind].details
        if not out:
            out += ["## Interval certificates of the law's loop", "",
                    "The discrete loop (what the simulator computes sample by sample) at every "
                    "load of each interval: a Taylor model of the loop in the load "
                    f"(degree {d['taylor_degree']}) whose remainder is bounded by Cauchy's "
                    "estimate on a complex disc of loads, a Lyapunov matrix affine in the load "
                    "on the interval, the conditions on their Bernstein coefficients "
                    "(`elevdesign.certify.law_intervals`). Each interval's bound holds for "
                    "every load in it; the envelope's is the largest.", ""]
        out += [f"| {name}: load interval [kg] | bound [{unit}] | worst true inside | "
                "tightness | blocks' bounds | remainder (largest block) | whole-loop check "
                "| SDP time [s] |", "|---|---|---|---|---|---|---|---|"]
        for row in rows:
            b = row["bound"]
            tight = (f"{b / row['worst_true']:.4f}" if np.isfinite(b) and row["worst_true"] > 0
                     else "--")
            whole = row.get("whole_loop_check")
            check = "--" if whole is None else (
                f"largest eigenvalue {whole['max_eigenvalue']:.3g}")
            out.append(f"| {row['lo_kg']:.0f} - {row['hi_kg']:.0f} | "
                       + (f"{b:.5g}" if np.isfinite(b) else "**none**")
                       + f" | {row['worst_true']:.5g} | {tight} | "
                       + ", ".join(f"{v:.5g}" for v in row["block_bounds"])
                       + f" | {max(row['remainders']):.2g} | {check} | "
                       + ", ".join(f"{t:.0f}" for t in row["solve_times_s"]) + " |")
        out.append("")
    return out


def _law_lines(r: CertifyReport) -> list[str]:
    """The dynamic law: what it is, and how its accelerometers and its x-y round-off are
    carried."""
    law = r.law
    whole = [(k, c.details["whole_loop_check"]) for k, c in r.certificates.items()
             if "whole_loop_check" in c.details]
    out = ["", "## The law", "",
           f"{law['meaning'][0].upper()}{law['meaning'][1:]}: a discrete linear system of "
           f"{law['states']} states (spectral radius {law['spectral_radius']:.6f}) reading "
           f"{len(law['sensors'])} sensors ({', '.join(law['sensors'])}) and commanding "
           f"{', '.join(law['commands'])}. The accelerometers read the car's acceleration at "
           "the sample, which depends on the load through M(s)^-1: the stability certificate "
           "carries the rates' derivatives as jump variables bound by the car's own equations "
           "(Finsler's lemma, a multiplier affine in the load), so every condition stays "
           "polynomial in the load and holds at every load; the H-infinity / H2 interval "
           "certificates take that dependence into the loop's Taylor model. The sensors' "
           "delay is carried as a delay of the command (the same loop for a linear law); the "
           "truth check delays the measurements instead."]
    if whole:
        dropped = max(w["law_coupling_dropped_relative"] for _k, w in whole)
        out.append(f"The law's x-y cross terms are round-off (at most {dropped:.1e} of their "
                   "row and column scale; the comfort LQG's come from its Riccati solutions): "
                   "the x and y families were "
                   "certified apart and the result checked on the whole loop with those "
                   "terms in (largest eigenvalue "
                   + ", ".join(f"{k} {w['max_eigenvalue']:.3g}" for k, w in whole) + ").")
    return out + [""]


def write_certificate(report: CertifyReport, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write certificate.json, CERTIFICATE.md and certificate.png (atomically); returns the
    paths.

    Parameters
    ----------
    report : CertifyReport
        The job's result.
    out_dir : str or path-like
        Output folder (created if missing); every file is written atomically.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "certificate.json", report.to_dict())
    write_text_atomic(out / "CERTIFICATE.md", render_certificate(report))
    unit = "mm/mm" if report.output == "displacement" else "(m/s^2)/mm"
    panels = []
    for kind, label, truth in (("hinf", "H-infinity norm", report.true_hinf),
                               ("h2", "H2 norm", report.true_h2)):
        cert = report.certificates[kind]
        steps = [(row["lo_kg"], row["hi_kg"], row["bound"])
                 for row in interval_rows_kg(report, kind)]
        note = "not requested" if cert.outcome == "not_requested" else "no certificate"
        panels.append((label, truth, cert.bound, unit, "true norm (python-control)", steps,
                       note))
    if report.saturated_truth:
        st = report.saturated_truth
        worst = np.max([row["gain_mm_per_mm"] for row in st["rows"]], axis=0)
        panels.append(("L2 gain, force saturated", worst,
                       report.certificates["saturated"].bound, unit,
                       "saturated loop in the simulator (worst probe and amplitude)"))
    paths = [out / "certificate.json", out / "CERTIFICATE.md", out / "certificate.png"]
    if report.regional_truth:
        rt = report.regional_truth
        marks = {"saturation onset (linear loop)": rt["saturation_energy_mm2_s"]}
        for key, label in (("regional", "certified, L2 gain"),
                           ("regional_stability", "certified, stability")):
            c = report.certificates.get(key)
            if c is not None and c.certified and np.isfinite(c.details["energy_bound_mm2_s"]):
                marks[label] = c.details["energy_bound_mm2_s"]
        plot_regional(rt, marks, out / "certificate_regional.png",
                      title=f"{report.controller} on {report.problem}: saturated loop "
                            f"({rt['force_limit_N']:.0f} N) in the simulator against the "
                            "regional certificate")
        paths.append(out / "certificate_regional.png")
    plot_certificate(report.truth_loads_kg, panels, out / "certificate.png",
                     title=f"{report.controller} on {report.problem}: {report.output} channel, "
                           f"{report.loop} loop -- bound for every load vs the true norm at "
                           f"{len(report.truth_loads_kg)} loads")
    return paths


def _lean_sentence(r: CertifyReport) -> str:
    """Which sampled SDPs were answered lean (no positivity of ``Pi`` posed with one clock
    piece, the first knot's with more; faster solver settings) and which by the full SDP
    after a lean one that did not end proven."""
    lean = [k for k, c in r.certificates.items() if c.details.get("lean")]
    full = [k for k, c in r.certificates.items() if "lean_attempt" in c.details]
    out = ""
    if lean:
        out += (f" Answered by the lean SDP ({', '.join(lean)}): Pi's positivity not posed "
                "(with more than one clock piece, at the first knot only) but checked on the "
                "returned matrices at every knot and corner of the load (and tolerance) box "
                "(exact: Pi is affine in each) -- and, where Clarabel solved them, but for H2, "
                "faster solver settings.")
    if full:
        out += (f" The lean SDP did not end proven for {', '.join(full)} (in at least one "
                "block): the full one (every knot, the solver's defaults) decided.")
    return out


def _ipm_sentence(r: CertifyReport) -> str:
    """Which SDPs the built-in normal-equations IPM answered, and where Clarabel decided
    instead (empty when the IPM was not asked)."""
    if r.solver != "ipm":
        return ""
    used = [k for k, c in r.certificates.items()
            if "ipm" in c.solver.split(" + ") and c.outcome != "not_requested"]
    passed = {k: c.details["ipm_attempt"] for k, c in r.certificates.items()
              if "ipm_attempt" in c.details}
    out = (" Solver `ipm`: the built-in normal-equations interior-point method "
           "(elevdesign.certify.normal_ipm) for the sampled loop's SDPs, linear and regional "
           "(each regional step tried with it first, with Clarabel where it gave no checked "
           "point); its points pass the same eigenvalue check as any solver's, and how near "
           "the SDP's optimum they are is estimated, not proven (a bound it proves may be a "
           "little looser or tighter than Clarabel's); the continuous-time SDPs and the "
           "robust-gain synthesis are Clarabel's.")
    if used:
        out += f" It answered {', '.join(used)}."
    if passed:
        out += (" Where it decided nothing, Clarabel did: "
                + "; ".join(f"{k} ({v})" for k, v in passed.items()) + ".")
    stopped = [k for k, c in r.certificates.items()
               if c.certified and c.details.get("ipm") == "FeasiblePoint"]
    if stopped:
        out += (f" For {', '.join(stopped)} (the block that sets the bound) it could not go on "
                "before its acceptance tests held; the bound comes from its least-objective "
                "primal-feasible iterate with complementarity below 1e-4 of the objective "
                "(`FeasiblePoint`): sound by the same check, its distance from the SDP's "
                "optimum less well estimated than for the others.")
    return out


def _roller_sentence(r: CertifyReport) -> str:
    """The roller-damping line of the enclosure section (empty without it)."""
    rd = r.roller_damping
    if not rd:
        return ""
    feed = rd["law_rail_feedthrough_max_N_per_m"]
    return (" Roller (tyre) damping is in the model: the rate state is shifted by the rail "
            f"(v = q' - H w, H up to {rd['rail_rate_shift_max_1_s']:.4g} 1/s), and "
            + (f"the law reads the rail directly through the stroke rate (up to {feed:.4g} "
               "N/m), which the certificate and the truth carry." if feed > 0 else
               "the law reads no rail directly."))
