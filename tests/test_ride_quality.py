"""Wd weighting and ISO 18738-style peak-to-peak figures."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal as sps

from elevdesign.analysis.ride_quality import (
    nearest_rank_percentile,
    peak_to_peak_values,
    ride_quality,
    wd_filter,
    wd_gain,
    wd_zpk,
)

FREQS = np.array([1.0, 2.0, 4.0, 8.0, 16.0])


def _formula(f):
    # DEFAULTS.md, typed independently of the module: Wd = Hh Hl Ht
    s = 2j * np.pi * f
    w1, w2, w3, w4, q4 = 2 * np.pi * 0.4, 2 * np.pi * 100, 2 * np.pi * 2.0, 2 * np.pi * 2.0, 0.63
    q = 1 / np.sqrt(2)
    hh = s ** 2 / (s ** 2 + w1 * s / q + w1 ** 2)
    hl = w2 ** 2 / (s ** 2 + w2 * s / q + w2 ** 2)
    ht = (1 + s / w3) / (1 + s / (q4 * w4) + s ** 2 / w4 ** 2)
    return np.abs(hh * hl * ht)


def test_discrete_wd_filter_matches_formula_within_0p1_db():
    # Acceptance: the filter actually applied (bilinear at 1 kHz) within 0.1 dB of the formula.
    z, p, k = wd_zpk()
    zd, pd, kd = sps.bilinear_zpk(z, p, k, 1000.0)
    _, h = sps.freqz_zpk(zd, pd, kd, worN=FREQS, fs=1000.0)
    db = 20 * np.log10(np.abs(h) / _formula(FREQS))
    assert np.all(np.abs(db) < 0.1)


def test_wd_filter_applied_to_sines_has_formula_gain():
    # Third method: filter long sines and read the steady-state amplitude.
    dt = 1e-3
    t = np.arange(0, 60.0, dt)
    for f in FREQS:
        y = wd_filter(np.sin(2 * np.pi * f * t), dt)
        amp = np.abs(y[t > 40.0]).max()
        assert 20 * np.log10(amp / _formula(f)) == pytest.approx(0.0, abs=0.1)


def test_wd_gain_matches_iso_2631_table():
    # ISO 2631-1:1997 Table 3, Wd (x 1000): 1 Hz 1011, 2 Hz 890, 4 Hz 512, 8 Hz 253, 16 Hz 125.
    table = np.array([1.011, 0.890, 0.512, 0.253, 0.125])
    np.testing.assert_allclose(wd_gain(FREQS), table, rtol=5e-3)
    np.testing.assert_allclose(wd_gain(FREQS), _formula(FREQS), rtol=1e-12)


def test_wd_matches_python_control_frequency_response():
    import control

    z, p, k = wd_zpk()
    num, den = sps.zpk2tf(z, p, k)
    sys = control.tf(num, den)
    mag = np.abs(sys(2j * np.pi * FREQS))
    np.testing.assert_allclose(mag, _formula(FREQS), rtol=1e-9)


def _lobes(amplitudes, samples_per_lobe=200):
    """Half-sine lobes of alternating sign with the given amplitudes."""
    lobe = np.sin(np.pi * (np.arange(samples_per_lobe) + 0.5) / samples_per_lobe)
    return np.concatenate([a * lobe * (-1) ** j for j, a in enumerate(amplitudes)])


def test_peak_to_peak_of_known_lobes():
    amps = np.arange(1, 41, dtype=float)  # 40 lobes, amplitudes 1..40
    x = _lobes(amps)
    pp = peak_to_peak_values(x)
    lobe_peak = np.sin(np.pi * 100.5 / 200)  # sampled peak of each lobe
    expected = (amps[:-1] + amps[1:]) * lobe_peak
    np.testing.assert_allclose(pp, expected, rtol=1e-12)
    assert pp.max() == pytest.approx(79 * lobe_peak)
    # nearest rank: 39 values 3, 5, ..., 79; ceil(0.95 * 39) = 38th smallest = 77
    assert nearest_rank_percentile(pp, 95) == pytest.approx(77 * lobe_peak)


def test_peak_to_peak_of_sine_is_twice_amplitude():
    t = np.arange(0, 10, 1e-3)
    pp = peak_to_peak_values(0.3 * np.sin(2 * np.pi * 1.3 * t + 0.1))
    assert pp.size >= 24
    np.testing.assert_allclose(pp[1:-1], 0.6, rtol=1e-5)


def test_ride_quality_units():
    dt = 1e-3
    t = np.arange(0, 30, dt)
    rq = ride_quality(0.1 * np.sin(2 * np.pi * 1.0 * t), dt, "acc")
    assert rq.weighted_rms_m_s2 == pytest.approx(0.1 * 1.011 / np.sqrt(2), rel=0.02)
    assert rq.a95_peak_to_peak_mg == pytest.approx(rq.a95_peak_to_peak_m_s2 / 9.80665e-3)
    assert rq.a95_peak_to_peak_m_s2 == pytest.approx(0.2 * 1.011, rel=0.01)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=2, max_size=300))
def test_peak_to_peak_bounds(values):
    x = np.array(values)
    pp = peak_to_peak_values(x)
    if pp.size:
        assert pp.max() <= np.ptp(x) + 1e-9
        assert nearest_rank_percentile(pp, 95) <= pp.max()
        assert np.all(pp >= 0)
