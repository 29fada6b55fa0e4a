"""Force profiles of the four techniques: shapes, fit to Table I, cached fits."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from massage_opt.analysis.compare import compare
from massage_opt.analysis.features import FEATURE_NAMES
from massage_opt.analysis.reference import EXPERT
from massage_opt.errors import InvalidInput, UnknownName, UnknownTechnique
from massage_opt.techniques import (
    TECHNIQUES,
    BeatProfile,
    PressPlateauProfile,
    PressProfile,
    PushProfile,
    fit_profile,
    fitted_profile,
    force_profile,
)
from massage_opt.techniques.fit import FITTED_JSON, PROFILE_CLASSES


@pytest.fixture(scope="module")
def table_i_comparison():
    measured = {k: fitted_profile(k).features(rate=1000.0, cycles=20) for k in TECHNIQUES}
    return compare(measured, EXPERT)


def _cells():
    for technique in TECHNIQUES:
        unmatched = PROFILE_CLASSES[technique].EXPERT_UNMATCHED
        for feature in FEATURE_NAMES:
            marks = ()
            if feature in unmatched:
                # Documented exception: no profile of the paper's shape reaches this cell.
                marks = pytest.mark.xfail(strict=True, reason=unmatched[feature])
            yield pytest.param(technique, feature, marks=marks, id=f"{technique}-{feature}")


@pytest.mark.parametrize("technique, feature", list(_cells()))
def test_fitted_profile_matches_table_i(table_i_comparison, technique, feature):
    cell = table_i_comparison.cell(technique, feature)
    assert cell.passed, f"{cell.measured:.3f} vs {cell.reference:.3f} (tol {cell.tolerance:.3f})"


def test_every_fitted_profile_reaches_table_i_but_its_documented_exceptions(table_i_comparison):
    """All 28 cells but the push's max: Table I's 81.65 N is a transient of a few ms that no
    lift-off and landing the arm can follow reaches (PushProfile.EXPERT_UNMATCHED)."""
    failed = {(c.technique, c.feature) for c in table_i_comparison.failed()}
    documented = {(k, f) for k in TECHNIQUES for f in PROFILE_CLASSES[k].EXPERT_UNMATCHED}
    assert failed == documented == {("push", "max")}
    assert table_i_comparison.score == 27


def test_push_lifts_off_and_lands_over_ramps_the_arm_can_follow():
    """The fitted push is on the body the whole stroke but at its start and end, where it
    lifts off and lands over at least MIN_RAMP, and fitting it from other starts finds
    no better fit (the residuals are not convex in the parameters)."""
    p = fitted_profile("push")
    assert isinstance(p, PushProfile) and p.ramp >= PushProfile.MIN_RAMP
    t = np.arange(0.0, p.period, 1e-3)
    f = p(t)
    assert f[0] == 0.0 and f.min() == 0.0
    assert np.all(f[(t > p.ramp) & (t < p.period - p.ramp)] > 10.0)
    shipped = fit_profile("push", initial=p).cost
    for start in ({"sink": 45.0, "sink_width": 0.02}, {"sink": 5.0, "sink_width": 0.1},
                  {"force": 40.0, "stroke": -10.0}):  # fmt: skip
        other = fit_profile("push", initial=dataclasses.replace(p, **start))
        assert other.cost >= shipped - 1e-6, start


def test_paper_press_misses_table_i_mean_and_std_only():
    """The paper's eq. 5, kept as the named alternative, fitted to the same row: its two
    documented exceptions and nothing else."""
    p = fitted_profile("press", "paper-eq5")
    assert isinstance(p, PressProfile)
    failed = {c.feature for c in compare({"press": p.features(1000.0, 20)}, EXPERT).failed()}
    assert failed == set(PressProfile.EXPERT_UNMATCHED) == {"mean", "std"}


def test_press_plateau_rests_presses_and_spikes():
    p = fitted_profile("press")
    assert isinstance(p, PressPlateauProfile)
    t = np.arange(0.0, p.period, 1e-3)
    f = p(t)
    # a light rest most of the time, a press plateau, a spike no narrower than MIN_SPIKE
    assert np.mean(np.abs(f - p.low) < 0.05) > 0.2
    assert np.mean(np.abs(f - p.plateau) < 0.05) > 0.4
    assert f.max() == pytest.approx(p.peak, abs=1e-3)
    above = t[f > 0.5 * (p.plateau + p.peak)]
    assert above.max() - above.min() >= 0.5 * PressPlateauProfile.MIN_SPIKE - 2e-3
    # smooth: no step larger than the ramps allow at 1 kHz
    assert np.max(np.abs(np.diff(f))) < 1.0
    with pytest.raises(InvalidInput):
        force_profile("press", plateau=5.0)  # below the rest
    with pytest.raises(UnknownName):
        fitted_profile("press", "paper-eq6")


@pytest.mark.parametrize("sine_period", [0.5, 1.0, 3.14, 10.0, 50.0])
def test_press_shape_cannot_reach_table_i_mean_and_std(sine_period):
    """The reason of the documented exception, checked over the whole family: with the range
    pinned to Table I, eq. 5's mean stays above the middle and its std above 12 N."""
    ref = EXPERT["press"]
    amp, mid = (ref.max - ref.min) / 2, (ref.max + ref.min) / 2
    m = PressProfile(amplitude=amp, offset=mid, sine_period=sine_period).moments()
    assert m["mean"] > mid > ref.mean + 1.564
    assert m["std"] >= 0.70 * amp > ref.std + 1.0


def test_press_follows_eq_5():
    p = fitted_profile("press", "paper-eq5")
    T, A, c = p.sine_period, p.amplitude, p.offset
    assert p.period == pytest.approx(T + 4.0)
    assert p.frequency == pytest.approx(EXPERT["press"].frequency, rel=1e-6)
    assert p(0.0) == pytest.approx(c)
    assert p(T / 8) == pytest.approx(c + A * np.sin(np.pi / 4))
    t = np.linspace(0, p.period, 71430, endpoint=False)
    f = p(t)
    dt = t[1] - t[0]
    assert np.sum(np.isclose(f, c + A)) * dt == pytest.approx(3.0, abs=0.01)  # peak held 3 s
    assert np.sum(np.isclose(f, c - A)) * dt == pytest.approx(1.0, abs=0.01)  # trough 1 s
    assert f.max() == pytest.approx(EXPERT["press"].max)
    assert f.min() == pytest.approx(EXPERT["press"].min)


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_profiles_are_periodic_vectorized_and_compressive(technique):
    p = fitted_profile(technique)
    rng = np.random.default_rng(3)
    t = rng.uniform(0, 30, size=(7, 11))  # arbitrary, unsorted, 2-D
    f = p(t)
    assert f.shape == t.shape
    assert np.all(f >= 0)
    np.testing.assert_allclose(p(t + 3 * p.period), f, atol=1e-6)
    assert p.period > 0 and p.technique == technique
    assert set(p.params) == set(type(p).PARAM_UNITS)
    assert float(p(np.float64(1.0))) == pytest.approx(float(p([1.0])[0]))


def test_fitted_profile_is_cached_and_matches_a_fresh_fit():
    assert fitted_profile("beat") is fitted_profile("beat")
    shipped = json.loads(FITTED_JSON.read_text())
    for technique in TECHNIQUES:
        fresh = fit_profile(technique)
        assert fresh.success
        for name, value in fresh.profile.params.items():
            assert shipped["profiles"][technique][name] == pytest.approx(
                value, rel=1e-4, abs=1e-6
            ), name
        assert fresh.unmatched == dict(PROFILE_CLASSES[technique].EXPERT_UNMATCHED)
        assert all(abs(r) <= 1.0 for r in fresh.residuals.values())
        assert fresh.harmonic_ratio < 0.9


def test_beat_is_loaded_with_brief_unloaded_gaps():
    p = fitted_profile("beat")
    assert isinstance(p, BeatProfile)
    assert p.rate == pytest.approx(2.79)
    assert p(0.0) == 0.0  # unloaded at the hand change-over
    # Loaded most of the time: the expert's mean is 81 % of the max.
    t = np.arange(0, 10, 1e-4)
    assert np.mean(p(t) > 0.5 * p.hold) > 0.9
    assert p.harmonic_ratio() < 0.9  # the strike rate is the dominant frequency


def test_force_profile_overrides_and_errors():
    p = force_profile("press", "paper-eq5", peak_hold=2.0)
    assert p.period == pytest.approx(fitted_profile("press", "paper-eq5").sine_period + 3.0)
    assert force_profile("vibrate").params == fitted_profile("vibrate").params
    with pytest.raises(UnknownTechnique):
        fitted_profile("knead")
    with pytest.raises(InvalidInput):
        force_profile("press", bogus=1.0)
    with pytest.raises(InvalidInput):
        force_profile("vibrate", depth=1.5)
    with pytest.raises(InvalidInput):
        force_profile("beat", ramp=0.3)  # longer than the strike period allows
    with pytest.raises(InvalidInput):
        fitted_profile("push")([0.0, np.nan])


def test_fit_to_other_features_moves_the_profile():
    target = dict(EXPERT["vibrate"].to_dict(), mean=30.0, max=35.67, min=24.32, frequency=5.0)
    fit = fit_profile("vibrate", target)
    assert fit.profile.frequency == pytest.approx(5.0)
    assert fit.profile.hold == pytest.approx(30.0, abs=0.5)
    assert fit.comparison.score == 7
    assert fit.unmatched == {}
