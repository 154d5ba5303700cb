"""The built-in normal-equations interior-point method (elevdesign.certify.normal_ipm):
closed forms, a second solver (Clarabel, HiGHS), an infeasibility certificate, and the
sampled-loop certificates it solves by default."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog

from elevdesign.certify.normal_ipm import (
    STALL_WINDOW,
    ConeProgram,
    _primal_stalled,
    _PSDBlock,
    solve_cone_program,
    solve_cvxpy_problem,
)
from elevdesign.certify.sampled import sampled_certificate, sampled_certificates

from .test_certify_sampled import _first_order, _two_state


def test_svec_maps_scaling_and_symmetric_kronecker_are_exact():
    # svec (upper triangle by columns, off-diagonal x sqrt 2) keeps inner products; the
    # Kronecker matrix is the map v -> svec(Q mat(v) Q'); the Nesterov-Todd scaling makes
    # both s and z the same diagonal matrix
    rng = np.random.default_rng(0)
    n = 5
    b = _PSDBlock(n, slice(0, 15), sp.csr_matrix(np.zeros((15, 1))))
    X = rng.normal(size=(n, n))
    X = X + X.T
    Y = rng.normal(size=(n, n))
    Y = Y + Y.T
    A = rng.normal(size=(n, n))
    assert np.allclose(b.mat(b.vec(X)), X, atol=1e-15)
    assert b.vec(X) @ b.vec(Y) == pytest.approx(np.trace(X @ Y), rel=1e-13)
    assert np.allclose(b.kron(A) @ b.vec(X), b.vec(A @ X @ A.T), atol=1e-12)
    S = A @ A.T + np.eye(n)
    Z = Y @ Y.T + np.eye(n)
    w = b.scaling(b.vec(S), b.vec(Z))
    assert np.allclose(w.Rinv @ S @ w.Rinv.T, np.diag(w.lam), atol=1e-12)
    assert np.allclose(w.R.T @ Z @ w.R, np.diag(w.lam), atol=1e-12)
    # the eigenvalues of the scaled point are those of (S Z)^(1/2)
    assert np.sort(w.lam ** 2) == pytest.approx(np.sort(np.linalg.eigvals(S @ Z).real),
                                                rel=1e-10)


def test_largest_eigenvalue_sdp_matches_its_closed_form():
    # min t s.t. t I - A >= 0  ->  t = lambda_max(A)
    rng = np.random.default_rng(1)
    for n in (3, 6, 10):
        A = rng.normal(size=(n, n))
        A = A + A.T
        t = cp.Variable()
        prob = cp.Problem(cp.Minimize(t), [t * np.eye(n) - A >> 0])
        status, info = solve_cvxpy_problem(prob)
        assert status == "optimal" and info["ipm"] == "Solved"
        assert t.value == pytest.approx(np.linalg.eigvalsh(A).max(), rel=1e-7, abs=1e-8)


def test_a_stopped_iteration_returns_its_best_primal_feasible_point():
    # Stopped at the iteration limit with the AlmostSolved tests off: the least-objective
    # primal-feasible iterate with s'z <= feasible_gap |c'x| comes back as FeasiblePoint --
    # feasible (t I - A >= 0), so t >= lambda_max, and near it; with feasible_gap = 0, none
    rng = np.random.default_rng(1)
    A = rng.normal(size=(10, 10))
    A = A + A.T
    top = np.linalg.eigvalsh(A).max()
    t = cp.Variable()
    prob = cp.Problem(cp.Minimize(t), [t * np.eye(10) - A >> 0])
    off = {"almost_gap": 0.0, "almost_estimate": 0.0, "max_iterations": 4}
    status, info = solve_cvxpy_problem(prob, feasible_gap=1e-2, **off)
    assert status == "optimal" and info["ipm"] == "FeasiblePoint"
    assert np.linalg.eigvalsh(float(t.value) * np.eye(10) - A).min() >= -1e-9
    assert top <= float(t.value) <= top * (1 + 1e-2)           # measured 3.0e-5 above
    assert solve_cvxpy_problem(prob, feasible_gap=0.0, **off)[0] == "ipm: MaxIterations"


def test_linear_programs_match_highs():
    rng = np.random.default_rng(2)
    for _ in range(5):
        m, n = 12, 5
        A = rng.normal(size=(m, n))
        x0 = rng.uniform(0.5, 1.5, size=n)
        b = A @ x0 - rng.uniform(0.1, 1.0, size=m)       # x0 strictly feasible: A x >= b
        c = rng.uniform(0.5, 2.0, size=n)
        ref = linprog(c, A_ub=-A, b_ub=-b, bounds=[(0, None)] * n, method="highs")
        prog = ConeProgram(c, sp.csr_matrix(np.vstack([-A, -np.eye(n)])),
                           np.concatenate([-b, np.zeros(n)]), m + n, ())
        res = solve_cone_program(prog)
        assert res.status == "Solved"
        assert res.primal_objective == pytest.approx(ref.fun, rel=1e-7, abs=1e-8)


def test_lyapunov_hinf_lmis_match_clarabel():
    # the bounded-real LMI of random stable systems (the certificates' kind of SDP): the
    # same optimum as Clarabel to 1e-6
    rng = np.random.default_rng(3)
    for n in (4, 8):
        A = rng.normal(size=(n, n))
        A -= (np.abs(np.linalg.eigvals(A)).max() + 0.5) * np.eye(n)
        B, C = rng.normal(size=(n, 2)), rng.normal(size=(2, n))
        P = cp.Variable((n, n), symmetric=True)
        g = cp.Variable(nonneg=True)
        lmi = cp.bmat([[A.T @ P + P @ A + C.T @ C, P @ B], [B.T @ P, -g * np.eye(2)]])
        prob = cp.Problem(cp.Minimize(g), [lmi << -1e-6 * np.eye(n + 2),
                                           P >> 1e-6 * np.eye(n)])
        prob.solve(solver=cp.CLARABEL)
        ref = prob.value
        status, _info = solve_cvxpy_problem(prob)
        assert status == "optimal"
        assert g.value == pytest.approx(ref, rel=1e-6)


def test_an_infeasible_lmi_is_proven_infeasible():
    # x I <= -I with x >= 0: the returned z is a Farkas certificate (in the cone, G' z = 0,
    # h' z = -1)
    x = cp.Variable(nonneg=True)
    prob = cp.Problem(cp.Minimize(x), [x * np.eye(3) << -np.eye(3)])
    data, _chain, _inv = prob.get_problem_data(cp.CLARABEL)
    dims = data["dims"]
    prog = ConeProgram(data["c"], sp.csr_matrix(data["A"]), data["b"], dims.nonneg,
                       tuple(dims.psd))
    res = solve_cone_program(prog)
    assert res.status == "PrimalInfeasible"
    assert data["b"] @ res.z == pytest.approx(-1.0)
    assert np.linalg.norm(data["A"].T @ res.z) <= 1e-8
    assert res.z[:dims.nonneg].min() >= 0
    assert solve_cvxpy_problem(prob)[0] == "infeasible"


def test_a_primal_residual_that_stops_falling_ends_the_iteration():
    # (pres, dres, gap, ap, ad) per step: above the tolerance and down by less than 10 %
    # over the window -> stalled (the PD's infeasible global sector SDP: 0.49 -> 0.45 over
    # 80 steps); falling faster, feasible, or too few steps -> not
    def hist(pres):
        return [(p, 1.0, 1.0, 0.1, 0.1) for p in pres]

    flat = np.linspace(0.50, 0.46, STALL_WINDOW + 1)
    assert _primal_stalled(hist(flat), 1e-8)
    assert not _primal_stalled(hist(flat[1:]), 1e-8)                     # too short
    assert not _primal_stalled(hist(np.linspace(0.50, 0.44, STALL_WINDOW + 1)), 1e-8)
    assert not _primal_stalled(hist(np.r_[flat[:-1], 1e-9]), 1e-8)        # feasible now
    assert not _primal_stalled(hist(np.full(STALL_WINDOW + 1, 1e-12)), 1e-8)


def test_cones_it_does_not_handle_are_refused():
    x = cp.Variable(2)
    prob = cp.Problem(cp.Minimize(cp.sum(x)), [x == 1])
    assert solve_cvxpy_problem(prob) == ("ipm: unsupported cones",
                                         {"ipm": "unsupported cones"})


def test_sampled_certificates_with_the_ipm_bound_the_closed_forms():
    # the one-mass closed forms of test_certify_sampled, certified by the IPM: the same
    # truths bounded, and no looser than Clarabel's bounds (the IPM's points are checked by
    # the same a-posteriori eigenvalue test)
    c, m0, m1, T = 1.0, 1.0, 1.5, 0.05
    sys = _first_order(c, m0, m1, T)
    phi = np.exp(-c * T / np.linspace(m0, m1, 201))
    h2_true = np.sqrt((1 - phi) / (1 + phi)).max()
    ipm = sampled_certificates(sys, ("stability", "hinf", "h2"), solver="ipm", pieces=2)
    ref = sampled_certificates(sys, ("stability", "hinf", "h2"), solver="clarabel", pieces=2)
    assert ipm["stability"].certified and ipm["stability"].solver == "ipm"
    assert 1.0 * (1 - 1e-9) <= ipm["hinf"].bound <= ref["hinf"].bound * (1 + 1e-6)
    assert h2_true * (1 - 1e-9) <= ipm["h2"].bound <= ref["h2"].bound * (1 + 1e-6)
    # a tolerance box (Lyapunov matrix affine in load and spring factor): here the IPM's
    # point is a little looser (measured 2.63565 against 2.63442, 4.7e-4; its optimality is
    # estimated, not proven)
    box = _two_state((40.0, 60.0))
    a = sampled_certificate(box, "hinf", solver="ipm")
    b = sampled_certificate(box, "hinf", solver="clarabel")
    assert a.certified and b.bound * (1 - 0.05) <= a.bound <= b.bound * (1 + 1e-3)


def test_where_the_ipm_decides_nothing_clarabel_does(monkeypatch):
    import elevdesign.certify.normal_ipm as normal_ipm

    monkeypatch.setattr(normal_ipm, "solve_cvxpy_problem",
                        lambda prob, **_options: ("ipm: MaxIterations", {"ipm": "MaxIterations"}))
    cert = sampled_certificate(_first_order(1.0, 1.0, 1.5, 0.05), "hinf", solver="ipm")
    assert cert.certified and cert.solver == "clarabel"
    assert cert.details["ipm_attempt"] == "ipm: MaxIterations"
