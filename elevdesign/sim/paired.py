"""Fast open-loop simulation of paired runs: plant ``i`` under excitation ``i``.

A Monte Carlo study gives every sample its own car (load, tolerances) and its own rails, so
the runs are pairs, not the cases x scenarios product :func:`~elevdesign.sim.simulator.simulate`
makes. Each plant's decoupled blocks (the x and the y family of the car) are diagonalised,
the modal forcing ``g = Bm u`` of the whole run comes from one matrix product, the scalar
recursions ``xi[k+1] = mu xi[k] + g[k]`` run in one compiled loop
(:mod:`elevdesign.sim.recursion`), and the outputs are one more product. The arithmetic is
that of the exact simulator (same zero-order-hold modal discretisation), so the two agree to
round-off; a plant whose eigenvectors are ill-conditioned is handed to the exact simulator.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from ..errors import ModelError
from ..model.car_model import RAIL_INPUTS
from ..model.plant import Plant
from .excitation import Excitation
from .recursion import modal_history_inplace
from .results import SimulationResult, check_run_finite
from .simulator import _modal, check_batch, decoupled_blocks, input_array, simulate

__all__ = ["simulate_paired", "paired_runs"]

_TIME_CHUNK = 4096  # samples per stretch of the modal recursion


def paired_runs(plants: Sequence[Plant], excitations: Sequence[Excitation], *,
                outputs: Sequence[str] | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """Simulate ``plants[i]`` under ``excitations[i]`` one run at a time.

    The streaming form of :func:`simulate_paired`, for studies that reduce each run to a few
    figures: memory stays that of one run whatever the number of runs.

    Parameters
    ----------
    plants : sequence of Plant
        One plant per run; all with the same inputs, outputs and states.
    excitations : sequence of Excitation
        One excitation per run, all on one uniform time grid.
    outputs : sequence of str, optional
        Plant outputs to compute (default all).

    Yields
    ------
    tuple of (int, numpy.ndarray)
        The run's index and its outputs (nt, n_outputs), in the order of ``outputs``;
        checked finite. The array is the caller's (not reused).
    """
    plants, excitations = list(plants), list(excitations)
    if len(plants) != len(excitations):
        raise ModelError(f"simulate_paired: {len(plants)} plants but {len(excitations)} "
                         "excitations (one per run)")
    dt = check_batch(plants, excitations)
    first = plants[0]
    names = tuple(first.output_names if outputs is None else outputs)
    rows = [first.output_index(n) for n in names]
    blocks = decoupled_blocks(plants)
    rails_only = first.input_names == RAIL_INPUTS
    for r, (plant, exc) in enumerate(zip(plants, excitations, strict=True)):
        u = exc.rail_m if rails_only and not exc.has_body_loads else \
            input_array(first, [exc], None)[0]
        C, D = plant.C[rows], plant.D[rows]
        x0 = plant.steady_state(u[0]) if exc.start_at_equilibrium else np.zeros(plant.n_states)
        y = np.zeros((u.shape[0], len(rows)))
        if _run_modal_blocks(plant, C, blocks, u, x0, dt, y):
            fed = np.flatnonzero(np.any(D != 0, axis=1))     # outputs with feed-through
            if fed.size:
                y[:, fed] += u @ D[fed].T
        else:
            y = simulate(plant, exc, store_states=False).outputs[0, 0][:, rows]
        yield r, check_run_finite(y, names, exc.time_s, f"run {r} ({exc.name!r})")


def simulate_paired(plants: Sequence[Plant], excitations: Sequence[Excitation], *,
                    outputs: Sequence[str] | None = None,
                    case_labels: Sequence[str] | None = None) -> SimulationResult:
    """Simulate ``plants[i]`` under ``excitations[i]`` for every ``i``.

    Parameters
    ----------
    plants : sequence of Plant
        One plant per run; all with the same inputs, outputs and states.
    excitations : sequence of Excitation
        One excitation per run, all on one uniform time grid. An excitation with
        ``start_at_equilibrium`` starts in static equilibrium with its first sample,
        otherwise at rest at zero.
    outputs : sequence of str, optional
        Plant outputs to compute (default all).
    case_labels : sequence of str, optional
        Labels of the runs (default the excitations' names).

    Returns
    -------
    SimulationResult
        One case per run and one scenario axis of length 1: ``outputs[i, 0, k, j]``.
        ``inputs`` holds each run's own inputs. Every run is checked finite as it ends.
    """
    plants, excitations = list(plants), list(excitations)
    out = [y for _, y in paired_runs(plants, excitations, outputs=outputs)]
    first = plants[0]
    names = tuple(first.output_names if outputs is None else outputs)
    u = np.stack([input_array(first, [e], None)[0] for e in excitations])
    labels = tuple(case_labels) if case_labels is not None else tuple(e.name for e in excitations)
    return SimulationResult(time_s=excitations[0].time_s.copy(), outputs=np.stack(out)[:, None],
                            inputs=u[:, None], states=None, output_names=names,
                            input_names=first.input_names, state_names=first.state_names,
                            case_labels=labels, scenario_names=("paired",))


def _run_modal_blocks(plant: Plant, C: np.ndarray, blocks: list[np.ndarray], u: np.ndarray,
                      x0: np.ndarray, dt: float, out: np.ndarray) -> bool:
    """Add every block's modal response to ``out`` (nt, ny); False if a block has no
    trustworthy modal form (then ``out`` is left for the caller to overwrite)."""
    modal = []
    for block in blocks:
        m = _modal(plant.A[np.ix_(block, block)], plant.B[block], C[:, block], dt)
        if m is None:
            return False
        modal.append((block, m))
    nt = u.shape[0]
    for block, (mu, Bm, Cw, _, Vinv) in modal:
        live_out = np.flatnonzero(np.any(Cw != 0, axis=1))
        if live_out.size == 0:
            continue
        n = mu.size
        B2 = np.ascontiguousarray(np.hstack([Bm.real.T, Bm.imag.T]))       # u @ B2 = [Re g, Im g]
        Cl = Cw[live_out]
        C2 = np.ascontiguousarray(np.vstack([Cl.real.T, -Cl.imag.T]))   # Re(xi C') = [re, im] C2
        xi = Vinv @ x0[block]
        g = np.empty((min(nt, _TIME_CHUNK), 2 * n))
        y = np.empty((nt, live_out.size))
        # stretches of _TIME_CHUNK samples: the forcing and history stay in the core's cache
        for k0 in range(0, nt, _TIME_CHUNK):
            k1 = min(nt, k0 + _TIME_CHUNK)
            gk = g[:k1 - k0]
            np.matmul(u[k0:k1], B2, out=gk)
            xi = modal_history_inplace(mu, gk, xi)
            np.matmul(gk, C2, out=y[k0:k1])
        out[:, live_out] += y
    return True
