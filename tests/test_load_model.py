"""Load model: mass properties against a brute-force point-mass sum."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from elevdesign import mass_properties


def _box_points(center, size, n=24):
    axes = [(np.arange(n) + 0.5) / n - 0.5 for _ in range(3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return np.asarray(center) + g * np.asarray(size)


def test_empty_car_is_unchanged(paper):
    mp = mass_properties(paper.car, paper.load, 0.0)
    assert (mp.mass_kg, mp.a_m, mp.b_m) == (2384.0, 2.5, 2.1)
    assert mp.Jxx_kg_m2 == 7048.0 and mp.Jxy_kg_m2 == 0.0


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.4, -0.3)])
def test_inertia_matches_point_mass_sum(paper, offset):
    car, load = paper.car, paper.load
    m_load = 1600.0
    mp = mass_properties(car, load, m_load, *offset)
    floor_z = -car.b_m
    pts = _box_points((offset[0], offset[1], floor_z + load.cg_height_above_floor_m),
                      (load.floor_width_x_m, load.floor_depth_y_m, 2 * load.cg_height_above_floor_m))
    dm = m_load / len(pts)
    cg = dm * pts.sum(0) / (car.mass_kg + m_load)
    np.testing.assert_allclose([mp.cg_x_m, mp.cg_y_m, mp.cg_z_m], cg, atol=1e-12)
    r = pts - cg
    rc = -cg
    tensor = np.diag([car.Jx_kg_m2, car.Jy_kg_m2, car.Jz_kg_m2]).astype(float)
    tensor += car.mass_kg * (rc @ rc * np.eye(3) - np.outer(rc, rc))
    tensor += dm * (np.sum(r * r) * np.eye(3) - r.T @ r)
    ours = np.array([[mp.Jxx_kg_m2, -mp.Jxy_kg_m2, -mp.Jxz_kg_m2],
                     [-mp.Jxy_kg_m2, mp.Jyy_kg_m2, -mp.Jyz_kg_m2],
                     [-mp.Jxz_kg_m2, -mp.Jyz_kg_m2, mp.Jzz_kg_m2]])
    # the midpoint grid of 24^3 points carries an O(1/n^2) error on the box's own inertia
    np.testing.assert_allclose(ours, tensor, rtol=2e-3, atol=1e-6)
    assert mp.a_m + mp.b_m == pytest.approx(car.a_m + car.b_m)
    assert mp.a_m > car.a_m  # a load on the floor lowers the centre of mass


def test_load_model_is_differentiable(paper):
    m = ca.SX.sym("m")
    mp = mass_properties(paper.car, paper.load, m)
    da = ca.Function("da", [m], [ca.jacobian(mp.a_m, m)])
    h = 1e-3
    fd = (mass_properties(paper.car, paper.load, 800 + h).a_m
          - mass_properties(paper.car, paper.load, 800 - h).a_m) / (2 * h)
    assert float(da(800.0)) == pytest.approx(fd, rel=1e-6)
