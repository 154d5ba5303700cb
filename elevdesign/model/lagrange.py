"""Linear equations of motion from energy, in CasADi.

Given kinetic energy ``T(q̇)``, potential energy ``V(q, w)``, Rayleigh dissipation
``D(q̇, ẇ)`` and the virtual work ``W(q, f, b)`` of applied forces ``f`` and body loads
``b``, quadratic or bilinear in their arguments (the potential may also have a term linear
in ``q``: gravity acting on a centre of mass that is not below the suspension point),
Lagrange's equations give

    M q̈ + C q̇ + K q = B_w w + B_wd ẇ + B_f f + B_b b + F_0

with M = ∂²T/∂q̇², C = ∂²D/∂q̇², K = ∂²V/∂q², B_w = -∂²V/∂q∂w,
B_wd = -∂²D/∂q̇∂ẇ, B_f = ∂²W/∂q∂f, B_b = ∂²W/∂q∂b and the constant generalised force
F_0 = -∂V/∂q at q = w = 0. ``F_0`` and ``B_b`` act in the static equilibrium
``K q = F_0 + B_w w + B_b b`` (quasi-static load cases); the dynamic state space is about
that equilibrium. Nothing is typed by hand: the matrices are
CasADi hessians/jacobians and stay symbolic in every parameter.

To keep the first-order form free of input derivatives when dampers connect to
the excitation (``B_wd != 0``), the state is ``z = [q; v]`` with
``v = q̇ - M⁻¹ B_wd w``. Where ``B_wd = 0`` (no roller damping) ``v = q̇``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..errors import ModelError

__all__ = ["EnergySystem", "SecondOrderMatrices", "SymbolicStateSpace", "second_order_matrices",
           "symbolic_state_space", "quasi_static_state_space"]


@dataclass(frozen=True)
class EnergySystem:
    """A mechanical system described by its energies (all CasADi ``SX``).

    Attributes
    ----------
    q : casadi.SX
        Generalised coordinates (column, n).
    qd : casadi.SX
        Generalised velocities (column, n).
    w : casadi.SX
        Prescribed (excitation) displacements (column, n_w).
    wd : casadi.SX
        Their time derivatives (column, n_w).
    f : casadi.SX
        Applied forces (column, n_f).
    params : casadi.SX
        Physical parameters (column); every matrix is a function of them.
    kinetic : casadi.SX
        Kinetic energy T(q̇), J.
    potential : casadi.SX
        Potential energy V(q, w), J.
    dissipation : casadi.SX
        Rayleigh dissipation function D(q̇, ẇ), W (half the dissipated power).
    virtual_work : casadi.SX
        Work of the applied forces W(q, f) = Σ f_j · (displacement of its point), J.
    body : casadi.SX, optional
        Body loads (column, n_b): forces and moments on the body (static cases, and
        inputs of the state space).
    body_work : casadi.SX, optional
        Their virtual work W_b(q, b), J (bilinear).
    """

    q: ca.SX
    qd: ca.SX
    w: ca.SX
    wd: ca.SX
    f: ca.SX
    params: ca.SX
    kinetic: ca.SX
    potential: ca.SX
    dissipation: ca.SX
    virtual_work: ca.SX
    body: ca.SX | None = None
    body_work: ca.SX | None = None


@dataclass(frozen=True)
class SecondOrderMatrices:
    """``M q̈ + C q̇ + K q = B_w w + B_wd ẇ + B_f f + B_b b + F_0``, each entry ``SX`` in
    ``params`` (``B_b`` has no columns and ``F_0`` is zero when the system has none)."""

    M: ca.SX
    C: ca.SX
    K: ca.SX
    B_w: ca.SX
    B_wd: ca.SX
    B_f: ca.SX
    B_b: ca.SX | None = None
    F_0: ca.SX | None = None


@dataclass(frozen=True)
class SymbolicStateSpace:
    """``ż = A z + B u``, ``y = C z + D u`` with ``u = [w; f]``, symbolic in ``params``."""

    A: ca.SX
    B: ca.SX
    C: ca.SX
    D: ca.SX


def _zero_at_origin(expr: ca.SX, system: EnergySystem) -> ca.SX:
    """Evaluate a hessian at q = q̇ = w = ẇ = f = 0 (exact for quadratic energies)."""
    variables = [system.q, system.qd, system.w, system.wd, system.f]
    zeros = [ca.SX.zeros(v.shape) for v in variables]
    return ca.substitute([expr], variables, zeros)[0]


def _require_constant(matrix: ca.SX, system: EnergySystem, name: str) -> None:
    for var, label in ((system.q, "q"), (system.qd, "qd"), (system.w, "w"),
                       (system.wd, "wd"), (system.f, "f")):
        if var.numel() and ca.depends_on(matrix, var):
            raise ModelError(
                f"{name} depends on {label}: the energies are not quadratic, so the "
                "system is not linear. Linearise the energies before building the model."
            )


def second_order_matrices(system: EnergySystem) -> SecondOrderMatrices:
    """Derive M, C, K and the input matrices from the energies by differentiation.

    Parameters
    ----------
    system : EnergySystem
        Energies of a linear (quadratic-energy) mechanical system.

    Returns
    -------
    SecondOrderMatrices
        Symbolic matrices; raises :class:`ModelError` if an energy is not quadratic.
    """
    M = ca.hessian(system.kinetic, system.qd)[0]
    K = ca.hessian(system.potential, system.q)[0]
    C = ca.hessian(system.dissipation, system.qd)[0]
    B_w = -ca.jacobian(ca.gradient(system.potential, system.q), system.w)
    B_wd = -ca.jacobian(ca.gradient(system.dissipation, system.qd), system.wd)
    B_f = ca.jacobian(ca.gradient(system.virtual_work, system.q), system.f)
    n = system.q.numel()
    if system.body is not None and system.body_work is not None:
        B_b = ca.jacobian(ca.gradient(system.body_work, system.q), system.body)
        if ca.depends_on(B_b, system.body) or ca.depends_on(B_b, system.q):
            raise ModelError("B_b depends on q or b: the body loads' work is not bilinear")
    else:
        B_b = ca.SX.zeros(n, 0)
    F_0 = -ca.gradient(system.potential, system.q)
    out = {}
    for name, mat in (("M", M), ("C", C), ("K", K), ("B_w", B_w), ("B_wd", B_wd), ("B_f", B_f),
                      ("B_b", B_b), ("F_0", F_0)):
        if name != "F_0":
            _require_constant(mat, system, name)
        out[name] = _zero_at_origin(mat, system)
    return SecondOrderMatrices(**out)


def _inputs_and_forces(system: EnergySystem, matrices: SecondOrderMatrices,
                       extra_inputs: tuple[ca.SX, ca.SX] | None) -> tuple[ca.SX, ca.SX]:
    """The input vector ``[w; f (; e)]`` and the generalised force it applies."""
    u = ca.vertcat(system.w, system.f)
    applied = matrices.B_w @ system.w + matrices.B_f @ system.f
    if extra_inputs is not None:
        symbols, B_extra = extra_inputs
        u = ca.vertcat(u, symbols)
        applied = applied + B_extra @ symbols
    return u, applied


def symbolic_state_space(system: EnergySystem, matrices: SecondOrderMatrices,
                         qdd: ca.SX, outputs: ca.SX,
                         extra_inputs: tuple[ca.SX, ca.SX] | None = None) -> SymbolicStateSpace:
    """First-order form with outputs that may use q, q̇, q̈, w and f.

    Parameters
    ----------
    system : EnergySystem
        The energies (for the symbols q, q̇, w, f).
    matrices : SecondOrderMatrices
        From :func:`second_order_matrices`.
    qdd : casadi.SX
        Symbol standing for q̈ inside ``outputs``.
    outputs : casadi.SX
        Column of output expressions, linear in (q, q̇, q̈, w, f).
    extra_inputs : (casadi.SX, casadi.SX), optional
        Further inputs ``e`` and their generalised-force matrix ``B_e`` (``M q̈ + ... = ... +
        B_e e``), appended after ``[w; f]`` (the car's body loads).

    Returns
    -------
    SymbolicStateSpace
        State ``z = [q; v]``, ``v = q̇ - M⁻¹ B_wd w``, input ``u = [w; f]`` (``[w; f; e]``
        with extra inputs ``e``).

    Raises
    ------
    ModelError
        If an output uses an acceleration that depends on the excitation's rate
        (ẇ), which the state-space form cannot express without ẇ as an input.
    """
    n = system.q.numel()
    M, C, K = matrices.M, matrices.C, matrices.K
    Minv_Bwd = ca.solve(M, matrices.B_wd)
    v = ca.SX.sym("v", n)
    z = ca.vertcat(system.q, v)
    u, applied = _inputs_and_forces(system, matrices, extra_inputs)
    qd_of_z = v + Minv_Bwd @ system.w
    vdot = ca.solve(M, -C @ qd_of_z - K @ system.q + applied)
    zdot = ca.vertcat(qd_of_z, vdot)
    # q̈ = v̇ + M⁻¹ B_wd ẇ: outputs may only use the part that does not need ẇ.
    if not _structurally_zero(ca.jacobian(outputs, qdd) @ Minv_Bwd):
        raise ModelError("an output uses an acceleration driven by the excitation rate "
                         "(ẇ); outputs may only use accelerations of coordinates that no "
                         "damper ties to the excitation")
    y = ca.substitute([outputs], [system.qd, qdd], [qd_of_z, vdot])[0]
    A = ca.jacobian(zdot, z)
    B = ca.jacobian(zdot, u)
    Cy = ca.jacobian(y, z)
    Dy = ca.jacobian(y, u)
    return SymbolicStateSpace(A=A, B=B, C=Cy, D=Dy)


def _structurally_zero(expr: ca.SX) -> bool:
    return not expr.nnz() or all(expr.nz[k].is_zero() for k in range(expr.nnz()))


def quasi_static_state_space(system: EnergySystem, matrices: SecondOrderMatrices, qdd: ca.SX,
                             outputs: ca.SX, massless: tuple[int, ...],
                             extra_inputs: tuple[ca.SX, ca.SX] | None = None
                             ) -> tuple[SymbolicStateSpace, ca.SX]:
    """First-order form when some coordinates carry no mass (quasi-static: their forces
    balance at every instant).

    With the coordinates split into massive ``c`` and massless ``r`` (``M_rr = M_rc = 0``),
    the massless rows are first order, ``C_rc q̇_c + C_rr q̇_r + K_rc q_c + K_rr q_r =
    (applied)_r + B_wd,r ẇ``, and need damping across each massless coordinate (``C_rr``
    invertible). The excitation's rate is kept out of the state equations by the shifts
    ``s = q_r - H w`` (``H = C_rr⁻¹ B_wd,r``) and ``v = q̇_c - M_cc⁻¹ G w``
    (``G = B_wd,c - C_cr H``); the state is ``z = [q_c, s (in coordinate order); v]``.

    Parameters
    ----------
    system, matrices, qdd, outputs, extra_inputs
        As :func:`symbolic_state_space`; ``matrices.M`` has zero rows and columns at
        ``massless``.
    massless : tuple of int
        Indices of the massless coordinates in ``system.q``.

    Returns
    -------
    tuple of (SymbolicStateSpace, casadi.SX)
        The state space (``y = C z + D u`` for the part of the outputs that does not need
        ``ẇ``) and the outputs' remaining feed-through of the excitation rate ``ẇ``
        (n_outputs, n_w): with damping between a massless coordinate and the excitation the
        accelerations (and the massless coordinates' rates) follow the rail's velocity
        directly, which a state space driven by ``w`` cannot express; a caller keeps only
        the outputs whose row of it is zero at its parameters.

    Raises
    ------
    ModelError
        If a massless coordinate has mass or an output uses its acceleration.
    """
    n = system.q.numel()
    r = list(massless)
    c = [k for k in range(n) if k not in massless]
    M, C, K = matrices.M, matrices.C, matrices.K
    if not (_structurally_zero(M[r, :]) and _structurally_zero(M[:, r])):
        raise ModelError("quasi_static_state_space: a massless coordinate has mass")
    if not _structurally_zero(ca.jacobian(outputs, qdd[r])):
        raise ModelError("an output uses the acceleration of a massless coordinate")
    M_cc, C_rr, B_wd = M[c, c], C[r, r], matrices.B_wd
    H = ca.solve(C_rr, B_wd[r, :])
    G_m = ca.solve(M_cc, B_wd[c, :] - C[c, r] @ H)
    u, applied = _inputs_and_forces(system, matrices, extra_inputs)
    q_c, s, v = ca.SX.sym("q_c", len(c)), ca.SX.sym("s", len(r)), ca.SX.sym("v", len(c))
    q_r = s + H @ system.w
    qd_c = v + G_m @ system.w
    s_rate = ca.solve(C_rr, applied[r] - C[r, c] @ qd_c - K[r, c] @ q_c - K[r, r] @ q_r)
    v_rate = ca.solve(M_cc, applied[c] - C[c, c] @ qd_c - C[c, r] @ s_rate - K[c, c] @ q_c
                      - K[c, r] @ q_r)

    def in_order(massive: ca.SX, massless_part: ca.SX) -> ca.SX:
        entries = [None] * n
        for k, i in enumerate(c):
            entries[i] = massive[k]
        for k, i in enumerate(r):
            entries[i] = massless_part[k]
        return ca.vertcat(*entries)

    leak = ca.jacobian(outputs, system.qd[r]) @ H + ca.jacobian(outputs, qdd[c]) @ G_m
    y = ca.substitute([outputs], [system.q, system.qd, qdd],
                      [in_order(q_c, q_r), in_order(qd_c, s_rate),
                       in_order(v_rate, ca.SX.zeros(len(r)))])[0]
    z = ca.vertcat(in_order(q_c, s), v)
    zdot = ca.vertcat(in_order(qd_c, s_rate), v_rate)
    ss = SymbolicStateSpace(A=ca.jacobian(zdot, z), B=ca.jacobian(zdot, u),
                            C=ca.jacobian(y, z), D=ca.jacobian(y, u))
    return ss, leak
