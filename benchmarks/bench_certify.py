"""Benchmark: LMI certificates on the paper problem, Clarabel against SCS in the same run.

Run: ``python benchmarks/bench_certify.py`` (``--sections sampled,regional`` for a part:
continuous, sampled, regional, synthesis)

Analysis: stability, H-infinity and H2 certificates of the paper's PD + compensation over the
whole load envelope (28 states, parameter-dependent Lyapunov matrix), displacement,
acceleration and comfort (Wd-weighted, 40 states with the filter) channels; synthesis: the
robust state feedback (P-K iteration) from the PD.
For each: wall time, outcome and bound per solver, and the time ratio SCS / Clarabel.
Sampled loop (the default of ``elevdesign certify``): the same PD with the sensors' delay,
clock-dependent Lyapunov matrix, each certificate's x and y SDPs on 2 worker processes as
``certify`` runs them (wall time: the target's measure; and each block's solver time),
Clarabel and SCS, the global saturation certificate of the sky-hook; and the
regional certificates of the saturated loop (L2 gain at 1.2 x the linear bound, stability).
Target: each linear certificate under 10 s, a saturation certificate under 60 s, on 2 cores.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from elevdesign import load_problem
from elevdesign.certify.lmi import h2_certificate, hinf_certificate, stability_certificate
from elevdesign.certify.regional import regional_certificate
from elevdesign.certify.robust_gain import synthesize_robust_gain
from elevdesign.certify.robust_loop import _FORCE_SCALE_N, affine_system, controller_for, true_norms
from elevdesign.certify.sampled import sampled_certificates
from elevdesign.certify.sampled_loop import sampled_system, sampled_true_norms
from elevdesign.control.factory import actuator_model
from elevdesign.model.descriptor import load_descriptor
from elevdesign.problem.bundled import bundled_problem_path
from elevdesign.sim.excitation import pulse_energy_mm2_s

SECTIONS = ("continuous", "sampled", "regional", "synthesis")
#: the sampled and regional certificates' solvers: the built-in normal-equations IPM (the
#: default of ``elevdesign certify``), Clarabel (the reference of the ratios) and SCS
SDP_SOLVERS = ("ipm", "clarabel", "scs")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sections", default=",".join(SECTIONS),
                    help=f"comma-separated, among {', '.join(SECTIONS)} (default all)")
    sections = set(ap.parse_args(argv).sections.split(","))
    if not sections <= set(SECTIONS):
        ap.error(f"--sections: choose among {', '.join(SECTIONS)}")
    problem = load_problem(bundled_problem_path())
    act = actuator_model(problem)
    t0 = time.perf_counter()
    desc = load_descriptor(problem, act)
    print(f"descriptor (41-load enclosure check): {time.perf_counter() - t0:.2f} s, "
          f"deviation {desc.enclosure_error:.1e}")
    pd = controller_for(problem, "pd", desc)
    loads = np.linspace(desc.load_min_kg, desc.load_max_kg, 21)
    if "continuous" in sections:
        _continuous(problem, act, desc, pd, loads)
    if sections & {"sampled", "regional"}:
        _sampled(problem, act, desc, pd, loads, sections)
    if "synthesis" in sections:
        energy = pulse_energy_mm2_s(problem)
        for solver in ("clarabel", "scs"):
            try:
                r = synthesize_robust_gain(desc, pd, "displacement", act.force_limit_N, energy,
                                           solver=solver)
                print(f"synthesis {solver:8s}: {r.time_s:6.1f} s, bound "
                      + " -> ".join(f"{v:.5g}" for v in r.history)
                      + f" ({r.stopped_because})")
            except Exception as exc:  # report and go on: the peer may fail
                print(f"synthesis {solver:8s}: failed: {exc}")
    print("target: each linear certificate under 10 s, a saturation certificate under 60 s, "
          "on 2 cores")


def _continuous(problem, act, desc, pd, loads) -> None:
    """The continuous-time certificates of the PD, three channels, Clarabel against SCS."""
    for output in ("displacement", "acceleration", "comfort"):
        sys = affine_system(desc, pd.closed_loop_A(desc), output)
        t1 = time.perf_counter()
        truth = true_norms(problem, pd, desc, output, loads, act)[0].max()
        t_truth = time.perf_counter() - t1
        print(f"{output}: truth check (python-control, 21 loads) {t_truth:.2f} s, worst "
              f"true H-infinity {truth:.5g}")
        for name, fn in (("stability", stability_certificate), ("hinf", hinf_certificate),
                         ("h2", h2_certificate)):
            times = {}
            for solver in ("clarabel", "scs"):
                c = fn(sys, solver=solver)
                times[solver] = c.solve_time_s
                bound = "" if c.bound is None or name == "stability" else f", bound {c.bound:.5g}"
                print(f"  {name:9s} {solver:8s}: {c.solve_time_s:6.2f} s, {c.outcome} "
                      f"({c.status}){bound}")
            print(f"  {name:9s} ratio SCS / Clarabel time: "
                  f"{times['scs'] / max(times['clarabel'], 1e-9):.1f}x")


def _sampled(problem, act, desc, pd, loads, sections: set[str]) -> None:
    """The sampled loop's linear certificates and (``regional``) the saturated loop's."""
    T = problem.actuator.sample_time_s
    sd = sampled_system(problem, desc, pd, act, T, 1)
    t1 = time.perf_counter()
    truth = sampled_true_norms(problem, pd, desc, loads, act, T, 1)[0].max()
    print(f"sampled loop (1 kHz, 1 sample delay): truth check {time.perf_counter() - t1:.2f} s, "
          f"worst true H-infinity {truth:.5g}")
    clarabel = {}                  # the Clarabel certificates (the regional level reuses hinf)
    for name in ("stability", "hinf", "h2") if "sampled" in sections else ():
        times = {}
        for solver in SDP_SOLVERS:
            t1 = time.perf_counter()
            c = sampled_certificates(sd, (name,), solver=solver, workers=2)[name]
            times[solver] = time.perf_counter() - t1
            if solver == "clarabel":
                clarabel[name] = c
            bound = "" if c.bound is None or name == "stability" else f", bound {c.bound:.5g}"
            print(f"  {name:9s} {solver:8s}: {times[solver]:6.2f} s wall on 2 workers "
                  f"({c.solve_time_s:.1f} s of solver time), {c.outcome} "
                  f"({c.status[:60]}){bound}")
        print(f"  {name:9s} time ratio to Clarabel: ipm {_ratio(times, 'ipm')}, SCS "
              f"{_ratio(times, 'scs')} (target: under 10 s)")
    if "sampled" in sections:
        _global_saturated(problem, act, desc, T)
    if "regional" not in sections:
        return
    # the saturated loop at the 300 N limit: regional certificates (the PD has no global
    # one), blocks on 2 workers, at 1.2 x the linear bound (solved above if "sampled" ran)
    lin = clarabel.get("hinf") or sampled_certificates(sd, ("hinf",), solver="clarabel",
                                                       workers=2)["hinf"]
    u0 = act.force_limit_N / _FORCE_SCALE_N
    for name, level in (("regional", 1.2 * lin.bound), ("regional_stability", None)):
        times = {}
        for solver in SDP_SOLVERS:
            t1 = time.perf_counter()
            c = regional_certificate(sd, level, u0, solver=solver, workers=2)
            times[solver] = time.perf_counter() - t1
            e = c.details.get("energy_bound")
            got = "" if e is None else f", energy {e * T:.4g} mm^2 s"
            print(f"  {name:18s} {solver:8s}: {times[solver]:6.1f} s, {c.outcome} "
                  f"({c.status[:50]}){got}")
        print(f"  {name:18s} time ratio to Clarabel: ipm {_ratio(times, 'ipm')}, SCS "
              f"{_ratio(times, 'scs')} (target: under 60 s)")


def _global_saturated(problem, act, desc, T: float) -> None:
    """The global saturation certificate (sector condition of the dead zone: the L2 gain for
    any rail input and any force limit) of the sky-hook, which has one (the PD has not: its
    compensation is positive feedback), both blocks on 2 workers."""
    sky = controller_for(problem, "skyhook", desc)
    sd = sampled_system(problem, desc, sky, act, T, 1)
    times = {}
    for solver in SDP_SOLVERS:
        t1 = time.perf_counter()
        c = sampled_certificates(sd, ("saturated",), solver=solver, workers=2)["saturated"]
        times[solver] = time.perf_counter() - t1
        bound = "" if c.bound is None else f", bound {c.bound:.5g}"
        print(f"  saturated (global, sky-hook) {solver:8s}: {times[solver]:6.2f} s wall on 2 "
              f"workers, {c.outcome} ({c.status[:50]}){bound}")
    print(f"  saturated (global, sky-hook) time ratio to Clarabel: ipm {_ratio(times, 'ipm')}, "
          f"SCS {_ratio(times, 'scs')} (target: under 60 s)")


def _ratio(times: dict[str, float], solver: str) -> str:
    return f"{times[solver] / max(times['clarabel'], 1e-9):.2f}x"


if __name__ == "__main__":
    main()
