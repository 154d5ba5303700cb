"""The design optimiser's pieces against independent references (fast tests)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

from elevdesign.design.casadi_linalg import expm, sampled_noise, squarings_for, stationary_covariance, zoh
from elevdesign.design.model import design_function, parameter_vector, variable_values
from elevdesign.design.optimize import solve_minmax
from elevdesign.design.verify import exact_terms
from elevdesign.model.lagrange import EnergySystem, second_order_matrices, symbolic_state_space

from .conftest import short_problem


def test_expm_and_covariance_match_scipy(paper_plant):
    A = paper_plant.A
    M = ca.MX.sym("M", *A.shape)
    dt = 0.01
    E = ca.Function("e", [M], [expm(M * dt, squarings_for(np.abs(A).sum(0).max() * dt))])(A)
    np.testing.assert_allclose(np.asarray(E), scipy.linalg.expm(A * dt), atol=1e-11)
    G = paper_plant.B[:, :8] @ paper_plant.B[:, :8].T
    Ad, Qd = sampled_noise(M, ca.MX(G), 0.005, squarings_for(np.abs(A).sum(0).max() * 0.01))
    P = np.asarray(ca.Function("p", [M], [stationary_covariance(Ad, Qd, 28)])(A))
    ref = scipy.linalg.solve_continuous_lyapunov(A, -G)
    np.testing.assert_allclose(P, ref, atol=1e-10 * np.abs(ref).max())
    Bm = ca.MX.sym("B", A.shape[0], 1)
    Ad2, Bd2 = zoh(M, Bm, dt, 8)
    from elevdesign import discretize_zoh

    d = discretize_zoh(A, paper_plant.B[:, :1], paper_plant.C, paper_plant.D[:, :1], dt)
    out = ca.Function("z", [M, Bm], [Ad2, Bd2])(A, paper_plant.B[:, :1])
    np.testing.assert_allclose(np.asarray(out[1]), d.Bd, atol=1e-12)


def test_design_gradient_matches_finite_differences():
    # Acceptance: CasADi's derivatives of the design terms equal central differences, for
    # the passive and the active model, in every variable. Passive trajectory terms: step
    # 1e-5 of each variable, 5e-5 relative. The ride terms (Van Loan covariance) and the
    # active model (the lag's 1/tau makes the exponentials stiff) carry ~1e-6..1e-9
    # relative round-off, which swamps small steps: steps 1e-3 (active) and 1e-2 (ride)
    # with Richardson extrapolation, 1e-3..2e-3 relative.
    problem = short_problem(8.0)
    x0 = variable_values(problem)
    p0 = parameter_vector(problem, 800.0)
    for active in (False, True):
        F, names, _ = design_function(problem, active)
        th = ca.MX.sym("th", 9)
        terms = F(th, p0)[0]
        scale = ca.DM(np.asarray(F(x0, p0)[0]).ravel())
        traj = (1e-3, 1e-3) if active else (1e-5, 5e-5)
        for group, rel_step, tol in ((False, *traj), (True, 1e-2, 2e-3)):
            rows = [k for k, n in enumerate(names) if n.startswith("ride") == group]
            w = ca.DM(np.linspace(1.0, 2.0, len(rows)))
            J = ca.dot(w, terms[rows] / scale[rows])
            f = ca.Function("f", [th], [J, ca.gradient(J, th)])
            grad = np.asarray(f(x0)[1]).ravel()
            def central(k, h, f=f):
                xp, xm = x0.copy(), x0.copy()
                xp[k] += h
                xm[k] -= h
                return (float(f(xp)[0]) - float(f(xm)[0])) / (2 * h)

            for k in range(9):
                h = rel_step * max(abs(x0[k]), 1.0)
                # Richardson: removes the h^2 truncation term (the active response is
                # strongly curved in the compensation gain near 1)
                fd = (4 * central(k, h / 2) - central(k, h)) / 3
                assert grad[k] == pytest.approx(fd, rel=tol, abs=1e-9), (active, group, k)


def test_design_model_matches_exact_verification(paper):
    # The optimiser's ride term (CasADi doubling) equals the verification's (scipy
    # Lyapunov); its smoothed pulse peak lies above the exact 1 ms peak by at most the
    # log-sum-exp bound, ref * ln(N) / sharpness (ref = 1 cm, N samples).
    x0 = variable_values(paper)
    F, names, _cons = design_function(paper, False)
    for load in (0.0, 1600.0):
        smooth = dict(zip(names, np.asarray(F(x0, parameter_vector(paper, load))[0]).ravel(),
                          strict=True))
        exact = exact_terms(paper, x0, [load], False)[0]
        cons = dict(zip(_cons, np.asarray(F(x0, parameter_vector(paper, load))[1]).ravel(),
                        strict=True))
        for loc in [f"{ax}{i}" for ax in "xy" for i in (1, 2, 3, 4)]:
            for key in (f"ride_stroke_{loc}", f"ride_roller_force_{loc}"):
                unit = "_m" if "stroke" in key else "_N"
                assert cons[key + unit] == pytest.approx(exact[key], rel=1e-5)
        for ax in "xy":
            assert smooth[f"ride_acc_{ax}"] == pytest.approx(exact[f"ride_acc_{ax}"], rel=1e-5)
            n_samples = int(round(paper.simulation.duration_s / paper.design.dt_s))
            bound = 0.01 * np.log(n_samples) / paper.design.smooth_max_sharpness
            assert 0.0 <= smooth[f"pulse_peak_{ax}"] - exact[f"pulse_peak_{ax}"] <= bound
            assert smooth[f"pulse_iae_{ax}"] == pytest.approx(exact[f"pulse_iae_{ax}"], rel=0.01)


def test_optimiser_recovers_h2_optimal_damping_of_one_dof():
    # Acceptance: a mass on a spring and damper to a base with white-noise acceleration
    # (intensity 1). The absolute acceleration's H2 norm squared is wn (zeta + 1/(4 zeta)),
    # minimal at zeta = 1/2, i.e. c* = sqrt(k m). Built through the energy -> Lagrange
    # path, H2 by the optimiser's covariance, solved by the optimiser's IPOPT core.
    m, k = 50.0, 2.0e4
    q, qd, qdd = ca.SX.sym("q", 1), ca.SX.sym("qd", 1), ca.SX.sym("qdd", 1)
    a_base = ca.SX.sym("a", 1)      # base acceleration, entering as an inertial force
    c = ca.SX.sym("c")
    empty = ca.SX.sym("e", 0)
    system = EnergySystem(q=q, qd=qd, w=empty, wd=empty, f=a_base, params=c,
                          kinetic=0.5 * m * qd[0] ** 2, potential=0.5 * k * q[0] ** 2,
                          dissipation=0.5 * c * qd[0] ** 2, virtual_work=-m * a_base[0] * q[0])
    ss = symbolic_state_space(system, second_order_matrices(system), qdd,
                              ca.vertcat(qdd[0] + a_base[0]))   # absolute acceleration
    fss = ca.Function("ss", [c], [ss.A, ss.B, ss.C, ss.D])
    assert float(ca.DM(fss(1.0)[3])[0]) == 0.0  # strictly proper: H2 finite
    s = ca.MX.sym("s", 1)
    c_lo, c_hi = 10.0, 5000.0
    c_of_s = c_lo + s * (c_hi - c_lo)
    A, B, C, _ = fss(c_of_s)
    Ad, Qd = sampled_noise(A, B @ B.T, 0.005, 6)
    P = stationary_covariance(Ad, Qd, 24)
    h2sq = C @ P @ C.T
    res = solve_minmax(s, [h2sq], ca.MX.zeros(0, 1), np.array([0.9]))
    assert res.best.success
    c_opt = c_lo + res.best.values[0] * (c_hi - c_lo)
    assert c_opt == pytest.approx(np.sqrt(k * m), rel=0.01)
    wn = np.sqrt(k / m)
    assert res.best.objective == pytest.approx(wn * (0.5 + 1 / 2.0), rel=1e-4)


def test_ride_covariance_agrees_with_a_kronecker_solve(paper, monkeypatch):
    # The verification's ride covariance (balanced Bartels-Stewart) against the plain
    # Kronecker-product linear solve of A P + P A' = Q, on the stiff ride system of the full
    # car (condition number ~1e9): scipy's unbalanced solve missed by 3e-6 here.
    import elevdesign.design.verify as verify

    # Both solves: the covariance and the top/bottom cross covariance (not symmetric).
    seen = []
    real = verify._lyapunov

    def spy(A, Q, symmetric=True):
        seen.append((A, Q, symmetric))
        return real(A, Q, symmetric)

    monkeypatch.setattr(verify, "_lyapunov", spy)
    verify.exact_terms(paper, variable_values(paper), [1600.0], False)
    assert [sym for *_, sym in seen] == [True, False]
    for A, Q, symmetric in seen:
        n = A.shape[0]
        kron = np.kron(np.eye(n), A) + np.kron(A, np.eye(n))
        P_ref = np.linalg.solve(kron, Q.reshape(-1)).reshape(n, n)
        P = real(A, Q, symmetric)
        assert np.linalg.cond(A) > 1e8
        np.testing.assert_allclose(P, P_ref, rtol=0, atol=1e-11 * np.abs(P_ref).max())


def test_joint_step_shaping_matches_the_simulated_rail_joints():
    # Independent check of the ride model's joint component: the ride excitation generator
    # (random level per 5 m section) with the profile switched off, its Welch spectrum at
    # 2-20 Hz against the leaky integrator's 2 q / (omega^2 + a^2) (one-sided), and its
    # variance against q / (2 a).
    from dataclasses import replace

    from scipy.signal import welch

    from elevdesign import load_problem
    from elevdesign.design.model import ride_shaping
    from elevdesign.sim.excitation import ride

    from .conftest import PAPER

    problem = load_problem(PAPER, ["scenarios.ride_10.psd_level_m3=0",
                                   "simulation.duration_s=600", "simulation.dt_s=0.005",
                                   "actuator.sample_time_s=0.005"])
    sc = problem.scenario("ride_10")
    (_, _), (a, q) = ride_shaping(problem)
    t = np.arange(0, 600.0, 0.005)
    rails = np.concatenate([ride(t, replace(sc, seed=k), 4.6).rail_m for k in range(4)])
    f, S = welch(rails[:, 0] - rails[:, 0].mean(), fs=200.0, nperseg=4096)
    band = (f > 2) & (f < 20)
    model = 2 * q / ((2 * np.pi * f[band]) ** 2 + a ** 2)
    assert np.median(S[band] / model) == pytest.approx(1.0, abs=0.2)
    assert rails[:, 0].var() == pytest.approx(q / (2 * a), rel=0.25)


def test_delayed_ride_h2_matches_a_frequency_domain_integral(paper):
    # Independent of both covariance methods: the variance of the Wd-weighted floor
    # acceleration as (1/pi) integral_0^inf sum_sources |H_top + H_bottom e^{-j w T}|^2
    # |shaping|^2 q dw on a dense grid (the bottom shoe sees the top shoe's rail T later).
    from scipy import signal as sps

    from elevdesign.analysis.ride_quality import wd_zpk
    from elevdesign.design.model import ride_delay_pairs, ride_delay_s, ride_shaping
    from elevdesign.model.plant import build_plant

    plant = build_plant(paper, 0.0)
    exact = exact_terms(paper, variable_values(paper), [0.0], False)[0]
    T = ride_delay_s(paper)
    assert T == pytest.approx((paper.car.a_m + paper.car.b_m) / 10.0)
    # piecewise-uniform grid: fine enough for e^{-j w T} (period 2 pi / T = 13.7 rad/s)
    w = np.concatenate([np.linspace(1e-4, 1.0, 4000), np.linspace(1.0, 300.0, 60000)[1:],
                        np.linspace(300.0, 2e4, 100000)[1:]])
    s = 1j * w
    lam, V = np.linalg.eig(plant.A)      # H(s) = C V (s - lam)^-1 V^-1 B, modes distinct
    VinvB = np.linalg.solve(V, plant.B[:, plant.rail_input_indices])
    _, wd = sps.freqs_zpk(*wd_zpk(), worN=w)
    for ax in ("x", "y"):
        cv = plant.C[plant.output_index(f"acc_floor_{ax}_m_s2")] @ V
        h = ((cv[None, :] / (s[:, None] - lam[None, :])) @ VinvB) * wd[:, None]
        integrand = np.zeros(w.size)
        for top, bottom in ride_delay_pairs():
            pair = np.abs(h[:, top] + h[:, bottom] * np.exp(-s * T)) ** 2
            for corner, q in ride_shaping(paper):
                integrand += pair * q / (w ** 2 + corner ** 2)
        var = np.trapezoid(integrand, w) / np.pi
        assert np.sqrt(var) == pytest.approx(exact[f"ride_acc_{ax}"], rel=1e-8)  # 1e-11 seen


@pytest.mark.parametrize("shoe", ["paper", "stiff"])
def test_ride_h2_matches_time_domain_rides(paper, shoe):
    # The optimiser's ride term (exact H2 of the rail model, top/bottom delay included)
    # against what the verification's simulator measures: eight 70 s rides at 10 m/s
    # (profile, joints and the (a+b)/v delay as synthesised), Wd RMS after 10 s. Measured:
    # H2 within 5 % of the mean (before the delay was modelled: 30-70 % over). Strokes: RMS
    # and the ride extreme of the budget against the rides' RMS and largest values.
    from dataclasses import replace

    from elevdesign.analysis.ride_quality import wd_filter
    from elevdesign.model.plant import build_plant
    from elevdesign.sim.excitation import ride
    from elevdesign.sim.simulator import simulate

    problem = paper
    if shoe == "stiff":
        problem = replace(paper, shoes=replace(paper.shoes, ke_x=8e4, ke_y=1.1e5,
                                               ce_x=5000.0, ce_y=5000.0))
    sc = problem.scenario(problem.design.ride_scenario)
    dt = 1e-3
    t = np.arange(0.0, 70.0, dt)
    rides = [ride(t, replace(sc, seed=seed), problem.car.a_m + problem.car.b_m)
             for seed in range(8)]
    h2 = exact_terms(problem, variable_values(problem), [0.0], False)[0]
    res = simulate(build_plant(problem, 0.0), rides, store_states=False)
    for ax in ("x", "y"):
        rms = np.array([np.sqrt(np.mean(wd_filter(res.signal(f"acc_floor_{ax}_m_s2", 0, k),
                                                  dt)[10000:] ** 2)) for k in range(8)])
        assert h2[f"ride_acc_{ax}"] == pytest.approx(rms.mean(), rel=0.08)
        for i in (1, 2):   # the stroke's ride extreme: ride_peak_factor x its RMS
            deltas = [res.signal(f"delta_{ax}{i}_m", 0, k)[10000:] for k in range(8)]
            rms = np.mean([np.sqrt(np.mean(d ** 2)) for d in deltas])
            largest = np.mean([np.abs(d).max() for d in deltas])
            h2_rms = h2[f"ride_stroke_{ax}{i}"] / problem.design.ride_peak_factor
            # measured: H2 0-18 % above (x), -3..+1 % (y): the leaky integrator's flat
            # spectrum below the longest wavelength, which the synthesised rails lack
            assert 0.95 * rms <= h2_rms <= 1.2 * rms
            # the default factor gives the mean largest stroke of a 60 s run: measured -7 %
            # (y) to +18 % (x, the RMS above)
            assert 0.9 * largest <= h2[f"ride_stroke_{ax}{i}"] <= 1.25 * largest


def test_coarse_tail_of_the_trajectories_agrees_with_every_step(paper, monkeypatch):
    # The optimiser samples the tail (input constant: after the pulse, and after the step's
    # jump) every fifth step, exactly; against every step: the pulse's peaks and strokes
    # (early) equal to 1e-6 (the log-sum-exp sums fewer tail samples), the step's (whose
    # static offset lasts into the tail) to 1e-3, integrals within 0.5 %, the step's peak
    # about its final value (the last sample is 2 steps earlier and the paper's soft yaw has
    # not settled at 30 s) within 1 %.
    import elevdesign.design.model as dm
    from elevdesign import load_problem

    from .conftest import PAPER

    problem = load_problem(PAPER, ["design.weights.step_peak=1"])
    x0 = variable_values(problem)
    pv = parameter_vector(problem, 800.0)
    F, names, cons_names = design_function(problem, False)
    coarse = dict(zip(names + cons_names, np.r_[np.asarray(F(x0, pv)[0]).ravel(),
                                                 np.asarray(F(x0, pv)[1]).ravel()], strict=True))
    monkeypatch.setattr(dm, "_TAIL_STRIDE", 1)
    F1, _, _ = design_function(problem, False)
    every = dict(zip(names + cons_names, np.r_[np.asarray(F1(x0, pv)[0]).ravel(),
                                                np.asarray(F1(x0, pv)[1]).ravel()], strict=True))
    assert "step_peak_x" in coarse
    for key, value in every.items():
        if "iae" in key or "settling" in key:
            assert coarse[key] == pytest.approx(value, rel=5e-3), key
        elif key.startswith("step_peak"):
            assert coarse[key] == pytest.approx(value, rel=1e-2), key
        elif key.startswith("step"):
            assert coarse[key] == pytest.approx(value, rel=1e-3), key
        elif key.startswith("pulse"):
            assert coarse[key] == pytest.approx(value, rel=1e-6), key
