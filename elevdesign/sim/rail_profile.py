"""Random rail profiles with a power-law spatial PSD, plus joint offsets.

The smooth part is a sum of cosines on the FFT grid of the profile length,
``z(s) = sum_k A_k cos(2 pi n_k s + phi_k)`` with ``A_k = sqrt(2 S(n_k) dn)`` and
uniform random phases, so its variance is ``sum_k S(n_k) dn ~ integral S(n) dn``
over the band. The joint part adds an independent normal offset per rail section.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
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

    def __call__(self, s_m: np.ndarray) -> np.ndarray:
        """Profile at positions ``s_m`` (m): linear interpolation of the smooth part
        plus the (exact, step-wise) section offsets."""
        s = np.asarray(s_m, float)
        grid = self.start_m + self.spacing_m * np.arange(self.smooth_m.size)
        smooth = np.interp(s, grid, self.smooth_m)
        section = np.floor((s - self.start_m) / self.section_length_m).astype(int)
        section = np.clip(section, 0, self.section_offsets_m.size - 1)
        return smooth + self.section_offsets_m[section]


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
    freqs = np.arange(n // 2 + 1) * dn
    amplitude = np.sqrt(2.0 * psd(freqs) * dn)
    phases = rng.uniform(0.0, 2.0 * np.pi, freqs.size)
    # The profile is the trigonometric polynomial of these n coefficients. It is sampled on
    # a grid of n_fast >= n points over the same period (the spectrum zero-padded): the same
    # function on a slightly finer grid, with an FFT length of small prime factors only
    # (n itself can have factors > 100, which makes the transform several times slower).
    n_fast = next_fast_len(n, real=True)
    while n_fast % 2:                    # an even length keeps the layout of the n-point grid
        n_fast = next_fast_len(n_fast + 1, real=True)
    coeffs = np.zeros(n_fast // 2 + 1, complex)
    coeffs[:freqs.size] = 0.5 * n_fast * amplitude * np.exp(1j * phases)
    coeffs[0] = 0.0
    coeffs[freqs.size - 1] = 0.0  # the Nyquist term of n would be a real cosine only; dropped
    smooth = irfft(coeffs, n=n_fast)
    sections = int(np.ceil(length_m / section_length_m)) + 1
    offsets = rng.normal(0.0, joint_offset_rms_m, sections) if joint_offset_rms_m > 0 \
        else np.zeros(sections)
    return RailProfile(start_m=start_m, spacing_m=spacing_m * n / n_fast, smooth_m=smooth,
                       section_length_m=section_length_m, section_offsets_m=offsets)
