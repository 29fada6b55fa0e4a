"""Features of force signals: analytic checks, invariances, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from massage_opt.analysis.features import FeatureWarning, features, spectrum
from massage_opt.errors import InvalidInput

RATE = 500.0


def sine(freq: float, duration: float, rate: float = RATE, amp: float = 2.0, offset: float = 5.0):
    t = np.arange(int(round(duration * rate))) / rate
    return t, offset + amp * np.sin(2 * np.pi * freq * t + 0.3)


def test_sine_has_zero_skew_excess_kurtosis_minus_1p5_and_its_own_frequency():
    # 20 whole cycles, so the sample moments equal the analytic ones.
    _, f = sine(1.25, 16.0)  # 400 samples per cycle
    feats = features(f, RATE)
    assert feats.skew == pytest.approx(0.0, abs=1e-6)
    assert feats.kurtosis == pytest.approx(-1.5, abs=1e-4)
    assert feats.frequency == pytest.approx(1.25, rel=1e-3)
    assert feats.mean == pytest.approx(5.0, abs=1e-9)
    assert feats.std == pytest.approx(2.0 / np.sqrt(2.0), rel=1e-6)
    assert feats.max == pytest.approx(7.0, abs=1e-3)
    assert feats.min == pytest.approx(3.0, abs=1e-3)
    assert feats.resolution == pytest.approx(RATE / f.size)
    assert feats.duration == pytest.approx(f.size / RATE)
    assert feats.cycles == pytest.approx(20.0, rel=1e-3)


def test_square_wave_and_normal_noise_kurtosis():
    t = np.arange(20000) / RATE
    square = np.sign(np.sin(2 * np.pi * 2.0 * t + 0.1))
    assert features(square, RATE).kurtosis == pytest.approx(-2.0, abs=1e-3)
    noise = np.random.default_rng(1).standard_normal(200000)
    got = features(noise + 0.5 * np.sin(2 * np.pi * 3.0 * np.arange(200000) / RATE), RATE)
    assert got.frequency == pytest.approx(3.0, rel=1e-3)


def test_interpolated_peak_is_finer_than_the_resolution():
    # 7.3 cycles: the true frequency falls between two raw bins.
    _, f = sine(2.37, 7.3 / 2.37)
    feats = features(f, RATE)
    assert feats.resolution > 0.3
    assert abs(feats.frequency - 2.37) < 0.1 * feats.resolution


def test_short_record_warns():
    _, f = sine(1.0, 2.0)  # two cycles
    with pytest.warns(FeatureWarning, match="cycles"):
        features(f, RATE)
    _, f = sine(1.0, 5.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", FeatureWarning)
        features(f, RATE)


def test_time_vector_uniform_and_non_uniform():
    t, f = sine(1.0, 10.0)
    a = features(f, t=t)
    assert not a.resampled and a.rate == pytest.approx(RATE)
    rng = np.random.default_rng(0)
    t2 = np.sort(rng.uniform(0, 10, 4000))
    f2 = 5 + 2 * np.sin(2 * np.pi * 1.0 * t2 + 0.3)
    b = features(f2, t=t2)
    assert b.resampled
    assert b.frequency == pytest.approx(1.0, rel=0.01)
    assert b.mean == pytest.approx(5.0, abs=0.05)


@pytest.mark.parametrize(
    "force, kwargs, match",
    [
        ([], {"rate": 100}, "samples"),
        ([1.0] * 5, {"rate": 100}, "samples"),
        ([1.0, np.nan] * 10, {"rate": 100}, "finite"),
        ([2.0] * 50, {"rate": 100}, "constant"),
        (np.ones((10, 2)), {"rate": 100}, "1-D"),
        (np.arange(20.0), {}, "exactly one"),
        (np.arange(20.0), {"rate": -1}, "rate"),
        (np.arange(20.0), {"rate": 10, "t": np.arange(20.0)}, "exactly one"),
        (np.arange(20.0), {"t": np.r_[np.arange(10.0), np.arange(10.0)]}, "increasing"),
        (np.arange(20.0), {"t": np.arange(19.0)}, "shape"),
    ],
)
def test_bad_input_raises_invalid_input(force, kwargs, match):
    with pytest.raises(InvalidInput, match=match):
        features(np.asarray(force, dtype=float), **kwargs)


def test_spectrum_amplitude_reads_the_sine_amplitude():
    _, f = sine(4.0, 10.0, amp=3.0)
    spec = spectrum(f, RATE)
    assert spec.peak == pytest.approx(4.0, rel=1e-3)
    assert spec.amplitude.max() == pytest.approx(3.0, rel=0.02)
    assert spec.amplitude[0] == pytest.approx(0.0, abs=1e-9)  # mean removed


@settings(max_examples=25, deadline=None)
@given(
    shift=st.floats(-100, 100),
    scale=st.floats(0.01, 100),
    seed=st.integers(0, 10_000),
)
def test_shift_and_scale(shift, scale, seed):
    """Moments transform as they should; skew, kurtosis and frequency are invariant."""
    rng = np.random.default_rng(seed)
    t = np.arange(3000) / RATE
    x = np.sin(2 * np.pi * 1.7 * t) + 0.3 * rng.standard_normal(t.size) + rng.uniform(-1, 1)
    a, b = features(x, RATE), features(shift + scale * x, RATE)
    assert b.mean == pytest.approx(shift + scale * a.mean, rel=1e-9, abs=1e-7)
    assert b.std == pytest.approx(scale * a.std, rel=1e-9)
    assert b.max == pytest.approx(shift + scale * a.max, rel=1e-9, abs=1e-7)
    assert b.skew == pytest.approx(a.skew, rel=1e-6, abs=1e-8)
    assert b.kurtosis == pytest.approx(a.kurtosis, rel=1e-6, abs=1e-8)
    assert b.frequency == pytest.approx(a.frequency, rel=1e-9)


@settings(max_examples=20, deadline=None)
@given(freq=st.floats(0.5, 40.0), cycles=st.floats(4.0, 40.0))
def test_frequency_of_any_resolved_sine(freq, cycles):
    _, f = sine(freq, cycles / freq, rate=200.0)
    feats = features(f, 200.0)
    assert feats.frequency == pytest.approx(freq, rel=0.01)
