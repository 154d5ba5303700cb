"""The ``elevdesign`` command: a thin skin over :mod:`elevdesign.studies.single_runs`.

Exit status: 0 success; 2 bad input (problem file, ``--set``, arguments);
1 a computation failed (e.g. a solver) or an output could not be written.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from .errors import ElevdesignError, ModelError, ProblemError
from .problem.bundled import bundled_problem_path
from .problem.choices import (
    CERTIFIED_CONTROLLERS,
    CERTIFIED_OUTPUTS,
    COMPARED_CONTROLLERS,
    LMI_SOLVERS,
)
from .problem.loader import load_problem

__all__ = ["main", "build_parser"]


def _add_problem_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("problem", help="problem file (TOML), e.g. problems/paper.toml")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                   help="override a field of the problem file, e.g. --set shoes.ke_x=5e4 "
                        "(repeatable; dotted path = TOML path)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``elevdesign`` command."""
    parser = argparse.ArgumentParser(
        prog="elevdesign",
        description="Horizontal vibration of high-speed elevator cars: model, simulate, design.")
    sub = parser.add_subparsers(dest="command", required=True)

    modes = sub.add_parser("modes", help="natural frequencies, damping ratios, dominant coordinates")
    _add_problem_args(modes)
    modes.add_argument("--load", type=float, default=None, metavar="KG",
                       help="passenger load in kg (default: load.nominal_kg of the problem)")
    modes.add_argument("--json", action="store_true", help="print one JSON object")

    sim = sub.add_parser("simulate", help="simulate the passive car under one scenario")
    _add_problem_args(sim)
    sim.add_argument("--scenario", required=True, help="scenario name in the problem file")
    sim.add_argument("--out", required=True, metavar="DIR", help="output folder")
    sim.add_argument("--load", type=float, default=None, metavar="KG",
                     help="passenger load in kg (default: load.nominal_kg of the problem)")

    sta = sub.add_parser("static", help="quasi-static load cases (eccentric load, sill loading, "
                                        "misalignment, side force): stroke and force at every "
                                        "shoe, STATIC.md + static.json")
    _add_problem_args(sta)
    sta.add_argument("--out", default=None, metavar="DIR", help="output folder (default: print only)")

    rep = sub.add_parser("reproduce", help="the paper's study on our model: figures + REPORT.md")
    rep.add_argument("problem", nargs="?", default=None,
                     help="problem file (default: the bundled problems/paper.toml)")
    rep.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                     help="override a field of the problem file (repeatable)")
    rep.add_argument("--out", default="results/reproduce", metavar="DIR",
                     help="output folder (default: results/reproduce)")

    des = sub.add_parser("design", help="robust spring/damper and gain design, SPEC.md + spec.json")
    _add_problem_args(des)
    des.add_argument("--out", required=True, metavar="DIR", help="output folder")
    des.add_argument("--passive-only", action="store_true",
                     help="skip the active-shoe designs (faster)")
    des.add_argument("--pareto", action="store_true",
                     help="also sweep the stroke limit (6-20 mm): the robust passive design's "
                          "Pareto front, pareto.png and a table in SPEC.md")
    des.add_argument("--workers", type=int, choices=(1, 2), default=2,
                     help="processes: 2 (default) runs the nominal design, the grid check and "
                          "the tolerance bands beside the main chain; 1 runs all in order "
                          "(same results)")

    cmp = sub.add_parser("compare", help="every controller vs the clairvoyant bound: REPORT.md, "
                                         "comparison.csv/json, figures")
    _add_problem_args(cmp)
    cmp.add_argument("--out", required=True, metavar="DIR", help="output folder")
    cmp.add_argument("--controllers", default=None, metavar="LIST",
                     help="comma-separated subset of: " + ", ".join(
                         k for k in COMPARED_CONTROLLERS if k != "clairvoyant") + " (default: all)")

    cer = sub.add_parser("certify", help="LMI certificates over the load envelope, checked "
                                         "against python-control: certificate.json + "
                                         "CERTIFICATE.md")
    _add_problem_args(cer)
    cer.add_argument("--controller", required=True,
                     choices=CERTIFIED_CONTROLLERS,
                     help="linear controller to certify (robust: synthesise the robust gain)")
    cer.add_argument("--output", default="displacement", choices=CERTIFIED_OUTPUTS,
                     help="performance channel from the rails (default displacement)")
    cer.add_argument("--solver", default="clarabel", choices=LMI_SOLVERS)
    cer.add_argument("--lyapunov", default="affine", choices=("affine", "common"),
                     help="Lyapunov matrix affine in the load (default) or common")
    cer.add_argument("--ke-tolerance", type=float, default=0.0, metavar="FRACTION",
                     help="relative tolerance of every shoe spring, e.g. 0.1 (default 0)")
    cer.add_argument("--ce-tolerance", type=float, default=0.0, metavar="FRACTION",
                     help="relative tolerance of every shoe damper, e.g. 0.1 (default 0)")
    cer.add_argument("--out", default=None, metavar="DIR", help="output folder (default: print only)")
    return parser


def _run(args: argparse.Namespace) -> int:
    problem = load_problem(args.problem or bundled_problem_path(), args.overrides)
    if args.command == "modes":
        from .studies.single_runs import modes_report
        report = modes_report(problem, args.load)
        print(json.dumps(report.to_dict(), indent=2) if args.json else report.to_text())
        return 0
    if args.command == "simulate":
        from .report.scenario import write_scenario_run
        from .studies.single_runs import run_scenario
        run = run_scenario(problem, args.scenario, args.load)
        paths = write_scenario_run(run, args.out)
        m = run.metrics.signals
        print(f"scenario '{run.scenario}' at load {run.load_kg:g} kg: "
              f"max |x| = {m['x_m'].max_abs * 1e3:.3f} mm, max |y| = {m['y_m'].max_abs * 1e3:.3f} mm, "
              f"IAE x = {m['x_m'].iae * 1e3:.3f} mm s, IAE y = {m['y_m'].iae * 1e3:.3f} mm s")
        for name, rq in run.metrics.ride.items():
            print(f"  {name}: A95 p-p = {rq.a95_peak_to_peak_mg:.2f} mg, "
                  f"max p-p = {rq.max_peak_to_peak_mg:.2f} mg (Wd-weighted)")
        for path in paths:
            print(f"wrote {path}")
        return 0
    if args.command == "static":
        from .analysis.static import static_load_cases
        from .report.static import static_table, write_static
        report = static_load_cases(problem)
        print("\n".join(static_table(report)))
        if args.out:
            for path in write_static(report, args.out):
                print(f"wrote {path}")
        return 0
    if args.command == "reproduce":
        from .report.reproduce import write_reproduction
        from .studies.reproduce import reproduce_study
        report, paths = write_reproduction(reproduce_study(problem), args.out)
        t2 = report.table2
        print(f"Table 2 on our model (pulse at shoe 1, {report.force_limit_N:g} N limit): "
              f"x max {t2.quantity('x').max_change_pct:+.1f} %, IAE "
              f"{t2.quantity('x').iae_change_pct:+.1f} %; y max "
              f"{t2.quantity('y').max_change_pct:+.1f} %, IAE {t2.quantity('y').iae_change_pct:+.1f} %")
        agree = sum(t.agrees for t in report.trends)
        print(f"paper's sweep statements: {agree} of {len(report.trends)} agree (see REPORT.md)")
        print(f"wrote {len(paths)} files to {args.out} in {report.wall_time_s:.1f} s")
        return 0
    if args.command == "design":
        from .design.job import run_design
        from .report.design import write_design
        report = run_design(problem, include_active=not args.passive_only, pareto=args.pareto,
                            progress=lambda m: print(f"elevdesign design: {m}", file=sys.stderr,
                                                     flush=True), workers=args.workers)
        paths = write_design(report, args.out)
        rob = report.outcomes["robust_passive"]
        print("robust passive shoe: " + ", ".join(f"{k} = {rob.values[k]:.4g}" for k in
                                                  ("ke_x", "ke_y", "ce_x", "ce_y")))
        for key, o in report.outcomes.items():
            print(f"  {key}: verified worst objective {o.worst.objective:.4f} at "
                  f"{o.worst.load_kg:.0f} kg")
        for path in paths:
            print(f"wrote {path}")
        if not report.all_converged:
            print("elevdesign: error: IPOPT did not converge for at least one design "
                  "(see the Solver section of SPEC.md); the best verified points were written",
                  file=sys.stderr)
            return 1
        return 0
    if args.command == "compare":
        from .report.compare import write_comparison
        from .studies.compare import run_comparison
        keys = None if args.controllers is None else \
            [k.strip() for k in args.controllers.split(",") if k.strip()]
        bad = [k for k in keys or () if k not in COMPARED_CONTROLLERS]
        if bad:
            raise ModelError(f"--controllers: unknown {', '.join(bad)}; choose from "
                             f"{', '.join(COMPARED_CONTROLLERS)}")
        report = run_comparison(problem, keys, progress=lambda m: print(f"  {m}", flush=True))
        paths = write_comparison(report, args.out)
        for c in report.checks:
            print(f"{'PASS' if c.passed else 'FAIL'}  {c.statement}: {c.detail}")
        for path in paths:
            print(f"wrote {path}")
        return 0
    if args.command == "certify":
        from .certify.job import run_certify
        from .report.certificate import write_certificate
        report = run_certify(problem, args.controller, args.output, args.solver, args.lyapunov,
                             ke_tolerance=args.ke_tolerance, ce_tolerance=args.ce_tolerance)
        for key, c in report.certificates.items():
            bound = f", bound {c.bound:.5g}" if c.certified and c.kind != "stability" else ""
            print(f"{key}: {c.outcome.upper().replace('_', ' ')}{bound} ({c.status})")
        for key in ("hinf", "h2"):
            t = report.truth(key)
            if t["holds"] is not None:
                print(f"  truth check {key}: worst true {t['worst_true']:.5g} at "
                      f"{t['at_load_kg']:.0f} kg, bound holds: {t['holds']}, tightness "
                      f"{t['tightness']:.4f}")
        if report.synthesis:
            s = report.synthesis
            print(f"robust gain: true worst H-infinity {s['robust_true_worst_hinf']:.5g} vs "
                  f"PD {s['pd_true_worst_hinf']:.5g} ({s['change_vs_pd_pct']:+.2f} %)")
        if args.out:
            for path in write_certificate(report, args.out):
                print(f"wrote {path}")
        failed = any(c.outcome == "solver_failure" for c in report.certificates.values())
        return 1 if failed and not report.certificates["hinf"].certified else 0
    raise AssertionError(args.command)  # pragma: no cover - argparse restricts commands


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return _run(args)
    except (ProblemError, ModelError) as exc:
        print(f"elevdesign: error: {exc}", file=sys.stderr)
        return 2
    except ElevdesignError as exc:
        print(f"elevdesign: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"elevdesign: error: cannot write output: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
