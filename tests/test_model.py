"""The symbolic car model: derivation from energy, symmetries, conventions, paper facts."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

from elevdesign import (
    OUTPUT_NAMES,
    PARAMETER_NAMES,
    RotationSigns,
    build_car_model,
    build_plant,
    car_parameters,
    excitation_for,
    modal_analysis,
    simulate,
)
from elevdesign.errors import ModelError
from elevdesign.model.lagrange import EnergySystem, second_order_matrices

from .conftest import PAPER, short_problem


def _matrices(params: dict[str, float], signs: RotationSigns | None = None):
    model = build_car_model(signs or RotationSigns())
    vals = model.matrices_function(ca.DM([params[n] for n in PARAMETER_NAMES]))
    return [np.asarray(v) for v in vals]


def test_matrices_symmetric_and_definite(paper):
    # Lagrange from quadratic energies must give symmetric M, C, K; M and K positive definite
    # (the rail springs ground every coordinate), C positive semi-definite.
    params = car_parameters(paper, 800.0, offset_x_m=0.3, offset_y_m=-0.2)
    M, C, K, *_ = _matrices(params)
    for mat in (M, C, K):
        np.testing.assert_allclose(mat, mat.T, rtol=0, atol=1e-9 * np.abs(mat).max())
    assert np.linalg.eigvalsh(M).min() > 0
    assert np.linalg.eigvalsh(K).min() > 0
    assert np.linalg.eigvalsh(C).min() > -1e-9 * np.abs(C).max()


def test_stiffness_matches_static_flexibility(paper):
    # Independent check of K and B_w: for a static rail offset w the equilibrium minimises
    # the potential energy. The quadratic V is probed only by evaluating the energy
    # expression (central differences, exact for a quadratic up to round-off), and its
    # minimiser is compared with K^-1 B_w w from the derived matrices.
    params = car_parameters(paper, 0.0, offset_x_m=0.2, offset_y_m=0.1)
    model = build_car_model()
    p = ca.DM([params[n] for n in PARAMETER_NAMES])
    w = np.array([0.01, 0.0, -0.004, 0.0, 0.002, 0.0, 0.0, 0.006])
    _, _, K, Bw, _, _ = _matrices(params)
    q_linear = np.linalg.solve(K, Bw @ w)

    def V(q):
        return float(model.energy_function(q, np.zeros(13), w, np.zeros(8), p)[1])

    n, h = 13, 1e-3
    eye = np.eye(n) * h
    grad0 = np.array([(V(eye[i]) - V(-eye[i])) / (2 * h) for i in range(n)])
    hess = np.array([[(V(eye[i] + eye[j]) - V(eye[i] - eye[j]) - V(-eye[i] + eye[j])
                       + V(-eye[i] - eye[j])) / (4 * h * h) for j in range(n)] for i in range(n)])
    q_energy = np.linalg.solve(hess, -grad0)
    np.testing.assert_allclose(hess, K, rtol=1e-6, atol=1e-6 * np.abs(K).max())
    np.testing.assert_allclose(q_energy, q_linear, rtol=1e-6, atol=1e-9)


def _match_eigenvalues(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """b reordered to pair each of a with its nearest (optimal assignment)."""
    from scipy.optimize import linear_sum_assignment

    _, cols = linear_sum_assignment(np.abs(a[:, None] - b[None, :]))
    return b[cols]


def test_eigenvalues_invariant_to_sign_convention(paper):
    # Flipping the sign of a rotation coordinate re-labels the physics; the eigenvalues
    # must not move, with the car symmetric and with an off-centre (coupled) load.
    for offsets in ((0.0, 0.0), (0.4, -0.3)):
        params = car_parameters(paper, 1200.0, offset_x_m=offsets[0], offset_y_m=offsets[1])
        ref = np.linalg.eigvals(_state_matrix(params, RotationSigns()))
        for signs in (RotationSigns(tilt=-1), RotationSigns(yaw=-1, pitch=-1),
                      RotationSigns(-1, -1, -1)):
            lam = _match_eigenvalues(ref, np.linalg.eigvals(_state_matrix(params, signs)))
            np.testing.assert_allclose(lam, ref, rtol=1e-9)


def _state_matrix(params, signs):
    model = build_car_model(signs)
    return np.asarray(model.state_space_function(ca.DM([params[n] for n in PARAMETER_NAMES]))[0])


def test_paper_lowest_translation_mode_about_1hz(paper):
    # Paper Section 4.1: the car vibrates "at its intrinsic frequency of about 1 Hz".
    modes = modal_analysis(build_plant(paper, 0.0))
    translation = [m for m in modes if m.dominant in ("x", "y")]
    assert len(translation) == 2
    for m in translation:
        assert 0.9 < m.frequency_hz < 1.2
    assert modes[0].frequency_hz < 1.2  # nothing below the car modes


def test_translation_mode_matches_series_spring_formula(paper):
    # Hand check: four shoes of ke in series with kr; rollers light. The x translation
    # frequency of the symmetric car is close to sqrt(4 ke kr / (ke + kr) / m) / 2 pi once
    # the tilt coupling (a != b) is removed by setting a = b and the dampers are removed
    # (with ce the series spring-damper is no longer a plain spring).
    # Gravity off: the rope hitch couples x to tilt (its own closed forms are tested below).
    problem = short_problem(extra=("car.a_m=2.3", "car.b_m=2.3", "shoes.ce_x=0", "shoes.ce_y=0",
                                   "suspension.gravity_m_s2=0"))
    plant = build_plant(problem, 0.0, roller_mass1_kg=1e-3, roller_mass2_kg=1e-3,
                        roller_mass3_kg=1e-3, roller_mass4_kg=1e-3)
    ke, kr, m = 4e4, 1e5, 2384.0
    f_expected = np.sqrt(4 * ke * kr / (ke + kr) / m) / (2 * np.pi)
    modes = [mo for mo in modal_analysis(plant) if mo.dominant == "x"]
    assert modes[0].frequency_hz == pytest.approx(f_expected, rel=1e-4)


def test_modal_frequencies_match_undamped_generalised_eigenproblem(paper):
    # Second method: with light damping (zeta ~ 0.02-0.08) |lambda| of the damped system is
    # within 0.5 % of the undamped frequencies from K phi = w^2 M phi.
    params = car_parameters(paper, 1600.0)
    M, _, K, *_ = _matrices(params)
    w2 = scipy.linalg.eigh(K, M, eigvals_only=True)
    f_undamped = np.sort(np.sqrt(w2) / (2 * np.pi))
    f_modes = np.sort([m.frequency_hz for m in modal_analysis(build_plant(paper, 1600.0))])
    np.testing.assert_allclose(f_modes, f_undamped, rtol=5e-3)


def test_x_excitation_leaves_y_family_at_zero_and_vice_versa():
    # Paper Section 4.1: x and y responses are orthogonal with symmetric stiffness.
    problem = short_problem()
    plant = build_plant(problem, 800.0)
    rx = simulate(plant, excitation_for(problem, "pulse_x"))
    for name in ("y_m", "yaw_rad", "pitch_rad", "acc_floor_y_m_s2"):
        assert np.all(rx.signal(name) == 0.0), name
    assert np.abs(rx.signal("x_m")).max() > 1e-3
    ry = simulate(plant, excitation_for(problem, "pulse_y"))
    for name in ("x_m", "tilt_rad", "acc_floor_x_m_s2"):
        assert np.all(ry.signal(name) == 0.0), name
    assert np.abs(ry.signal("y_m")).max() > 1e-3


def test_off_centre_load_couples_x_and_y():
    # A load off the centreline moves the centre of mass, so yaw moves the shoes in x
    # (offset in y) and y moves with yaw (offset in x), and the inertia tensor gets
    # products: an x pulse now excites yaw and y.
    problem = short_problem(extra=("load.offset_x_m=0.5", "load.offset_y_m=0.4"))
    r = simulate(build_plant(problem, 1600.0), excitation_for(problem, "pulse_x"))
    x_peak = np.abs(r.signal("x_m")).max()
    assert np.abs(r.signal("yaw_rad")).max() * problem.car.d_m > 1e-2 * x_peak
    assert np.abs(r.signal("y_m")).max() > 1e-3 * x_peak
    assert np.abs(r.signal("pitch_rad")).max() > 0


def test_every_parameter_is_symbolic():
    # The state space is a function of every parameter (later work differentiates it).
    model = build_car_model()
    p = model.system.params
    A, B, C, D = model.state_space.A, model.state_space.B, model.state_space.C, model.state_space.D
    deps = [ca.depends_on(ca.vertcat(ca.vec(A), ca.vec(B), ca.vec(C), ca.vec(D)), p[k])
            for k in range(p.numel())]
    assert all(deps), [n for n, d in zip(PARAMETER_NAMES, deps, strict=True) if not d]


def test_derivative_of_frequency_wrt_stiffness_matches_finite_difference(paper):
    # Differentiability through the model: d(trace K M^-1)/d ke_x1 by CasADi vs central
    # differences of the numeric model.
    model = build_car_model()
    p = model.system.params
    M, K = model.matrices.M, model.matrices.K
    expr = ca.trace(ca.solve(M, K))
    k = PARAMETER_NAMES.index("ke_x1_N_m")
    grad = ca.Function("g", [p], [ca.jacobian(expr, p[k])])
    val = ca.Function("v", [p], [expr])
    params = car_parameters(paper, 400.0)
    x0 = np.array([params[n] for n in PARAMETER_NAMES])
    h = 1.0
    xp, xm = x0.copy(), x0.copy()
    xp[k] += h
    xm[k] -= h
    fd = (float(val(xp)) - float(val(xm))) / (2 * h)
    assert float(grad(x0)) == pytest.approx(fd, rel=1e-7)


def test_non_quadratic_energy_is_refused():
    q = ca.SX.sym("q", 1)
    qd = ca.SX.sym("qd", 1)
    empty = ca.SX.sym("e", 0)
    system = EnergySystem(q=q, qd=qd, w=empty, wd=empty, f=empty, params=ca.SX.sym("p", 1),
                          kinetic=0.5 * qd ** 2, potential=q ** 4, dissipation=ca.SX(0),
                          virtual_work=ca.SX(0))
    with pytest.raises(ModelError, match="not quadratic"):
        second_order_matrices(system)


def test_output_names_have_units():
    from elevdesign.model.signals import UNIT_TEXT, signal

    for name in OUTPUT_NAMES:
        sig = signal(name)          # raises if a name has no identity
        assert sig.unit in UNIT_TEXT and name.endswith("_" + sig.unit)
    assert PAPER.exists()
