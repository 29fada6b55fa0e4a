"""Evaluation of run logs (no simulation): windows, tracking errors, cell reasons, scores.
The logs here are synthetic (built from formulas), which is all these checks need."""

from __future__ import annotations

import numpy as np
import pytest

from massage_opt.errors import InvalidInput
from massage_opt.evaluate import SETTLE_TIME, evaluate, evaluate_run, tracking_error
from massage_opt.sim.run import RunLog


def synthetic_log(technique, f_d, plate, *, period=0.008, approach=0.5, vibration=None):
    k = len(f_d)
    n_app = int(approach / period)
    t = np.arange(n_app + k) * period
    fd = np.r_[np.zeros(n_app), f_d]
    pl = np.r_[np.zeros(n_app), plate]
    phase = np.array(["approach"] * n_app + ["technique"] * k, dtype=object)
    vib = (
        np.zeros(n_app + k, bool) if vibration is None else np.r_[np.zeros(n_app, bool), vibration]
    )
    z = np.zeros((n_app + k, 6))
    return RunLog(
        t, z, z, np.zeros((n_app + k, 7)), fd, pl.copy(), pl, np.zeros(n_app + k),
        np.zeros(n_app + k), phase, vib, pl, [], {"technique": technique},
    )  # fmt: skip


def press_like(duration=40.0, period=0.008):
    t = np.arange(int(duration / period)) * period
    return 25.0 + 17.0 * np.sin(2 * np.pi * 0.14 * t)


def test_tracking_error_of_a_known_offset():
    rng = np.random.default_rng(0)
    f_d = press_like()
    plate = f_d + 0.5 + 0.1 * rng.standard_normal(f_d.size)
    plate[:50] += 20.0  # a first-contact transient of 0.4 s
    res = evaluate_run(synthetic_log("press", f_d, plate))
    track = res.tracking["plate"]
    assert track.max > 19.0  # the whole contact sees the transient
    assert track.rms_settled == pytest.approx(np.hypot(0.5, 0.1), rel=0.1)  # after 1 s
    assert track.max_settled < 1.0
    assert res.window == "contact"


def test_window_starts_after_settling_and_upstream_reasons():
    f_d = press_like()
    res = evaluate_run(synthetic_log("press", f_d, f_d.copy()))
    assert res.features["plate"].n == pytest.approx(f_d.size - SETTLE_TIME / 0.008, abs=2)
    # the profile's mean is 25 N, the expert's 15.64 N: the cause is upstream
    assert not res.expert.cell("press", "mean").passed
    assert res.reasons["mean"].startswith("upstream")
    # the same features for plate and f_d: nothing is blamed on the execution
    assert not any(r.startswith("execution") for r in res.reasons.values())


def test_execution_reason_when_only_the_run_misses():
    f_d = press_like()
    res = evaluate_run(synthetic_log("press", f_d, 2.0 * f_d))
    assert res.reasons["max"].startswith("execution")


def test_vibrate_window_is_the_vibration():
    t = np.arange(5000) * 0.008
    f_d = np.full(t.size, 20.0)
    plate = 20.0 + 3.0 * np.sin(2 * np.pi * 7.49 * t)
    vib = t > 2.0
    res = evaluate_run(synthetic_log("vibrate", f_d, plate, vibration=vib))
    assert res.window == "vibration on"
    assert res.features["plate"].frequency == pytest.approx(7.49, rel=0.02)
    assert "plate_mean" in res.tracking


def test_evaluate_scores_and_table():
    f_d = press_like()
    ev = evaluate({"press": synthetic_log("press", f_d, f_d.copy())})
    assert ev.total == 7 and 0 <= ev.score <= 7
    assert ev.paper_score == 4  # Table II press against Table I under the default rule
    text = ev.table()
    assert "paper robot" in text and "tracking" in text
    assert ev.to_dict()["techniques"]["press"]["expert"]["score"] == ev.score


def test_bad_input():
    f_d = press_like()
    log = synthetic_log("press", f_d, f_d.copy())
    with pytest.raises(InvalidInput):
        evaluate_run(log, channel="elbow")
    with pytest.raises(InvalidInput):
        evaluate_run(log, "knead")
    with pytest.raises(InvalidInput):
        evaluate({})
    with pytest.raises(InvalidInput):
        tracking_error(np.array([]), np.array([]), np.array([]))
    flat = np.full(2000, 30.0)
    with pytest.raises(InvalidInput):  # a constant run: no features, and it says why
        evaluate_run(synthetic_log("press", flat, flat.copy()))
