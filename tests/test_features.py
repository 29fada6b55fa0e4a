"""Features of force signals: analytic checks, invariances, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from massage_opt.analysis.features import (
    FUNDAMENTAL_RATIO,
    PERIODICITY_MIN,
    FeatureWarning,
    features,
    segments,
    shape_moments,
    spectrum,
)
from massage_opt.errors import InvalidInput
from massage_opt.techniques.press import PressProfile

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
    # A sine carrying 11 % of the variance: its frequency is found, and the warning says
    # that the periodic part does not stand out of the noise.
    with pytest.warns(FeatureWarning, match="periodicity|correlates"):
        got = features(noise + 0.5 * np.sin(2 * np.pi * 3.0 * np.arange(200000) / RATE), RATE)
    assert got.frequency == pytest.approx(3.0, rel=1e-3)
    assert got.periodicity == pytest.approx(0.125 / 1.125, abs=0.02)  # SNR / (1 + SNR)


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


# --- fundamental ---------------------------------------------------------------------


def _bump(u, centre, width):
    """Raised-cosine bump of height 1 and total width ``width`` [s] at ``centre`` [s]."""
    return np.where(np.abs(u - centre) < width / 2, np.cos(np.pi * (u - centre) / width) ** 2, 0)


def _t(duration, rate):
    return np.arange(int(round(duration * rate))) / rate


def _matrix():
    """(name, force [N], rate [Hz], fundamental [Hz], tolerance [Hz], largest peak [Hz])."""
    t125, t500 = _t(20.0, 125.0), _t(20.0, 500.0)
    u = np.mod(t500, 1.0)
    press = PressProfile()  # eq. 5 at 0.14 Hz: period 7.14 s
    t_press = _t(3 * press.period, 125.0)
    return [
        ("sine 7.49 Hz", 20 + 3 * np.sin(2 * np.pi * 7.49 * t125 + 0.3), 125.0, 7.49, 0.01, 7.49),
        (
            "1 Hz + larger 3 Hz",
            np.sin(2 * np.pi * t500) + 2.0 * np.sin(2 * np.pi * 3.0 * t500 + 1.0),
            500.0, 1.0, 0.005, 3.0,
        ),
        (
            "1 Hz strike with rebound",
            5 + 30 * _bump(u, 0.1, 0.12) + 21 * _bump(u, 0.6, 0.12),
            500.0, 1.0, 0.005, 2.0,
        ),
        (
            "half-wave-rectified 1.3 Hz",
            10 * np.maximum(np.sin(2 * np.pi * 1.3 * t500), 0.0),
            500.0, 1.3, 0.005, 1.3,
        ),
        (
            "rectified 1.3 Hz pulses (duty 20 %)",
            np.maximum(np.sin(2 * np.pi * 1.3 * t500) - 0.8, 0.0),
            500.0, 1.3, 0.005, 1.3,
        ),
        ("square 2 Hz", np.sign(np.sin(2 * np.pi * 2.0 * t500 + 0.1)), 500.0, 2.0, 0.005, 2.0),
        (
            "7.49 Hz modulated by 0.25 Hz",
            20 + 3 * (1 + 0.8 * np.sin(2 * np.pi * 0.25 * t125)) * np.sin(2 * np.pi * 7.49 * t125),
            125.0, 7.49, 0.01, 7.49,
        ),
        ("0.14 Hz press, 3 periods", press(t_press), 125.0, 0.14, 0.005, 0.14),
        (
            "0.14 Hz sine, 3 periods",
            25 + 17 * np.sin(2 * np.pi * 0.14 * t_press + 0.3),
            125.0, 0.14, 0.005, 0.14,
        ),
    ]  # fmt: skip


@pytest.mark.parametrize("case", _matrix(), ids=lambda c: c[0])
def test_fundamental_of_periodic_signals(case):
    _, force, rate, f0, tol, peak = case
    with warnings.catch_warnings():
        warnings.simplefilter("error", FeatureWarning)  # clean periodic signals: no warning
        feats = features(force, rate)
    assert feats.frequency == pytest.approx(f0, abs=tol)
    assert feats.peak == pytest.approx(peak, abs=tol)  # the largest peak is kept apart
    assert feats.periodicity > 0.9
    spec = spectrum(force, rate)
    assert spec.fundamental == feats.frequency and spec.peak == feats.peak


def test_white_noise_warns_that_no_periodicity_stands_out():
    noise = np.random.default_rng(4).standard_normal(10000)
    with pytest.warns(FeatureWarning, match="no periodicity"):
        feats = features(noise, RATE)
    assert abs(feats.periodicity) < 0.1 < PERIODICITY_MIN
    assert feats.frequency == feats.peak  # no fundamental stands out: the largest peak


@pytest.mark.parametrize("cycles", [2.5, 3.0, 4.0, 5.0, 5.5, 7.0, 10.0, 50.0])
@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_a_sine_never_reads_a_subharmonic(cycles, noise):
    # 5 cycles put the first Hann sidelobe of f exactly at f/2; noise adds random peaks.
    rng = np.random.default_rng(int(cycles * 10))
    t = _t(cycles / 2.3, RATE)
    x = np.sin(2 * np.pi * 2.3 * t + 1.0) + noise * rng.standard_normal(t.size)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FeatureWarning)  # the short records warn
        feats = features(x, RATE)
    assert feats.frequency == feats.peak
    assert feats.frequency == pytest.approx(2.3, abs=0.3 * feats.resolution)


def test_a_subharmonic_needs_energy_of_its_own():
    t = _t(20.0, RATE)
    base = np.sin(2 * np.pi * 2.0 * t)
    # A real 1 Hz component makes the record repeat every second: 1 Hz is its fundamental.
    real = features(base + 0.2 * np.sin(2 * np.pi * 1.0 * t + 0.4), RATE)
    assert real.frequency == pytest.approx(1.0, abs=1e-3) and real.peak == pytest.approx(2.0)
    # One below FUNDAMENTAL_RATIO of the largest peak does not count.
    weak = features(base + 0.5 * FUNDAMENTAL_RATIO * np.sin(2 * np.pi * 1.0 * t), RATE)
    assert weak.frequency == pytest.approx(2.0, abs=1e-3)
    # An unrelated peak below the largest does not make a fundamental (2 Hz is not one of
    # its harmonics).
    other = features(base + 0.5 * np.sin(2 * np.pi * 0.7 * t), RATE)
    assert other.frequency == pytest.approx(2.0, abs=1e-3)


# --- segments ------------------------------------------------------------------------


def test_segments_are_the_contiguous_true_runs():
    mask = np.array([0, 1, 1, 0, 0, 1, 1, 1, 0, 1], dtype=bool)
    assert segments(mask) == [slice(1, 3), slice(5, 8), slice(9, 10)]
    assert segments(mask, min_length=2) == [slice(1, 3), slice(5, 8)]
    assert segments(mask.astype(int), 3) == [slice(5, 8)]  # 0/1 numbers are booleans
    assert segments(np.ones(4, dtype=bool)) == [slice(0, 4)]
    assert segments(np.zeros(4, dtype=bool)) == [] and segments([]) == []


@pytest.mark.parametrize(
    "mask, min_length, match",
    [
        (np.ones((2, 3), dtype=bool), 1, "1-D"),
        (np.array([0.0, 0.5, 1.0]), 1, "boolean"),
        (np.array(["a", "b"]), 1, "boolean"),
        (np.ones(3, dtype=bool), 0, "min_length"),
        (np.ones(3, dtype=bool), 1.5, "min_length"),
    ],
)
def test_segments_bad_input(mask, min_length, match):
    with pytest.raises(InvalidInput, match=match):
        segments(mask, min_length)


def _bursts(rate=125.0, on=4.0, off=1.0, duration=30.0):
    """A 7.49 Hz vibration on a 20 N hold, evaluated in ``on`` [s] bursts every ``on + off``."""
    t = _t(duration, rate)
    return 20 + 3 * np.sin(2 * np.pi * 7.49 * t + 0.3), np.mod(t, on + off) < on


def test_masked_bursts_keep_the_frequency_that_splicing_shifts():
    force, mask = _bursts()
    feats = features(force, 125.0, mask=mask)
    assert feats.segments == 6
    assert feats.frequency == pytest.approx(7.49, abs=0.01)
    assert feats.resolution == pytest.approx(125.0 / 500)  # one 4 s burst, not the 24 s
    assert feats.cycles == pytest.approx(7.49 * 4.0, rel=1e-3)
    assert feats.periodicity > 0.99
    spec = spectrum(force, 125.0, mask=mask)
    assert spec.fundamental == feats.frequency and spec.segments == 6
    assert spec.amplitude.max() == pytest.approx(3.0, rel=0.02)  # still a sine's amplitude
    # Spliced end to end, the phase jumps at the seams move the peak (not asserted: how far
    # depends on the phase at the seams).
    spliced = features(force[mask], 125.0)
    assert spliced.segments == 1 and abs(spliced.frequency - 7.49) > abs(feats.frequency - 7.49)


def test_masked_moments_are_those_of_the_pooled_samples():
    force, mask = _bursts()
    force = force + np.linspace(0.0, 5.0, force.size)  # the bursts differ: order would matter
    feats = features(force, 125.0, mask=mask)
    pooled = force[mask][::-1]  # any order
    assert feats.n == pooled.size and feats.duration == pytest.approx(pooled.size / 125.0)
    assert feats.mean == pytest.approx(np.mean(pooled))
    assert feats.std == pytest.approx(np.std(pooled))
    assert (feats.max, feats.min) == (np.max(pooled), np.min(pooled))
    assert feats.skew == pytest.approx(stats.skew(pooled))
    assert feats.kurtosis == pytest.approx(stats.kurtosis(pooled))


def test_a_full_mask_is_the_plain_record_and_short_runs_are_dropped():
    _, force = sine(1.25, 16.0)
    plain = features(force, RATE)
    assert features(force, RATE, mask=np.ones(force.size, dtype=bool)) == plain
    mask = np.ones(force.size, dtype=bool)
    mask[100:102] = False
    mask[:5] = True
    mask[5] = False  # a 5-sample run at the start: shorter than the default min_segment
    got = features(force, RATE, mask=mask)
    assert got.segments == 2 and got.n == force.size - 8
    assert features(force, RATE, mask=mask, min_segment=1).segments == 3


def test_mask_follows_a_resampled_time_vector():
    rng = np.random.default_rng(2)
    t = np.sort(rng.uniform(0, 30, 6000))
    force = 20 + 3 * np.sin(2 * np.pi * 1.49 * t)
    mask = np.mod(t, 5.0) < 4.0
    feats = features(force, t=t, mask=mask)
    assert feats.resampled and feats.segments == 6
    assert feats.frequency == pytest.approx(1.49, abs=0.01)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"mask": np.ones(10, dtype=bool)}, "one entry per force sample"),
        ({"mask": np.arange(200) % 4 == 0}, "run of at least 8"),
        ({"mask": np.ones(200, dtype=bool), "min_segment": 0}, "min_segment"),
        ({"mask": np.ones(200)[None]}, "1-D"),
    ],
)
def test_bad_mask_raises_invalid_input(kwargs, match):
    x = np.sin(np.arange(200.0))
    with pytest.raises(InvalidInput, match=match):
        features(x, 100.0, **kwargs)
    with pytest.raises(InvalidInput, match=match):
        spectrum(x, 100.0, **kwargs)


def test_to_dict_has_the_new_fields():
    _, f = sine(1.0, 10.0)
    d = features(f, RATE).to_dict()
    assert {"peak", "periodicity", "segments"} <= set(d)
    assert isinstance(d["segments"], int) and d["periodicity"] == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("seed", range(5))
def test_shape_moments_are_scipys_to_the_bit(seed):
    """Skewness and excess kurtosis are computed without scipy.stats (its import cost a
    planning process most of a second) by scipy's own operations: the same bits."""
    rng = np.random.default_rng(seed)
    for x in (rng.standard_normal(7), 20.0 + 3.0 * rng.standard_normal(4000),
              rng.exponential(size=999), np.maximum(rng.standard_normal(500), 0.0)):
        assert shape_moments(x) == (stats.skew(x, bias=True),
                                    stats.kurtosis(x, fisher=True, bias=True))


def test_shape_moments_of_a_constant_signal_are_nan():
    assert all(np.isnan(shape_moments(np.full(50, 12.5))))
