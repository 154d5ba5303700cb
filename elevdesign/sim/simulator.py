"""Simulators of the linear car model.

:func:`simulate` runs many plants (parameter cases) against many excitations in
one vectorised call. It is exact for inputs held between samples: each plant is
diagonalised once (``A = V diag(lambda) V^-1``), the modal coordinates obey the
scalar recursions ``xi[k+1] = exp(lambda dt) xi[k] + (exp(lambda dt) - 1)/lambda *
(V^-1 B u[k])``, and all cases x scenarios x modes advance together. A plant whose
eigenvector matrix is ill-conditioned (a defective or nearly defective A) is
advanced with the real matrices ``e^{A dt}`` instead.

Closed loops (a controller in the loop) are in :mod:`elevdesign.sim.closed_loop`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from ..errors import ModelError
from ..model.car_model import RAIL_INPUTS
from ..model.discretize import discretize_zoh
from ..model.plant import Plant
from ..model.plant import case_labels as default_case_labels
from ..resources import check_memory
from .excitation import Excitation
from .results import SimulationResult, check_finite

__all__ = ["simulate", "decoupled_blocks", "MAX_EIGENVECTOR_CONDITION", "check_batch",
           "input_array", "starting_states", "check_stiffness", "MAX_STIFFNESS_RATIO"]

#: eigenvector-matrix condition number above which a plant is simulated without modes
MAX_EIGENVECTOR_CONDITION = 1e8
_CHUNK_ELEMENTS = 4_000_000  # complex modal samples held in memory per time chunk


def check_batch(plants: Sequence[Plant], excitations: Sequence[Excitation]) -> float:
    """Check that plants share their signals and excitations one uniform grid; return dt."""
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
    for p in plants:
        check_stiffness(p, dt)
    return dt


#: largest |lambda| dt of the exact discretisation that we trust: measured on the pulse at
#: shoe 1 with ever lighter rollers and stiffer tyre damping, the peak moves < 0.1 % up to
#: 1e5, 0.4-3 % at 1e6 and is garbage beyond 1e7 (round-off in e^{A dt} and its input part)
MAX_STIFFNESS_RATIO = 1e5


def check_stiffness(plant: Plant, dt: float) -> None:
    """Refuse a plant whose fastest mode the exact discretisation at ``dt`` cannot resolve
    accurately (|lambda| dt > :data:`MAX_STIFFNESS_RATIO`), with the reason.

    Parameters
    ----------
    plant : Plant
        The car at one parameter point.
    dt : float
        Simulation step, s.

    Raises
    ------
    ModelError
        Naming the fastest mode's time constant and what usually causes it.
    """
    lam = np.linalg.eigvals(plant.A)
    if not np.all(np.isfinite(lam)):
        raise ModelError("simulate: the state matrix has non-finite eigenvalues (a mass or "
                         "inertia near zero?)")
    fastest = float(np.abs(lam).max())
    if fastest * dt > MAX_STIFFNESS_RATIO:
        load = f" at {plant.load_kg:g} kg" if np.isfinite(plant.load_kg) else ""
        raise ModelError(f"simulate: the car{load} has a mode with time constant "
                         f"{1.0 / fastest:.2g} s, {fastest * dt:.1e} times shorter than the step "
                         f"{dt:g} s; the exact discretisation is accurate only up to "
                         f"{MAX_STIFFNESS_RATIO:.0e} (measured), so the result would be wrong. "
                         "Usually a very light roller (shoes.roller_mass_kg) on a stiff or "
                         "heavily damped tyre (shoes.kr_*, shoes.cr_*): raise the roller mass, "
                         "lower kr / cr, or (simulate, modes) model the rollers as massless: "
                         "shoes.roller_model = 'quasi_static'")


def input_array(plant: Plant, excitations: Sequence[Excitation],
                forces_N: np.ndarray | None) -> np.ndarray:
    """Inputs (n_scen, nt, n_inputs) of ``plant``: rail columns by name, body loads from the
    excitations (0 where they have none), forces given or 0."""
    nt = excitations[0].time_s.size
    u = np.zeros((len(excitations), nt, len(plant.input_names)))
    rail = [(k, RAIL_INPUTS.index(n)) for k, n in enumerate(plant.input_names) if n in RAIL_INPUTS]
    body = plant.body_input_indices
    for s, e in enumerate(excitations):
        for k, col in rail:
            u[s, :, k] = e.rail_m[:, col]
        if e.has_body_loads:
            if body.size == 0:
                raise ModelError(f"excitation {e.name!r} has body loads (forces on the car) but "
                                 "the plant has no body-load inputs: build it with "
                                 "build_plant(..., body_loads=True)")
            u[s][:, body] = e.body_N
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
    """Modal form of one block: one representative per complex-conjugate pair.

    Returns ``(mu, Bm, Cw, V, Vinv)`` for the representatives, with ``Cw`` already
    carrying the factor 2 of a pair (its conjugate's contribution), or None if the
    eigenvector matrix is too ill-conditioned to trust.
    """
    lam, V = np.linalg.eig(A)
    if not np.all(np.isfinite(V)) or np.linalg.cond(V) > MAX_EIGENVECTOR_CONDITION:
        return None
    Vinv = np.linalg.inv(V)
    scale = np.abs(lam) + 1e-300
    real = np.abs(lam.imag) <= 1e-12 * scale
    rep = np.flatnonzero(real | (lam.imag > 0))
    if 2 * np.count_nonzero(lam.imag > 0) + np.count_nonzero(real) != lam.size:
        return None  # pairs were not returned as exact conjugates; use the real recursion
    weight = np.where(real[rep], 1.0, 2.0)
    lam, V, Vinv = lam[rep], V[:, rep], Vinv[rep]
    mu = np.exp(lam * dt)
    small = np.abs(lam * dt) < 1e-9
    gain = np.where(small, dt * (1 + lam * dt / 2), (mu - 1) / np.where(small, 1, lam))
    return mu, gain[:, None] * (Vinv @ B), (C @ V) * weight, V * weight, Vinv


def starting_states(plant: Plant, u: np.ndarray, equilibrium: Sequence[bool]) -> np.ndarray:
    """Initial state per scenario (n_scen, n_states): static equilibrium with the first
    input sample where ``equilibrium`` says so, else rest at zero."""
    x0 = np.zeros((u.shape[0], plant.n_states))
    for s, eq in enumerate(equilibrium):
        if eq:
            x0[s] = plant.steady_state(u[s, 0])
    return x0


def simulate(plants: Plant | Sequence[Plant], excitations: Excitation | Sequence[Excitation],
             *, forces_N: np.ndarray | None = None, initial_states: np.ndarray | None = None,
             store_states: bool = True,
             case_labels: Sequence[str] | None = None,
             max_memory_bytes: float | None = None) -> SimulationResult:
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
    max_memory_bytes : float, optional
        Refuse (ModelError) before allocating if the outputs would need more (default: half
        of the memory available, :mod:`elevdesign.resources`).

    Returns
    -------
    SimulationResult
        ``outputs[c, s, k]`` is the output at ``time_s[k]``; an excitation with
        ``start_at_equilibrium`` starts in static equilibrium with its first sample,
        otherwise the car starts at rest at zero.
    """
    plants = [plants] if isinstance(plants, Plant) else list(plants)
    excitations = [excitations] if isinstance(excitations, Excitation) else list(excitations)
    dt = check_batch(plants, excitations)
    first = plants[0]
    per_step = (len(first.output_names) + len(first.input_names)
                + (first.n_states if store_states else 0))
    check_memory(8.0 * per_step * len(plants) * len(excitations) * excitations[0].time_s.size,
                 "the simulation's outputs", "simulation.duration_s, simulation.dt_s, the "
                 "number of loads or scenarios", max_memory_bytes)
    u = input_array(first, excitations, forces_N)
    n_scen, nt, _ = u.shape
    nx, ny, nc = first.n_states, len(first.output_names), len(plants)
    # Stored signal-major (one contiguous time series per signal, case, scenario) and
    # returned as (case, scenario, time, signal) views.
    outputs_t = np.zeros((ny, nc, n_scen, nt))
    states_t = np.zeros((nx, nc, n_scen, nt)) if store_states else None
    outputs = outputs_t.transpose(1, 2, 3, 0)
    states = None if states_t is None else states_t.transpose(1, 2, 3, 0)
    equilibrium = [e.start_at_equilibrium for e in excitations]

    if initial_states is None:
        x0 = np.stack([starting_states(p, u, equilibrium) for p in plants])   # (c, s, nx)
    else:
        x0 = np.broadcast_to(np.asarray(initial_states, float), (nc, n_scen, nx)).copy()
    D_all = np.stack([p.D for p in plants])
    if np.any(D_all):
        outputs += (u[None] @ D_all.transpose(0, 2, 1)[:, None])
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
            _run_modal(modal, block, u, x0, outputs_t, states_t)
    for c in sorted(direct):  # redo ill-conditioned cases whole, with real matrices
        _run_direct(plants[c], dt, u, x0[c], outputs, states, c)

    if case_labels is None:
        case_labels = default_case_labels(plants)
    result = SimulationResult(time_s=excitations[0].time_s.copy(), outputs=outputs,
                              inputs=u[None], states=states, output_names=first.output_names,
                              input_names=first.input_names, state_names=first.state_names,
                              case_labels=tuple(case_labels),
                              scenario_names=tuple(e.name for e in excitations))
    check_finite(result)
    return result


_MIN_CLOSED_FORM_RUN = 32   # constant-input stretches at least this long use closed form
_POWER_BLOCK = 512          # samples per block of precomputed powers mu^j


def _constant_runs(u: np.ndarray) -> list[tuple[int, int]]:
    """Maximal index ranges [k0, k1) over which every scenario's input is constant."""
    change = np.flatnonzero(np.any(u[:, 1:] != u[:, :-1], axis=(0, 2))) + 1
    edges = np.concatenate([[0], change, [u.shape[1]]])
    return list(zip(edges[:-1].tolist(), edges[1:].tolist(), strict=True))


def _as_index(idx: list[int]) -> slice | list[int]:
    """A slice when the case indices are contiguous (avoids fancy-index copies)."""
    if idx == list(range(idx[0], idx[-1] + 1)):
        return slice(idx[0], idx[-1] + 1)
    return idx


def _split(x: np.ndarray | tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(x, tuple):
        return x
    return np.ascontiguousarray(x.real), np.ascontiguousarray(x.imag)


def _real_matmul(a: np.ndarray | tuple[np.ndarray, np.ndarray],
                 b: np.ndarray | tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Re(a @ b) for complex a, b with two real products instead of four.

    Either operand may be given pre-split as contiguous ``(real, imag)``; the parts
    are made contiguous so that numpy hands each product to BLAS.
    """
    ar, ai = _split(a)
    br, bi = _split(b)
    return ar @ br - ai @ bi


def _run_modal(modal: list, block: np.ndarray, u: np.ndarray, x0: np.ndarray,
               outputs_t: np.ndarray, states_t: np.ndarray | None) -> None:
    """Advance one decoupled block of well-conditioned cases in modal coordinates; add its
    output contribution and fill its states.

    Cases are grouped by their number of modal representatives (so arrays stack).
    Stretches where the input is constant advance in closed form,
    ``xi[k0 + j] = mu^j (xi[k0] - xi_eq) + xi_eq`` with ``xi_eq = g / (1 - mu)``;
    elsewhere one vectorised step per sample.
    """
    groups: dict[int, list] = {}
    for c, m in modal:
        groups.setdefault(m[0].size, []).append((c, m))
    active = np.flatnonzero(np.any(u != 0, axis=(0, 1)))
    ua = u[:, :, active]
    runs = _constant_runs(u)
    for members in groups.values():
        _advance_group(members, block, ua, active, runs, x0, outputs_t, states_t)


def _advance_group(members: list, block: np.ndarray, ua: np.ndarray, active: np.ndarray,
                   runs: list[tuple[int, int]], x0: np.ndarray, outputs_t: np.ndarray,
                   states_t: np.ndarray | None) -> None:
    """Advance one group of cases; ``outputs_t``/``states_t`` are (signal, c, s, t)."""
    idx = [c for c, _ in members]
    rows = _as_index(idx)
    mu = np.stack([m[0] for _, m in members])                    # (c, n)
    Bm = np.stack([m[1][:, active] for _, m in members])         # (c, n, na)
    Cw = np.stack([m[2] for _, m in members])                    # (c, ny, n)
    Vw = np.stack([m[3] for _, m in members])                    # (c, nb, n)
    Vinv = np.stack([m[4] for _, m in members])                  # (c, n, nb)
    n_scen, nt, _ = ua.shape
    nc, n = mu.shape
    xi = np.einsum("cmb,csb->csm", Vinv, x0[idx][:, :, block])   # (c, s, n)
    mu_b = mu[:, None, :]
    powers = np.empty((nc, _POWER_BLOCK, n), complex)            # mu^j, (c, j, n)
    powers[:, 0] = 1.0
    powers[:, 1:] = mu[:, None, :]
    np.cumprod(powers, axis=1, out=powers)
    powers_t = powers.transpose(0, 2, 1)                         # (c, n, j)
    powers_re = np.ascontiguousarray(powers_t.real)
    powers_im = np.ascontiguousarray(powers_t.imag)
    mu_block = mu_b ** _POWER_BLOCK
    stable = np.all(np.abs(1 - mu) > 1e-12)
    # signals this block reaches (with decoupled blocks, about half of the outputs)
    targets = [(outputs_t, Cw, np.flatnonzero(np.any(Cw != 0, axis=(0, 2))))]
    if states_t is not None:
        targets.append((states_t, Vw, block))

    def emit(k0: int, hist: np.ndarray) -> None:
        """Add the signals of the modal history ``hist`` (c, s, T, n) from sample k0."""
        length = hist.shape[2]
        flat = hist.reshape(nc, -1, n)
        for target, proj, sig in targets:
            live = proj if sig is block else proj[:, sig]
            y = _real_matmul(flat, live.transpose(0, 2, 1)).reshape(nc, n_scen, length, -1)
            for j, o in enumerate(sig):
                target[o, rows, :, k0:k0 + length] += y[..., j]

    def emit_closed_form(k0: int, length: int, dev: np.ndarray, eq: np.ndarray) -> None:
        """Signals of xi[k0 + j] = mu^j dev + eq (j < length) without forming xi:
        y = Re((dev * C) @ mu^j) + Re(C eq)."""
        pw = (powers_re[:, :, :length], powers_im[:, :, :length])    # (c, n, L)
        for target, proj, sig in targets:
            live = proj if sig is block else proj[:, sig]             # (c, w, n)
            mixed = dev[:, :, None, :] * live[:, None]                # (c, s, w, n)
            y = _real_matmul(mixed.reshape(nc, -1, n), pw)             # (c, s*w, L)
            y = y.reshape(nc, n_scen, len(sig), length)
            y += _real_matmul(eq, live.transpose(0, 2, 1))[:, :, :, None]
            for j, o in enumerate(sig):
                target[o, rows, :, k0:k0 + length] += y[:, :, j]

    def forced(k0: int, k1: int) -> np.ndarray:
        return (ua[None, :, k0:k1] @ Bm.transpose(0, 2, 1)[:, None])   # (c, s, T, n)

    chunk = max(1, min(nt, _CHUNK_ELEMENTS // max(1, nc * n_scen * n)))
    pending: list[tuple[int, int]] = []
    for k0, k1 in runs + [(nt, nt)]:
        if (k1 - k0 >= _MIN_CLOSED_FORM_RUN and stable) or k0 == nt:
            for a, b in pending:                  # short runs: one step per sample
                for c0 in range(a, b, chunk):
                    c1 = min(b, c0 + chunk)
                    g = forced(c0, c1)
                    hist = np.empty_like(g)
                    for t in range(c1 - c0):
                        hist[:, :, t] = xi
                        xi = mu_b * xi + g[:, :, t]
                    emit(c0, hist)
            pending = []
            if k0 == nt:
                break
            g = forced(k0, k0 + 1)[:, :, 0]       # constant forcing over the run
            eq = g / (1 - mu_b)
            for b0 in range(k0, k1, _POWER_BLOCK):
                length = min(_POWER_BLOCK, k1 - b0)
                dev = xi - eq                        # (c, s, n)
                emit_closed_form(b0, length, dev, eq)
                xi = (mu_block * dev + eq) if length == _POWER_BLOCK else \
                    (mu_b ** length) * dev + eq
        elif pending and pending[-1][1] == k0:
            pending[-1] = (pending[-1][0], k1)
        else:
            pending.append((k0, k1))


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
