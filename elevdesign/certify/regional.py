"""Regional certificate of the saturated sampled loop: the largest rail energy it covers.

The global sector condition of :mod:`.sampled` (``kind="saturated"``) lets the dead zone
``psi = K x - sat(K x)`` be anything between 0 and ``K x``: it must hold for the loop with
the motor switched off, and fails for a law whose loop is not stable without it (the paper's
PD: its compensation is positive feedback of the spring). The *generalised* sector
condition (Gomes da Silva and Tarbouriech, IEEE TAC 50(1), 2005, lemma 1) holds only in a
region: for any ``G``,

    ``|(K - G) x|_i <= u0``  =>  ``psi_i (psi - G x)_i <= 0``,

with ``u0`` the force limit. Added to the jump condition by the S-procedure (``T >= 0``
diagonal), the dissipation inequality of :mod:`.sampled` at level ``mu = gamma^2`` holds at
every sample whose state lies in that region. From rest, ``W(T, zeta_k^-) <= mu sum_(j<=k)
|w_j|^2``; so if the ellipsoid ``{W(T, .) <= mu delta}`` lies inside the region at every
load (``[M' Pi(T, s) M, g_i'; g_i, c] >= 0`` on the Bernstein coefficients, ``g_i`` the
``i``-th row of ``K - G``, ``c = u0^2 / (mu delta)``), then **every rail input of energy
``sum |w_k|^2 <= delta``** keeps the state in the region at every sample (induction), the
saturated loop's L2 gain is at most ``gamma`` and, once the rail input stops, ``W``
decreases strictly: the state returns to rest. That holds at every load of the envelope and
every tolerance corner.

``T G`` is bilinear: each SDP fixes one of them -- ``G`` (``T``, ``Pi`` free) or ``T``
(``G``, ``Pi`` free) -- and minimises ``c`` at the fixed level: first
``G = 0`` (the linear region ``|K x| <= u0``, ``T`` free), then ``T`` a decade, two, ...
below that solve's multiplier with ``G`` free while the energy grows by ``tolerance``, then
``T`` free at the best ``G``. Every solve is checked a posteriori and is a certificate on its
own; the best is kept. A local method: the energy found is a certified lower bound on the
largest one, not the largest.

The SDPs are posed with the output divided by the level (supply rate ``|w|^2 - |z /
gamma|^2``, ``mu = 1``): the same inequalities divided by ``gamma^2``, with ``Pi``, ``T`` and
``c`` of order one. Posed with ``mu = gamma^2`` the solvers stopped far from the optimum
(Clarabel "optimal" at 4.8x the optimal ``c`` on the bundled PD's first step).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import cvxpy as cp
import numpy as np

from .lmi import _TRY, Certificate, _solve, first_failure, joined_solvers
from .sampled import (
    DEFAULT_PIECES,
    Knot,
    SampledSystem,
    _at,
    _bernstein,
    _bound_of,
    _conditions,
    _Hybrid,
    _positivity,
    _unstable_at,
    split_sampled,
)

__all__ = ["RegionalStep", "regional_certificate", "regional_certificates", "REGIONAL_TOLERANCE",
           "REGIONAL_SOLVES"]

#: a solve that raises the certified energy by less than this (relative) ends the iterations
REGIONAL_TOLERANCE = 0.02

#: most SDP solves per block (the first at ``G = 0``)
REGIONAL_SOLVES = 8


@dataclass
class RegionalStep:
    """One SDP of the alternation.

    Attributes
    ----------
    fixed : str
        ``"G"`` (the sector gain fixed; the multiplier ``T`` free) or ``"T"``.
    status : str
        The solver's status.
    energy : float or None
        Rail energy ``sum |w_k|^2`` (scaled: mm^2 per sample) this solve certifies (None:
        none).
    level : float or None
        The level ``gamma`` its matrices prove (mm/mm).
    solve_time_s : float
        Wall time, s.
    solver : str
        The solver of the last attempt (``"ipm"``: :mod:`.normal_ipm`).
    """

    fixed: str
    status: str
    energy: float | None
    level: float | None
    solve_time_s: float
    solver: str


@dataclass
class _Point:
    """A certified point: matrices and what they prove."""

    knots: list[Knot]
    T: np.ndarray
    G: np.ndarray
    level: float
    energy: float
    worst: float
    cond: float


def _end_blocks(h: _Hybrid, last: Knot) -> list[Any]:
    """The Bernstein coefficients ``B_i`` of ``M(s)' Pi(T, s, k) M(s)`` (cvxpy expressions
    or arrays, as ``last`` is)."""
    def f(s1: float, s2: float, s3: float, kP: tuple, _kA: tuple) -> Any:
        return h.M(s1).T @ _at(last, s2, kP) @ h.M(s3)
    return _bernstein(f, h.sys.n_tol, 1)


def _containment(h: _Hybrid, last: Knot, g: Any, c: Any) -> list[Any]:
    """Matrices that must be PSD: ``[B_i, g_j'; g_j, c]`` for every coefficient ``B_i`` of
    :func:`_end_blocks` and every input ``j`` (``g``: the rows of ``K - G`` over ``chi``)."""
    corner = cp.reshape(c, (1, 1), order="C")
    return [cp.bmat([[B, g[j:j + 1, :].T], [g[j:j + 1, :], corner]])
            for B in _end_blocks(h, last) for j in range(h.nu)]


def _g_rows(h: _Hybrid, G: Any) -> Any:
    """Rows of ``K - G`` over ``chi`` (``G`` acts on ``x`` only)."""
    pad = np.zeros((h.nu, h.nchi - h.n))
    if isinstance(G, cp.Expression):
        return cp.hstack([h.sys.K - G, pad])
    return np.hstack([h.sys.K - G, pad])


def _proven(h: _Hybrid, knots: list[Knot], T: np.ndarray, G: np.ndarray, mu: float,
            u0: float, gain_scale: float = 1.0) -> tuple[float, float, float, float] | None:
    """``(level, energy, worst eigenvalue, condition number)`` the matrices prove, or None:
    positive ``Pi``, the flow and jump conditions (the smallest level they prove, from
    ``mu`` up: :func:`.sampled._bound_of`), and the smallest ``c`` of the containment
    (``g B^-1 g'``, exact). ``gain_scale``: the output rows of ``h`` are the loop's divided
    by it (the level returned is the loop's: ``gain_scale sqrt(mu)``)."""
    root_mu, worst, cond = _bound_of(h, knots, "saturated", mu, (T, G))
    if root_mu is None:
        return None
    mu = root_mu ** 2
    g = _g_rows(h, G)
    c = 0.0
    for B in _end_blocks(h, knots[-1]):
        if np.linalg.eigvalsh(B).min() <= 0:
            return None
        for j in range(h.nu):
            c = max(c, float(g[j] @ np.linalg.solve(B, g[j])))
    energy = float("inf") if c <= 1e-300 else u0 ** 2 / (mu * c)
    return float(gain_scale * root_mu), energy, worst, cond


def _solve_step(h: _Hybrid, mu: float, u0: float, pieces: int, margin: float, solver: str,
                T_fixed: np.ndarray | None, G_fixed: np.ndarray | None,
                positivity: bool = True, gain_scale: float = 1.0
                ) -> tuple[str, float, _Point | None]:
    """One SDP at level ``mu``: ``T`` or ``G`` fixed, the other free; minimise ``c``.
    ``positivity`` False: no ``Pi >= margin I`` constraint (:func:`_proven` checks it at
    every knot and corner, exactly; see :func:`.sampled._positivity`). ``solver="ipm"``:
    the built-in interior-point method (:mod:`.normal_ipm`). ``gain_scale``: see
    :func:`_proven`."""
    sys = h.sys
    knots = [tuple(cp.Variable((h.nchi, h.nchi), symmetric=True)
                   for _ in range(2 + sys.n_tol)) for _ in range(pieces + 1)]
    T = cp.Variable(h.nu, nonneg=True) if T_fixed is None else T_fixed
    G = cp.Variable((h.nu, h.n)) if G_fixed is None else G_fixed
    c = cp.Variable(nonneg=True)
    cons = [M + margin * np.eye(M.shape[0]) << 0 for M in _conditions(h, knots, mu, (T, G))]
    cons += _positivity(h, knots, margin) if positivity else []
    cons += [B >> 0 for B in _containment(h, knots[-1], _g_rows(h, G), c)]
    status, elapsed, _info = _solve(cp.Problem(cp.Minimize(c), cons), solver, use_ipm=True)
    if status != "optimal":
        return status, elapsed, None
    values = [tuple(np.asarray(P.value) for P in knot) for knot in knots]
    Tv = np.asarray(T.value if isinstance(T, cp.Variable) else T, float).reshape(h.nu)
    Gv = np.asarray(G.value if isinstance(G, cp.Variable) else G, float).reshape(h.nu, h.n)
    got = _proven(h, values, Tv, Gv, mu, u0, gain_scale)
    if got is None:
        return f"{status}, but the a-posteriori check failed", elapsed, None
    level, energy, worst, cond = got
    return status, elapsed, _Point(values, Tv, Gv, level, energy, worst, cond)


def _regional_block(sys: SampledSystem, level: float | None, u0: float, solver: str,
                    margin: float, pieces: int, max_solves: int, tolerance: float
                    ) -> Certificate:
    kind = "regional" if level is not None else "regional_stability"
    if level is None:                   # no output: the supply rate |w|^2 alone (scale-free)
        sys = replace(sys, C=np.zeros((0, sys.n)))
    # the level in the output (z / level, supply |w|^2 - |z / level|^2): the same
    # inequalities divided by level^2, but Pi and c of order one -- posed with mu = level^2,
    # Clarabel stopped "optimal" at 4.8x the optimal c (the PD's first step: energy 48 scaled
    # against 118) and the interior-point method stalled
    output_scale = 1.0 if level is None else float(level)
    h = _Hybrid(replace(sys, C=sys.C / output_scale), "saturated")
    mu = 1.0
    details: dict[str, Any] = {"lyapunov": f"clock-dependent ({pieces} pieces), affine in load",
                               "level_requested": level, "force_limit_scaled": u0}
    bad = _unstable_at(sys)
    if bad is not None:
        return Certificate(kind, "not_certified", None, solver,
                           f"sampled loop unstable at load fraction s = {bad[0]:g}: no LMI "
                           "posed", 0.0, margin, what_to_try="stabilise the linear loop first",
                           details=details)
    best: _Point | None = None
    history: list[RegionalStep] = []
    total = 0.0

    def attempt(fixed: str, T: np.ndarray | None, G: np.ndarray | None) -> _Point | None:
        nonlocal best, total
        status, elapsed, point, used = "", 0.0, None, solver
        # first without the positivity of Pi (left to the check: 151 -> 109 s for the
        # bundled PD's gain search, energy 0.0417 -> 0.0480 mm^2 s); any outcome but a
        # checked point or a proof of infeasibility: with it (with the first knot's only,
        # Clarabel once crashed on an infeasible step), then with a larger margin. The
        # interior-point method once, first; Clarabel's attempts where it decides nothing
        after = "clarabel" if solver == "ipm" else solver
        tries = ([(1.0, False, "ipm")] if solver == "ipm" else []) + [
            (1.0, False, after), (1.0, True, after), (10.0, True, after)]
        for factor, positive, used in tries:
            status, t, point = _solve_step(h, mu, u0, pieces, margin * factor, used, T, G,
                                           positivity=positive, gain_scale=output_scale)
            elapsed += t
            if point is not None or status.startswith("infeasible"):
                break
        total += elapsed
        history.append(RegionalStep(fixed, status, None if point is None else point.energy,
                                    None if point is None else point.level, elapsed, used))
        if point is not None and (best is None or point.energy > best.energy):
            best = point
        return point

    # 1. the linear region (G = 0, T free)
    first = attempt("G", None, np.zeros((h.nu, h.n)))
    if first is not None and np.isfinite(first.energy):
        # 2. G free at fixed multipliers, a decade below the first solve's and down by
        #    decades while the energy grows (the first solve's own multiplier -- a huge one,
        #    any will do at G = 0 -- gives the linear region back; a small one, no room)
        t_scale, previous = float(np.max(first.T)), first.energy
        for f in (0.1, 0.01, 1e-3, 1e-4)[:max(max_solves - 2, 1)]:
            point = attempt("T", np.full(h.nu, t_scale * f), None)
            energy = -np.inf if point is None else point.energy
            if energy == np.inf or energy < previous * (1 + tolerance):
                break
            previous = energy
        # 3. T free at the best G found (if it is not the linear region's)
        if best is not None and best is not first and np.isfinite(best.energy) \
                and len(history) < max_solves:
            attempt("G", None, best.G)
    details["iterations"] = [vars(s) for s in history]
    if best is None:
        first = history[0].status if history else "no solve"
        outcome = "not_certified" if first.startswith("infeasible") else "solver_failure"
        decided = history[0].solver if history else solver     # who proved or failed
        return Certificate(kind, outcome, None, decided, first, total, margin,
                           what_to_try=("a higher level (--regional-level-factor): at this one "
                                        "even the linear region gives no certificate")
                           if outcome == "not_certified" else _TRY.get(decided, ""),
                           details=details)
    details.update(energy_bound=best.energy, sector_multiplier=best.T.tolist(),
                   sector_gain=best.G.tolist(), solves=len(history), output_scale=output_scale)
    # the matrices of the inequalities as posed: output divided by ``output_scale`` (Pi and
    # T of the loop's inequality at mu = level^2 are these times level^2)
    matrices = {"lyapunov_end": best.knots[-1], "sector_gain": best.G,
                "sector_multiplier": best.T}
    return Certificate(kind, "certified", best.level if level is not None else 0.0,
                       joined_solvers(step.solver for step in history
                                      if step.energy is not None),
                       history[-1].status
                       if history[-1].energy is not None else "optimal", total, margin,
                       best.worst, best.cond, details=details, matrices=matrices)


def regional_certificate(sys: SampledSystem, level: float | None, force_limit: float,
                         solver: str = "clarabel", margin: float = 1e-6,
                         pieces: int = DEFAULT_PIECES, max_solves: int = REGIONAL_SOLVES,
                         tolerance: float = REGIONAL_TOLERANCE, split: bool = True,
                         workers: int = 1, progress: Callable[[str], None] | None = None
                         ) -> Certificate:
    """The largest rail energy (found by the alternation) for which the saturated sampled
    loop is certified stable with L2 gain at most ``level`` (``level=None``: stable only --
    every trajectory from rest returns to rest), at every load.

    Parameters
    ----------
    sys : SampledSystem
        The loop (scaled, :func:`~elevdesign.certify.sampled_loop.sampled_system`).
    level : float or None
        The L2 gain to certify (scaled: mm/mm); at least the linear loop's bound. None:
        stability only (kind ``"regional_stability"``; no output channel, so the energy is
        not reduced by a gain requirement).
    force_limit : float
        The motors' force limit in the scaled command units of ``sys.K``.
    solver : str
        SDP solver: ``"clarabel"``, ``"scs"`` or ``"ipm"`` (the built-in interior-point
        method of :mod:`.normal_ipm` first at each step, Clarabel where it gives no checked
        point or infeasibility proof).
    margin : float
        Strictness margin of the flow and jump conditions (scaled units).
    pieces : int
        Clock pieces of the Lyapunov matrix per sample.
    max_solves : int
        Most SDPs per block.
    tolerance : float
        Stop when a solve raises the energy by less than this, relative.
    split : bool
        Certify decoupled blocks apart (energy: the smallest block's; level: the largest).
    workers : int
        Processes for the blocks.
    progress : callable, optional
        Called with a short message as each block finishes.

    Returns
    -------
    Certificate
        Kind ``"regional"`` (``bound``: the level proven) or ``"regional_stability"``;
        ``details["energy_bound"]`` the rail energy ``sum |w_k|^2`` (scaled units, per
        sample), ``details["iterations"]`` the solves.
    """
    if level is not None and not (np.isfinite(level) and level > 0):
        raise ValueError(f"level {level!r}: must be a positive number")
    if not (np.isfinite(force_limit) and force_limit > 0):
        raise ValueError(f"force_limit {force_limit!r}: must be a positive number")
    return regional_certificates(sys, [level], force_limit, solver, margin, pieces,
                                 max_solves, tolerance, split, workers, progress)[0]


def regional_certificates(sys: SampledSystem, levels: Sequence[float | None],
                          force_limit: float, solver: str = "clarabel", margin: float = 1e-6,
                          pieces: int = DEFAULT_PIECES, max_solves: int = REGIONAL_SOLVES,
                          tolerance: float = REGIONAL_TOLERANCE, split: bool = True,
                          workers: int = 1, progress: Callable[[str], None] | None = None
                          ) -> list[Certificate]:
    """:func:`regional_certificate` at several levels, every (level, block) search on one
    worker pool (the largest blocks first), so that no worker waits for another level's.

    Parameters
    ----------
    sys : SampledSystem
        The loop (scaled).
    levels : sequence of float or None
        The L2 levels (None: stability only), one certificate each.
    force_limit : float
        The motors' force limit in the scaled command units of ``sys.K``.
    solver : str
        SDP solver: ``"clarabel"``, ``"scs"`` or ``"ipm"`` (the built-in interior-point
        method of :mod:`.normal_ipm` first at each step, Clarabel where it gives no checked
        point or infeasibility proof).
    margin : float
        Strictness margin of the flow and jump conditions (scaled units).
    pieces : int
        Clock pieces of the Lyapunov matrix per sample.
    max_solves : int
        Most SDPs per block.
    tolerance : float
        Stop when a solve raises the energy by less than this, relative.
    split : bool
        Certify decoupled blocks apart.
    workers : int
        Processes for the searches.
    progress : callable, optional
        Called with a short message as each search finishes.

    Returns
    -------
    list of Certificate
        One per level, in their order.
    """
    for level in levels:
        if level is not None and not (np.isfinite(level) and level > 0):
            raise ValueError(f"level {level!r}: must be a positive number")
    if not (np.isfinite(force_limit) and force_limit > 0):
        raise ValueError(f"force_limit {force_limit!r}: must be a positive number")
    say = progress or (lambda _msg: None)
    t0 = time.perf_counter()
    blocks = split_sampled(sys) if split else [sys]
    blocks = sorted((b for b in blocks if b.B_u.shape[1] > 0 and np.any(b.K)),
                    key=lambda b: -b.n)
    jobs = [(i, j) for j in range(len(blocks)) for i in range(len(levels))]
    args = [(blocks[j], None if levels[i] is None else float(levels[i]), float(force_limit),
             solver, margin, int(pieces), int(max_solves), float(tolerance)) for i, j in jobs]
    from ..process_pool import map_in_pool

    parts = map_in_pool(_regional_job, args, workers,
                        lambda k, n: say(f"regional certificates: {k} of {n} searches done"))
    out = []
    for i in range(len(levels)):
        cert = _combined_regional([p for (li, _j), p in zip(jobs, parts, strict=True)
                                   if li == i])
        cert.details = dict(cert.details, wall_time_s=time.perf_counter() - t0)
        out.append(cert)
    return out


def _regional_job(args: tuple) -> Certificate:
    return _regional_block(*args)


def _combined_regional(parts: list[Certificate]) -> Certificate:
    """One certificate from the blocks': every block must hold; a rail input of energy at
    most the smallest block's energy has at most that energy in every block, so each block
    keeps its bound: level = the largest, energy = the smallest."""
    if not parts:
        raise ValueError("no block with a motor: nothing saturates")
    failed = first_failure(parts)
    if failed is not None:
        return failed
    if len(parts) == 1:
        return parts[0]
    energies = [p.details["energy_bound"] for p in parts]
    weakest = int(np.argmin(energies))
    return Certificate(parts[0].kind, "certified", max(p.bound for p in parts),
                       joined_solvers(p.solver for p in parts),
                       parts[weakest].status, sum(p.solve_time_s for p in parts),
                       parts[0].margin, max(p.check_max_eigenvalue for p in parts),
                       max(p.lmi_condition_number for p in parts),
                       details=dict(parts[weakest].details, blocks=len(parts),
                                    energy_bound=float(min(energies)),
                                    block_energy_bounds=energies,
                                    block_levels=[p.bound for p in parts],
                                    block_iterations=[p.details["iterations"] for p in parts]))
