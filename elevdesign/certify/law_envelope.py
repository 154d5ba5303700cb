"""A dynamic law's H-infinity and H2 certificates over the whole load envelope, interval by
interval (:mod:`.law_intervals`), as the :class:`~.lmi.Certificate` the certify job reports.

The envelope ``[0, 1]`` is cut into equal load intervals; on each, every decoupled block of
the loop (the car's x and y families, :func:`.sampled.split_sampled`) gets its own SDP, on a
worker process of its own (``workers > 1``). An interval's bound is the blocks' largest
(H-infinity) or the root of their sum of squares (H2); the envelope's is the intervals'
largest. Where the law's round-off couples the blocks (entries below
:data:`.sampled.LAW_COUPLING_DUST` of their scale are not split on), the blocks' matrices
are checked on the *whole* loop, interval by interval: the block-diagonal Lyapunov matrices
in the whole loop's Bernstein conditions, with the whole loop's own Taylor model (the
coupling in it), and the bound is the smallest level that check proves.
"""

from __future__ import annotations

import itertools
import os
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..errors import ModelError
from ..problem.choices import DEFAULT_LOAD_INTERVALS, DEFAULT_TAYLOR_DEGREE
from ..resources import available_memory_bytes
from .interval_sdp import INTERVAL_SOLVERS, interval_sdp_shape
from .law_intervals import IntervalCertificate, _proven, interval_certificate, loop_taylor_model
from .lmi import Certificate
from .sampled import (
    SampledSystem,
    _Hybrid,
    _picklable,
    _split_indices,
    _subsystem,
    _unstable_at,
    block_chi,
)

__all__ = ["law_envelope_certificates", "interval_sdp_memory_bytes", "DEFAULT_LOAD_INTERVALS",
           "DEFAULT_TAYLOR_DEGREE", "INTERVAL_KINDS", "MEMORY_PER_ENTRY_B"]

#: the kinds certified interval by interval
INTERVAL_KINDS = ("hinf", "h2")
#: bytes of peak memory per entry of an interval SDP's dense constraint matrix
#: (:func:`.interval_sdp.interval_sdp_shape`), by solver, measured on the bundled car's x
#: block (16 350 x 2 452, Taylor degree 3) and y block (35 480 x 2 864, degree 8): the IPM
#: 37 / 28 B (the matrix, its equilibrated copy and the products: 1.5 / 2.8 GB), Clarabel's
#: factorisation 80 / 91 B (3.2 / 9.3 GB) -- with a margin
MEMORY_PER_ENTRY_B = {"ipm": 40.0, "clarabel": 112.0}
#: share of the available memory the interval SDPs may plan to use together
MEMORY_SHARE = 0.85
#: seconds between the progress lines of a running interval SDP
HEARTBEAT_S = 60.0
#: the whole-loop check's splits of a block's remainder into its own columns and the rest
#: (Young's ``tau``: ``(1 + tau)`` on the own part, ``(1 + 1/tau)`` on the rest), tried in turn
_TAUS = (1e-4, 1e-3, 1e-2, 1e-1, 1.0)


def interval_sdp_memory_bytes(states: int, rails: int, degree: int, kind: str = "hinf",
                              solver: str = "ipm") -> float:
    """Estimated peak memory of one interval SDP: :data:`MEMORY_PER_ENTRY_B` per entry of
    its dense constraint matrix (``2 q + 2`` Bernstein blocks of ``states + rails`` rows,
    each reading all ``states (states + 1)`` entries of the two Lyapunov matrices), bytes.

    Parameters
    ----------
    states, rails : int
        The block's ``chi`` states and rail inputs.
    degree : int
        The Taylor polynomial's degree.
    kind : str
        ``"hinf"`` or ``"h2"``.
    solver : str
        One of :data:`.interval_sdp.INTERVAL_SOLVERS`.
    """
    rows, cols = interval_sdp_shape(states, rails, degree, kind)
    return float(MEMORY_PER_ENTRY_B[solver] * rows * cols)


def _job(args: tuple[str, SampledSystem, float, float, int, str, bool, int, Any]
         ) -> IntervalCertificate:
    """One interval's SDP; with ``progress``, a line every :data:`HEARTBEAT_S` while it
    runs (the IPM's step, or Clarabel's time: it reports nothing through its interface)."""
    kind, block, lo, hi, degree, solver, fallback, threads, progress = args
    if progress is None:
        return interval_certificate(block, lo, hi, kind, degree, solver=solver,
                                    fallback=fallback, threads=threads)
    label = (f"interval certificate: {kind} SDP on {_Hybrid(block, 'hinf').nchi} states, load "
             f"interval [{lo:.3g}, {hi:.3g}]")
    stop = threading.Event()
    t0 = time.perf_counter()
    state = {"step": 0}

    def on_step(step: int, *_residuals: float) -> None:
        state["step"] = step

    def beat() -> None:
        while not stop.wait(HEARTBEAT_S):
            where = f"IPM step {state['step']}" if solver == "ipm" and state["step"] else \
                "running"
            progress(f"{label}: {where}, {time.perf_counter() - t0:.0f} s")
    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    try:
        return interval_certificate(block, lo, hi, kind, degree, solver=solver,
                                    fallback=fallback, threads=threads, on_step=on_step)
    finally:
        stop.set()


def _whole_check(sys: SampledSystem, kind: str, blocks: list[tuple],
                 parts: list[IntervalCertificate], degree: int) -> tuple[float, float]:
    """``(bound, largest eigenvalue at it)`` of the blocks' matrices on the whole loop over
    one interval (inf where they prove nothing): the block-diagonal Lyapunov matrices, each
    block's Young split (``lam_b``, its own) with the whole loop's remainder on that block's
    rows."""
    h = _Hybrid(sys, "hinf")
    lo, hi = parts[0].lo, parts[0].hi
    scale = np.ones(h.nchi)
    Ps = [np.zeros((h.nchi, h.nchi)), np.zeros((h.nchi, h.nchi))]
    weighted = [np.zeros((h.nchi, h.nchi)), np.zeros((h.nchi, h.nchi))]
    W = np.zeros((h.w_new, h.w_new))
    rows = []
    for block, part in zip(blocks, parts, strict=True):
        chi, ws = block_chi(h, block), np.asarray(block[2], int)
        rows.append((chi, ws))
        scale[chi] = part.matrices["scale"]
        lam = part.details["young_lambda"]
        for end in (0, 1):
            Ps[end][np.ix_(chi, chi)] = part.matrices["P"][end]
            weighted[end][np.ix_(chi, chi)] = (1.0 + lam) * part.matrices["P"][end]
        if kind == "h2":
            W[np.ix_(ws, ws)] = part.matrices["level"]
    ncol = h.nchi + h.w_new
    mine = [np.concatenate([chi, h.nchi + ws]) if h.w_new else chi for chi, ws in rows]
    others = [np.setdiff1d(np.arange(ncol), cols) for cols in mine]
    subs = [(chi, c) for (chi, _ws), cols, rest in zip(rows, mine, others, strict=True)
            for c in (cols, rest)]
    tm = loop_taylor_model(sys, lo, hi, degree, scale=scale, sub_blocks=subs)
    if min(float(np.linalg.eigvalsh(P)[0]) for P in Ps) <= 0:
        return float("inf"), float("inf")
    # R' P R = sum_b R_b' P_b R_b (R_b: block b's rows), and R_b = own columns + the others
    # (the coupling's only): (1 + tau) on the own part, (1 + 1/tau) on the rest -- any tau > 0
    # holds, so the check takes the best of a few
    weights, owns, rests = [], [], []
    for b, ((chi, _ws), part) in enumerate(zip(rows, parts, strict=True)):
        lam = part.details["young_lambda"]
        pbar = max(float(np.linalg.eigvalsh(P[np.ix_(chi, chi)])[-1]) for P in Ps)
        weights.append((1.0 + 1.0 / lam) * pbar)
        owns.append(tm.group_remainders[2 * b])
        rests.append(tm.group_remainders[2 * b + 1])
    level = max(p.bound for p in parts) ** 2 if kind == "hinf" else W
    best = (float("inf"), float("inf"))
    for tau in _TAUS:
        penalty = np.zeros(ncol)
        for b in range(len(rows)):
            penalty[mine[b]] += weights[b] * (1.0 + tau) * owns[b] ** 2
            penalty[others[b]] += weights[b] * (1.0 + 1.0 / tau) * rests[b] ** 2
        found = _proven(tm, kind, Ps, level, 0.0, (weighted, penalty))
        if found[0] < best[0] or (not np.isfinite(best[0]) and found[1] < best[1]):
            best = found
    return best


def law_envelope_certificates(sys: SampledSystem, kinds: Sequence[str] = INTERVAL_KINDS,
                              intervals: int = DEFAULT_LOAD_INTERVALS,
                              degree: int = DEFAULT_TAYLOR_DEGREE, workers: int = 1,
                              progress: Callable[[str], None] | None = None,
                              solver: str = "ipm") -> dict[str, Certificate]:
    """H-infinity and H2 certificates of a dynamic law's discrete loop over the whole load
    envelope, interval by interval (module docstring).

    Parameters
    ----------
    sys : SampledSystem
        The loop of a dynamic law (scaled), unsplit.
    kinds : sequence of str
        Any of :data:`INTERVAL_KINDS`.
    intervals : int
        Equal load intervals of the envelope (>= 1).
    degree : int
        The Taylor polynomial's degree on each (>= 1; the remainder falls like the
        interval's half-width to the power ``degree + 1``).
    workers : int
        Processes for the SDPs (1: all here).
    progress : callable, optional
        Called with a short message as each SDP finishes and every :data:`HEARTBEAT_S`
        while one runs (from worker processes only if ``progress`` can be pickled).
    solver : str
        ``"ipm"`` (the dense normal-equations IPM, Clarabel on the same data where its point
        proves nothing and Clarabel's memory fits) or ``"clarabel"``.

    Returns
    -------
    dict of str to Certificate
        ``details["intervals"]``: each interval's ``lo``, ``hi`` (load fractions),
        ``bound``, the blocks' bounds, remainders, statuses and times.
    """
    if sys.law is None:
        raise ModelError("the interval certificates are for a dynamic law's loop")
    if solver not in INTERVAL_SOLVERS:
        raise ModelError(f"solver {solver!r} for the interval certificates: choose one of "
                         f"{', '.join(INTERVAL_SOLVERS)}")
    bad = sorted(set(kinds) - set(INTERVAL_KINDS))
    if bad or int(intervals) < 1 or int(degree) < 1:
        raise ModelError(f"kinds {list(kinds)!r}, {intervals!r} intervals, degree {degree!r}: "
                         f"kinds among {', '.join(INTERVAL_KINDS)}, at least 1 interval and "
                         "degree 1")
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    bad = _unstable_at(sys)         # the hybrid certificate's own check (21 loads)
    if bad is not None:
        radius = float(np.abs(np.linalg.eigvals(sys.loop_matrices(bad[0])[0])).max())
        why = (f"unstable: the discrete loop's spectral radius is {radius:.6g} at load "
               f"fraction {bad[0]:.3g}")
        return {kind: Certificate(kind, "not_certified", None, solver, why, 0.0, 0.0,
                                  what_to_try="a stabilising law: no bound exists")
                for kind in kinds}
    block_idx, dropped = _split_indices(sys)
    blocks = [_subsystem(sys, b) for b in block_idx] if len(block_idx) > 1 else [sys]
    edges = np.linspace(0.0, 1.0, int(intervals) + 1)
    pieces = list(itertools.pairwise(edges.tolist()))
    keys = [(kind, bi, j) for kind in kinds for bi in range(len(blocks))
            for j in range(len(pieces))]
    sizes = [(h.nchi, h.w_new) for h in (_Hybrid(b, "hinf") for b in blocks)]
    def memory(name: str) -> float:
        return max(interval_sdp_memory_bytes(n, m, int(degree), kind, name)
                   for n, m in sizes for kind in kinds)
    need = memory(solver)
    room = MEMORY_SHARE * available_memory_bytes()
    if need > room:
        raise ModelError(f"the interval certificate's largest SDP needs about {need / 2**30:.1f} "
                         f"GiB (Taylor degree {degree}), more than the {room / 2**30:.1f} GiB "
                         "this machine has free for it: lower --taylor-degree and raise "
                         "--load-intervals (the remainder falls with the interval's width too)")
    if int(workers) > 1 and 2 * need > room:
        say(f"interval certificate: one SDP at a time -- two would need about "
            f"{2 * need / 2**30:.1f} GiB, {room / 2**30:.1f} GiB are free")
        workers = 1
    # the IPM's fallback, Clarabel, only where its memory fits beside the other worker's
    fallback = solver == "ipm" and memory("clarabel") + (
        need if int(workers) > 1 else 0.0) <= room
    if solver == "ipm" and not fallback:
        say("interval certificate: no Clarabel fallback for the IPM -- it would need about "
            f"{memory('clarabel') / 2**30:.1f} GiB")
    threads = max(1, (os.cpu_count() or 1) // max(1, int(workers)))
    beats = progress if progress is not None and (workers <= 1 or _picklable(progress)) \
        else None
    jobs = [(kind, blocks[bi], *pieces[j], int(degree), solver, fallback, threads, beats)
            for kind, bi, j in keys]
    # the largest SDPs first, so that two workers end together
    order = sorted(range(len(jobs)), key=lambda i: -sizes[keys[i][1]][0])
    say(f"interval certificate: {len(jobs)} SDPs ({len(kinds)} kind(s) x {len(blocks)} "
        f"block(s) x {len(pieces)} load interval(s), Taylor degree {degree}) on "
        f"{max(1, int(workers))} worker(s), {solver}, minutes each")
    from ..process_pool import map_in_pool

    solved = map_in_pool(_job, [jobs[i] for i in order], workers,
                         lambda k, n: say(f"interval certificate: {k} of {n} SDPs solved"))
    results = [c for _i, c in sorted(zip(order, solved, strict=True), key=lambda t: t[0])]
    out = {}
    for kind in kinds:
        rows, bounds, failed = [], [], []
        for j, (lo, hi) in enumerate(pieces):
            parts = [results[keys.index((kind, bi, j))] for bi in range(len(blocks))]
            if all(p.certified for p in parts):
                bound = max(p.bound for p in parts) if kind == "hinf" else \
                    float(np.sqrt(sum(p.bound ** 2 for p in parts)))
            else:
                bound = float("inf")
                failed.append(j)
            row: dict[str, Any] = {
                "lo": lo, "hi": hi, "bound": bound, "block_bounds": [p.bound for p in parts],
                "remainders": [p.remainder for p in parts],
                "statuses": [p.status for p in parts],
                "check_max_eigenvalues": [p.details.get("check_max_eigenvalue")
                                          for p in parts],
                "solve_times_s": [p.solve_time_s for p in parts]}
            if dropped and np.isfinite(bound):
                whole, worst = _whole_check(sys, kind, block_idx, parts, int(degree))
                row["whole_loop_check"] = {"bound": whole, "max_eigenvalue": worst,
                                           "blocks_bound": bound}
                bound = max(bound, whole)
                row["bound"] = bound
                if not np.isfinite(whole):
                    failed.append(j)
            rows.append(row)
            bounds.append(bound)
        details = {"method": "discrete loop, Taylor model in the load with a certified "
                             "remainder, a Lyapunov matrix affine in the load per interval",
                   "intervals": rows, "taylor_degree": int(degree), "blocks": len(blocks),
                   "law_coupling_dropped_relative": dropped,
                   "wall_time_s": time.perf_counter() - t0}
        checks = [row["whole_loop_check"] for row in rows if "whole_loop_check" in row]
        if checks:
            details["whole_loop_check"] = {
                "max_eigenvalue": max(c["max_eigenvalue"] for c in checks),
                "law_coupling_dropped_relative": dropped,
                "blocks_bound": max(c["blocks_bound"] for c in checks)}
        solve_time = float(sum(r for row in rows for r in row["solve_times_s"]))
        if failed:
            j = failed[0]
            out[kind] = Certificate(
                kind, "solver_failure", None, solver,
                f"load interval [{pieces[j][0]:.3g}, {pieces[j][1]:.3g}]: "
                + "; ".join(rows[j]["statuses"]) + (
                    "; the blocks' matrices fail on the whole loop"
                    if "whole_loop_check" in rows[j] else ""),
                solve_time, 0.0, what_to_try="more load intervals or a higher Taylor degree "
                                             "(--load-intervals, --taylor-degree)",
                details=details)
        else:
            worst = max([e for row in rows for e in row["check_max_eigenvalues"]]
                        + [c["max_eigenvalue"] for c in checks])
            used = " + ".join(dict.fromkeys(
                results[i].details.get("solver", solver) for i, key in enumerate(keys)
                if key[0] == kind))
            out[kind] = Certificate(kind, "certified", float(max(bounds)), used,
                                    "every load interval certified", solve_time, 0.0,
                                    check_max_eigenvalue=float(worst), details=details)
    return out
