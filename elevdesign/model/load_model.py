"""Mass properties of car + passenger load (DEFAULTS.md load model).

The empty car has its centre of mass at the origin of the car frame, inertias
Jx, Jy, Jz about it, top shoes at z = +a and bottom shoes at z = -b. The load is a
uniform box over the floor (``floor_width_x_m`` x ``floor_depth_y_m``), twice as
tall as the height of its centre of mass above the floor, centred on the floor
centre plus an optional offset. Combining the two by the parallel-axis theorem
gives the mass, the full inertia tensor about the combined centre of mass, its
horizontal offset and the new shoe heights a and b.

Only arithmetic is used, so ``load_kg`` (and the offsets) may be CasADi symbols:
the load model is differentiable like the rest of the model.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from ..problem.specs import CarSpec, LoadSpec

__all__ = ["MassProperties", "mass_properties"]


@dataclass(frozen=True)
class MassProperties:
    """Mass, inertia about the combined centre of mass, and shoe geometry.

    ``J*_kg_m2`` are the moments (``Jxx``) and products (``Jxy = sum m x y``) of
    inertia about the combined centre of mass; the inertia tensor is
    ``[[Jxx, -Jxy, -Jxz], [-Jxy, Jyy, -Jyz], [-Jxz, -Jyz, Jzz]]``.
    ``cg_x_m``/``cg_y_m`` locate the combined centre of mass relative to the car
    centreline; ``a_m``/``b_m`` are the top/bottom shoe heights relative to it.
    """

    mass_kg: Any
    Jxx_kg_m2: Any
    Jyy_kg_m2: Any
    Jzz_kg_m2: Any
    Jxy_kg_m2: Any
    Jxz_kg_m2: Any
    Jyz_kg_m2: Any
    cg_x_m: Any
    cg_y_m: Any
    cg_z_m: Any
    a_m: Any
    b_m: Any

    def as_dict(self) -> dict[str, Any]:
        """Fields as a dict."""
        return asdict(self)


def mass_properties(car: CarSpec, load: LoadSpec, load_kg: Any,
                    offset_x_m: Any = None, offset_y_m: Any = None) -> MassProperties:
    """Mass properties of the car carrying ``load_kg`` of passengers.

    Parameters
    ----------
    car : CarSpec
        The empty car.
    load : LoadSpec
        Floor size, load height and default placement.
    load_kg : float or casadi.SX
        Passenger load, kg (0 = empty car).
    offset_x_m, offset_y_m : float or casadi.SX, optional
        Load centre offset from the floor centre, m (default: ``load.offset_*_m``).

    Returns
    -------
    MassProperties
    """
    ox = load.offset_x_m if offset_x_m is None else offset_x_m
    oy = load.offset_y_m if offset_y_m is None else offset_y_m
    floor_z = -car.b_m + load.floor_height_above_bottom_shoes_m
    h = load.cg_height_above_floor_m
    lz = floor_z + h
    m_c, m_l = car.mass_kg, load_kg
    m = m_c + m_l
    cx, cy, cz = m_l * ox / m, m_l * oy / m, m_l * lz / m
    # Moments and products of inertia about the combined centre of mass.
    wx, wy, wz = load.floor_width_x_m, load.floor_depth_y_m, 2.0 * h
    rc = (-cx, -cy, -cz)            # empty car centre of mass relative to the combined one
    rl = (ox - cx, oy - cy, lz - cz)  # load centre of mass relative to the combined one

    def moment(j_car: float, box: Any, i: int, k: int) -> Any:
        return (j_car + m_c * (rc[i] ** 2 + rc[k] ** 2)
                + box + m_l * (rl[i] ** 2 + rl[k] ** 2))

    def product(i: int, k: int) -> Any:
        return m_c * rc[i] * rc[k] + m_l * rl[i] * rl[k]

    return MassProperties(
        mass_kg=m,
        Jxx_kg_m2=moment(car.Jx_kg_m2, m_l * (wy ** 2 + wz ** 2) / 12.0, 1, 2),
        Jyy_kg_m2=moment(car.Jy_kg_m2, m_l * (wx ** 2 + wz ** 2) / 12.0, 0, 2),
        Jzz_kg_m2=moment(car.Jz_kg_m2, m_l * (wx ** 2 + wy ** 2) / 12.0, 0, 1),
        Jxy_kg_m2=product(0, 1),
        Jxz_kg_m2=product(0, 2),
        Jyz_kg_m2=product(1, 2),
        cg_x_m=cx, cg_y_m=cy, cg_z_m=cz,
        a_m=car.a_m - cz, b_m=car.b_m + cz,
    )
