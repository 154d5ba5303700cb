"""Controllers as discrete linear systems, and the sampled closed loop they make with a car.

Every controller of the comparison but preview and the robust LMI gain is, while no limit
binds, a discrete LTI system at its sample time (:class:`LinearController`)::

    xi[k+1] = Ac xi[k] + Bc y[k]        f[k] = Cc xi[k] + Dc y[k]

with ``y[k]`` its measurement at sample ``k`` (taken before the new force is applied, as the
closed-loop simulator takes it). Static laws (passive, PD + compensation, sky-hook, LQR) have
no state; the comfort LQG and the MPCs carry the Kalman filter's last estimate and force and
their own Wd filter; an MPC is its first move with no constraint active (the QP's
unconstrained minimiser, linear in the estimated state and rail offsets).

:func:`closed_loop_matrix` joins one with a car discretised exactly (ZOH, the motor lag in
the plant) into the one matrix of the sampled loop, state ``[x; xi; f[k-1]]``: its
eigenvalues are the loop's modes (spectral radius < 1: stable). Sensor delay is not in the
map (refused when the problem has one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ModelError
from ..model.actuator import ActuatorModel, actuated_plant
from ..model.discretize import discretize_zoh
from ..model.plant import Plant
from .lqg import ShapedLQGController
from .mpc import MPCController
from .open_loop import PassiveController
from .sensed import EstimatedController

__all__ = ["LinearController", "linear_controller", "closed_loop_matrix", "loop_modes",
           "LoopModes"]


@dataclass(frozen=True)
class LinearController:
    """``xi+ = Ac xi + Bc y``, ``f = Cc xi + Dc y`` at ``sample_time_s``.

    Attributes
    ----------
    Ac, Bc, Cc, Dc : numpy.ndarray
        The controller's matrices (``Ac`` may be 0 x 0: a static law ``f = Dc y``).
    measurement_names : tuple of str
        What ``y`` is, in order.
    force_names : tuple of str
        What ``f`` is, in order.
    sample_time_s : float
        Controller period, s.
    """

    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    measurement_names: tuple[str, ...]
    force_names: tuple[str, ...]
    sample_time_s: float


def _static(gain: np.ndarray, controller: object) -> LinearController:
    nf, nm = gain.shape
    return LinearController(np.zeros((0, 0)), np.zeros((0, nm)), np.zeros((nf, 0)), gain,
                            tuple(controller.measurement_names), tuple(controller.force_names),
                            float(controller.sample_time_s))


def _estimating(controller: object, kx: np.ndarray, kw: np.ndarray | None, kxw: np.ndarray,
                estimator: object | None, wd: tuple[np.ndarray, np.ndarray, np.ndarray] | None
                ) -> LinearController:
    """``f = -kx xhat - kw what - kxw xw`` with ``xhat, what`` the filter's estimate (or the
    measured state) and ``xw`` the controller's Wd filter ``xw+ = Aw xw + Bwx xhat + Bwu f``."""
    nf = kx.shape[0]
    nw = 0 if wd is None else wd[0].shape[0]
    if estimator is None:
        n = kx.shape[1]
        nz, nm = 0, n
        xh = (np.zeros((n, nw)), np.eye(n))         # xhat = y: coefficients on (xi, y)
        wh = None
        z_now = None
    else:
        Mz, Mf, L = estimator.update_map()
        nz, nm, n = Mz.shape[0], L.shape[1], estimator.n_plant
        # xi = [z_prev (nz), f_prev (nf), xw (nw)]; z_now = Mz z_prev + Mf f_prev + L y
        z_now = (np.hstack([Mz, Mf, np.zeros((nz, nw))]), L)
        xh = (z_now[0][:n], z_now[1][:n])
        nr = n + estimator.n_rail
        wh = (z_now[0][n:nr], z_now[1][n:nr])
    nxi = (nz + nf if estimator is not None else 0) + nw
    sel_w = np.zeros((nw, nxi))
    sel_w[:, nxi - nw:] = np.eye(nw)
    f_xi = -kx @ xh[0] - kxw @ sel_w
    f_y = -kx @ xh[1]
    if kw is not None and wh is not None:
        f_xi, f_y = f_xi - kw @ wh[0], f_y - kw @ wh[1]
    Ac = np.zeros((nxi, nxi))
    Bc = np.zeros((nxi, nm))
    if estimator is not None:
        Ac[:nz], Bc[:nz] = z_now                    # z_prev+ = z_now
        Ac[nz:nz + nf], Bc[nz:nz + nf] = f_xi, f_y  # f_prev+ = f
    if nw:
        Aw, Bwx, Bwu = wd
        Ac[nxi - nw:] = Aw @ sel_w + Bwx @ xh[0] + Bwu @ f_xi
        Bc[nxi - nw:] = Bwx @ xh[1] + Bwu @ f_y
    return LinearController(Ac, Bc, f_xi, f_y, tuple(controller.measurement_names),
                            tuple(controller.force_names), float(controller.sample_time_s))


def _sensed(controller: EstimatedController) -> LinearController:
    """An inner law on the Kalman filter's estimate: state ``[z_prev; f_prev; xi_inner]``,
    ``z = Mz z_prev + Mf f_prev + L y``, the inner law reads ``C z[:n] + D f_prev``."""
    inner = linear_controller(controller.inner)
    Mz, Mf, L = controller.estimator.update_map()
    nz, nm, n = Mz.shape[0], L.shape[1], controller.estimator.n_plant
    nf, ni = Mf.shape[1], inner.Ac.shape[0]
    N = nz + nf + ni
    z_now = np.hstack([Mz, Mf, np.zeros((nz, ni))])               # on xi; + L y
    Cz = np.hstack([controller.C_hat, np.zeros((controller.C_hat.shape[0], nz - n))])
    Yx = Cz @ z_now + np.hstack([np.zeros((Cz.shape[0], nz)), controller.D_hat,
                                 np.zeros((Cz.shape[0], ni))])     # what the law reads
    Yy = Cz @ L
    Fx = np.hstack([np.zeros((nf, nz + nf)), inner.Cc]) + inner.Dc @ Yx
    Fy = inner.Dc @ Yy
    Ac = np.vstack([z_now, Fx, np.hstack([np.zeros((ni, nz + nf)), inner.Ac]) + inner.Bc @ Yx])
    Bc = np.vstack([L, Fy, inner.Bc @ Yy])
    return LinearController(Ac.reshape(N, N), Bc.reshape(N, nm), Fx, Fy,
                            tuple(controller.measurement_names), tuple(controller.force_names),
                            float(controller.sample_time_s))


def linear_controller(controller: object) -> LinearController:
    """The controller as a :class:`LinearController` (no limit binding).

    Parameters
    ----------
    controller : Controller
        Passive, a static law (``static_gain``: PD + compensation, sky-hook, state
        feedback), the filtered PD, :class:`~elevdesign.control.lqg.ShapedLQGController`,
        :class:`~elevdesign.control.mpc.MPCController` without preview, or any of these on
        the filter's estimate (:class:`~elevdesign.control.sensed.EstimatedController`).

    Raises
    ------
    ModelError
        For a controller with no linear form here (preview, derived velocities, others).
    """
    if isinstance(controller, PassiveController):
        return _static(np.zeros((len(controller.force_names), 0)), controller)
    if isinstance(controller, EstimatedController):
        return _sensed(controller)
    form = controller.linear_form() if hasattr(controller, "linear_form") else None
    if form is not None:
        Ac, Bc, Cc, Dc = form
        return LinearController(Ac, Bc, Cc, Dc, tuple(controller.measurement_names),
                                tuple(controller.force_names), float(controller.sample_time_s))
    if hasattr(controller, "static_gain"):
        gain = controller.static_gain(1)
        if gain is None:
            raise ModelError(f"{type(controller).__name__} has memory (derived velocities): "
                             "no static linear form")
        return _static(np.asarray(gain)[0], controller)
    if isinstance(controller, ShapedLQGController):
        d = controller.design
        wm, n = d.model, d.model.n_plant
        f = d.force_columns
        wd = (wm.A[n:, n:], wm.A[n:, :n], wm.B[n:][:, f]) if wm.channels else None
        return _estimating(controller, d.gain[:, :n], None, d.gain[:, n:], controller.estimator,
                           wd)
    if isinstance(controller, MPCController):
        if controller.preview_delay_s is not None or controller.rail_preview is not None:
            raise ModelError("the MPC with preview reads its rail-estimate history: no "
                             "finite linear form here")
        kx, kw, kxw = controller.first_move_gains()
        wm, n = controller._weighted, controller._weighted.n_plant
        f = controller._force_columns
        wd = (wm.A[n:, n:], wm.A[n:, :n], wm.B[n:][:, f]) if wm.channels else None
        use_w = controller.estimator is not None and controller.use_disturbance
        return _estimating(controller, kx, kw if use_w else None, kxw, controller.estimator, wd)
    raise ModelError(f"{type(controller).__name__}: no linear form")


def closed_loop_matrix(plant: Plant, actuator: ActuatorModel, lin: LinearController,
                       delay_samples: int = 0) -> np.ndarray:
    """The sampled closed loop of ``plant`` (passive, force inputs at the actuator) with
    ``lin``: one matrix, state ``[x; xi; f[k-1]; y[k-1]; ...; y[k-d]]``, rails at rest.

    Parameters
    ----------
    plant : Plant
        The car.
    actuator : ActuatorModel
        Its motors (the lag is in the plant; the limit is not: no limit binds).
    lin : LinearController
        The controller.
    delay_samples : int
        Measurement delay ``d`` in controller samples: the controller reads ``y[k-d]``, as
        :class:`~elevdesign.model.sensors.SensorChannel` delivers it (0: none).
    """
    d = int(delay_samples)
    if d < 0:
        raise ModelError(f"delay_samples {delay_samples!r}: must be >= 0")
    model = actuated_plant(plant, actuator)
    f_idx = model.force_input_indices
    names = tuple(model.input_names[k] for k in f_idx)
    if names != lin.force_names:
        raise ModelError(f"controller drives {lin.force_names}, the plant has {names}")
    dt = discretize_zoh(model.A, model.B, model.C, model.D, lin.sample_time_s)
    A, Bf = dt.Ad, dt.Bd[:, f_idx]
    Cm, Dm = model.signal_matrices(list(lin.measurement_names))
    Dm = Dm[:, f_idx]
    n, nxi, nf, ny = A.shape[0], lin.Ac.shape[0], Bf.shape[1], Cm.shape[0]
    N = n + nxi + nf + d * ny
    # what the controller reads: y = Cm x + Dm f_prev now (d = 0) or the oldest buffer entry
    read = np.zeros((ny, N))
    if d == 0:
        read[:, :n], read[:, n + nxi:n + nxi + nf] = Cm, Dm
    else:
        read[:, N - ny:] = np.eye(ny)
    force = lin.Cc @ np.eye(nxi, N, n) + lin.Dc @ read          # f[k] as a row block of s
    T = np.zeros((N, N))
    T[:n] = Bf @ force
    T[:n, :n] += A
    T[n:n + nxi] = lin.Bc @ read
    T[n:n + nxi, n:n + nxi] += lin.Ac
    T[n + nxi:n + nxi + nf] = force
    if d:
        b = n + nxi + nf                                       # y[k-1] .. y[k-d]
        T[b:b + ny, :n], T[b:b + ny, n + nxi:b] = Cm, Dm
        for j in range(1, d):
            T[b + j * ny:b + (j + 1) * ny, b + (j - 1) * ny:b + j * ny] = np.eye(ny)
    return T


@dataclass(frozen=True)
class LoopModes:
    """The modes of one sampled closed loop.

    Attributes
    ----------
    spectral_radius : float
        Largest ``|lambda|`` (< 1: stable).
    min_damping_ratio : float
        Smallest damping ratio of the continuous equivalents ``s = ln(lambda) / T`` of the
        oscillating and decaying modes (negative: unstable).
    at_frequency_hz : float
        Natural frequency of that mode, Hz.
    """

    spectral_radius: float
    min_damping_ratio: float
    at_frequency_hz: float


def loop_modes(T: np.ndarray, sample_time_s: float) -> LoopModes:
    """Spectral radius and the least damped mode of a sampled loop matrix.

    Parameters
    ----------
    T : numpy.ndarray
        The loop matrix (:func:`closed_loop_matrix`).
    sample_time_s : float
        Its sample time, s.
    """
    lam = np.linalg.eigvals(T)
    if not np.all(np.isfinite(lam)):
        raise ModelError("the closed-loop eigenvalues are not finite")
    lam = lam[np.abs(lam) > 1e-12]                 # dead-beat modes have no damping ratio
    s = np.log(lam.astype(complex)) / sample_time_s
    wn = np.abs(s)
    keep = wn > 1e-9
    zeta = -s.real[keep] / wn[keep]
    k = int(np.argmin(zeta))
    return LoopModes(spectral_radius=float(np.abs(lam).max()),
                     min_damping_ratio=float(zeta[k]),
                     at_frequency_hz=float(wn[keep][k] / (2 * np.pi)))
