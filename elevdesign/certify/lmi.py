"""Robust-performance certificates (LMIs, cvxpy + Clarabel) for a system affine in one parameter.

The system (scaled so that its entries are of order 1..100)::

    E(s) x' = A(s) x + B w,  E(s) = E0 + s E1,  A(s) = A + s A1,  s in [0, 1]
    z = C x + S a,           a = the rates of the rows ``acc_rows``' states (accelerations)

Lyapunov function ``V = (E x)' P(s) (E x)`` -- a quadratic form in positions and momenta with
``P(s) = P0 + s P1`` (``lyapunov="affine"``; ``"common"``: ``P1 = 0``). With ``xi = E x``,
``xi' = A x + B w``, so ``V' = 2 (E x)' P(s) (A x + B w)``: every condition below is a matrix
polynomial in ``s`` of degree <= 2, or <= 3 when ``A`` depends on the load too (gravity: the
hitch's stiffness grows with the suspended mass, ``A1 != 0``). Accelerations enter through
Finsler's lemma: ``a`` obeys
``E_aa(s) a = A_a x + B_a w`` (the momentum rows), so ``q' Phi q < 0`` on that subspace iff
``Phi + He(G Lambda(s)) < 0`` for some ``G`` (kept constant in ``s``: conservative, see
docs/CERTIFICATES.md). A condition
``F(s) = F0 + s F1 + s^2 F2 < 0`` on [0, 1] follows from the exact inequality
``F(s) = (1 - s) F(0) + s F(1) - s (1 - s) F2 <= (1 - s) F(0) + s F(1) + tau / 4`` when
``F2 >= -tau I`` (relaxed multi-convexity, ``tau >= 0`` a variable, so the problem stays
strictly feasible); the a-posteriori check uses the same inequality with the eigenvalues of
the returned matrices. For degree 3 (``A1 != 0``) the condition is imposed on the four
Bernstein coefficients of ``F(s)`` on [0, 1] (``F(s)`` is their convex combination, so all
four ``< -margin I`` gives ``F(s) < -margin I`` on the segment). The condition is
multi-affine in ``(s_E, s_P, s_A)`` (each of ``E``, ``P``, ``A`` at its own ``s``), so the
k-th coefficient is the mean of its values at the cube's corners with k coordinates at 1: a
positive average, no cancellation. The a-posteriori check uses the same coefficients.

- H-infinity: ``V' + |z|^2 - mu |w|^2 < 0``  =>  ``||G||_inf <= sqrt(mu)`` at every ``s``.
- H2 (observability form, ``w = 0``): ``V' + |z|^2 < 0`` and ``trace(B' P(s) B) <= nu``
  =>  ``||G||_2 <= sqrt(nu)``. If the solve ends inaccurate (an unobservable mode makes it
  degenerate), it is retried with the output ``[z; eps x]`` (:data:`H2_REGULARISATION`), whose
  bound also bounds ``z``; the certificate says so.
- Stability: ``V' < 0`` and ``P > 0``.

Three outcomes, never mixed up: ``certified`` (solver optimal *and* the a-posteriori
eigenvalue check of the returned matrices passes; the bound is recomputed from the check),
``not_certified`` (infeasible, or the system is unstable at a checked load -- then no LMI is
even posed), ``solver_failure`` (inaccurate or failed solve, or the check fails).
"""

from __future__ import annotations

import itertools
import time
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np

from ..problem.choices import LMI_SOLVERS
from ..solver_stats import SolverStats

__all__ = ["AffineSystem", "Certificate", "hinf_certificate", "h2_certificate",
           "stability_certificate", "OUTCOMES", "gain_step", "central_certificate",
           "split_blocks", "smallest_proven_level"]

OUTCOMES = ("certified", "not_certified", "solver_failure", "not_requested")


@dataclass(frozen=True)
class AffineSystem:
    """``E(s) x' = A x + B w``, ``z = C x + S a`` (see module doc); all arrays scaled.

    ``acc_rows`` are the state indices whose rates ``a`` the output uses (the momentum rows:
    ``E[acc_rows][:, acc_rows] a = A[acc_rows] x + B[acc_rows] w``, and ``E[acc_rows]`` has no
    other columns). ``S`` may be None (no acceleration output). ``A_vertices``: further vertices
    of a polytope of ``A`` (the certificate covers every ``A`` in their hull with ``A``).
    ``A1``: the load slope of every vertex, ``A(s) = A_v + s A1`` (None: ``A`` constant).
    """

    E0: np.ndarray
    E1: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    S: np.ndarray | None = None
    acc_rows: np.ndarray | None = None
    A_vertices: tuple[np.ndarray, ...] = ()
    A1: np.ndarray | None = None

    def A_at(self, A: Any, s: float) -> Any:
        """Vertex ``A`` (array or expression) at load fraction ``s``.

        Parameters
        ----------
        A : numpy.ndarray or cvxpy expression
            One vertex of the ``A`` polytope at ``s = 0``.
        s : float
            Position in the load envelope, 0 (empty) to 1 (rated).

        Returns
        -------
        numpy.ndarray or cvxpy expression
        """
        return A if self.A1 is None or s == 0.0 else A + s * self.A1

    @property
    def all_A(self) -> tuple[np.ndarray, ...]:
        """``A`` and the extra vertices of a polytope of ``A`` (e.g. ke/ce tolerance corners):
        the conditions, affine in ``A`` for a fixed Lyapunov matrix, hold on the whole hull."""
        return (self.A, *self.A_vertices)

    @property
    def n(self) -> int:
        """States."""
        return self.A.shape[0]

    def E(self, s: float) -> np.ndarray:
        """``E`` at ``s``.

        Parameters
        ----------
        s : float
            Position in the load envelope, 0 (empty) to 1 (rated).
        """
        return self.E0 + s * self.E1

    def state_space(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Ordinary state space ``(A, B, C_z, D_z)`` at ``s`` (outputs include the
        acceleration terms).

        Parameters
        ----------
        s : float
            Position in the load envelope, 0 (empty) to 1 (rated).
        """
        E = self.E(s)
        Ax = np.linalg.solve(E, self.A_at(self.A, s))
        Bx = np.linalg.solve(E, self.B)
        C, D = self.C.copy(), np.zeros((self.C.shape[0], self.B.shape[1]))
        if self.S is not None:
            C = C + self.S @ Ax[self.acc_rows]
            D = D + self.S @ Bx[self.acc_rows]
        return Ax, Bx, C, D


@dataclass
class Certificate:
    """Outcome of one LMI certificate.

    Attributes
    ----------
    kind : str
        ``"hinf"``, ``"h2"`` or ``"stability"``.
    outcome : str
        One of :data:`OUTCOMES`.
    bound : float or None
        The certified bound (only when ``outcome == "certified"``).
    solver : str
        Solver used.
    status : str
        The solver's status (or why no LMI was posed).
    solve_time_s : float
        Wall time of the solve.
    margin : float
        The strictness margin required (scaled units).
    check_max_eigenvalue : float or None
        Largest eigenvalue found by the a-posteriori check of the returned matrices
        (negative: the conditions hold).
    lmi_condition_number : float or None
        Ratio of the largest to the smallest |eigenvalue| of the vertex LMIs at the solution.
    data_condition_number : float
        Largest condition number of ``E`` over the vertices, times ``max |A|``.
    what_to_try : str
        For the non-certified outcomes.
    details : dict
        Extra numbers (``lyapunov``, solver iterations, ...).
    """

    kind: str
    outcome: str
    bound: float | None
    solver: str
    status: str
    solve_time_s: float
    margin: float
    check_max_eigenvalue: float | None = None
    lmi_condition_number: float | None = None
    data_condition_number: float = float("nan")
    what_to_try: str = ""
    details: dict[str, Any] = field(default_factory=dict)
    matrices: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def solver_stats(self) -> SolverStats:
        """The SDP solve as a :class:`~elevdesign.solver_stats.SolverStats` (success: certified)."""
        iterations = self.details.get("iterations")
        return SolverStats(solver=self.solver, status=self.status, success=self.certified,
                           iterations=None if iterations is None else int(iterations),
                           solve_time_s=self.solve_time_s, message=self.what_to_try)

    @property
    def certified(self) -> bool:
        """True only for a checked certificate."""
        return self.outcome == "certified"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"kind": self.kind, "outcome": self.outcome, "bound": self.bound,
                "solver": self.solver, "status": self.status, "solve_time_s": self.solve_time_s,
                "margin": self.margin, "check_max_eigenvalue": self.check_max_eigenvalue,
                "lmi_condition_number": self.lmi_condition_number,
                "data_condition_number": self.data_condition_number,
                "what_to_try": self.what_to_try, "details": self.details}


def _sym(M: Any) -> Any:
    return 0.5 * (M + M.T)


def _unstable_at(sys: AffineSystem, samples: int = 21) -> tuple[float, int] | None:
    """``(s, vertex)`` where the frozen system is not asymptotically stable, if any
    (vertex 0: ``A``, then ``A_vertices``)."""
    for s in np.linspace(0.0, 1.0, samples):
        for v, A in enumerate(sys.all_A):
            if np.linalg.eigvals(np.linalg.solve(sys.E(s), sys.A_at(A, s))).real.max() >= 0:
                return float(s), v
    return None


def _data_condition(sys: AffineSystem) -> float:
    return float(max(np.linalg.cond(sys.E(s)) for s in (0.0, 1.0))
                 * max(np.abs(A).max() for A in sys.all_A))


class _Pieces:
    """The blocks of the certificate's matrix polynomial in ``s``, for cvxpy or numbers."""

    def __init__(self, sys: AffineSystem, kind: str) -> None:
        self.sys, self.kind = sys, kind
        self.n, self.nw = sys.n, sys.B.shape[1]
        self.na = 0 if sys.S is None else len(sys.acc_rows)
        self.Zx, self.Za = sys.C, sys.S        # z = Zx x + Za a

    def lam(self, s: float, A: np.ndarray | None = None,
            corner: tuple[float, float, float] | None = None) -> np.ndarray:
        """``Lambda(s) = [-A_a, -B_a, E_aa(s)]`` (in the variables of ``kind``); ``corner``
        = ``(s_E, s_P, s_A)`` evaluates each factor at its own ``s``."""
        s_e, _, s_a = corner or (s, s, s)
        r = self.sys.acc_rows
        A = self.sys.A if A is None or not isinstance(A, np.ndarray) else A
        A = self.sys.A_at(A, s_a)
        E = self.sys.E(s_e)[np.ix_(r, r)]
        cols = [-A[r]] + ([-self.sys.B[r]] if self.kind == "hinf" else []) + [E]
        return np.hstack(cols)

    def matrix(self, P: Any, mu: Any, G: Any, s: float, quadratic_only: bool = False,
               A: Any = None, corner: tuple[float, float, float] | None = None) -> Any:
        """The condition's matrix at ``s`` (or only its ``s^2`` coefficient); ``A`` replaces
        the system's (e.g. a closed loop with a gain variable). ``corner = (s_E, s_P, s_A)``
        evaluates ``E``, ``P`` and ``A`` each at its own ``s``: the matrix is multi-affine in
        the three, and its values at the corners give the Bernstein coefficients of ``F(s)``."""
        s_e, s_p, s_a = corner or (s, s, s)
        sys, n, nw, na = self.sys, self.n, self.nw, self.na
        A = sys.A if A is None else A
        P0, P1 = P
        numeric = isinstance(P0, np.ndarray) and isinstance(A, np.ndarray)
        if quadratic_only:
            E, Pm = sys.E1, P1
            EPA = E.T @ Pm @ A
            EPB = E.T @ Pm @ sys.B
            zero_z = True
        else:
            E = sys.E(s_e)
            Pm = P0 + s_p * P1
            EPA = E.T @ Pm @ sys.A_at(A, s_a)
            EPB = E.T @ Pm @ sys.B
            zero_z = False
        blocks_x = EPA + EPA.T
        with_w = self.kind == "hinf"
        dims = [n] + ([nw] if with_w else []) + ([na] if na else [])
        mat = _Block(dims, numeric)
        mat.add(0, 0, blocks_x)
        if with_w:
            mat.add(0, 1, EPB)
            mat.add(1, 0, EPB.T)
            if not quadratic_only:
                mat.add(1, 1, -mu * np.eye(nw))
        if self.kind in ("hinf", "h2"):      # |z|^2 by a Schur complement: [.. Z'; Z -I]
            ia = len(dims) - 1
            iz = len(dims)
            nz = self.Zx.shape[0]
            mat.dims.append(nz)
            if not zero_z:
                mat.add(iz, 0, self.Zx)
                mat.add(0, iz, self.Zx.T)
                if na:
                    mat.add(iz, ia, self.Za)
                    mat.add(ia, iz, self.Za.T)
                mat.add(iz, iz, -np.eye(nz))
        if na and G is not None:          # Finsler: He(G(s) Lambda(s)), G(s) = G0 + s G1
            G0, G1 = G
            if quadratic_only:
                r = self.sys.acc_rows
                lam1 = np.zeros((na, self.n + (nw if with_w else 0) + na))
                lam1[:, -na:] = self.sys.E1[np.ix_(r, r)]
                GL = G1 @ lam1
            else:
                GL = (G0 + s_p * G1) @ self.lam(s, A, corner)
            mat.add_full(GL + GL.T)
        return mat.build()

    def size(self) -> int:
        """Side of the condition's matrix."""
        z = self.Zx.shape[0] if self.kind in ("hinf", "h2") else 0
        return self.n + (self.nw if self.kind == "hinf" else 0) + self.na + z


class _Block:
    """Assemble a symmetric block matrix from numpy or cvxpy pieces."""

    def __init__(self, dims: list[int], numeric: bool) -> None:
        self.dims, self.numeric = dims, numeric
        self.parts: dict[tuple[int, int], Any] = {}
        self.full: list[Any] = []

    def add(self, i: int, j: int, M: Any) -> None:
        self.parts[(i, j)] = self.parts[(i, j)] + M if (i, j) in self.parts else M

    def add_full(self, M: Any) -> None:
        self.full.append(M)

    def build(self) -> Any:
        k = len(self.dims)
        rows = [[self.parts.get((i, j), np.zeros((self.dims[i], self.dims[j])))
                 for j in range(k)] for i in range(k)]
        if self.numeric:
            out = np.block([[np.asarray(b, float) for b in r] for r in rows])
        else:
            out = cp.bmat(rows)
        for M in self.full:          # acts on the leading (x, w, a) blocks
            k0 = M.shape[0]
            total = sum(self.dims)
            if k0 < total:
                pad = total - k0
                if self.numeric:
                    M = np.block([[M, np.zeros((k0, pad))], [np.zeros((pad, k0)), np.zeros((pad, pad))]])
                else:
                    M = cp.bmat([[M, np.zeros((k0, pad))], [np.zeros((pad, k0)), np.zeros((pad, pad))]])
            out = out + M
        return out


#: Clarabel settings of a first, faster attempt (no iterative refinement of the linear solves,
#: no merging of the chordal decomposition's cliques): 1.3-1.5x faster on the sampled-loop
#: SDPs with bounds equal to 3e-4 (no gain on the continuous SDPs, which therefore never use
#: them). Every result is checked a posteriori with eigenvalues anyway; see
#: :func:`elevdesign.certify.sampled._attempt`
FAST_CLARABEL = {"iterative_refinement_enable": False,
                 "chordal_decomposition_merge_method": "none"}


def _solve(prob: cp.Problem, solver: str, fast: bool = False, use_ipm: bool = False,
           on_step: Callable[[int, float, float, float], None] | None = None
           ) -> tuple[str, float, dict[str, Any]]:
    """Solve ``prob``: its status (cvxpy's), the time it took and solver facts.

    ``solver="ipm"``: with ``use_ipm`` (the sampled-loop and regional certificates, whose
    callers fall back to Clarabel themselves), the normal-equations interior-point method of
    :mod:`.normal_ipm` (``on_step``: its per-step report,
    :func:`.normal_ipm.solve_cone_program`); without it, Clarabel: on the continuous-time
    SDPs that method's points were sometimes far from the optimum (see
    :func:`.normal_ipm.solve_cone_program`)."""
    t0 = time.perf_counter()
    with warnings.catch_warnings():        # the status says it; no stray console warning
        warnings.simplefilter("ignore")
        if solver == "ipm" and use_ipm:
            from .normal_ipm import solve_cvxpy_problem

            status, info = solve_cvxpy_problem(prob, on_step=on_step)
            return status, time.perf_counter() - t0, info
        return _solve_quiet(prob, "clarabel" if solver == "ipm" else solver, t0, fast)


def _solve_quiet(prob: cp.Problem, solver: str, t0: float, fast: bool = False
                 ) -> tuple[str, float, dict[str, Any]]:
    try:
        if solver == "clarabel":
            prob.solve(solver=cp.CLARABEL, **(FAST_CLARABEL if fast else {}))
        elif solver == "scs":
            prob.solve(solver=cp.SCS, eps=1e-7, max_iters=20000)
        else:
            raise ValueError(f"solver {solver!r}: choose one of {LMI_SOLVERS}")
        status = str(prob.status)
    except cp.error.SolverError as exc:
        status = f"solver error: {str(exc).splitlines()[0]}"
    info = {}
    stats = getattr(prob, "solver_stats", None)
    if stats is not None and stats.num_iters is not None:
        info["iterations"] = int(stats.num_iters)
    return status, time.perf_counter() - t0, info


_TRY = {
    "ipm": "try solver='clarabel' (it decides where the built-in method cannot), a narrower "
           "load envelope, or the other Lyapunov structure",
    "clarabel": "try solver='scs' for comparison, a narrower load envelope, or the "
                "other Lyapunov structure; check the closed loop's damping",
    "scs": "try solver='clarabel' (interior point, more accurate)",
}


#: corners (s_E, s_P, s_A) of the unit cube with k coordinates at 1, k = 0..3: the mean of a
#: multi-affine matrix over them is the k-th Bernstein coefficient of its diagonal cubic
_CORNERS = tuple(tuple(c for c in itertools.product((0.0, 1.0), repeat=3) if sum(c) == k)
                 for k in range(4))


def _bernstein(pieces: _Pieces, P: Any, mu: Any, G: Any, A: Any) -> list[Any]:
    """The four Bernstein coefficient matrices of the cubic condition ``F(s)`` on [0, 1]
    (positive averages of corner values: no cancellation)."""
    return [sum(_sym(pieces.matrix(P, mu, G, 0.0, A=A, corner=c)) for c in group) / len(group)
            for group in _CORNERS]


def _segment_constraints(pieces: _Pieces, P: Any, mu: Any, G: Any, A: Any, level: Any,
                         tau: Any, dim_q: int, convexity: bool = True) -> list[Any]:
    """cvxpy constraints giving ``F(s) + level I < 0`` for every ``s`` in [0, 1]: relaxed
    multi-convexity for degree 2 (``tau``; ``convexity`` False when the ``s^2`` coefficient
    is zero, a common Lyapunov matrix), Bernstein coefficients for degree 3."""
    eye = np.eye(dim_q)
    if pieces.sys.A1 is None:
        cons = [_sym(pieces.matrix(P, mu, G, s, A=A)) + (level + tau / 4) * eye << 0
                for s in (0.0, 1.0)]
        if convexity:
            cons.append(_sym(pieces.matrix(P, mu, G, 0.0, quadratic_only=True, A=A))
                        + tau * eye >> 0)
        return cons
    return [b + level * eye << 0 for b in _bernstein(pieces, P, mu, G, A)]


def _segment_worst(pieces: _Pieces, P: tuple[np.ndarray, np.ndarray], G: Any, mu: Any,
                   A: np.ndarray) -> tuple[float, list[float]]:
    """Numeric bound on the largest eigenvalue of ``F(s)`` over [0, 1] (the same relaxation
    as :func:`_segment_constraints`), and the condition numbers of the matrices checked."""
    if pieces.sys.A1 is None:
        lam, conds = [], []
        for s in (0.0, 1.0):
            ev = np.linalg.eigvalsh(_sym(pieces.matrix(P, mu, G, s, A=A)))
            lam.append(ev.max())
            conds.append(np.abs(ev).max() / max(np.abs(ev).min(), 1e-300))
        quad = np.linalg.eigvalsh(_sym(pieces.matrix(P, mu, G, 0.0, quadratic_only=True,
                                                     A=A))).min()
        return max(lam) + max(0.0, -quad) / 4.0, conds
    worst, conds = -np.inf, []
    for b in _bernstein(pieces, P, mu, G, A):
        ev = np.linalg.eigvalsh(b)
        worst = max(worst, ev.max())
        conds.append(np.abs(ev).max() / max(np.abs(ev).min(), 1e-300))
    return worst, conds


def _certify(sys: AffineSystem, kind: str, lyapunov: str, solver: str, margin: float,
             center_mu: float | None = None) -> Certificate:
    if lyapunov not in ("affine", "common"):
        raise ValueError(f"lyapunov {lyapunov!r}: choose 'affine' or 'common'")
    cond = _data_condition(sys)
    bad = _unstable_at(sys)
    if bad is not None:
        s_bad, vertex = bad
        where = "" if vertex == 0 else f", tolerance corner {vertex}"
        return Certificate(kind, "not_certified", None, solver,
                           f"unstable at load fraction s = {s_bad:g}{where} (eigenvalue with "
                           "real part >= 0): no LMI posed", 0.0, margin,
                           data_condition_number=cond,
                           what_to_try="stabilise the closed loop first (another gain)",
                           details={"lyapunov": lyapunov, "unstable_at_s": s_bad,
                                    "unstable_vertex": vertex})
    n = sys.n
    pieces = _Pieces(sys, kind)
    P0 = cp.Variable((n, n), symmetric=True)
    P1 = cp.Variable((n, n), symmetric=True) if lyapunov == "affine" else np.zeros((n, n))
    mu = (cp.Variable(nonneg=True) if center_mu is None else cp.Constant(center_mu)) \
        if kind == "hinf" else None
    slack = cp.Variable(nonneg=True) if center_mu is not None else cp.Constant(0.0)
    nu = cp.Variable(nonneg=True) if kind == "h2" else None
    na = pieces.na
    dim_q = pieces.size()
    dim_g = n + (sys.B.shape[1] if kind == "hinf" else 0) + na
    # G constant in s (an affine G(s) made Clarabel end inaccurate on the car)
    G = (cp.Variable((dim_g, na)), np.zeros((dim_g, na))) if na else None
    # multi-convexity, relaxed so the problem stays strictly feasible: F2 >= -tau I and the
    # vertices below -(margin + tau / 4) I give F(s) < -margin I on the whole segment
    tau = cp.Variable(nonneg=True) if lyapunov == "affine" and sys.A1 is None \
        else cp.Constant(0.0)
    cons = []
    for A in sys.all_A:
        cons += _segment_constraints(pieces, (P0, P1), mu, G, A, margin + slack, tau, dim_q,
                                     convexity=lyapunov == "affine")
    for s in (0.0, 1.0):
        cons.append(P0 + s * P1 >> margin * np.eye(n))
        if kind == "h2":
            cons.append(cp.trace(sys.B.T @ (P0 + s * P1) @ sys.B) <= nu)
    objective = mu if kind == "hinf" else (nu if kind == "h2" else cp.Constant(0.0))
    if center_mu is not None:      # the most strictly feasible P at a fixed bound
        cons.append(slack <= 10.0)
        objective = -slack
    prob = cp.Problem(cp.Minimize(objective), cons)
    status, elapsed, info = _solve(prob, solver)
    info["lyapunov"] = lyapunov
    if status == "infeasible":
        return Certificate(kind, "not_certified", None, solver, status, elapsed, margin,
                           data_condition_number=cond,
                           what_to_try="no certificate with this Lyapunov structure (not a "
                                       "proof of instability): try lyapunov='affine'",
                           details=info)
    if status != "optimal":
        return Certificate(kind, "solver_failure", None, solver, status, elapsed, margin,
                           data_condition_number=cond, what_to_try=_TRY.get(solver, ""),
                           details=info)
    Pv = (np.asarray(P0.value), np.asarray(P1.value) if lyapunov == "affine" else P1)
    Gv = None if G is None else tuple(np.asarray(g.value) if isinstance(g, cp.Variable)
                                      else g for g in G)
    bound, worst, lmi_cond = _a_posteriori(sys, pieces, kind, Pv, Gv,
                                           None if mu is None else float(mu.value),
                                           None if nu is None else float(nu.value))
    if bound is None:
        return Certificate(kind, "solver_failure", None, solver,
                           f"{status}, but the a-posteriori check failed (largest eigenvalue "
                           f"{worst:.3g})", elapsed, margin, worst, lmi_cond, cond,
                           what_to_try=_TRY.get(solver, ""), details=info)
    if mu is not None:
        info["solver_bound"] = float(np.sqrt(max(float(mu.value), 0.0)))
    return Certificate(kind, "certified", bound, solver, status, elapsed, margin, worst,
                       lmi_cond, cond, details=info,
                       matrices={"P0": Pv[0], "P1": Pv[1], "G": Gv,
                                 "mu": None if mu is None else float(mu.value)})


def central_certificate(sys: AffineSystem, mu: float, lyapunov: str = "affine",
                        solver: str = "clarabel", margin: float = 1e-6) -> Certificate:
    """The H-infinity certificate at the fixed level ``mu`` (bound ``sqrt(mu)``) whose
    conditions hold with the largest slack: the starting point of a gain step (a tight
    certificate leaves the gain no room)."""
    return _certify(sys, "hinf", lyapunov, solver, margin, center_mu=mu)


def _worst(pieces: _Pieces, P: tuple[np.ndarray, np.ndarray], G: np.ndarray | None,
           mu: float | None) -> tuple[float, float]:
    """(largest eigenvalue bound over s in [0, 1], condition number of the vertex LMIs)."""
    worst, conds = -np.inf, []
    for A in pieces.sys.all_A:          # each vertex of A: its own bound over the segment
        w, c = _segment_worst(pieces, P, G, mu, A)
        worst = max(worst, w)
        conds += c
    return worst, max(conds)


def smallest_proven_level(worst_at: Any, mu: float) -> float | None:
    """The smallest level ``mu' >= mu`` at which fixed certificate matrices prove the
    condition (``worst_at(mu') < 0``, its largest eigenvalue), to bisection precision: the
    solver's ``mu`` can be a hair short. None if doubling 60 times never gets there.

    Parameters
    ----------
    worst_at : callable
        ``mu -> largest eigenvalue`` of the conditions with the matrices fixed (decreasing
        in ``mu``).
    mu : float
        The solver's level.
    """
    hi = mu * 2.0 + 1e-9
    for _ in range(60):
        if worst_at(hi) < 0:
            break
        hi *= 2.0
    else:
        return None
    lo = mu
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if worst_at(mid) < 0:
            hi = mid
        else:
            lo = mid
    return hi


def _a_posteriori(sys: AffineSystem, pieces: _Pieces, kind: str,
                  P: tuple[np.ndarray, np.ndarray], G: np.ndarray | None, mu: float | None,
                  nu: float | None) -> tuple[float | None, float, float]:
    """Check the returned matrices with eigenvalues; recompute the bound they prove."""
    for s in (0.0, 1.0):
        if np.linalg.eigvalsh(_sym(P[0] + s * P[1])).min() <= 0:
            return None, float("inf"), float("nan")
    if kind == "hinf":
        worst, cond = _worst(pieces, P, G, mu)
        if worst >= 0:      # the solver's mu is a hair short: find the mu these matrices prove
            mu = smallest_proven_level(lambda m: _worst(pieces, P, G, m)[0], mu)
            if mu is None:
                return None, worst, cond
            worst, cond = _worst(pieces, P, G, mu)
        return float(np.sqrt(mu)), worst, cond
    worst, cond = _worst(pieces, P, G, None)
    if worst >= 0:
        return None, worst, cond
    if kind == "h2":
        trace = max(float(np.trace(sys.B.T @ (P[0] + s * P[1]) @ sys.B)) for s in (0.0, 1.0))
        return float(np.sqrt(trace)), worst, cond
    return 0.0, worst, cond


def split_blocks(sys: AffineSystem) -> list[AffineSystem]:
    """The system as independent subsystems (states no matrix couples, with their inputs and
    outputs), found from exact zeros only; one block if nothing decouples. A symmetric car
    splits into its x family and its y family."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    link = (sys.E0 != 0) | (sys.E1 != 0)
    for A in sys.all_A:
        link = link | (A != 0)
    if sys.A1 is not None:
        link = link | (sys.A1 != 0)
    link = link | link.T
    extra = [np.flatnonzero(col) for col in (sys.B != 0).T]
    rows = sys.C != 0
    if sys.S is not None:
        rows = rows.copy()
        rows[:, sys.acc_rows] |= sys.S != 0
    extra += [np.flatnonzero(r) for r in rows]
    for idx in extra:                       # an input or output touching states joins them
        for a, b in itertools.pairwise(idx):
            link[a, b] = link[b, a] = True
    n_blocks, labels = connected_components(csr_matrix(link), directed=False)
    if n_blocks == 1:
        return [sys]
    blocks = []
    for b in range(n_blocks):
        st = np.flatnonzero(labels == b)
        ins = [k for k in range(sys.B.shape[1]) if np.any(sys.B[st, k] != 0)]
        outs = [k for k in range(rows.shape[0]) if np.any(rows[k, st])]
        if not outs and not ins and sys.C.shape[0]:
            continue                        # states neither driven nor seen: stability only
        S = acc = None
        if sys.S is not None:
            acc_local = [i for i, r in enumerate(st) if r in set(sys.acc_rows)]
            acc = np.array(acc_local, int)
            cols = [list(sys.acc_rows).index(st[i]) for i in acc_local]
            S = sys.S[np.ix_(outs, cols)]
        blocks.append(AffineSystem(sys.E0[np.ix_(st, st)], sys.E1[np.ix_(st, st)],
                                   sys.A[np.ix_(st, st)], sys.B[np.ix_(st, ins)],
                                   sys.C[np.ix_(outs, st)], S, acc,
                                   tuple(A[np.ix_(st, st)] for A in sys.A_vertices),
                                   None if sys.A1 is None else sys.A1[np.ix_(st, st)]))
    return blocks


def joined_solvers(labels: Iterable[str]) -> str:
    """One solver label from several (each a solver or already ``"a + b"``): every solver
    once, in the order it first appears, joined by ``" + "`` (``"ipm + clarabel"``).

    Parameters
    ----------
    labels : iterable of str
        The parts' ``Certificate.solver`` (or the solvers of a search's steps).
    """
    return " + ".join(dict.fromkeys(name for label in labels for name in label.split(" + ")))


def first_failure(parts: list[Certificate]) -> Certificate | None:
    """The first block that is not certified (not-certified before solver failure), with
    the blocks' count and their summed solve time; None if every block is certified.

    Parameters
    ----------
    parts : list of Certificate
        The blocks' certificates.
    """
    for outcome in ("not_certified", "solver_failure"):
        bad = [p for p in parts if p.outcome == outcome]
        if bad:
            first = bad[0]
            first.details = dict(first.details, blocks=len(parts))
            first.solve_time_s = sum(p.solve_time_s for p in parts)
            return first
    return None


def _combined(kind: str, parts: list[Certificate]) -> Certificate:
    """One certificate from the blocks': H-inf = max, H2 = root of the sum of squares."""
    failed = first_failure(parts)
    if failed is not None:
        return failed
    binding = 0
    if kind in ("hinf", "saturated"):
        binding = int(np.argmax([p.bound for p in parts]))
        bound = parts[binding].bound
    elif kind == "h2":
        bound = float(np.sqrt(sum(p.bound ** 2 for p in parts)))
    else:
        bound = 0.0
    # the details (solver bound, iterations, ...) of the block that sets the bound; the
    # solvers that answered, in block order ("ipm + clarabel" where the IPM decided one)
    return Certificate(kind, "certified", bound, joined_solvers(p.solver for p in parts),
                       parts[binding].status,
                       sum(p.solve_time_s for p in parts), parts[0].margin,
                       max(p.check_max_eigenvalue for p in parts),
                       max(p.lmi_condition_number for p in parts),
                       max(p.data_condition_number for p in parts),
                       details=dict(parts[binding].details, blocks=len(parts),
                                    binding_block=binding,
                                    block_bounds=[p.bound for p in parts],
                                    block_solvers=[p.solver for p in parts]))


#: output regularisations tried when an H2 solve ends inaccurate (scaled units)
H2_REGULARISATION = (0.1, 0.3)
#: the same for H-infinity, tried only when the plain solve (and its margin retries) failed
#: or proved a bound far above the solver's own (a degenerate solve): smaller weights, as
#: every H-infinity bound of ``[z; eps x]`` is at least ``z``'s and the weight adds to it
HINF_REGULARISATION = (0.01, 0.03)


def _regularised(sys: AffineSystem, eps: float) -> AffineSystem:
    """``z' = [z; eps x]``: every H2 (and H-infinity) bound of it bounds ``z`` too, and the
    pair becomes observable (an unobservable mode -- e.g. the roller the paper's full
    compensation hides from the car -- makes the H2 LMI degenerate)."""
    C = np.vstack([sys.C, eps * np.eye(sys.n)])
    S = None if sys.S is None else np.vstack([sys.S, np.zeros((sys.n, sys.S.shape[1]))])
    return AffineSystem(sys.E0, sys.E1, sys.A, sys.B, C, S, sys.acc_rows, sys.A_vertices,
                        sys.A1)


#: strictness margins retried (times the requested one) when a solve ends in a numerical
#: failure: a larger margin keeps the solver away from the boundary of the feasible set
#: (continuous and sampled certificates alike)
MARGIN_RETRIES = (10.0, 100.0)


def _with_margin_retries(solve: Callable[[float], Certificate], margin: float) -> Certificate:
    """``solve(margin)``, retried at each of :data:`MARGIN_RETRIES` times the margin while it
    ends in an inaccurate or unconfirmed solve, or certifies a bound more than
    :data:`LOOSE_CHECK` times the solver's own (the returned matrices, checked by
    eigenvalues, prove only a much larger level: a degenerate solve); the smallest checked
    bound wins (``details.margin_retry``; the times add up). A solver that crashed (status
    ``solver error: ...``) is not retried: the margin is not what failed."""
    cert = solve(margin)
    for factor in MARGIN_RETRIES:
        if cert.certified and not _loose(cert):
            break
        if not cert.certified and (cert.outcome != "solver_failure"
                                   or cert.status.startswith("solver error")):
            break
        retry = solve(margin * factor)
        retry.details = dict(retry.details, margin_retry=factor, first_status=cert.status)
        retry.solve_time_s += cert.solve_time_s
        if cert.certified and not (retry.certified and retry.bound < cert.bound):
            cert.solve_time_s = retry.solve_time_s
            continue                   # the loose certificate still stands; try the next
        if retry.certified:
            retry.status = f"{retry.status} (margin x{factor:g} after: {cert.status[:60]}" + (
                f", whose checked bound was {cert.bound:.4g}" if cert.certified else "") + ")"
        cert = retry
    return cert


#: a checked bound this many times the solver's own marks a degenerate solve (retried)
LOOSE_CHECK = 1.05


def _loose(cert: Certificate) -> bool:
    own = cert.details.get("solver_bound")
    return bool(own and cert.bound is not None and cert.bound > LOOSE_CHECK * own)


def _one_block(sys: AffineSystem, kind: str, lyapunov: str, solver: str, margin: float
               ) -> Certificate:
    cert = _with_margin_retries(lambda m: _certify(sys, kind, lyapunov, solver, m), margin)
    regularisation = {"h2": H2_REGULARISATION, "hinf": HINF_REGULARISATION}.get(kind, ())
    if not regularisation or (cert.certified and not _loose(cert)) or \
            (not cert.certified and cert.outcome != "solver_failure"):
        return cert
    for eps in regularisation:
        retry = _certify(_regularised(sys, eps), kind, lyapunov, solver, margin)
        if retry.certified and not (cert.certified and retry.bound >= cert.bound):
            retry.status = f"{retry.status} (output regularised by {eps:g} x state)"
            retry.details = dict(retry.details, output_regularisation=eps,
                                 plain_status=cert.status)
            retry.solve_time_s += cert.solve_time_s
            return retry
        cert.solve_time_s += retry.solve_time_s
    return cert


def _by_blocks(sys: AffineSystem, kind: str, lyapunov: str, solver: str, margin: float,
               split: bool) -> Certificate:
    blocks = split_blocks(sys) if split else [sys]
    if len(blocks) == 1:
        return _one_block(blocks[0], kind, lyapunov, solver, margin)
    return _combined(kind, [_one_block(b, kind, lyapunov, solver, margin) for b in blocks])


def hinf_certificate(sys: AffineSystem, lyapunov: str = "affine", solver: str = "clarabel",
                     margin: float = 1e-6, split: bool = True) -> Certificate:
    """Guaranteed H-infinity bound from ``w`` to ``z`` for every ``s`` in [0, 1]
    (``split``: certify decoupled subsystems apart and take the largest bound).

    Parameters
    ----------
    sys : AffineSystem
        The closed loop, affine in the load (two vertices, plus any tolerance corners).
    lyapunov : str
        ``"affine"``: Lyapunov matrix affine in the load; ``"common"``: one for the whole
        envelope.
    solver : str
        SDP solver (see :data:`~elevdesign.problem.choices.LMI_SOLVERS`).
    margin : float
        Strictness margin of the LMIs (scaled units).
    split : bool
        Certify the x and y families apart when the system decouples exactly (faster, same
        answer).
    """
    return _by_blocks(sys, "hinf", lyapunov, solver, margin, split)


def h2_certificate(sys: AffineSystem, lyapunov: str = "affine", solver: str = "clarabel",
                   margin: float = 1e-6, split: bool = True) -> Certificate:
    """Guaranteed H2 bound from ``w`` to ``z`` for every ``s`` in [0, 1] (``z`` must not
    depend directly on ``w``).

    Parameters
    ----------
    sys : AffineSystem
        The closed loop, affine in the load (two vertices, plus any tolerance corners).
    lyapunov : str
        ``"affine"``: Lyapunov matrix affine in the load; ``"common"``: one for the whole
        envelope.
    solver : str
        SDP solver (see :data:`~elevdesign.problem.choices.LMI_SOLVERS`).
    margin : float
        Strictness margin of the LMIs (scaled units).
    split : bool
        Certify the x and y families apart when the system decouples exactly (faster, same
        answer).
    """
    D = [sys.state_space(s)[3] for s in (0.0, 1.0)]
    if any(np.abs(d).max() > 1e-12 * max(1.0, np.abs(sys.C).max()) for d in D):
        return Certificate("h2", "not_certified", None, solver,
                           "the output depends directly on the input: the H2 norm is infinite",
                           0.0, margin, what_to_try="use an output without feedthrough")
    return _by_blocks(sys, "h2", lyapunov, solver, margin, split)


def stability_certificate(sys: AffineSystem, lyapunov: str = "affine",
                          solver: str = "clarabel", margin: float = 1e-6,
                          split: bool = True) -> Certificate:
    """Robust stability for every ``s`` in [0, 1].

    Parameters
    ----------
    sys : AffineSystem
        The closed loop, affine in the load (two vertices, plus any tolerance corners).
    lyapunov : str
        ``"affine"``: Lyapunov matrix affine in the load; ``"common"``: one for the whole
        envelope.
    solver : str
        SDP solver (see :data:`~elevdesign.problem.choices.LMI_SOLVERS`).
    margin : float
        Strictness margin of the LMIs (scaled units).
    split : bool
        Certify the x and y families apart when the system decouples exactly (faster, same
        answer).
    """
    bare = AffineSystem(sys.E0, sys.E1, sys.A, sys.B * 0, np.zeros((0, sys.n)),
                        A_vertices=sys.A_vertices, A1=sys.A1)
    return _by_blocks(bare, "stability", lyapunov, solver, margin, split)


def gain_step(sys: AffineSystem, B_u: np.ndarray, cert: Certificate, solver: str = "clarabel",
              margin: float = 1e-6, force: tuple[np.ndarray, float] | None = None,
              gain_norm_limit: float | None = None) -> tuple[np.ndarray | None, str]:
    """One gain update of the P-K iteration: with ``cert``'s Lyapunov matrices fixed, the
    state feedback ``K`` (``u = -K x`` on the open loop ``sys``, both scaled) minimising the
    H-infinity bound. ``force = (X_list, c)``: keep ``K_i X^-1 K_i' <= c`` for each ``X`` in
    ``X_list`` (the force bound). ``gain_norm_limit`` bounds the Frobenius norm of ``K`` (the
    bound is flat in some gain directions; without a limit the solve can drift). Returns
    ``(K, status)`` (``K`` None on failure)."""
    pieces = _Pieces(sys, "hinf")
    P = (cert.matrices["P0"], cert.matrices["P1"])
    G = cert.matrices["G"]
    nu_ = B_u.shape[1]
    dK = cp.Variable((nu_, sys.n))
    mu = cp.Variable(nonneg=True)
    tau = cp.Variable(nonneg=True)
    A = sys.A - B_u @ dK
    dim_q = pieces.size()
    cons = _segment_constraints(pieces, P, mu, G, A, margin, tau, dim_q)
    if gain_norm_limit is not None:
        cons.append(cp.norm(dK, "fro") <= gain_norm_limit)
    if force is not None:
        X_list, c = force
        for X in X_list:
            for i in range(nu_):
                cons.append(cp.bmat([[X, dK[i:i + 1].T], [dK[i:i + 1], np.array([[c]])]]) >> 0)
    prob = cp.Problem(cp.Minimize(mu), cons)
    status, _, _ = _solve(prob, solver)
    if status not in ("optimal", "optimal_inaccurate") or dK.value is None:
        return None, status      # an inaccurate step is only a candidate: analysis checks it
    return np.asarray(dK.value), status
