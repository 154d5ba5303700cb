"""Compiled first-order modal recursions (numba), the inner loop of the fast simulators.

A diagonalised linear system advances each modal coordinate by the scalar recursion
``xi[k+1] = mu xi[k] + g[k]``: one complex multiply-add per mode and sample, a chain that
numpy can only run one Python step at a time. Here it is one compiled loop over time with
the modes (of all cases in a batch) innermost, so independent chains run side by side.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["StaticFeedbackLoop", "modal_history_inplace"]


@njit(cache=True, nogil=True)
def _history(mu_re: np.ndarray, mu_im: np.ndarray, g: np.ndarray, x_re: np.ndarray,
             x_im: np.ndarray) -> None:  # pragma: no cover - compiled
    T, R = g.shape[0], mu_re.size
    for k in range(T):
        for r in range(R):
            f_re, f_im = g[k, r], g[k, R + r]
            a, b = x_re[r], x_im[r]
            g[k, r], g[k, R + r] = a, b
            x_re[r] = mu_re[r] * a - mu_im[r] * b + f_re
            x_im[r] = mu_re[r] * b + mu_im[r] * a + f_im


def modal_history_inplace(mu: np.ndarray, forcing: np.ndarray, xi0: np.ndarray) -> np.ndarray:
    """Replace the forcing ``g[k]`` by the modal state ``xi[k]`` of
    ``xi[k+1] = mu xi[k] + g[k]``.

    The complex values are stored as real and imaginary halves of one real array, so that
    the products that make the forcing (``u @ [Re B', Im B']``) and read the outputs
    (``[Re xi, Im xi] @ [Re C'; -Im C']``) are single real BLAS calls.

    Parameters
    ----------
    mu : numpy.ndarray
        Discrete modal poles ``exp(lambda dt)`` (R,), complex.
    forcing : numpy.ndarray
        The forcing ``[Re g, Im g]`` (T, 2R), float64, C-contiguous; overwritten with the
        history ``[Re xi, Im xi]`` at samples 0 .. T-1 (the state at each sample, before
        that sample's forcing acts).
    xi0 : numpy.ndarray
        Modal state at sample 0 (R,), complex.

    Returns
    -------
    numpy.ndarray
        The state after the last sample, ``xi[T]`` (R,), complex.
    """
    mu = np.asarray(mu, np.complex128)
    if forcing.dtype != np.float64 or not forcing.flags.c_contiguous or \
            forcing.ndim != 2 or forcing.shape[1] != 2 * mu.size:
        raise ValueError(f"forcing must be a C-contiguous float64 array (T, {2 * mu.size})")
    xi = np.asarray(xi0, np.complex128)
    if xi.shape != mu.shape:
        raise ValueError(f"xi0 must have shape {mu.shape}")
    x_re, x_im = xi.real.copy(), xi.imag.copy()
    _history(np.ascontiguousarray(mu.real), np.ascontiguousarray(mu.imag), forcing, x_re, x_im)
    return x_re + 1j * x_im


@njit(cache=True, nogil=True, fastmath=False)
def _static_feedback(mu_re, mu_im, g, Bf_re, Bf_im, Kc_re, Kc_im, k_rail, Kf, k_noise, limit,
                     n_hold, delay, k_start, x_re, x_im, ring, wanted, force, command, applied,
                     commands):  # pragma: no cover - compiled
    T, n = g.shape[0], mu_re.size
    nf = Bf_re.shape[0]
    for k in range(T):
        kg = k_start + k                      # step of the whole run
        if kg % n_hold == 0:
            j = kg // n_hold                  # controller sample of the whole run
            for c in range(nf):
                acc = k_rail[k, c] + k_noise[j, c]
                for m in range(n):
                    acc += Kc_re[c, m] * x_re[m] - Kc_im[c, m] * x_im[m]
                for f in range(nf):
                    acc += Kf[c, f] * force[f]
                wanted[c] = acc
            if delay > 0:
                for c in range(nf):
                    ring[j % (delay + 1), c] = wanted[c]
                for c in range(nf):
                    wanted[c] = ring[(j - delay) % (delay + 1), c] if j >= delay else 0.0
            for c in range(nf):
                command[c] = wanted[c]
                force[c] = min(max(wanted[c], -limit), limit)
        for f in range(nf):
            applied[k, f] = force[f]
            commands[k, f] = command[f]
        for m in range(n):
            a, b = x_re[m], x_im[m]
            f_re, f_im = g[k, 2 * m], g[k, 2 * m + 1]
            g[k, 2 * m], g[k, 2 * m + 1] = a, b
            new_re = mu_re[m] * a - mu_im[m] * b + f_re
            new_im = mu_re[m] * b + mu_im[m] * a + f_im
            for f in range(nf):
                new_re += Bf_re[f, m] * force[f]
                new_im += Bf_im[f, m] * force[f]
            x_re[m], x_im[m] = new_re, new_im


class StaticFeedbackLoop:
    """A closed-loop run of a modal plant under static output feedback ``f = K y``, advanced
    stretch by stretch (so that a caller can make each stretch's forcing just before it runs,
    while it is in the core's cache).

    Every ``n_hold`` steps the measurement ``y = Re(CmW xi) + d_rail[k] + DmT_f' f + noise``
    (then delayed by ``delay`` controller samples, zeros until the first arrives) gives the
    command ``K y``, clipped to +/- ``force_limit_N`` and held; between, the plant advances
    ``xi <- mu xi + g[k] + BfT' f``. The law is linear before the clip, so the loop forms
    ``K y`` directly from ``K CmW`` (and delays the product): the same numbers with the
    measurement's size out of the inner loop.

    Parameters
    ----------
    mu : numpy.ndarray
        Modal poles (n,), complex.
    BfT : numpy.ndarray
        Modal input of the force commands (nf, n), complex.
    CmW : numpy.ndarray
        Measured signals' modal weights (nm, n), complex (pairs counted twice).
    DmT_f : numpy.ndarray
        Force feed-through of the measured signals (nf, nm).
    K : numpy.ndarray
        Feedback gain (nf, nm), N per measurement unit.
    force_limit_N : float
        Saturation, N (``inf`` for none).
    n_hold : int
        Simulation steps per controller sample.
    delay : int
        Measurement delay, controller samples.
    noise : numpy.ndarray or None
        Measurement noise per controller sample of the whole run (n_ctrl, nm); None: none.
    n_steps : int
        Steps of the whole run (``noise`` must cover its ``ceil(n_steps / n_hold)`` samples).
    xi0 : numpy.ndarray
        Modal state at sample 0 (n,).
    """

    def __init__(self, mu: np.ndarray, BfT: np.ndarray, CmW: np.ndarray, DmT_f: np.ndarray,
                 K: np.ndarray, force_limit_N: float, n_hold: int, delay: int,
                 noise: np.ndarray | None, n_steps: int, xi0: np.ndarray) -> None:
        c = np.ascontiguousarray
        nf = BfT.shape[0]
        n_ctrl = -(-int(n_steps) // int(n_hold))
        if noise is not None and noise.shape[0] < n_ctrl:
            raise ValueError("noise has fewer rows than controller samples")
        self._K = np.asarray(K, float)
        Kc = self._K @ CmW
        mu = np.asarray(mu, np.complex128)
        xi = np.asarray(xi0, np.complex128)
        self._poles = (c(mu.real), c(mu.imag))
        self._force_and_gain = (c(BfT.real), c(BfT.imag), c(Kc.real), c(Kc.imag))
        self._k_noise = np.zeros((n_ctrl, nf)) if noise is None else c(noise @ self._K.T)
        self._Kf = c(self._K @ DmT_f.T)
        self._limit, self._n_hold, self._delay = float(force_limit_N), int(n_hold), int(delay)
        self._n_steps = int(n_steps)
        self._state = (xi.real.copy(), xi.imag.copy(), np.zeros((self._delay + 1, nf)),
                       np.zeros(nf), np.zeros(nf), np.zeros(nf))
        self._k = 0

    def advance(self, forcing: np.ndarray, d_rail: np.ndarray, applied: np.ndarray,
                commands: np.ndarray) -> None:
        """Run the next ``T`` steps.

        Parameters
        ----------
        forcing : numpy.ndarray
            Rail forcing of the stretch (T, n), complex128, C-contiguous; overwritten with
            the history xi[k] (the state at each step, before that step's forcing acts).
        d_rail : numpy.ndarray
            Rail feed-through of the measured signals over the stretch (T, nm).
        applied, commands : numpy.ndarray
            (T, nf) buffers: the applied (clipped) force and the command at each step.
        """
        if forcing.dtype != np.complex128 or not forcing.flags.c_contiguous:
            raise ValueError("forcing must be a C-contiguous complex128 array (T, n)")
        T = forcing.shape[0]
        if self._k + T > self._n_steps:
            raise ValueError(f"the run has {self._n_steps} steps; {self._k} are done and "
                             f"{T} more were given")
        x_re, x_im, ring, wanted, force, command = self._state
        _static_feedback(*self._poles, forcing.view(np.float64), *self._force_and_gain,
                         np.ascontiguousarray(d_rail @ self._K.T), self._Kf, self._k_noise,
                         self._limit, self._n_hold, self._delay, self._k, x_re, x_im, ring,
                         wanted, force, command, applied, commands)
        self._k += T
