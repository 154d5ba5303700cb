"""Rail preview: the rail walk's spectrum, the fixed-lag smoother against the Kalman filter of
the model augmented with the delay line, and the preview's rows against the ride's geometry."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from elevdesign.control.factory import actuator_model
from elevdesign.control.rail_preview import RailPreview, rail_walk
from elevdesign.errors import ModelError
from elevdesign.model.plant import build_plant
from elevdesign.sim.rail_profile import PowerLawPSD, synthesize_profile

from .conftest import PAPER


@pytest.fixture(scope="module")
def car(paper):
    act = actuator_model(paper)
    return build_plant(paper, 0.0, actuators=act.locations), act


def test_rail_walk_has_the_spectrum_of_the_synthesised_rail(paper):
    """The walk's one-sided spectrum equals the Welch estimate of a long synthesised rail
    (PSD part and joint steps, at 10 m/s): each Welch point over 1-10 Hz within 20 % (its
    scatter, ~250 segments), their mean within 5 %; with no joints the walk matches the
    analytic PSD to 4 % over 1-10 Hz (the corner at 0.2 Hz)."""
    ride = paper.scenarios["ride_10"]
    dt, v = 1e-3, ride.speed_m_s
    step, tau = rail_walk(ride, dt)
    f = np.linspace(1.0, 10.0, 10)
    walk = 2 * step ** 2 / dt / (tau ** -2 + (2 * np.pi * f) ** 2)
    smooth_only = replace(ride, joint_offset_rms_m=0.0)
    s0, tau0 = rail_walk(smooth_only, dt)
    analytic = ride.psd_level_m3 * (f / v / ride.psd_reference_cycles_per_m) ** -2 / v
    walk0 = 2 * s0 ** 2 / dt / (tau0 ** -2 + (2 * np.pi * f) ** 2)
    np.testing.assert_allclose(walk0, analytic, rtol=0.04)
    psd = PowerLawPSD(ride.psd_level_m3, ride.psd_reference_cycles_per_m, ride.psd_exponent,
                      1 / ride.max_wavelength_m, 1 / ride.min_wavelength_m)
    rng = np.random.default_rng(3)
    spacing = v * dt
    profile = synthesize_profile(0.0, 20_000.0, spacing, psd, ride.section_length_m,
                                 ride.joint_offset_rms_m, rng)
    x = profile(np.arange(0.0, 20_000.0, spacing))
    freq, welch = scipy.signal.welch(x, fs=1 / dt, nperseg=2 ** 14)
    measured = np.interp(f, freq, welch)
    np.testing.assert_allclose(measured, walk, rtol=0.20)
    assert abs(np.mean(measured / walk) - 1.0) < 0.05


def test_rail_walk_refuses_a_ride_without_rail(paper):
    flat = replace(paper.scenarios["ride_10"], psd_level_m3=0.0, joint_offset_rms_m=0.0)
    with pytest.raises(ModelError, match="rail walk"):
        rail_walk(flat, 1e-3)


def test_smoother_is_the_kalman_filter_of_the_delay_line_model(car):
    """The fixed-lag smoother's estimates of the top rails 0..L samples back equal the
    steady-state Kalman filter of the model augmented with the delay line of the top rails
    (an independent DARE, scipy's), on random measurements, to 1e-6 of their size: the two
    DAREs agree to ~1e-9 and the lagged gains to ~4e-8 (the residuals of the solvers; a wrong
    gain formula is off by O(1))."""
    plant, act = car
    lag = 4
    prev = RailPreview(plant, act, delay_s=lag * 1e-3, rail_step_m=2e-5,
                       rail_time_constant_s=0.8)
    kf = prev.filter
    n, nt = kf.A.shape[0], prev.top.size
    top_rows = kf.n_plant + prev.top
    A = np.zeros((n + lag * nt, n + lag * nt))
    A[:n, :n] = kf.A
    A[n:n + nt, top_rows] = np.eye(nt)                     # d_1(k+1) = w_top(k)
    for i in range(1, lag):
        A[n + i * nt:n + (i + 1) * nt, n + (i - 1) * nt:n + i * nt] = np.eye(nt)
    B = np.vstack([kf.B, np.zeros((lag * nt, kf.B.shape[1]))])
    C = np.hstack([kf.C, np.zeros((kf.C.shape[0], lag * nt))])
    Q = scipy.linalg.block_diag(kf.process_covariance, np.zeros((lag * nt, lag * nt)))
    P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, kf.measurement_covariance)
    L = P @ C.T @ np.linalg.inv(C @ P @ C.T + kf.measurement_covariance)
    rng = np.random.default_rng(0)
    ys = rng.normal(size=(300, 2, C.shape[0])) * 1e-4
    fs = rng.normal(size=(300, 2, B.shape[1])) * 50.0
    state, z, worst, scale = prev.start(), None, 0.0, 0.0
    for k in range(300):
        ahead = prev.rails_ahead(state, ys[k], fs[k - 1] if k else np.zeros_like(fs[0]))
        f_prev = fs[k - 1] if k else np.zeros_like(fs[0])
        zp = np.zeros((2, A.shape[0])) if z is None else z @ A.T + f_prev @ B.T
        z = zp + (ys[k] - zp @ C.T - f_prev @ kf.D.T) @ L.T
        if k < 200:            # the smoother's gains are steady-state ones: from sample 200
            continue
        ring = state["ring"]
        for i in range(lag + 1):
            est = z[:, top_rows] if i == 0 else z[:, n + (i - 1) * nt:n + i * nt]
            mine = ring[:, (k - i) % (lag + 1)]
            worst = max(worst, float(np.abs(mine - est).max()))
            scale = max(scale, float(np.abs(est).max()))
        # the bottom shoes' rows are the top estimates L - j samples back
        for j in range(lag):
            np.testing.assert_array_equal(ahead[:, j, prev._bottom],
                                          ring[:, (k - lag + j) % (lag + 1)][:, prev._bottom_top])
    assert worst <= 1e-6 * scale, (worst, scale)


def test_rails_ahead_rows_follow_the_walk_beyond_what_is_known(car):
    """Top shoes: the filter's estimate now times a^j; bottom shoes past the delay: the top
    shoe's estimate now; the span is L + 1 rows."""
    plant, act = car
    prev = RailPreview(plant, act, delay_s=0.05, rail_step_m=2e-5, rail_time_constant_s=0.8)
    state = prev.start()
    rng = np.random.default_rng(1)
    for _ in range(3):
        out = prev.rails_ahead(state, rng.normal(size=(3, 16)) * 1e-4, np.zeros((3, 2)))
    assert out.shape == (3, 51, 8)
    w_now = state["z"][:, prev.filter.n_plant:]
    a = prev.decay
    np.testing.assert_allclose(out[:, :, prev.top], w_now[:, None, prev.top]
                               * a ** np.arange(51)[None, :, None], rtol=1e-14)
    np.testing.assert_allclose(out[:, 50, prev._bottom], w_now[:, prev.source[prev._bottom]],
                               rtol=1e-14)
    with pytest.raises(ModelError, match="under one sample"):
        RailPreview(plant, act, delay_s=1e-4, rail_step_m=2e-5, rail_time_constant_s=0.8)


def test_washout_is_a_one_pole_high_pass_of_every_row(car):
    # the washed rails are the unwashed ones through y = x - low, low[k] = low[k-1] +
    # alpha (x[k] - low[k-1]), low[0] = x[0] (scipy's lfilter here); the corner is -3 dB
    plant, act = car
    kw = dict(delay_s=0.02, rail_step_m=2e-5, rail_time_constant_s=0.8)
    plain, washed = RailPreview(plant, act, **kw), RailPreview(plant, act, washout_hz=1.0, **kw)
    sp, sw = plain.start(), washed.start()
    rng = np.random.default_rng(3)
    xs, ys = [], []
    for _ in range(400):
        y, f = rng.normal(size=(2, 16)) * 1e-4, rng.normal(size=(2, 2)) * 10.0
        xs.append(plain.rails_ahead(sp, y, f))
        ys.append(washed.rails_ahead(sw, y, f))
    x, yw = np.stack(xs), np.stack(ys)                    # time, runs, rows, rails
    alpha = 1 - np.exp(-2 * np.pi * 1.0 * 1e-3)
    low = scipy.signal.lfilter([alpha], [1, -(1 - alpha)], x, axis=0, zi=(1 - alpha) * x[:1])[0]
    np.testing.assert_allclose(yw, x - low, rtol=1e-12, atol=1e-12 * np.abs(x).max())
    assert np.all(yw[0] == 0)
    _, h = scipy.signal.freqz([1 - alpha, -(1 - alpha)], [1, -(1 - alpha)], worN=[1.0], fs=1e3)
    assert abs(h[0]) == pytest.approx(2 ** -0.5, rel=1e-2)
    with pytest.raises(ModelError, match="washout_hz"):
        RailPreview(plant, act, washout_hz=-1.0, **kw)


def _preview_mpc(paper, plant, act, horizon: int, prev: RailPreview):
    from elevdesign.control.factory import _kalman_filter, comfort_cost
    from elevdesign.control.mpc import MPCController
    cost = comfort_cost(paper)
    settings = replace(paper.control.mpc, horizon=horizon, stroke_check_steps=min(4, horizon),
                       force_weight=cost.force_weight, stroke_penalty=cost.stroke_penalty)
    return MPCController(plant, act, cost.output_weights, settings,
                         sample_time_s=paper.actuator.sample_time_s,
                         stroke_limit_m=cost.stroke_limit_m,
                         estimator=_kalman_filter(paper, plant, act), rail_preview=prev)


def test_unconstrained_preview_mpc_is_the_infinite_horizon_preview_law(paper, car):
    """With no constraint active the comfort MPC's first move under preview equals the LQ
    preview law ``u = -K x - M^-1 B' (P B_w w_0 + s_1)``, ``s_k = (A - BK)' (P B_w w_k +
    s_{k+1})`` swept back over the rails ahead and 20,000 samples of their decay (an
    independent recursion), to 1e-9; and the same for horizons 5 and 20 (the terminal term
    is the exact cost to go)."""
    plant, act = car
    prev = RailPreview(plant, act, delay_s=0.1, rail_step_m=2e-5, rail_time_constant_s=0.8)
    rng = np.random.default_rng(4)
    W = rng.normal(size=(prev.span, 8)) * 2e-4
    moves, x_car = [], rng.normal(size=plant.A.shape[0] + 2) * 1e-5   # car and motor lags
    for horizon in (5, 20):
        mpc = _preview_mpc(paper, plant, act, horizon, prev)
        x0 = np.zeros(mpc._A.shape[0])
        x0[:mpc._weighted.n_plant] = x_car[:mpc._weighted.n_plant]
        plan, ok = mpc.solve(x0, rail_m=W)
        assert ok and np.abs(plan).max() < act.force_limit_N      # unconstrained
        moves.append(plan[0])
        A, B, Bw, P, K = mpc._A, mpc._B, mpc._weighted.B[:, plant.rail_input_indices], \
            mpc._P, mpc.lqr_K
        acl_t = (A - B @ K).T
        rails = np.vstack([W, W[-1] * prev.decay ** np.arange(1, 20_001)[:, None]])
        s = np.zeros(A.shape[0])
        for w in rails[:0:-1]:                      # s_1 from the far end back
            s = acl_t @ (P @ Bw @ w + s)
        M = mpc._R + B.T @ P @ B
        law = -K @ x0 - np.linalg.solve(M, B.T @ (P @ Bw @ W[0] + s))
        np.testing.assert_allclose(plan[0], law, rtol=1e-9, atol=1e-9 * np.abs(law).max())
    np.testing.assert_allclose(moves[0], moves[1], rtol=1e-9)
    with pytest.raises(ModelError, match="span"):
        mpc.solve(x0, rail_m=W[:-1])


def test_compare_runs_the_comfort_preview_mpc_when_asked_and_states_its_robustness(tmp_path):
    # opt-in: not in the default list; asked for, it rides the protocol designed at each
    # load, its 1.5x statement and its simulated corner check are in the checks and report
    from elevdesign.problem.choices import OPT_IN_CONTROLLERS
    from elevdesign.problem.loader import load_problem
    from elevdesign.report.compare import write_comparison
    from elevdesign.studies.compare import run_comparison
    from elevdesign.studies.ride_protocol import RideProtocol

    assert "mpc_comfort_preview" in OPT_IN_CONTROLLERS
    problem = load_problem(PAPER, ["compare.scenarios=['ride_10']",
                                          "compare.load_fractions=[0.0]",
                                          "compare.robustness_loads=2"])
    cmp = run_comparison(problem, ["passive", "mpc_comfort", "mpc_comfort_preview",
                                   "perfect_information"],
                         workers=1, protocol=RideProtocol(duration_s=1.0, realisations=2))
    row = cmp.row("mpc_comfort_preview", "ride_10", 0.0)
    assert row.realisations == 2 and np.isfinite(row.a95_pp_floor_acc_x_mg)
    assert row.comfort_cost >= cmp.row("clairvoyant_comfort", "ride_10", 0.0).comfort_cost
    t = cmp.timing["mpc_comfort_preview:ride_10"]
    assert t["failures"] == 0 and t["steps"] == 2 * 1001
    (corner,) = cmp.corner_robustness
    assert corner.controller == "mpc_comfort_preview" and len(corner.rides) == 5
    statements = [c.statement for c in cmp.checks]
    assert sum("comfort MPC with rail preview within 1.5x" in s for s in statements) == 1
    assert sum("corner (simulated: no linear form)" in s for s in statements) == 1
    write_comparison(cmp, tmp_path)
    text = (tmp_path / "REPORT.md").read_text()
    assert "comfort MPC + rail preview" in text and "robustness by simulation" in text
    assert "- Rail preview for the comfort MPC (rides ride_10" in text
    # the perfect-information reference (opt-in too): rides only, ideal sensors, never below
    # the bound, no robustness claimed, its 1.5x statement and its report line
    assert "perfect_information" in OPT_IN_CONTROLLERS
    ref = cmp.row("perfect_information", "ride_10", 0.0)
    assert ref.comfort_cost >= cmp.row("clairvoyant_comfort", "ride_10", 0.0).comfort_cost
    assert ref.comfort_cost < row.comfort_cost
    assert sum("perfect-information reference (true state" in s for s in statements) == 1
    (loop,) = [r for r in cmp.robustness if r.controller == "perfect_information"]
    assert loop.cases == 0 and not corner.controller == "perfect_information"
    assert "- Perfect information (the true state" in text and "no car can run" in text
    # asked without the plain comfort MPC, the preview and the reference keep their statements
    from elevdesign.studies.compare import _comfort_checks

    said = [c.statement for c in _comfort_checks(replace(
        cmp, rows=[r for r in cmp.rows if r.controller != "mpc_comfort"]))]
    assert sum("comfort MPC with rail preview within 1.5x" in s for s in said) == 1
    assert sum("perfect-information reference (true state" in s for s in said) == 1
    assert not any("comfort MPC's mean A95" in s for s in said)


def test_the_washout_makes_the_preview_mpc_ride_the_tolerance_corners():
    # Without the washout the preview filter's spring-rate error, fed forward, grows into a
    # low-frequency force at the limit within seconds (docs/ACTIVE_SHOE.md, "Rail preview");
    # with the default washout (2 Hz) every ke/ce +/-25 % corner rides no worse than passive
    # (1 Hz does on ride_10, not on ride_6: docs/ACTIVE_SHOE.md)
    from elevdesign.control.factory import preview_comfort_mpc
    from elevdesign.problem.loader import load_problem
    from elevdesign.studies.corner_rides import corner_ride_robustness

    # The kinematic preview (the default source) has no filter state to absorb the
    # spring-rate error and needs no washout: it rides every corner too.
    verdicts = {}
    for washout in (0.0, None, "kinematic"):
        problem = load_problem(PAPER, [] if washout == "kinematic" else
                               ["control.mpc.preview_source=filter"] + (
                                   [] if washout is None else
                                   [f"control.mpc.preview_washout_hz={washout}"]))
        rec = corner_ride_robustness(
            problem, "mpc_comfort_preview",
            lambda plant, problem=problem: preview_comfort_mpc(problem, plant, "ride_10"),
            "ride_10", [0.0], tolerance=0.25, duration_s=6.0)
        verdicts[washout] = rec
    assert not verdicts[0.0].passed and verdicts[0.0].worst.ratio_to_passive > 2
    assert problem.control.mpc.preview_washout_hz == 2.0
    assert problem.control.mpc.preview_source == "kinematic"
    for key in (None, "kinematic"):
        assert verdicts[key].passed and verdicts[key].worst.ratio_to_passive < 0.9, key
        assert max(r.peak_stroke_m for r in verdicts[key].rides) < 2e-3, key
