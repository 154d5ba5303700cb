"""Experiment (not part of the tool): why the bundled car's comfort-LQG certificate SDPs do not
solve -- the fixed-load discrete bounded-real LMI of the same loop, in two state scalings.

Run: ``python docs/experiments/dynamic_law_conditioning.py [BLOCK] [--hybrid]`` (BLOCK 0: the
x family, default; 1: y; ~1 min per SDP; ``--hybrid`` adds the certificate's own SDP at the
same fixed load, built-in IPM, ~6 min). It takes the x (or y) block of
``dynamic_sampled_system(paper, comfort LQG, delay 1, comfort channel)``, freezes the load at
mid-envelope, and solves ``min gamma^2`` subject to the discrete bounded-real LMI of the
sampled loop ``(Phi, G, Cz)`` (``loop_matrices``) with Clarabel:

- in the certificate's units (the car energy-scaled, the law's states scaled to their steady
  variance, ``certify/dynamic_loop.py``);
- with every state rescaled to its peak gain from the rails over frequency (a diagonal
  similarity: the same loop and norm).

Measured 2026-12-21 (x block, 49 states, true H-infinity 0.10529 at mid-envelope): in the
certificate's units Clarabel ends ``NumericalError`` (19 steps, the objective stuck at
gamma ~0.25) and CVXOPT "singular KKT matrix"; SCS returns gamma 0.005 -- below the truth,
i.e. an infeasible point; the simple Lyapunov LMI ``Phi' P Phi - P < -I`` fails too (its
solution has eigenvalues 1 .. 7.7e6: the closed loop's 0.9 Hz mode at |z| = 0.9993 and the law's
states at peak gains 6-39 against the Wd filter's 0.001-0.003). Rescaled to the peak gains,
**Clarabel solves the discrete bounded-real LMI in 10-16 s to gamma 0.10541 (1.001x the truth)**,
P's eigenvalues 7.4e-3 .. 202 (y block, 53 states: 0.39769 against the true 0.39765, 31 s;
its certificate's units: Clarabel fails too). The certificate's hybrid (clock-dependent) SDP at the same
fixed load does not solve in either scaling: built-in IPM ``NumericalError`` at step 25 (gap
estimate 30) in the certificate's units, ``InsufficientProgress`` at step 43 over the whole
envelope rescaled; Clarabel (rescaled, fixed load, every knot positive) ``optimal_inaccurate``
after 17 steps, 642 s. Pinning the Finsler multiplier's null directions (``Y0 += N0' W``,
``W`` skew, a kernel of dimension 1 for the x block's two accelerations) changed nothing
(``NumericalError`` at step 30, as before). So neither the load dependence, nor Finsler's
multiplier, nor the scaling alone is the obstacle: the hybrid formulation's performance
terms for a loop with 24 law states held over the period are (its stability SDPs solve in 3-4
steps and certify; a fixed-level H-infinity feasibility SDP at 1.44x the truth stalls). The
tool now certifies a dynamic law's H-infinity / H2 on the discrete loop in these peak-gain
units, with a certified Taylor model of ``Phi(s)``, ``G(s)`` in the load, interval by
interval (``elevdesign.certify.law_intervals``, ``law_envelope``; docs/CERTIFICATES.md).
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace

import cvxpy as cp
import numpy as np

from elevdesign import load_problem
from elevdesign.certify import sampled
from elevdesign.certify.dynamic_loop import dynamic_law, dynamic_sampled_system
from elevdesign.certify.law_intervals import rail_peak_gains as peak_gains
from elevdesign.certify.sampled_loop import discrete_loop_norms
from elevdesign.control.factory import actuator_model
from elevdesign.model.descriptor import load_descriptor

PAPER = "problems/paper.toml"


def bounded_real(Phi: np.ndarray, G: np.ndarray, Cz: np.ndarray) -> tuple[str, float, float]:
    """``min gamma`` of the discrete bounded-real LMI (margin 1e-6), Clarabel: status, gamma,
    seconds."""
    n, nw = Phi.shape[0], G.shape[1]
    P = cp.Variable((n, n), symmetric=True)
    mu = cp.Variable(nonneg=True)
    M = cp.bmat([[Phi.T @ P @ Phi - P + Cz.T @ Cz, Phi.T @ P @ G],
                 [G.T @ P @ Phi, G.T @ P @ G - mu * np.eye(nw)]])
    prob = cp.Problem(cp.Minimize(mu), [(M + M.T) / 2 << -1e-6 * np.eye(n + nw), P >> 0])
    t0 = time.perf_counter()
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.SolverError as err:
        return f"solver error ({str(err)[:40]})", float("nan"), time.perf_counter() - t0
    return prob.status, float(np.sqrt(mu.value)), time.perf_counter() - t0


def main(argv: list[str]) -> None:
    block = int(argv[0]) if argv and argv[0].isdigit() else 0
    problem = load_problem(PAPER)
    act = actuator_model(problem)
    desc = load_descriptor(problem, act)
    lin = dynamic_law(problem, "lqg_comfort")
    T = lin.sample_time_s
    sd = dynamic_sampled_system(problem, desc, lin, act, T, 1, "comfort")
    b = sampled.split_sampled(sd)[block]
    Phi, G, Cz = b.loop_matrices(0.5)
    truth = discrete_loop_norms([(Phi, G, Cz)], T)[0][0]
    print(f"block {block}: {Phi.shape[0]} states, true H-infinity at mid-envelope {truth:.5f}",
          flush=True)
    print("certificate's units:", bounded_real(Phi, G, Cz), flush=True)
    d = peak_gains(Phi, G, T)
    print("peak-gain units:", bounded_real(Phi / d[:, None] * d[None, :], G / d[:, None],
                                           Cz * d[None, :]), flush=True)
    if "--hybrid" in argv:
        fixed = replace(b, E0=b.E(0.5), E1=np.zeros_like(b.E0), A=b.A_at(0.5), A1=None)
        h = sampled._Hybrid(fixed, "hinf")
        cert = sampled._attempt(h, "ipm", 1e-6, sampled.DEFAULT_PIECES, {}, 1.0, lean=True)
        print("hybrid SDP at the fixed load (built-in IPM):", cert.outcome, cert.status,
              f"{cert.solve_time_s:.0f} s", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
