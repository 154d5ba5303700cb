"""A slow, independent reference simulator built on scipy's ``solve_ivp``.

It integrates ``x' = A x + B u`` piece by piece, the input held constant between
its change points (exactly the zero-order-hold input of :func:`~elevdesign.simulate`),
so it answers the same question by a different method. Use it to check results,
not for sweeps.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.integrate import solve_ivp

from ..model.plant import Plant
from ..model.signals import signal
from .excitation import Excitation
from .results import SimulationResult

__all__ = ["simulate_solve_ivp"]


def simulate_solve_ivp(plant: Plant, excitation: Excitation, *, method: str = "RK45",
                       rtol: float = 1e-10, atol: float = 1e-14,
                       initial_state: np.ndarray | None = None) -> SimulationResult:
    """Simulate ``plant`` under ``excitation`` with ``scipy.integrate.solve_ivp``.

    Parameters
    ----------
    plant : Plant
        The plant; its force inputs are held at zero.
    excitation : Excitation
        Rail input, held between samples.
    method, rtol, atol
        Passed to ``solve_ivp``.
    initial_state : numpy.ndarray, optional
        State at t = 0 (default rest; equilibrium if the excitation asks for it).

    Returns
    -------
    SimulationResult
        Same layout as :func:`~elevdesign.simulate` (one case, one scenario).
    """
    t = excitation.time_s
    u = np.zeros((t.size, len(plant.input_names)))
    for k, name in enumerate(plant.input_names):
        if signal(name).kind == "rail":
            u[:, k] = excitation.rail(name)
    if initial_state is not None:
        x = np.asarray(initial_state, float).copy()
    elif excitation.start_at_equilibrium:
        x = plant.steady_state(u[0])
    else:
        x = np.zeros(plant.n_states)
    changes = [0] + [k for k in range(1, t.size) if np.any(u[k] != u[k - 1])] + [t.size]
    states = np.empty((t.size, plant.n_states))
    for a, b in itertools.pairwise(changes):
        t_end = t[b] if b < t.size else t[-1]
        t_eval = t[a:b + 1] if b < t.size else t[a:b]
        uk = u[a]
        if t_end > t[a]:
            sol = solve_ivp(lambda _t, xx, uk=uk: plant.A @ xx + plant.B @ uk, (t[a], t_end), x,
                            method=method, rtol=rtol, atol=atol, t_eval=t_eval)
            n = min(sol.y.shape[1], t.size - a)
            states[a:a + n] = sol.y.T[:n]
            x = sol.y[:, -1]
        else:
            states[a] = x
    outputs = states @ plant.C.T + u @ plant.D.T
    return SimulationResult(time_s=t.copy(), outputs=outputs[None, None], inputs=u[None, None],
                            states=states[None, None], output_names=plant.output_names,
                            input_names=plant.input_names, state_names=plant.state_names,
                            case_labels=("solve_ivp",), scenario_names=(excitation.name,))
