"""Simulators of the linear car model.

:func:`simulate` runs many plants (parameter cases) against many excitations in
one vectorised call. It is exact for inputs held between samples: each plant is
diagonalised once (``A = V diag(lambda) V^-1``), the modal coordinates obey the
scalar recursions ``xi[k+1] = exp(lambda dt) xi[k] + (exp(lambda dt) - 1)/lambda *
(V^-1 B u[k])``, and all cases x scenarios x modes advance together. A plant whose
eigenvector matrix is ill-conditioned (a defective or nearly defective A) is
advanced with the real matrices ``e^{A dt}`` instead.

:func:`simulate_closed_loop` steps one plant with a discrete-time
:class:`~elevdesign.controllers.Controller` in the loop at the controller's own
sample rate.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from .controllers import Controller
from .discretize import discretize_zoh
from .errors import ModelError
from .excitation import Excitation
from .plant import Plant
from .results import SimulationResult

__all__ = ["simulate", "simulate_closed_loop", "decoupled_blocks", "MAX_EIGENVECTOR_CONDITION"]

#: eigenvector-matrix condition number above which a plant is simulated without modes
MAX_EIGENVECTOR_CONDITION = 1e8
_CHUNK_ELEMENTS = 4_000_000  # complex modal samples held in memory per time chunk


def _check_batch(plants: Sequence[Plant], excitations: Sequence[Excitation]) -> float:
    if not plants:
        raise ModelError("simulate: no plants given")
    if not excitations:
        raise ModelError("simulate: no excitations given")
    first = plants[0]
    for p in plants[1:]:
        if (p.input_names, p.output_names, p.state_names) != \
                (first.input_names, first.output_names, first.state_names):
            raise ModelError("simulate: all plants must have the same inputs, outputs and states")
    t0 = excitations[0].time_s
    for e in excitations[1:]:
        if e.time_s.shape != t0.shape or not np.allclose(e.time_s, t0, rtol=0, atol=1e-12):
            raise ModelError("simulate: all excitations must share one time grid")
    dt = float(t0[1] - t0[0])
    if not np.allclose(np.diff(t0), dt, rtol=1e-9, atol=1e-12):
        raise ModelError("simulate: the time grid must be uniform")
    return dt


def _input_array(plant: Plant, excitations: Sequence[Excitation],
                 forces_N: np.ndarray | None) -> np.ndarray:
    nt = excitations[0].time_s.size
    u = np.zeros((len(excitations), nt, len(plant.input_names)))
    rail = plant.rail_input_indices
    for s, e in enumerate(excitations):
        u[s, :, rail] = e.rail_m.T
    force = plant.force_input_indices
    if forces_N is not None:
        forces_N = np.asarray(forces_N, float)
        if forces_N.shape != (nt, force.size):
            raise ModelError(f"forces_N must have shape {(nt, force.size)}, got {forces_N.shape}")
        u[:, :, force] = forces_N
    return u


def decoupled_blocks(plants: Sequence[Plant]) -> list[np.ndarray]:
    """State index sets that no A entry couples, in any of ``plants``.

    With symmetric shoes the x family (x, tilt, x rollers) and the y family
    (y, yaw, pitch, y rollers) of the car are exactly decoupled; simulating them
    apart keeps the other family exactly at zero instead of at round-off.
    """
    pattern = np.zeros(plants[0].A.shape, bool)
    for p in plants:
        pattern |= p.A != 0
    n_blocks, labels = connected_components(csr_matrix(pattern | pattern.T), directed=False)
    return [np.flatnonzero(labels == b) for b in range(n_blocks)]


def _modal(A: np.ndarray, B: np.ndarray, C: np.ndarray, dt: float) -> tuple[np.ndarray, ...] | None:
    lam, V = np.linalg.eig(A)
    if not np.all(np.isfinite(V)) or np.linalg.cond(V) > MAX_EIGENVECTOR_CONDITION:
        return None
    Vinv = np.linalg.inv(V)
    mu = np.exp(lam * dt)
    small = np.abs(lam * dt) < 1e-9
    gain = np.where(small, dt * (1 + lam * dt / 2), (mu - 1) / np.where(small, 1, lam))
    return mu, gain[:, None] * (Vinv @ B), C @ V, V, Vinv


def _initial_states(plant: Plant, u: np.ndarray, equilibrium: Sequence[bool]) -> np.ndarray:
    x0 = np.zeros((u.shape[0], plant.n_states))
    for s, eq in enumerate(equilibrium):
        if eq:
            x0[s] = plant.steady_state(u[s, 0])
    return x0


def simulate(plants: Plant | Sequence[Plant], excitations: Excitation | Sequence[Excitation],
             *, forces_N: np.ndarray | None = None, initial_states: np.ndarray | None = None,
             store_states: bool = True,
             case_labels: Sequence[str] | None = None) -> SimulationResult:
    """Open-loop simulation of every plant under every excitation.

    Parameters
    ----------
    plants : Plant or sequence of Plant
        Parameter cases; all with the same inputs, outputs and states.
    excitations : Excitation or sequence of Excitation
        Scenarios on one uniform time grid (the simulation step is its spacing).
    forces_N : numpy.ndarray, optional
        Open-loop actuator forces (nt, n_forces), N, applied in every scenario
        (default zero).
    initial_states : numpy.ndarray, optional
        State at ``time_s[0]``: shape (n_states,), or (n_cases, n_scenarios, n_states).
        Default: static equilibrium with the first sample for an excitation with
        ``start_at_equilibrium``, otherwise rest at zero.
    store_states : bool
        Keep the state trajectories (memory: cases x scenarios x nt x 26 floats).
    case_labels : sequence of str, optional
        Labels of the cases (default ``"load=<kg>"`` or the index).

    Returns
    -------
    SimulationResult
        ``outputs[c, s, k]`` is the output at ``time_s[k]``; an excitation with
        ``start_at_equilibrium`` starts in static equilibrium with its first sample,
        otherwise the car starts at rest at zero.
    """
    plants = [plants] if isinstance(plants, Plant) else list(plants)
    excitations = [excitations] if isinstance(excitations, Excitation) else list(excitations)
    dt = _check_batch(plants, excitations)
    first = plants[0]
    u = _input_array(first, excitations, forces_N)
    n_scen, nt, _ = u.shape
    nx, ny, nc = first.n_states, len(first.output_names), len(plants)
    outputs = np.empty((nc, n_scen, nt, ny))
    states = np.empty((nc, n_scen, nt, nx)) if store_states else None
    equilibrium = [e.start_at_equilibrium for e in excitations]

    if initial_states is None:
        x0 = np.stack([_initial_states(p, u, equilibrium) for p in plants])   # (c, s, nx)
    else:
        x0 = np.broadcast_to(np.asarray(initial_states, float), (nc, n_scen, nx)).copy()
    outputs[:] = np.einsum("coi,sti->csto", np.stack([p.D for p in plants]), u)
    direct = set()
    for block in decoupled_blocks(plants):
        modal = []
        for c, p in enumerate(plants):
            m = _modal(p.A[np.ix_(block, block)], p.B[block], p.C[:, block], dt)
            if m is None:
                direct.add(c)
            else:
                modal.append((c, m))
        if modal:
            _run_modal(modal, block, u, x0, outputs, states)
    for c in sorted(direct):  # redo ill-conditioned cases whole, with real matrices
        _run_direct(plants[c], dt, u, x0[c], outputs, states, c)

    if case_labels is None:
        case_labels = [f"load={p.load_kg:g}kg" if np.isfinite(p.load_kg) else str(c)
                       for c, p in enumerate(plants)]
    return SimulationResult(time_s=excitations[0].time_s.copy(), outputs=outputs,
                            inputs=u[None], states=states, output_names=first.output_names,
                            input_names=first.input_names, state_names=first.state_names,
                            case_labels=tuple(case_labels),
                            scenario_names=tuple(e.name for e in excitations))


def _run_modal(modal: list, block: np.ndarray, u: np.ndarray, x0: np.ndarray,
               outputs: np.ndarray, states: np.ndarray | None) -> None:
    """Advance one decoupled block of every well-conditioned case in modal coordinates;
    add its output contribution and fill its states."""
    idx = [c for c, _ in modal]
    mu = np.stack([m[0] for _, m in modal])            # (c, n)
    Bm = np.stack([m[1] for _, m in modal])            # (c, n, nu)
    Cm = np.stack([m[2] for _, m in modal])            # (c, ny, n)
    V = np.stack([m[3] for _, m in modal])             # (c, nb, n)
    Vinv = np.stack([m[4] for _, m in modal])          # (c, n, nb)
    n_scen, nt, _ = u.shape
    nc, n = mu.shape
    xi = np.einsum("cmb,csb->csm", Vinv, x0[idx][:, :, block])   # (c, s, n)
    mu_b = mu[:, None, :]
    chunk = max(1, min(nt, _CHUNK_ELEMENTS // max(1, nc * n_scen * n)))
    for k0 in range(0, nt, chunk):
        k1 = min(nt, k0 + chunk)
        forced = np.einsum("cmi,sti->cstm", Bm, u[:, k0:k1])   # (c, s, T, n)
        hist = np.empty_like(forced)
        for t in range(k1 - k0):
            hist[:, :, t] = xi
            xi = mu_b * xi + forced[:, :, t]
        flat = hist.reshape(nc, -1, n)
        outputs[idx, :, k0:k1] += (flat @ Cm.transpose(0, 2, 1)).real.reshape(
            nc, n_scen, k1 - k0, -1)
        if states is not None:
            blk = (flat @ V.transpose(0, 2, 1)).real.reshape(nc, n_scen, k1 - k0, -1)
            for j, c in enumerate(idx):
                states[c, :, k0:k1][..., block] = blk[j]


def _run_direct(plant: Plant, dt: float, u: np.ndarray, x0: np.ndarray,
                outputs: np.ndarray, states: np.ndarray | None, c: int) -> None:
    sysd = discretize_zoh(plant.A, plant.B, plant.C, plant.D, dt)
    for s in range(u.shape[0]):
        x = x0[s].copy()
        traj = np.empty((u.shape[1], plant.n_states))
        for k in range(u.shape[1]):
            traj[k] = x
            x = sysd.Ad @ x + sysd.Bd @ u[s, k]
        outputs[c, s] = traj @ plant.C.T + u[s] @ plant.D.T
        if states is not None:
            states[c, s] = traj


def simulate_closed_loop(plant: Plant, excitation: Excitation, controller: Controller,
                         *, store_states: bool = True) -> SimulationResult:
    """Simulate one plant with a discrete-time controller in the loop.

    Parameters
    ----------
    plant : Plant
        Its force inputs must be exactly ``controller.force_names``.
    excitation : Excitation
        The rail input; its sample time is the simulation step.
    controller : Controller
        Runs every ``controller.sample_time_s`` (a whole multiple of the step). At a
        controller sample ``k`` it reads ``y[k]`` computed with the force held so far,
        and its answer is held from ``t[k]`` until its next sample.
    store_states : bool
        Keep the state trajectory.

    Returns
    -------
    SimulationResult
        One case, one scenario; ``inputs`` holds the rail input and the applied forces.
    """
    dt = _check_batch([plant], [excitation])
    force_idx = plant.force_input_indices
    force_names = tuple(plant.input_names[k] for k in force_idx)
    if tuple(controller.force_names) != force_names:
        raise ModelError(f"controller drives {tuple(controller.force_names)} but the plant's "
                         f"force inputs are {force_names}")
    ratio = controller.sample_time_s / dt
    n_hold = int(round(ratio))
    if n_hold < 1 or abs(ratio - n_hold) > 1e-6 * ratio:
        raise ModelError(f"controller sample time {controller.sample_time_s!r} s is not a whole "
                         f"multiple of the simulation step {dt!r} s")
    meas_idx = [plant.output_index(n) for n in controller.measurement_names]
    sysd = discretize_zoh(plant.A, plant.B, plant.C, plant.D, dt)
    u = _input_array(plant, [excitation], None)[0]
    nt = u.shape[0]
    x = _initial_states(plant, u[None], [excitation.start_at_equilibrium])[0]
    Cm, Dm = plant.C[meas_idx], plant.D[meas_idx]
    traj = np.empty((nt, plant.n_states))
    force = np.zeros(force_idx.size)
    controller.reset()
    for k in range(nt):
        if k % n_hold == 0:
            u[k, force_idx] = force
            measurement = Cm @ x + Dm @ u[k]
            force = np.asarray(controller.step(measurement), float).reshape(force_idx.size)
            if not np.all(np.isfinite(force)):
                raise ModelError(f"controller returned a non-finite force {force!r} at "
                                 f"t = {excitation.time_s[k]:.6g} s")
        u[k, force_idx] = force
        traj[k] = x
        x = sysd.Ad @ x + sysd.Bd @ u[k]
    outputs = traj @ plant.C.T + u @ plant.D.T
    return SimulationResult(time_s=excitation.time_s.copy(), outputs=outputs[None, None],
                            inputs=u[None, None], states=traj[None, None] if store_states else None,
                            output_names=plant.output_names, input_names=plant.input_names,
                            state_names=plant.state_names,
                            case_labels=(f"load={plant.load_kg:g}kg",),
                            scenario_names=(excitation.name,))
