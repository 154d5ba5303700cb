"""Random rail profiles with a power-law spatial PSD, plus joint offsets.

The smooth part is a sum of cosines on the FFT grid of the profile length,
``z(s) = sum_k A_k cos(2 pi n_k s + phi_k)`` with ``A_k = sqrt(2 S(n_k) dn)`` and
uniform random phases, so its variance is ``sum_k S(n_k) dn ~ integral S(n) dn``
over the band. The joint part adds an independent normal offset per rail section.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.fft import irfft, next_fast_len

__all__ = ["PowerLawPSD", "RailProfile", "synthesize_profile"]


@dataclass(frozen=True)
class PowerLawPSD:
    """One-sided spatial PSD ``S(n) = level_m3 * (n / reference_cycles_per_m) ** -exponent``.

    Non-zero only for ``min_cycles_per_m <= n <= max_cycles_per_m``; ``n`` in cycles/m,
    ``S`` in m^2/(cycle/m).
    """

    level_m3: float
    reference_cycles_per_m: float
    exponent: float
    min_cycles_per_m: float
    max_cycles_per_m: float

    def __call__(self, n: np.ndarray) -> np.ndarray:
        """PSD at spatial frequencies ``n`` (cycles/m)."""
        n = np.asarray(n, float)
        inside = (n >= self.min_cycles_per_m) & (n <= self.max_cycles_per_m) & (n > 0)
        out = np.zeros_like(n)
        out[inside] = self.level_m3 * (n[inside] / self.reference_cycles_per_m) ** -self.exponent
        return out

    def variance_m2(self) -> float:
        """Exact integral of the PSD over its band, m^2."""
        lo, hi, e = self.min_cycles_per_m, self.max_cycles_per_m, self.exponent
        c = self.level_m3 * self.reference_cycles_per_m ** e
        if abs(e - 1.0) < 1e-12:
            return c * np.log(hi / lo)
        return c * (hi ** (1 - e) - lo ** (1 - e)) / (1 - e)


@dataclass(frozen=True)
class RailProfile:
    """A rail's lateral profile along the hoistway.

    Attributes
    ----------
    start_m : float
        Position of the first grid point, m.
    spacing_m : float
        Grid spacing of the smooth part, m.
    smooth_m : numpy.ndarray
        Smooth (PSD) part on the grid, m.
    section_length_m : float
        Joint spacing, m; section ``j`` covers ``[start_m + j L, start_m + (j+1) L)``.
    section_offsets_m : numpy.ndarray
        Offset of each section, m.
    """

    start_m: float
    spacing_m: float
    smooth_m: np.ndarray
    section_length_m: float
    section_offsets_m: np.ndarray

    def __call__(self, s_m: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Profile at positions ``s_m`` (m): linear interpolation of the smooth part on its
        uniform grid (held at the end values outside it, as :func:`numpy.interp`) plus the
        (exact, step-wise) section offsets.

        Parameters
        ----------
        s_m : numpy.ndarray
            Positions, m (1-D).
        out : numpy.ndarray, optional
            A float64 view (for example a column of a ride's rail array) to write into.
        """
        s = np.ascontiguousarray(s_m, float).ravel()
        out = np.empty(s.size) if out is None else out
        _sample_profile(self.smooth_m, self.start_m, self.spacing_m, self.section_length_m,
                        self.section_offsets_m, s, out)
        return out


@njit(cache=True, nogil=True)
def _sample_profile(smooth, start, spacing, section_length, offsets, s, out
                    ) -> None:  # pragma: no cover - compiled
    last = smooth.size - 1
    n_sections = offsets.size
    for k in range(s.size):
        t = (s[k] - start) / spacing
        if t <= 0.0:
            value = smooth[0]
        elif t >= last:
            value = smooth[last]
        else:
            j = int(t)
            frac = t - j
            value = smooth[j] + frac * (smooth[j + 1] - smooth[j])
        section = int(np.floor((s[k] - start) / section_length))
        section = min(max(section, 0), n_sections - 1)
        out[k] = value + offsets[section]


def synthesize_profile(start_m: float, length_m: float, spacing_m: float, psd: PowerLawPSD,
                       section_length_m: float, joint_offset_rms_m: float,
                       rng: np.random.Generator) -> RailProfile:
    """Draw one random rail profile.

    Parameters
    ----------
    start_m, length_m : float
        The profile covers ``[start_m, start_m + length_m]``, m.
    spacing_m : float
        Grid spacing of the smooth part, m; keep it well below the shortest wavelength.
    psd : PowerLawPSD
        Spectrum of the smooth part.
    section_length_m, joint_offset_rms_m : float
        Joint spacing and RMS section offset, m.
    rng : numpy.random.Generator
        Source of randomness (seeded by the caller).
    """
    # FFT grid at least twice the longest wavelength, so that the band's low end is resolved.
    span = max(length_m, 2.0 / psd.min_cycles_per_m)
    n = int(np.ceil(span / spacing_m)) + 1
    n += n % 2
    dn = 1.0 / (n * spacing_m)
    n_freqs = n // 2 + 1
    phases = rng.uniform(0.0, 2.0 * np.pi, n_freqs)    # one phase per frequency, band or not
    # only the band's frequencies carry amplitude (a few hundred of ~10^4): the rest stay 0
    lo = max(1, int(np.floor(psd.min_cycles_per_m / dn)))
    hi = min(n_freqs - 2, int(np.ceil(psd.max_cycles_per_m / dn)))  # n_freqs - 1: Nyquist
    band = np.arange(lo, hi + 1)
    amplitude = np.sqrt(2.0 * psd(band * dn) * dn)
    # The profile is the trigonometric polynomial of these n coefficients. It is sampled on
    # a grid of n_fast >= n points over the same period (the spectrum zero-padded): the same
    # function on a slightly finer grid, with an FFT length of small prime factors only
    # (n itself can have factors > 100, which makes the transform several times slower).
    n_fast = next_fast_len(n, real=True)
    while n_fast % 2:                    # an even length keeps the layout of the n-point grid
        n_fast = next_fast_len(n_fast + 1, real=True)
    coeffs = np.zeros(n_fast // 2 + 1, complex)
    # the constant term and the Nyquist term of n (a real cosine only) stay 0
    coeffs[band] = 0.5 * n_fast * amplitude * np.exp(1j * phases[band])
    smooth = irfft(coeffs, n=n_fast)
    sections = int(np.ceil(length_m / section_length_m)) + 1
    offsets = rng.normal(0.0, joint_offset_rms_m, sections) if joint_offset_rms_m > 0 \
        else np.zeros(sections)
    return RailProfile(start_m=start_m, spacing_m=spacing_m * n / n_fast, smooth_m=smooth,
                       section_length_m=section_length_m, section_offsets_m=offsets)
