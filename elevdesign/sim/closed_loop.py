"""Closed-loop simulation: plants with a discrete-time controller in the loop.

One call runs every plant (case) under every excitation (scenario) in parallel, with
one controller object driving all runs at once (its ``step`` sees (n_runs, n_meas)).
The plant is discretised exactly at the excitation's step ``dt`` (zero-order hold).
The controller runs every ``controller.sample_time_s`` (a whole multiple of ``dt``):
at a controller sample ``k`` it reads the (sensor-processed) outputs ``y[k]``,
computed with the force held so far; its command is clipped to the actuator's force
limit and held until its next sample; the actuator's current-loop lag (if any) is
part of the plant.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from threadpoolctl import threadpool_limits

from ..errors import ModelError
from ..model.actuator import ActuatorModel, actuated_plant
from ..model.discretize import discretize_zoh
from ..model.plant import Plant, case_labels
from ..model.sensors import SensorModel
from ..model.signals import at_shoe, signal
from .controller import Controller
from .excitation import Excitation
from .results import SimulationResult, check_finite
from .simulator import check_batch, input_array, starting_states

__all__ = ["simulate_closed_loop", "command_names"]

_CHUNK = 1000  # samples of state history kept before projecting onto outputs


def command_names(force_names: Sequence[str]) -> tuple[str, ...]:
    """``force_x1_N`` -> ``command_x1_N``: the controller's request before saturation.

    Parameters
    ----------
    force_names : sequence of str
        Force input names of the plant.

    Returns
    -------
    tuple of str
        The command signal at each force's shoe and axis.
    """
    return tuple(at_shoe("command", signal(n).axis, signal(n).shoe).name for n in force_names)


def simulate_closed_loop(plants: Plant | Sequence[Plant],
                         excitations: Excitation | Sequence[Excitation],
                         controller: Controller, *, actuator: ActuatorModel | None = None,
                         sensors: SensorModel | None = None,
                         outputs: Sequence[str] | None = None,
                         initial_states: np.ndarray | None = None,
                         store_states: bool = False) -> SimulationResult:
    """Simulate plants under excitations with ``controller`` in the loop.

    Parameters
    ----------
    plants : Plant or sequence of Plant
        Passive plants whose force inputs are the actuator's locations, in order.
    excitations : Excitation or sequence of Excitation
        Rail inputs on one uniform grid (its spacing is the simulation step).
    controller : Controller
        Drives ``controller.force_names`` (must equal the plants' force inputs).
    actuator : ActuatorModel, optional
        Force limit and lag (default: no limit, no lag).
    sensors : SensorModel, optional
        Measurement noise and delay (default: ideal).
    outputs : sequence of str, optional
        Outputs to keep (default all, plus ``motor_force_*_N``). ``command_*_N`` (the
        unclipped controller request) is always appended.
    initial_states : numpy.ndarray, optional
        Initial plant state (n_states,) or (n_cases, n_scenarios, n_states) of the
        passive plant (actuator lag states start at zero). Default: rest, or
        equilibrium for an excitation that asks for it.
    store_states : bool
        Keep the state trajectories.

    Returns
    -------
    SimulationResult
        ``inputs`` hold the rail input and the applied (clipped) force commands.
    """
    plants = [plants] if isinstance(plants, Plant) else list(plants)
    excitations = [excitations] if isinstance(excitations, Excitation) else list(excitations)
    dt = check_batch(plants, excitations)
    first = plants[0]
    force_names = tuple(first.input_names[k] for k in first.force_input_indices)
    if tuple(controller.force_names) != force_names:
        raise ModelError(f"controller drives {tuple(controller.force_names)} but the plant's "
                         f"force inputs are {force_names}")
    if actuator is None:
        actuator = ActuatorModel(locations=tuple((signal(n).axis, signal(n).shoe)
                                                 for n in force_names))
    ratio = controller.sample_time_s / dt
    n_hold = int(round(ratio))
    if n_hold < 1 or abs(ratio - n_hold) > 1e-6 * ratio:
        raise ModelError(f"controller sample time {controller.sample_time_s!r} s is not a whole "
                         f"multiple of the simulation step {dt!r} s")
    aug = [actuated_plant(p, actuator) for p in plants]
    keep = list(aug[0].output_names if outputs is None else outputs)
    for name in keep:
        aug[0].output_index(name)
    keep_idx = [aug[0].output_index(n) for n in keep]

    nc, ns = len(plants), len(excitations)
    u = input_array(first, excitations, None)                    # (s, t, nu)
    nt, nu = u.shape[1], u.shape[2]
    n_aug, n_pl = aug[0].n_states, first.n_states
    f_idx = first.force_input_indices
    r_idx = np.setdiff1d(np.arange(nu), f_idx)
    disc = [discretize_zoh(p.A, p.B, p.C, p.D, dt) for p in aug]
    Ad = np.stack([d.Ad for d in disc])                           # (c, n, n)
    Bd = np.stack([d.Bd for d in disc])                           # (c, n, nu)
    meas = [p.signal_matrices(controller.measurement_names) for p in aug]  # outputs or states
    Cm = np.stack([c for c, _ in meas])
    Dm = np.stack([d for _, d in meas])
    Ck = np.stack([p.C[keep_idx] for p in aug])
    Dk = np.stack([p.D[keep_idx] for p in aug])
    case_of = np.repeat(np.arange(nc), ns)                        # run -> case
    scen_of = np.tile(np.arange(ns), nc)                          # run -> scenario
    R = nc * ns

    # initial states of the augmented plant
    x = np.zeros((R, n_aug))
    if initial_states is None:
        equilibrium = [e.start_at_equilibrium for e in excitations]
        for c, p in enumerate(plants):
            x[c * ns:(c + 1) * ns, :n_pl] = starting_states(p, u, equilibrium)
    else:
        x[:, :n_pl] = np.broadcast_to(np.asarray(initial_states, float),
                                      (nc, ns, n_pl)).reshape(R, n_pl)

    shared = nc == 1
    AdT = Ad[0].T if shared else Ad.transpose(0, 2, 1)[case_of]
    BdwT = Bd[:, :, r_idx].transpose(0, 2, 1)                     # (c, nr, n)
    BdfT = Bd[:, :, f_idx].transpose(0, 2, 1)[case_of]            # (R, nf, n)
    CmT, DmT = Cm.transpose(0, 2, 1)[case_of], Dm.transpose(0, 2, 1)[case_of]
    limit = actuator.force_limit_N
    channel = (sensors or SensorModel()).channel(controller.measurement_names,
                                                 controller.sample_time_s)
    out = np.empty((R, nt, len(keep)))
    states = np.empty((R, nt, n_aug)) if store_states else None
    applied = np.zeros((R, nt, f_idx.size))
    commands = np.zeros((R, nt, f_idx.size))
    force = np.zeros((R, f_idx.size))
    command = np.zeros((R, f_idx.size))
    controller.reset()
    hist = np.empty((R, _CHUNK, n_aug))
    # one BLAS thread for the step loop: its products are small, and the threads of two
    # processes side by side spin against each other (measured: ride runs 10x slower;
    # elevdesign/process_pool.py)
    with threadpool_limits(1):
        for k0 in range(0, nt, _CHUNK):
            k1 = min(nt, k0 + _CHUNK)
            # rail contribution to the next state, for every run, this chunk
            rail = np.stack([u[scen_of[r], k0:k1][:, r_idx] @ BdwT[case_of[r]] for r in range(R)])
            for k in range(k0, k1):
                if k % n_hold == 0:
                    uk = u[scen_of, k].copy()
                    uk[:, f_idx] = force
                    true = np.einsum("rn,rnm->rm", x, CmT) + np.einsum("ru,rum->rm", uk, DmT)
                    command = np.asarray(controller.step(channel.measure(true)), float)
                    command = command.reshape(R, f_idx.size)
                    if not np.all(np.isfinite(command)):
                        raise ModelError(f"controller returned a non-finite force at t = "
                                         f"{excitations[0].time_s[k]:.6g} s")
                    force = np.clip(command, -limit, limit)
                hist[:, k - k0] = x
                applied[:, k] = force
                commands[:, k] = command
                if shared:
                    x = x @ AdT + rail[:, k - k0] + np.einsum("rf,rfn->rn", force, BdfT)
                else:
                    x = np.einsum("rn,rnm->rm", x, AdT) + rail[:, k - k0] + \
                        np.einsum("rf,rfn->rn", force, BdfT)
            seg = hist[:, :k1 - k0]
            u_seg = u[scen_of, k0:k1].copy()
            u_seg[:, :, f_idx] = applied[:, k0:k1]
            for c in range(nc):
                rows = slice(c * ns, (c + 1) * ns)
                out[rows, k0:k1] = seg[rows] @ Ck[c].T + u_seg[rows] @ Dk[c].T
            if states is not None:
                states[:, k0:k1] = seg
    u_all = u[scen_of].copy()
    u_all[:, :, f_idx] = applied
    out = np.concatenate([out, commands], axis=2)
    out_names = tuple(keep) + command_names(force_names)
    result = SimulationResult(
        time_s=excitations[0].time_s.copy(), outputs=out.reshape(nc, ns, nt, -1),
        inputs=u_all.reshape(nc, ns, nt, nu),
        states=None if states is None else states.reshape(nc, ns, nt, n_aug),
        output_names=out_names, input_names=first.input_names,
        state_names=aug[0].state_names,
        case_labels=case_labels(plants),
        scenario_names=tuple(e.name for e in excitations))
    check_finite(result)
    return result
