"""Symbolic car + four-roller model (13 degrees of freedom), built from energy.

Conventions (also in docs/MODEL.md of this project)
---------------------------------------------------
Axes: ``x`` lateral towards the rail faces (the rails stand at x = -d and x = +d),
``y`` lateral front-to-back, ``z`` vertical up. The origin is the centre of mass
of car + frame + load; every rotation is small.

Coordinates ``q`` (in this order)::

    x, y            car translation, m
    yaw             rotation about z, rad  (paper: alpha)
    pitch           rotation about x, rad  (paper: beta)  -- moves top/bottom shoes oppositely in y
    tilt            rotation about y, rad  (paper: theta) -- moves top/bottom shoes oppositely in x
    x1..x4, y1..y4  roller (guide wheel) displacements, m

Shoes (paper's numbering): 1 top-left, 2 bottom-left, 3 top-right, 4 bottom-right;
top shoes at height ``+a`` above the centre of mass, bottom shoes at ``-b``; left
shoes on the rail at ``x = -d``, right shoes at ``x = +d``. With the rotation
vector ``phi = (pitch, tilt, yaw)`` the car point at shoe ``i`` (position ``r_i``
relative to the centre of mass) moves ``(x, y) + (phi x r_i)_{x,y}``, i.e. for a
centred car ``ux_i = x + z_i*tilt`` and ``uy_i = y + s_i*d*yaw - z_i*pitch``.

Elements per shoe and axis: spring ``ke`` and damper ``ce`` between car point and
roller; roller tyre ``kr`` (and damping ``cr``) between roller and rail. The rail
displacement at the shoe is the excitation. An actuator force ``f`` acts between
car point and roller, positive pushing the car in +axis and the roller in -axis.

Gravity and the ropes (not in the paper): the car hangs from its ropes at a hitch point
``r_h`` (relative to the combined centre of mass); the ropes of free length ``L`` are
inextensible and their upper end fixed, so the hitch rises ``|u_h|^2 / (2 L)`` when it moves
``u_h`` sideways, and the centre of mass sits ``c = -r_h`` from the hitch. The gravity
potential ``V_g = m g (|u_h|^2 / (2 L) + (phi x c)_z + (phi x (phi x c))_z / 2)`` (second
order in the small rotations) gives the pendulum stiffness ``m g / L`` in translation, the
restoring stiffness ``m g h`` in pitch and tilt (``h``: hitch height above the centre of
mass), and -- when the centre of mass is not below the hitch (an eccentric load) -- a
constant moment, the linear term ``F_0`` of the equations (see
:mod:`elevdesign.model.lagrange`). Body loads ``b = (F_x, F_y, M_x, M_y, M_z)`` (N, N m) act
on the car at its centre of mass, for quasi-static load cases. The dynamic equations are
about the static equilibrium; roller masses, rope mass and travelling cables are left out of
the gravity terms.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca

from ..problem.choices import ROLLER_MODELS
from .lagrange import (
    EnergySystem,
    SecondOrderMatrices,
    SymbolicStateSpace,
    quasi_static_state_space,
    second_order_matrices,
    symbolic_state_space,
)
from .signals import (
    AXES,
    BODY_LOAD_SIGNALS,
    COORDINATE_SIGNALS,
    SHOES,
    at_shoe,
    body_signal,
    velocity_state,
)

__all__ = [
    "SHOES", "AXES", "COORDINATES", "PARAMETER_NAMES", "RAIL_INPUTS", "FORCE_INPUTS",
    "OUTPUT_NAMES", "STATE_NAMES", "QUASI_STATIC_STATE_NAMES", "ROLLER_MODELS", "BODY_LOADS",
    "BODY_INPUTS", "RotationSigns", "CarModel",
    "build_car_model", "per_shoe_parameter",
]

#: (shoe, "top"/"bottom", side sign: -1 left rail at x=-d, +1 right rail at x=+d)
SHOE_LAYOUT: dict[int, tuple[str, int]] = {1: ("top", -1), 2: ("bottom", -1),
                                           3: ("top", +1), 4: ("bottom", +1)}

COORDINATES: tuple[str, ...] = tuple(c.name for c in COORDINATE_SIGNALS)
_BODY = ("mass_kg", "Jxx_kg_m2", "Jyy_kg_m2", "Jzz_kg_m2", "Jxy_kg_m2", "Jxz_kg_m2",
         "Jyz_kg_m2", "cg_x_m", "cg_y_m", "a_m", "b_m", "d_m")
#: gravity and suspension: hitch x, y relative to the car centreline, z above the combined
#: centre of mass; free rope length
_SUSPENSION = ("gravity_m_s2", "hitch_x_m", "hitch_y_m", "hitch_z_m", "rope_length_m")
_PER_SHOE = ("roller_mass_kg",)
_PER_SHOE_AXIS = ("ke_N_m", "ce_N_s_m", "kr_N_m", "cr_N_s_m")


_STEM_UNIT = {"roller_mass_kg": ("roller_mass", "kg"), "ke_N_m": ("ke", "N_m"),
              "ce_N_s_m": ("ce", "N_s_m"), "kr_N_m": ("kr", "N_m"), "cr_N_s_m": ("cr", "N_s_m")}


def per_shoe_parameter(kind: str, shoe: int, axis: str | None = None) -> str:
    """Name of a per-shoe parameter.

    Parameters
    ----------
    kind : str
        Parameter kind with its unit, e.g. ``"ke_N_m"``, ``"roller_mass_kg"``.
    shoe : int
        Shoe 1-4.
    axis : str, optional
        ``"x"`` or ``"y"``; None for a parameter per shoe only.

    Examples
    --------
    >>> per_shoe_parameter("ke_N_m", 1, "x")
    'ke_x1_N_m'
    >>> per_shoe_parameter("roller_mass_kg", 3)
    'roller_mass3_kg'
    """
    stem, unit = _STEM_UNIT[kind]
    return f"{stem}_{axis}{shoe}_{unit}" if axis else f"{stem}{shoe}_{unit}"


PARAMETER_NAMES: tuple[str, ...] = (
    _BODY
    + tuple(per_shoe_parameter("roller_mass_kg", i) for i in SHOES)
    + tuple(per_shoe_parameter(k, i, ax) for k in _PER_SHOE_AXIS for ax in AXES for i in SHOES)
    + _SUSPENSION
)
#: body loads on the car at its centre of mass (the quasi-static cases' wrench)
BODY_LOADS: tuple[str, ...] = ("force_x_N", "force_y_N", "moment_x_N_m", "moment_y_N_m",
                               "moment_z_N_m")
#: body-load inputs of the state space (after the rail and force inputs): forces along x, y
#: and moments about x, y, z at the car's reference point -- its vertical centre line at the
#: bottom-shoe level, a point fixed in the car whatever the load (aerodynamic scenarios)
BODY_INPUTS: tuple[str, ...] = tuple(s.name for s in BODY_LOAD_SIGNALS)
RAIL_INPUTS: tuple[str, ...] = tuple(at_shoe("rail", ax, i).name for ax in AXES for i in SHOES)
FORCE_INPUTS: tuple[str, ...] = tuple(at_shoe("force", ax, i).name for ax in AXES for i in SHOES)
STATE_NAMES: tuple[str, ...] = COORDINATES + tuple(velocity_state(c).name
                                                   for c in COORDINATE_SIGNALS)
#: massless coordinates of the quasi-static roller model: the eight rollers
_ROLLER_INDICES: tuple[int, ...] = tuple(k for k, c in enumerate(COORDINATE_SIGNALS)
                                         if c.kind == "roller")
#: states with quasi-static (massless) rollers: the 13 displacements (each roller shifted by
#: its share of the rail, ``cr / (ce + cr)``, when the tyre is damped) and the car's 5 rates
QUASI_STATIC_STATE_NAMES: tuple[str, ...] = COORDINATES + tuple(
    velocity_state(c).name for c in COORDINATE_SIGNALS if c.kind != "roller")
OUTPUT_NAMES: tuple[str, ...] = (
    COORDINATES[:5]
    + tuple(at_shoe("car", ax, i).name for ax in AXES for i in SHOES)
    + tuple(at_shoe("delta", ax, i).name for ax in AXES for i in SHOES)
    + tuple(at_shoe("delta_rate", ax, i).name for ax in AXES for i in SHOES)
    + tuple(at_shoe("vel", ax, i).name for ax in AXES for i in SHOES)
    + tuple(body_signal(kind, "m_s2", ax).name for kind in ("acc_cg", "acc_floor") for ax in AXES)
    + tuple(at_shoe("acc", ax, i).name for ax in AXES for i in SHOES)
)


@dataclass(frozen=True)
class RotationSigns:
    """Sign of each rotation coordinate relative to the right-hand rule about its axis.

    The physics does not depend on these (tests flip them and check that the
    eigenvalues do not move); they exist to make that check possible.
    """

    yaw: int = 1
    pitch: int = 1
    tilt: int = 1


@dataclass(frozen=True)
class CarModel:
    """The symbolic car model.

    Attributes
    ----------
    system : EnergySystem
        Coordinates, inputs, parameters and the four energy expressions.
    matrices : SecondOrderMatrices
        M, C, K, B_w, B_wd, B_f derived from the energies.
    state_space : SymbolicStateSpace
        A, B, C, D with inputs ``[rail (8); force (8); body loads (5, :data:`BODY_INPUTS`)]``
        and outputs :data:`OUTPUT_NAMES`.
    state_space_function : casadi.Function
        ``params -> (A, B, C, D)``.
    matrices_function : casadi.Function
        ``params -> (M, C, K, B_w, B_wd, B_f)``.
    energy_function : casadi.Function
        ``(q, qd, w, wd, params) -> (T, V, 2 D)``: kinetic and potential energy (J)
        and dissipated power (W), evaluated from the energy expressions themselves (``V``
        of the motion about the static equilibrium: without the linear term ``-F_0 q``).
    static_function : casadi.Function
        ``params -> (K, B_w, B_b, F_0)``: the static equilibrium ``K q = F_0 + B_w w + B_b b``
        (rail offsets ``w``, m; body loads ``b`` in :data:`BODY_LOADS` order).
    rail_rate_function : casadi.Function
        ``params -> E``: each output's feed-through of the rail *velocity* (n_outputs, 8),
        zero for every output of the inertial model; quasi-static rollers on damped tyres
        (``cr > 0``) pass the rail's velocity to the car's accelerations, so those outputs
        are not defined by a state space driven by rail displacements.
    rollers : str
        ``"inertial"`` (rollers with mass) or ``"quasi_static"`` (massless rollers, first
        order: their forces balance at every instant; ``roller_mass_*`` is not used).
    """

    system: EnergySystem
    matrices: SecondOrderMatrices
    state_space: SymbolicStateSpace
    state_space_function: ca.Function
    matrices_function: ca.Function
    energy_function: ca.Function
    static_function: ca.Function
    rail_rate_function: ca.Function
    rollers: str = "inertial"

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the state: :data:`STATE_NAMES`, or :data:`QUASI_STATIC_STATE_NAMES` with
        massless rollers."""
        return STATE_NAMES if self.rollers == "inertial" else QUASI_STATIC_STATE_NAMES


def _cross_xy(phi: ca.SX, r: tuple[ca.SX, ca.SX, ca.SX]) -> tuple[ca.SX, ca.SX]:
    """x and y components of phi x r."""
    return phi[1] * r[2] - phi[2] * r[1], phi[2] * r[0] - phi[0] * r[2]


def _cross(a: tuple, b: tuple) -> tuple:
    """a x b for 3-tuples."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@lru_cache(maxsize=8)
def build_car_model(signs: RotationSigns = RotationSigns(), rollers: str = "inertial"
                    ) -> CarModel:
    """Build the symbolic car model from its energies.

    Parameters
    ----------
    signs : RotationSigns, optional
        Sign convention of the rotation coordinates (default: right-hand rule).
    rollers : str
        ``"inertial"`` (default) or ``"quasi_static"``: massless rollers (no roller kinetic
        energy; the roller coordinates become first order,
        :func:`~elevdesign.model.lagrange.quasi_static_state_space`), for rollers so light
        or tyres so stiff that the roller's own mode is far above every frequency of
        interest.

    Returns
    -------
    CarModel
        Symbolic in every entry of :data:`PARAMETER_NAMES`.
    """
    if rollers not in ROLLER_MODELS:
        raise ValueError(f"rollers must be one of {ROLLER_MODELS}, got {rollers!r}")
    p = ca.SX.sym("p", len(PARAMETER_NAMES))
    par = {name: p[k] for k, name in enumerate(PARAMETER_NAMES)}
    q = ca.SX.sym("q", len(COORDINATES))
    qd = ca.SX.sym("qd", len(COORDINATES))
    qdd = ca.SX.sym("qdd", len(COORDINATES))
    w = ca.SX.sym("w", len(RAIL_INPUTS))
    wd = ca.SX.sym("wd", len(RAIL_INPUTS))
    f = ca.SX.sym("f", len(FORCE_INPUTS))

    def rotation(vec: ca.SX) -> ca.SX:
        # rotation vector (about x, about y, about z) = (pitch, tilt, yaw)
        return ca.vertcat(signs.pitch * vec[3], signs.tilt * vec[4], signs.yaw * vec[2])

    def point(vec: ca.SX, r: tuple[ca.SX, ca.SX, ca.SX]) -> tuple[ca.SX, ca.SX]:
        dx, dy = _cross_xy(rotation(vec), r)
        return vec[0] + dx, vec[1] + dy

    def shoe_position(i: int) -> tuple[ca.SX, ca.SX, ca.SX]:
        level, side = SHOE_LAYOUT[i]
        z = par["a_m"] if level == "top" else -par["b_m"]
        return (side * par["d_m"] - par["cg_x_m"], -par["cg_y_m"], z)

    def roller(vec: ca.SX, axis: str, i: int) -> ca.SX:
        return vec[COORDINATES.index(at_shoe("roller", axis, i).name)]

    def rail(vec: ca.SX, axis: str, i: int) -> ca.SX:
        return vec[RAIL_INPUTS.index(at_shoe("rail", axis, i).name)]

    def shoe_param(kind: str, axis: str, i: int) -> ca.SX:
        return par[per_shoe_parameter(kind, i, axis)]

    # Kinetic energy: car translation + rotation with the full inertia tensor, rollers.
    inertia = ca.vertcat(
        ca.horzcat(par["Jxx_kg_m2"], -par["Jxy_kg_m2"], -par["Jxz_kg_m2"]),
        ca.horzcat(-par["Jxy_kg_m2"], par["Jyy_kg_m2"], -par["Jyz_kg_m2"]),
        ca.horzcat(-par["Jxz_kg_m2"], -par["Jyz_kg_m2"], par["Jzz_kg_m2"]),
    )
    omega = rotation(qd)
    kinetic = 0.5 * par["mass_kg"] * (qd[0] ** 2 + qd[1] ** 2) + 0.5 * ca.dot(omega, inertia @ omega)
    for i in SHOES if rollers == "inertial" else ():
        m_i = par[per_shoe_parameter("roller_mass_kg", i)]
        kinetic += 0.5 * m_i * (roller(qd, "x", i) ** 2 + roller(qd, "y", i) ** 2)

    potential = ca.SX(0)
    dissipation = ca.SX(0)
    virtual_work = ca.SX(0)
    points, deltas, delta_rates, velocities, accelerations = {}, {}, {}, {}, {}
    for i in SHOES:
        r = shoe_position(i)
        u = dict(zip(AXES, point(q, r), strict=True))
        ud = dict(zip(AXES, point(qd, r), strict=True))
        udd = dict(zip(AXES, point(qdd, r), strict=True))
        for ax in AXES:
            delta = u[ax] - roller(q, ax, i)
            delta_rate = ud[ax] - roller(qd, ax, i)
            tyre = roller(q, ax, i) - rail(w, ax, i)
            tyre_rate = roller(qd, ax, i) - rail(wd, ax, i)
            potential += 0.5 * shoe_param("ke_N_m", ax, i) * delta ** 2
            potential += 0.5 * shoe_param("kr_N_m", ax, i) * tyre ** 2
            dissipation += 0.5 * shoe_param("ce_N_s_m", ax, i) * delta_rate ** 2
            dissipation += 0.5 * shoe_param("cr_N_s_m", ax, i) * tyre_rate ** 2
            virtual_work += f[FORCE_INPUTS.index(at_shoe("force", ax, i).name)] * delta
            points[(ax, i)] = u[ax]
            deltas[(ax, i)] = delta
            delta_rates[(ax, i)] = delta_rate
            velocities[(ax, i)] = ud[ax]
            accelerations[(ax, i)] = udd[ax]

    # Gravity on the car hung from its ropes (module docstring): the rise of the centre of
    # mass to second order in the hitch's sideways motion and the rotations
    r_h = (par["hitch_x_m"] - par["cg_x_m"], par["hitch_y_m"] - par["cg_y_m"], par["hitch_z_m"])
    c = tuple(-v for v in r_h)
    phi = rotation(q)
    phi_t = (phi[0], phi[1], phi[2])
    hitch_x, hitch_y = point(q, r_h)
    rise = ((hitch_x ** 2 + hitch_y ** 2) / (2 * par["rope_length_m"])
            + _cross(phi_t, c)[2] + 0.5 * _cross(phi_t, _cross(phi_t, c))[2])
    potential += par["mass_kg"] * par["gravity_m_s2"] * rise

    b = ca.SX.sym("b", len(BODY_LOADS))
    body_work = b[0] * q[0] + b[1] * q[1] + ca.dot(b[2:5], phi)

    system = EnergySystem(q=q, qd=qd, w=w, wd=wd, f=f, params=p, kinetic=kinetic,
                          potential=potential, dissipation=dissipation, virtual_work=virtual_work,
                          body=b, body_work=body_work)
    matrices = second_order_matrices(system)

    floor = (-par["cg_x_m"], -par["cg_y_m"], -par["b_m"])
    floor_acc = point(qdd, floor)
    outputs = (
        [q[0], q[1], q[2], q[3], q[4]]
        + [points[(ax, i)] for ax in AXES for i in SHOES]
        + [deltas[(ax, i)] for ax in AXES for i in SHOES]
        + [delta_rates[(ax, i)] for ax in AXES for i in SHOES]
        + [velocities[(ax, i)] for ax in AXES for i in SHOES]
        + [qdd[0], qdd[1], floor_acc[0], floor_acc[1]]
        + [accelerations[(ax, i)] for ax in AXES for i in SHOES]
    )
    # body-load inputs at the reference point R (centre line, bottom-shoe level): their work
    # F . u(R) + M . phi, through the same rigid-body kinematics as the shoes
    b_ref = ca.SX.sym("b_ref", len(BODY_INPUTS))
    ref_x, ref_y = point(q, (-par["cg_x_m"], -par["cg_y_m"], -par["b_m"]))
    ref_work = b_ref[0] * ref_x + b_ref[1] * ref_y + ca.dot(b_ref[2:5], phi)
    B_ref = ca.jacobian(ca.gradient(ref_work, q), b_ref)
    if rollers == "inertial":
        ss = symbolic_state_space(system, matrices, qdd, ca.vertcat(*outputs), (b_ref, B_ref))
        rate_feedthrough = ca.SX.zeros(len(outputs), len(RAIL_INPUTS))
    else:
        ss, rate_feedthrough = quasi_static_state_space(
            system, matrices, qdd, ca.vertcat(*outputs), _ROLLER_INDICES, (b_ref, B_ref))
    rail_rate_function = ca.Function("car_rail_rate_feedthrough", [p], [rate_feedthrough],
                                     ["params"], ["E"])
    state_space_function = ca.Function("car_state_space", [p], [ss.A, ss.B, ss.C, ss.D],
                                       ["params"], ["A", "B", "C", "D"])
    matrices_function = ca.Function(
        "car_matrices", [p],
        [matrices.M, matrices.C, matrices.K, matrices.B_w, matrices.B_wd, matrices.B_f],
        ["params"], ["M", "C", "K", "B_w", "B_wd", "B_f"])
    energy_function = ca.Function("car_energy", [q, qd, w, wd, p],
                                  [kinetic, potential + ca.dot(matrices.F_0, q), 2 * dissipation],
                                  ["q", "qd", "w", "wd", "params"],
                                  ["kinetic_J", "potential_J", "dissipated_power_W"])
    static_function = ca.Function("car_static", [p],
                                  [matrices.K, matrices.B_w, matrices.B_b, matrices.F_0],
                                  ["params"], ["K", "B_w", "B_b", "F_0"])
    return CarModel(system=system, matrices=matrices, state_space=ss,
                    state_space_function=state_space_function,
                    matrices_function=matrices_function, energy_function=energy_function,
                    static_function=static_function, rail_rate_function=rail_rate_function,
                    rollers=rollers)
