"""Robust state-feedback gain of the active shoe over the whole load envelope.

P-K iteration on the certificate of :mod:`elevdesign.certify.lmi` (parameter-dependent Lyapunov
function in positions and momenta): starting from a stabilising gain (default the paper's
PD + compensation written as state feedback), alternately (a) fix the gain and find the
Lyapunov matrices with the smallest guaranteed H-infinity bound, (b) fix those matrices and
find the gain with the smallest bound (an LMI in the gain). Each step can only lower the
bound, so the result is never worse than the start, in the certified sense. The iteration is
a local method (the joint problem is not convex); it stops when the bound improves by less
than ``tolerance`` or after ``iterations`` rounds.

Force bound: for every rail input of energy ``|w|_2^2 <= disturbance_mm2_s`` the Lyapunov
level stays below ``mu |w|^2``, so ``|u_i| <= sqrt(mu |w|^2 K_i X(s)^-1 K_i')`` with
``X(s) = E(s)' P(s) E(s)``; both steps keep this below the force limit at the load
fractions ``FORCE_CHECK_S`` (a bound at those loads, not a certificate between them). The
bound is imposed only once the current gain meets it (a starting gain far above it, like the
PD's ~40 kN bound on the paper car, would make the first step infeasible); the result says
whether it was.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import SolverError
from ..model.descriptor import LoadDescriptor
from .lmi import Certificate, central_certificate, gain_step, hinf_certificate
from .robust_loop import LinearController, _scales, affine_system

__all__ = ["RobustGain", "synthesize_robust_gain", "FORCE_CHECK_S"]

FORCE_CHECK_S = (0.0, 0.25, 0.5, 0.75, 1.0)


@dataclass
class RobustGain:
    """Result of :func:`synthesize_robust_gain`."""

    controller: LinearController
    certificate: Certificate
    history: list[float] = field(default_factory=list)
    force_bound_N: float = float("nan")
    iterations: int = 0
    time_s: float = 0.0
    stopped_because: str = ""
    force_bound_imposed: bool = False


def _force_bound(sys, K_scaled: np.ndarray, cert: Certificate, energy: float) -> float:
    P0, P1, mu = cert.matrices["P0"], cert.matrices["P1"], cert.bound ** 2
    worst = 0.0
    for s in FORCE_CHECK_S:
        E = sys.E(s)
        X = E.T @ (P0 + s * P1) @ E
        for k in K_scaled:
            worst = max(worst, float(k @ np.linalg.solve(X, k)))
    return float(np.sqrt(mu * energy * worst))


def synthesize_robust_gain(desc: LoadDescriptor, start: LinearController, output: str,
                           force_limit_N: float, disturbance_mm2_s: float,
                           iterations: int = 8, tolerance: float = 2e-3,
                           solver: str = "clarabel", gain_growth: float = 3.0,
                           centering: float = 1.05) -> RobustGain:
    """Robust state feedback minimising the guaranteed H-infinity bound (see module doc).

    Parameters
    ----------
    desc : LoadDescriptor
        The car in body-fixed coordinates, affine in the load.
    start : LinearController
        The gain the P-K iteration starts from (usually the PD).
    output : str
        Performance channel (see :data:`~elevdesign.problem.choices.CERTIFIED_OUTPUTS`).
    force_limit_N : float
        Largest force magnitude of a motor, N.
    disturbance_mm2_s : float
        Rail-input energy of the force-bound check, mm^2 s.
    iterations : int
        Largest number of P-K rounds.
    tolerance : float
        Stop when the bound improves by less than this fraction.
    solver : str
        SDP solver (see :data:`~elevdesign.problem.choices.LMI_SOLVERS`).
    gain_growth : float
        Cap on the gain norm, as a multiple of the start gain's.
    centering : float
        Centre the Lyapunov matrix before each gain step.

    Raises
    ------
    SolverError
        If the starting gain cannot be certified (nothing to improve from).
    """
    t0 = time.perf_counter()
    S, _ = _scales(desc)
    open_sys = affine_system(desc, desc.A, output)
    R = _scales(desc)[1]
    B_u = np.diag(R) @ desc.B_u                          # u in N, x scaled
    K = start.state_feedback(desc) @ np.diag(S)          # scaled gain
    cert = hinf_certificate(affine_system(desc, desc.A - desc.B_u @ K @ np.diag(1 / S), output),
                            solver=solver, split=False)
    if not cert.certified:
        raise SolverError(solver, cert.status, "the starting gain has no certificate; start "
                                               "from a stabilising, certifiable gain")
    history = [cert.bound]
    best = (K, cert)
    reason = f"{iterations} rounds"
    rounds = 0
    imposed = False
    for _round in range(1, iterations + 1):
        rounds = _round
        mu_prev = best[1].bound ** 2
        c = force_limit_N ** 2 / (mu_prev * disturbance_mm2_s)
        Xs = [open_sys.E(s).T @ (best[1].matrices["P0"] + s * best[1].matrices["P1"])
              @ open_sys.E(s) for s in FORCE_CHECK_S]
        X_ok = _force_bound(open_sys, best[0], best[1], disturbance_mm2_s) <= force_limit_N
        imposed = imposed or X_ok
        center = central_certificate(
            affine_system(desc, desc.A - desc.B_u @ best[0] @ np.diag(1 / S), output),
            mu_prev * centering ** 2, solver=solver)
        if not center.certified:
            reason = f"centring: {center.status}"
            break
        K_new, status = gain_step(open_sys, B_u, center, solver,
                                  force=(Xs, c) if X_ok else None,
                                  gain_norm_limit=gain_growth * max(np.linalg.norm(K), 1.0))
        if K_new is None:
            reason = f"gain step: {status}"
            break
        cert_new = hinf_certificate(
            affine_system(desc, desc.A - desc.B_u @ K_new @ np.diag(1 / S), output), solver=solver,
            split=False)
        if not cert_new.certified or cert_new.bound >= best[1].bound * (1 - tolerance):
            if cert_new.certified and cert_new.bound < best[1].bound:
                best = (K_new, cert_new)
                history.append(cert_new.bound)
            reason = "converged" if cert_new.certified else f"analysis: {cert_new.status}"
            break
        best = (K_new, cert_new)
        history.append(cert_new.bound)
    K_best, cert_best = best
    controller = LinearController("robust", state_gain=K_best @ np.diag(1 / S))
    return RobustGain(controller=controller, certificate=cert_best, history=history,
                      force_bound_N=_force_bound(open_sys, K_best, cert_best, disturbance_mm2_s),
                      iterations=rounds, time_s=time.perf_counter() - t0, stopped_because=reason,
                      force_bound_imposed=imposed)
