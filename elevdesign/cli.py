"""The ``elevdesign`` command: a thin skin over :mod:`elevdesign.studies.single_runs`.

Exit status: 0 success; 2 bad input (problem file, ``--set``, arguments, ``--out``);
1 a computation failed (e.g. a solver) or an output could not be written; 3 an unexpected
internal error (one line; ``--debug`` shows the traceback); 130 / 143 stopped by SIGINT
(Ctrl-C) / SIGTERM. Every ``--out`` folder is checked before any work and written whole or
not at all, with a ``run.json`` manifest (:mod:`elevdesign.run_output`).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from .errors import ElevdesignError, Interrupted, ModelError, ProblemError
from .interrupts import clear_stop, request_stop
from .problem.bundled import bundled_problem_path
from .problem.choices import (
    CERTIFIED_CONTROLLERS,
    CERTIFIED_OUTPUTS,
    COMPARED_CONTROLLERS,
    DEFAULT_LOAD_INTERVALS,
    DEFAULT_TAYLOR_DEGREE,
    LMI_SOLVERS,
    MONTECARLO_CONTROLLERS,
    OPT_IN_CONTROLLERS,
)
from .problem.loader import load_problem
from .problem.specs import OVERLOAD_FACTOR, Problem
from .run_output import OutputDirError, StagedOutput

__all__ = ["main", "build_parser"]


def _add_problem_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("problem", help="problem file (TOML), e.g. problems/paper.toml")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show the traceback of an unexpected error")
    p.add_argument("--quiet", action="store_true", default=argparse.SUPPRESS,
                   help="no progress lines on stderr")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                   help="override a field of the problem file, e.g. --set shoes.ke_x=5e4 "
                        "(repeatable; dotted path = TOML path)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``elevdesign`` command."""
    parser = argparse.ArgumentParser(
        prog="elevdesign",
        description="Horizontal vibration of high-speed elevator cars: model, simulate, design.")
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an unexpected error")
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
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
    sim.add_argument("--outputs", default=None, metavar="NAMES",
                     help="comma-separated signals of timeseries.csv (default: every input and "
                          "output; needed when that file would exceed "
                          f"{MAX_DEFAULT_CSV_CELLS:.0e} values)")
    sim.add_argument("--max-memory", type=float, default=None, metavar="GIB",
                     help="memory the simulation may plan to use, GiB (default: half of the "
                          "memory available)")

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
                         k for k in COMPARED_CONTROLLERS if not k.startswith("clairvoyant"))
                     + " (default: all but " + ", ".join(OPT_IN_CONTROLLERS) + ")")

    pla = sub.add_parser("placement", help="actuator placement and count: comfort MPC and "
                                           "comfort bound by shoe set and force limit on the "
                                           "ride protocol: REPORT.md, placement.csv/json, "
                                           "placement_a95.png")
    _add_problem_args(pla)
    pla.add_argument("--out", required=True, metavar="DIR", help="output folder")
    pla.add_argument("--workers", type=int, choices=(1, 2), default=2,
                     help="processes (default 2; 1 runs everything here: same numbers)")

    cer = sub.add_parser("certify", help="LMI certificates over the load envelope, checked "
                                         "against python-control: certificate.json + "
                                         "CERTIFICATE.md")
    _add_problem_args(cer)
    cer.add_argument("--controller", required=True,
                     choices=CERTIFIED_CONTROLLERS,
                     help="linear controller to certify (robust: synthesise the robust gain; "
                          "lqg_comfort, mpc_comfort: the comfort LQG and the comfort MPC's "
                          "unconstrained law on the car's sensors, sampled loop only; their "
                          "H-infinity / H2 are certified load interval by load interval: about "
                          "an hour and 20 GB each on the bundled car, docs/CERTIFICATES.md)")
    cer.add_argument("--output", default="displacement", choices=CERTIFIED_OUTPUTS,
                     help="performance channel from the rails (default displacement; "
                          "comfort: the Wd-weighted floor acceleration, the A95 signals)")
    cer.add_argument("--certificates", default="stability,hinf,h2", metavar="KINDS",
                     help="comma-separated certificates to solve among stability, hinf, h2 "
                          "(hinf always, except for lqg_comfort / mpc_comfort, which may ask "
                          "for any, e.g. stability alone in minutes; default all three). "
                          "The others are reported as not "
                          "requested and do not count in the exit status (e.g. leave out h2 "
                          "on the acceleration and comfort channels, where it fails with "
                          "gravity)")
    cer.add_argument("--solver", default="ipm", choices=LMI_SOLVERS,
                     help="SDP solver: ipm (built-in, Clarabel where it cannot decide; default), "
                          "clarabel or scs (lqg_comfort / mpc_comfort's H-infinity and H2 "
                          "interval SDPs: ipm or clarabel)")
    cer.add_argument("--lyapunov", default="affine", choices=("affine", "common"),
                     help="Lyapunov matrix affine in the load (default) or common")
    cer.add_argument("--ke-tolerance", type=float, default=0.0, metavar="FRACTION",
                     help="relative tolerance of every shoe spring, e.g. 0.1 (default 0)")
    cer.add_argument("--ce-tolerance", type=float, default=0.0, metavar="FRACTION",
                     help="relative tolerance of every shoe damper, e.g. 0.1 (default 0)")
    cer.add_argument("--loop", default=None, choices=("sampled", "continuous"),
                     help="sampled: the loop as simulated (hold, lag, the sensors' delay; "
                          "displacement and comfort channels; the default for "
                          "displacement); continuous: the continuous-time idealisation "
                          "(every channel; the default for acceleration and comfort)")
    cer.add_argument("--clock-pieces", type=int, default=1, metavar="N",
                     help="sampled loop: pieces of the clock-dependent Lyapunov matrix per "
                          "sample (default 1; more can only tighten, and take longer)")
    cer.add_argument("--workers", type=int, choices=(1, 2), default=2,
                     help="processes for the sampled certificate's SDPs (default 2; 1: same "
                          "numbers)")
    cer.add_argument("--load-intervals", type=int, default=DEFAULT_LOAD_INTERVALS, metavar="N",
                     help="lqg_comfort / mpc_comfort: equal load intervals of their H-infinity "
                          f"/ H2 certificates (default {DEFAULT_LOAD_INTERVALS}; each interval "
                          "gets its own bound)")
    cer.add_argument("--taylor-degree", type=int, default=DEFAULT_TAYLOR_DEGREE, metavar="Q",
                     help="lqg_comfort / mpc_comfort: the degree of the loop's Taylor model in "
                          f"the load on each interval (default {DEFAULT_TAYLOR_DEGREE}; 1-20; "
                          "higher: a smaller remainder, larger SDPs)")
    cer.add_argument("--saturated", action="store_true",
                     help="also certify the loop with the force command saturated (sampled "
                          "loop): the L2 gain for any rail input (global sector), and the "
                          "largest rail energy with a bounded gain and with stability at the "
                          "actual force limit (regional); checked against the saturated "
                          "loop in the simulator")
    cer.add_argument("--regional-level-factor", type=float, default=1.2, metavar="F",
                     help="--saturated: the regional certificate's L2 level, times the "
                          "linear loop's bound (default 1.2; > 1)")
    cer.add_argument("--out", default=None, metavar="DIR", help="output folder (default: print only)")

    mc = sub.add_parser("montecarlo", help="fleet Monte Carlo on Dask: A95, stroke and force "
                                           "statistics with confidence intervals, REPORT.md + "
                                           "samples.parquet (resumable)")
    _add_problem_args(mc)
    mc.add_argument("--out", required=True, metavar="DIR",
                    help="study folder (chunks written as they finish; --resume continues)")
    mc.add_argument("--samples", type=int, default=None, metavar="N",
                    help="number of samples (default: montecarlo.samples)")
    mc.add_argument("--controller", default="passive", choices=MONTECARLO_CONTROLLERS,
                    help="the car as simulated (default passive)")
    mc.add_argument("--seed", type=int, default=None, metavar="S",
                    help="study seed (default: montecarlo.seed)")
    engine = mc.add_mutually_exclusive_group()
    engine.add_argument("--workers", type=int, default=2, metavar="W",
                        help="worker processes of the embedded Dask LocalCluster (default 2; "
                             "0: this process, no Dask)")
    engine.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="join an existing Dask cluster, e.g. tcp://10.0.0.5:8786")
    mc.add_argument("--resume", action="store_true",
                    help="continue the study in --out, skipping its finished chunks")
    mc.add_argument("--max-time", type=float, default=None, metavar="SECONDS",
                    help="refuse (exit 2, before any work) a study whose run-time estimate "
                         "exceeds this")
    page = sub.add_parser("html", help="(re)write report.html of an output folder (every job "
                                       "writes it; this renders it again, e.g. after a "
                                       "library call)")
    page.add_argument("folder", metavar="DIR", help="an elevdesign output folder")
    return parser


#: ``simulate`` writes every signal to timeseries.csv up to this many values (~300 MB)
MAX_DEFAULT_CSV_CELLS = 2e7


def _csv_columns(problem: Problem, args: argparse.Namespace) -> list[str] | None:
    """The CSV's columns (None: all), checked before the run: names known, size bounded."""
    from .model.car_model import BODY_INPUTS, OUTPUT_NAMES, RAIL_INPUTS

    known = list(RAIL_INPUTS) + list(BODY_INPUTS) + list(OUTPUT_NAMES)
    steps = problem.simulation.n_steps + 1
    if args.outputs is None:
        cells = steps * (len(known) - len(BODY_INPUTS) + 1)
        if cells > MAX_DEFAULT_CSV_CELLS:
            raise ModelError(f"timeseries.csv would hold {cells:.2g} values (~{cells * 16 / 1e9:.1f} "
                             f"GB) of {len(known)} signals x {steps} steps; choose the signals "
                             "with --outputs, e.g. --outputs x_m,y_m,acc_floor_x_m_s2, or "
                             "shorten simulation.duration_s")
        return None
    names = [n.strip() for n in args.outputs.split(",") if n.strip()]
    bad = [n for n in names if n not in known]
    if bad or not names:
        raise ModelError(f"--outputs: unknown {', '.join(bad) or '(none given)'}; choose from "
                         f"{', '.join(known)}")
    return names


def _check_quasi_static_columns(problem: Problem, columns: list[str] | None,
                                load_kg: float | None) -> None:
    """Refuse, before the run, CSV columns that quasi-static rollers on damped tyres do not
    define (the plant builder names them and why)."""
    if columns is None or problem.shoes.roller_model == "inertial":
        return
    from .model.car_model import OUTPUT_NAMES
    from .model.plant import build_plant

    build_plant(problem, load_kg, outputs=[c for c in columns if c in OUTPUT_NAMES],
                quasi_static_ok=True)


class _StderrLines:
    """Progress lines on stderr, ``elevdesign <command>: ...`` (picklable: worker processes
    report through it too)."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __call__(self, msg: str) -> None:
        print(f"elevdesign {self.command}: {msg}", file=sys.stderr, flush=True)


def _silent(_msg: str) -> None:
    """No progress (``--quiet``)."""


def _progress(args: argparse.Namespace) -> Callable[[str], None]:
    """Progress lines on stderr (``elevdesign <command>: ...``), or none with ``--quiet``."""
    if getattr(args, "quiet", False):
        return _silent
    return _StderrLines(args.command)


def _progress_bar(args: argparse.Namespace) -> Callable[[int, int, str], None]:
    """Progress of a long job on stderr: a bar with rate and ETA on a terminal (tqdm), plain
    lines (at most every 5 s, and at the end) otherwise, nothing with ``--quiet``."""
    if getattr(args, "quiet", False):
        return lambda _d, _t, _m: None
    prefix = f"elevdesign {args.command}"
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar: dict[str, tqdm] = {}

        def show(done: int, total: int, message: str) -> None:
            if "bar" not in bar:
                bar["bar"] = tqdm(total=total, initial=done, unit="sample", desc=prefix,
                                  file=sys.stderr, dynamic_ncols=True)
            if message:
                bar["bar"].write(f"{prefix}: {message}", file=sys.stderr)
            bar["bar"].update(done - bar["bar"].n)
            if done >= total:
                bar["bar"].close()
        return show
    state = {"t0": time.monotonic(), "last": -1e9, "start": None}

    def log(done: int, total: int, message: str) -> None:
        now = time.monotonic()
        if message:
            print(f"{prefix}: {message}", file=sys.stderr, flush=True)
        if state["start"] is None:
            state["start"] = done
        if now - state["last"] < 5.0 and done < total:
            return
        state["last"] = now
        elapsed = now - state["t0"]
        new = done - state["start"]
        rate = new / elapsed if elapsed > 0 and new > 0 else 0.0
        eta = f", ETA {(total - done) / rate:.0f} s" if rate > 0 and done < total else ""
        print(f"{prefix}: {done}/{total} samples ({done / total:.0%}), {rate:.1f} samples/s"
              f"{eta}", file=sys.stderr, flush=True)
    return log


def _run_montecarlo(args: argparse.Namespace, argv: Sequence[str], problem: Problem) -> int:
    """``elevdesign montecarlo``: the study folder is written chunk by chunk (so that a killed
    run can resume), then its report; ``run.json`` last."""
    from .atomic_io import write_json_atomic
    from .montecarlo.study import montecarlo_study
    from .report.html import HTML_REPORT
    from .report.montecarlo import write_montecarlo
    from .run_output import MANIFEST, manifest_record, utc_now

    if str(args.out).strip() == "" or Path(args.out).is_file():
        raise OutputDirError(f"--out {args.out!r}: give a folder name (not a file, not empty)")
    started, t0 = utc_now(), time.perf_counter()
    report = montecarlo_study(problem, args.out, samples=args.samples, controller=args.controller,
                              seed=args.seed, workers=args.workers, scheduler=args.scheduler,
                              resume=args.resume, progress=_progress_bar(args),
                              command_line=["elevdesign", *argv], max_time_s=args.max_time)
    study = json.loads((Path(args.out) / "study.json").read_text())
    written = write_montecarlo(report, study["population"], args.out)
    files = [str(p.relative_to(Path(args.out))) for p in written] + ["study.json"]
    manifest = manifest_record(["elevdesign", *argv], args.problem, args.overrides, started,
                               time.perf_counter() - t0, [*files, HTML_REPORT])
    if _html_page(Path(args.out), manifest) is None:   # the page first: run.json marks the end
        manifest["files"] = sorted(files)
    write_json_atomic(Path(args.out) / MANIFEST, manifest)
    s = report.summary
    for e in s.exceedances:
        p = e.probability
        print(f"{e.event}: {p.value:.2%} ({p.low:.2%} .. {p.high:.2%}, {s.confidence:.0%} "
              f"Wilson; {e.count} of {e.n})")
    for name in ("a95_x_mg", "a95_y_mg"):
        m = s.metric(name)
        q = m.percentiles["P95"]
        print(f"{name}: mean {m.mean.value:.2f}, P95 {q.value:.2f} ({q.low:.2f} .. {q.high:.2f})")
    print(f"wrote {Path(args.out) / 'REPORT.md'} and {len(written)} more files "
          f"({report.run.computed_chunks} chunks computed, {report.run.resumed_chunks} resumed, "
          f"{report.run.wall_time_s:.1f} s, "
          f"{'in this process' if report.run.engine == 'in-process' else report.run.engine})")
    return 0


def _html_page(folder: Path, manifest: dict) -> Path | None:
    """``report.html`` of a finished folder; a failure to make it costs the page only (the
    job's results are still written), said on stderr."""
    from .report.html import write_html_report

    try:
        return write_html_report(folder, manifest)
    except Exception as exc:            # the results matter more than the page
        print(f"elevdesign: warning: report.html not written ({type(exc).__name__}: {exc}); "
              "the other files are complete; `elevdesign html` on the output folder retries",
              file=sys.stderr)
        return None


def _write(stage: StagedOutput | None, writer: Callable[[Path], Sequence[Path]]) -> None:
    """Write a command's files into its staged folder, swap it in, and list them."""
    if stage is None:
        return
    with stage:
        paths = stage.commit(writer(stage.path), finish=_html_page)
    for path in paths:
        print(f"wrote {path}")


def _run_html(args: argparse.Namespace) -> int:
    """``elevdesign html DIR``: the folder's page, from its markdown, figures and manifest."""
    from .report.html import HtmlReportError, write_html_report

    folder = Path(args.folder)
    if not folder.is_dir():
        print(f"elevdesign: error: html {args.folder}: not a folder; give an elevdesign "
              "output folder", file=sys.stderr)
        return 2
    try:
        path = write_html_report(folder)
    except HtmlReportError as exc:
        print(f"elevdesign: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


def _run(args: argparse.Namespace, argv: Sequence[str]) -> int:
    if args.command == "html":
        return _run_html(args)
    out = getattr(args, "out", None)
    stage = (None if out is None or args.command == "montecarlo" else
             StagedOutput(out, ["elevdesign", *argv], args.problem, args.overrides))
    problem = load_problem(args.problem or bundled_problem_path(), args.overrides)
    if args.command == "montecarlo":
        return _run_montecarlo(args, argv, problem)
    load = getattr(args, "load", None)
    if load is not None and load > problem.load.rated_kg:
        print(f"elevdesign: warning: --load {load:g} kg is above the rated load "
              f"{problem.load.rated_kg:g} kg (an overload case; allowed up to "
              f"{OVERLOAD_FACTOR:g} x)", file=sys.stderr)
    if args.command == "modes":
        from .studies.single_runs import modes_report
        report = modes_report(problem, args.load)
        print(json.dumps(report.to_dict(), indent=2) if args.json else report.to_text())
        return 0
    if args.command == "simulate":
        from .report.scenario import write_scenario_run
        from .studies.single_runs import run_scenario
        columns = _csv_columns(problem, args)
        _check_quasi_static_columns(problem, columns, args.load)
        run = run_scenario(problem, args.scenario, args.load,
                           max_memory_bytes=None if args.max_memory is None
                           else args.max_memory * 2 ** 30)
        m = run.metrics.signals
        print(f"scenario '{run.scenario}' at load {run.load_kg:g} kg: "
              f"max |x| = {m['x_m'].max_abs * 1e3:.3f} mm, max |y| = {m['y_m'].max_abs * 1e3:.3f} mm, "
              f"IAE x = {m['x_m'].iae * 1e3:.3f} mm s, IAE y = {m['y_m'].iae * 1e3:.3f} mm s")
        for name, rq in run.metrics.ride.items():
            print(f"  {name}: A95 p-p = {rq.a95_peak_to_peak_mg:.2f} mg, "
                  f"max p-p = {rq.max_peak_to_peak_mg:.2f} mg (Wd-weighted)")
        for note in run.notes:
            print(f"elevdesign: note: {note}", file=sys.stderr)
        _write(stage, lambda d: write_scenario_run(run, d, columns))
        return 0
    if args.command == "static":
        from .analysis.static import static_load_cases
        from .report.static import static_table, write_static
        report = static_load_cases(problem)
        print("\n".join(static_table(report)))
        _write(stage, lambda d: write_static(report, d))
        return 0
    if args.command == "reproduce":
        from .report.reproduce import write_reproduction
        from .studies.reproduce import reproduce_study
        report = reproduce_study(problem, progress=_progress(args))
        t2 = report.table2
        print(f"Table 2 on our model (pulse at shoe 1, {report.force_limit_N:g} N limit): "
              f"x max {t2.quantity('x').max_change_pct:+.1f} %, IAE "
              f"{t2.quantity('x').iae_change_pct:+.1f} %; y max "
              f"{t2.quantity('y').max_change_pct:+.1f} %, IAE {t2.quantity('y').iae_change_pct:+.1f} %")
        agree = sum(t.agrees for t in report.trends)
        print(f"paper's sweep statements: {agree} of {len(report.trends)} agree (see REPORT.md)")
        _write(stage, lambda d: write_reproduction(report, d)[1])
        print(f"in {report.wall_time_s:.1f} s")
        return 0
    if args.command == "design":
        from .design.job import run_design
        from .report.design import write_design
        report = run_design(problem, include_active=not args.passive_only, pareto=args.pareto,
                            progress=_progress(args), workers=args.workers)
        _write(stage, lambda d: write_design(report, d))
        rob = report.outcomes["robust_passive"]
        print("robust passive shoe: " + ", ".join(f"{k} = {rob.values[k]:.4g}" for k in
                                                  ("ke_x", "ke_y", "ce_x", "ce_y")))
        for key, o in report.outcomes.items():
            print(f"  {key}: verified worst objective {o.worst.objective:.4f} at "
                  f"{o.worst.load_kg:.0f} kg")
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
        report = run_comparison(problem, keys, progress=_progress(args))
        for c in report.checks:
            print(f"{'PASS' if c.passed else 'FAIL'}  {c.statement}: {c.detail}")
        _write(stage, lambda d: write_comparison(report, d))
        return 0
    if args.command == "placement":
        from .report.placement import write_placement
        from .studies.placement import run_placement
        report = run_placement(problem, progress=_progress(args), workers=args.workers)
        for line in report.notes:
            print(f"elevdesign: note: {line}", file=sys.stderr)
        _write(stage, lambda d: write_placement(report, d))
        print(f"placement study in {report.wall_time_s:.0f} s")
        return 0
    if args.command == "certify":
        from .certify.job import run_certify
        from .report.certificate import write_certificate
        if args.clock_pieces < 1:
            raise ModelError(f"--clock-pieces {args.clock_pieces}: must be >= 1")
        report = run_certify(problem, args.controller, args.output, args.solver, args.lyapunov,
                             ke_tolerance=args.ke_tolerance, ce_tolerance=args.ce_tolerance,
                             loop=args.loop, clock_pieces=args.clock_pieces,
                             workers=args.workers, progress=_progress(args),
                             saturated=args.saturated,
                             regional_level_factor=args.regional_level_factor,
                             certificates=tuple(k.strip() for k in args.certificates.split(",")
                                                if k.strip()),
                             load_intervals=args.load_intervals,
                             taylor_degree=args.taylor_degree)
        for key, c in report.certificates.items():
            bound = f", bound {c.bound:.5g}" if c.certified and c.kind not in (
                "stability", "regional_stability") else ""
            if c.certified and "energy_bound_mm2_s" in c.details:
                e = c.details["energy_bound_mm2_s"]
                bound += (f", rail energy up to {e:.4g} mm^2 s" if e < float("inf") else
                          ", every rail energy")
            why = report.contradicted(key)
            print(f"{key}: {report.label(key)}{bound} ({c.status})"
                  + (f": {why}" if why else ""))
        for key in ("hinf", "h2"):
            t = report.truth(key)
            if t["holds"] is not None:
                tight = "--" if t["tightness"] is None else f"{t['tightness']:.4f}"
                print(f"  truth check {key}: worst true {t['worst_true']:.5g} at "
                      f"{t['at_load_kg']:.0f} kg, bound holds: {t['holds']}, tightness {tight}")
        if report.saturated_truth:
            st = report.saturated_truth
            print(f"  saturated loop in the simulator ({len(st['probes'])} probe sinusoids x "
                  f"{len(st['rows']) // len(st['probes'])} amplitudes x "
                  f"{len(st['loads_kg'])} loads, commands up to "
                  f"{max(r['peak_command_N'] for r in st['rows']):.0f} N against "
                  f"{st['force_limit_N']:.0f} N): worst gain "
                  f"{st['worst_gain_mm_per_mm']:.5g} mm/mm")
        if report.regional_truth:
            rt = report.regional_truth
            lost = rt["first_lost"]
            where = (f"first exceeds the level at {lost['energy_multiple']:g} x the certified "
                     f"energy ({rt['probes'][lost['probe']]})") if lost else \
                (f"never exceeds the level up to {rt['not_lost_up_to_multiple']:g} x the "
                 "certified energy")
            print(f"  regional: the linear loop first saturates at "
                  f"{rt['saturation_energy_mm2_s']:.4g} mm^2 s (certified "
                  f"{rt['certified_over_saturation_energy']:.3g} x that); in the simulator the "
                  f"saturated loop {where}")
        if report.synthesis:
            s = report.synthesis
            print(f"robust gain: true worst H-infinity {s['robust_true_worst_hinf']:.5g} vs "
                  f"PD {s['pd_true_worst_hinf']:.5g} ({s['change_vs_pd_pct']:+.2f} %)")
        _write(stage, lambda d: write_certificate(report, d))
        certified, reason = report.verdict()
        if not certified:
            print(f"elevdesign certify: NOT CERTIFIED: {reason}", file=sys.stderr)
            return 1
        return 0
    raise AssertionError(args.command)  # pragma: no cover - argparse restricts commands


@contextmanager
def _stop_signals() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`~elevdesign.errors.Interrupted` while a command runs
    (in the main thread; the previous handlers come back afterwards)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum: int, _frame: object) -> None:
        request_stop(signum)        # for code after a native solver that swallows this
        raise Interrupted(signum)

    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        clear_stop()


def _where(exc: BaseException) -> str:
    """``file:line in function`` of the innermost frame of ``exc``'s traceback."""
    frames = traceback.extract_tb(exc.__traceback__)
    if not frames:
        return "unknown place"
    last = frames[-1]
    return f"{Path(last.filename).name}:{last.lineno} in {last.name}"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        with _stop_signals():
            return _run(args, argv)
    except (Interrupted, KeyboardInterrupt) as exc:
        signum = exc.signum if isinstance(exc, Interrupted) else signal.SIGINT
        name = signal.Signals(signum).name
        if args.command == "montecarlo":
            print(f"elevdesign: stopped by {name}; the study's finished chunks are kept in "
                  f"{args.out} (add --resume to continue it)", file=sys.stderr)
        else:
            print(f"elevdesign: stopped by {name}; no output folder was changed",
                  file=sys.stderr)
        return 128 + int(signum)
    except (ProblemError, ModelError, OutputDirError) as exc:
        print(f"elevdesign: error: {exc}", file=sys.stderr)
        return 2
    except ElevdesignError as exc:
        print(f"elevdesign: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"elevdesign: error: cannot write output: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:
        if getattr(args, "debug", False):
            raise
        print(f"elevdesign: internal error in `{args.command}`: {type(exc).__name__}: "
              f"{str(exc).splitlines()[0] if str(exc) else ''} (at {_where(exc)}); run with "
              "--debug for the traceback, and please report it", file=sys.stderr)
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
