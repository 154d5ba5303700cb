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
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..errors import ModelError
from ..problem.choices import DEFAULT_LOAD_INTERVALS, DEFAULT_TAYLOR_DEGREE
from ..resources import available_memory_bytes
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
           "DEFAULT_TAYLOR_DEGREE", "INTERVAL_KINDS", "MEMORY_PER_NONZERO_B"]

#: the kinds certified interval by interval
INTERVAL_KINDS = ("hinf", "h2")
#: bytes of memory per nonzero of an interval SDP's constraint matrix (CVXPY's compilation
#: and Clarabel's factorisation), measured on the bundled car: 15.2 (x block, 8 LMIs, 3.4
#: GB) and 14.6 (y block, 18 LMIs, 10 GB) -- with a margin
MEMORY_PER_NONZERO_B = 16 * 8
#: share of the available memory the interval SDPs may plan to use together
MEMORY_SHARE = 0.85
#: seconds between the progress lines of a running interval SDP
HEARTBEAT_S = 60.0
#: the whole-loop check's split of a block's remainder into its own columns and the rest
_TAU = 1e-3


def interval_sdp_memory_bytes(states: int, rails: int, degree: int) -> float:
    """Estimated peak memory of one interval SDP (:data:`MEMORY_PER_NONZERO_B` per nonzero
    of its dense constraint matrix: ``2 q + 2`` Bernstein matrices of ``states + rails``
    rows, each depending on all ``states (states + 1)`` entries of the two ``P``), bytes.

    Parameters
    ----------
    states, rails : int
        The block's ``chi`` states and rail inputs.
    degree : int
        The Taylor polynomial's degree.
    """
    rows = states + rails
    return float(MEMORY_PER_NONZERO_B * (2 * degree + 2) * states * (states + 1)
                 * rows * (rows + 1) / 2)


def _job(args: tuple[str, SampledSystem, float, float, int, Any]) -> IntervalCertificate:
    """One interval's SDP; with ``progress``, a line every :data:`HEARTBEAT_S` while
    Clarabel runs (it reports nothing itself through CVXPY)."""
    kind, block, lo, hi, degree, progress = args
    if progress is None:
        return interval_certificate(block, lo, hi, kind, degree)
    label = (f"interval certificate: {kind} SDP on {_Hybrid(block, 'hinf').nchi} states, load "
             f"interval [{lo:.3g}, {hi:.3g}]")
    stop = threading.Event()
    t0 = time.perf_counter()

    def beat() -> None:
        while not stop.wait(HEARTBEAT_S):
            progress(f"{label}: Clarabel running, {time.perf_counter() - t0:.0f} s")
    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    try:
        return interval_certificate(block, lo, hi, kind, degree)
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
    # (the coupling's only): (1 + tau) on the own part, (1 + 1/tau) on the rest
    penalty = np.zeros(ncol)
    for b, ((chi, _ws), part) in enumerate(zip(rows, parts, strict=True)):
        lam = part.details["young_lambda"]
        pbar = max(float(np.linalg.eigvalsh(P[np.ix_(chi, chi)])[-1]) for P in Ps)
        own, rest = tm.group_remainders[2 * b], tm.group_remainders[2 * b + 1]
        weight = (1.0 + 1.0 / lam) * pbar
        penalty[mine[b]] += weight * (1.0 + _TAU) * own ** 2
        penalty[others[b]] += weight * (1.0 + 1.0 / _TAU) * rest ** 2
    level = max(p.bound for p in parts) ** 2 if kind == "hinf" else W
    return _proven(tm, kind, Ps, level, 0.0, (weighted, penalty))


def law_envelope_certificates(sys: SampledSystem, kinds: Sequence[str] = INTERVAL_KINDS,
                              intervals: int = DEFAULT_LOAD_INTERVALS,
                              degree: int = DEFAULT_TAYLOR_DEGREE, workers: int = 1,
                              progress: Callable[[str], None] | None = None
                              ) -> dict[str, Certificate]:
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

    Returns
    -------
    dict of str to Certificate
        ``details["intervals"]``: each interval's ``lo``, ``hi`` (load fractions),
        ``bound``, the blocks' bounds, remainders, statuses and times.
    """
    if sys.law is None:
        raise ModelError("the interval certificates are for a dynamic law's loop")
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
        return {kind: Certificate(kind, "not_certified", None, "clarabel", why, 0.0, 0.0,
                                  what_to_try="a stabilising law: no bound exists")
                for kind in kinds}
    block_idx, dropped = _split_indices(sys)
    blocks = [_subsystem(sys, b) for b in block_idx] if len(block_idx) > 1 else [sys]
    edges = np.linspace(0.0, 1.0, int(intervals) + 1)
    pieces = list(itertools.pairwise(edges.tolist()))
    keys = [(kind, bi, j) for kind in kinds for bi in range(len(blocks))
            for j in range(len(pieces))]
    sizes = [(h.nchi, h.w_new) for h in (_Hybrid(b, "hinf") for b in blocks)]
    need = max(interval_sdp_memory_bytes(n, m, int(degree)) for n, m in sizes)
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
    beats = progress if progress is not None and (workers <= 1 or _picklable(progress)) \
        else None
    jobs = [(kind, blocks[bi], *pieces[j], int(degree), beats) for kind, bi, j in keys]
    # the largest SDPs first, so that two workers end together
    order = sorted(range(len(jobs)), key=lambda i: -sizes[keys[i][1]][0])
    say(f"interval certificate: {len(jobs)} SDPs ({len(kinds)} kind(s) x {len(blocks)} "
        f"block(s) x {len(pieces)} load interval(s), Taylor degree {degree}) on "
        f"{max(1, int(workers))} worker(s), minutes each")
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
                kind, "solver_failure", None, "clarabel",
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
            out[kind] = Certificate(kind, "certified", float(max(bounds)), "clarabel",
                                    "every load interval certified", solve_time, 0.0,
                                    check_max_eigenvalue=float(worst), details=details)
    return out
