"""Evaluation of run logs (no simulation): windows, tracking errors, cell reasons, scores.
The logs here are synthetic (built from formulas), which is all these checks need."""

from __future__ import annotations

import numpy as np
import pytest

from massage_opt.analysis.evaluate import SETTLE_TIME, evaluate, evaluate_run, tracking_error
from massage_opt.errors import FileFormatError, InvalidInput, UnknownName
from massage_opt.planner.plan import PlanInfo
from massage_opt.sim import load_run_log
from massage_opt.sim.log import RunLog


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
        np.zeros(n_app + k), phase, vib, pl, [], {},
        PlanInfo(technique, "palm", "lumbar", technique_frequency=7.49),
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
    assert res.windows["settled"].description.startswith("planned contact")


def test_window_starts_after_settling_and_upstream_reasons():
    f_d = press_like()
    res = evaluate_run(synthetic_log("press", f_d, f_d.copy()))
    assert res.features["settled"]["plate"].n == pytest.approx(
        f_d.size - SETTLE_TIME / 0.008, abs=2
    )
    # the whole window: every sample from the first to the last planned contact
    assert res.features["whole"]["plate"].n == f_d.size
    assert res.windows["whole"].start == pytest.approx(0.5, abs=0.008)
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
    assert res.windows["settled"].description.startswith("the vibration module on")
    assert res.features["settled"]["plate"].frequency == pytest.approx(7.49, rel=0.02)
    assert "plate_mean" in res.tracking


def test_windows_are_scored_per_segment_not_spliced():
    """Bursts of vibration with gaps: each burst is a segment of its own, so the frequency
    is the vibration's, not shifted by the seams a splice would make."""
    t = np.arange(6000) * 0.008
    f_d = np.full(t.size, 20.0)
    plate = 20.0 + 3.0 * np.sin(2 * np.pi * 7.49 * t)
    vib = (t % 5.0) < 4.0
    res = evaluate_run(synthetic_log("vibrate", f_d, plate, vibration=vib))
    settled = res.windows["settled"]
    assert settled.segments >= 8
    assert res.features["settled"]["plate"].frequency == pytest.approx(7.49, abs=0.01)


def test_headline_is_the_lower_channel_on_the_whole_phase():
    """The wrist under-reads by 10 N: the plate passes the mean, the wrist does not, and
    the headline is the wrist's; f_d is scored beside both."""
    f_d = press_like()
    log = synthetic_log("press", f_d, f_d.copy())
    log.wrist_force[:] = np.maximum(log.plate_force - 10.0, 0.0)
    res = evaluate_run(log)
    assert res.channel == "wrist"
    assert res.expert is res.scores["whole"]["wrist"]
    assert res.score("plate") > res.score("wrist")
    assert res.score("f_d") == res.score("plate")
    ev = evaluate({"press": log})
    assert ev.score == ev.total_of("wrist") < ev.total_of("plate")
    assert evaluate_run(log, channel="plate").channel == "plate"


def test_evaluate_scores_and_table():
    f_d = press_like()
    ev = evaluate({"press": synthetic_log("press", f_d, f_d.copy())})
    assert ev.total == 7 and 0 <= ev.score <= 7
    assert ev.paper_score == 4  # Table II press against Table I under the default rule
    text = ev.table()
    assert "paper robot" in text and "tracking" in text and "window whole" in text
    report = ev.to_dict()
    assert report["techniques"]["press"]["expert"]["score"] == ev.score
    assert set(report["scores"]) == {"whole", "settled"}
    assert set(report["scores"]["whole"]) == {"f_d", "plate", "wrist"}
    assert report["techniques"]["press"]["windows"]["whole"]["samples"] == f_d.size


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


# -- run log files -----------------------------------------------------------------------------
#: Decimals RunLog.to_csv writes per array (times, angles, pose, offsets 6; forces 4).
WRITTEN_DECIMALS = {
    **dict.fromkeys(("t", "q", "q_command", "tool_pose", "x_c", "phi"), 6),
    **dict.fromkeys(("f_d", "wrist_force", "plate_force", "true_force"), 4),
}


def _as_written(values, decimals):
    """What the file holds: each value formatted with ``decimals`` decimals, read back."""
    return np.vectorize(lambda v: float(f"{v:.{decimals}f}"))(values)


def rich_log(k=400, n=6, seed=0):
    """A log with every column varying, events and a meta like simulate()'s (numpy values,
    NaN, nested dicts)."""
    rng = np.random.default_rng(seed)
    t = np.arange(k) * 0.008
    phase = np.array(["approach"] * 50 + ["technique"] * (k - 80) + ["protective_stop"] * 30)
    events = [
        {"t": 0.4, "kind": "run", "cause": "vibration_on",
         "values": {"force": np.float64(3.25), "f_d": np.float32(3.5)}},
        {"t": 2.96, "kind": "safety", "cause": "force_limit",
         "values": {"force": np.array([0.0, 0.0, 81.5]), "limit": 80.0}},
    ]  # fmt: skip
    meta = {"technique": "vibrate", "tool": "palm", "region": "lumbar", "period": 0.008,
            "real_time_factor": float("nan"), "controller": {"mass": np.float64(2.0)},
            "tissue_bounds": (0.1, 0.2), "synthetic": True}  # fmt: skip
    return RunLog(
        t, rng.normal(size=(k, n)), rng.normal(size=(k, n)), rng.normal(size=(k, 7)),
        rng.uniform(0, 30, k), rng.normal(20, 5, k), rng.normal(20, 5, k),
        rng.normal(0, 1e-3, k), rng.normal(0, 1e-2, k), phase, rng.random(k) > 0.5,
        rng.normal(20, 5, k), events, meta, PlanInfo("vibrate", "palm", "lumbar"),
    )  # fmt: skip


def test_run_log_round_trip_is_exact_at_the_written_precision(tmp_path):
    log = rich_log()
    path = log.to_csv(tmp_path / "logs" / "vibrate_run.csv")
    text = path.read_text()
    assert text.startswith('# format: "massage_opt.run_log"\n# version: 1\n# period: 0.008\n')
    assert "\n# n_joints: 6\n" in text and '"real_time_factor": null' in text
    back = load_run_log(path)
    for name, decimals in WRITTEN_DECIMALS.items():
        written = _as_written(getattr(log, name), decimals)
        np.testing.assert_array_equal(getattr(back, name), written, err_msg=name)
    assert back.q.shape == (400, 6) and back.tool_pose.shape == (400, 7)
    np.testing.assert_array_equal(back.vibration, log.vibration)
    assert back.vibration.dtype == bool and list(back.phase) == list(log.phase)
    assert back.period == pytest.approx(0.008) and back.tripped
    assert back.events[1] == {"t": 2.96, "kind": "safety", "cause": "force_limit",
                              "values": {"force": [0.0, 0.0, 81.5], "limit": 80.0}}  # fmt: skip
    assert back.info == log.info and back.meta["synthetic"] is True
    assert back.meta["real_time_factor"] is None and back.meta["tissue_bounds"] == [0.1, 0.2]
    # nothing is lost any more: writing the loaded log gives the same file
    assert back.to_csv(tmp_path / "again.csv").read_text() == text
    assert not list(tmp_path.glob("logs/*.tmp"))


def test_loaded_run_log_evaluates_like_the_original(tmp_path):
    f_d = press_like()
    log = synthetic_log("press", f_d, f_d + 0.3 * np.sin(np.arange(f_d.size)))
    back = load_run_log(log.to_csv(tmp_path / "press_run.csv"))
    assert back.meta == {"synthetic": True} and back.info == log.info  # simulated: synthetic
    a, b = evaluate_run(log), evaluate_run(back)
    assert a.expert.score == b.expert.score and a.channel == b.channel
    assert a.windows == b.windows
    for feature in ("max", "mean", "std", "frequency"):
        assert getattr(b.features["settled"]["plate"], feature) == pytest.approx(
            getattr(a.features["settled"]["plate"], feature), abs=1e-3
        )


def test_run_log_to_recording():
    log = rich_log()
    rec = log.to_recording("wrist")
    assert rec.synthetic and rec.technique == "vibrate" and rec.t.size == 320
    np.testing.assert_array_equal(rec.force, log.wrist_force[log.mask("technique")])
    assert rec.meta == {"channel": "wrist", "window": "phase 'technique'"}
    assert log.to_recording("true", phase=None).t.size == 400
    assert log.to_recording(phase="hold").meta["window"] == "all rows (no rows of phase 'hold')"
    with pytest.raises(UnknownName, match="force channel 'elbow'"):
        log.to_recording("elbow")


def _corrupt(text, old, new):
    assert old in text
    return text.replace(old, new, 1)


@pytest.mark.parametrize(
    "edit, problem",
    [
        (lambda s: _corrupt(s, '"massage_opt.run_log"', '"massage_opt.trajectory"'),
         "not a run log file: format is 'massage_opt.trajectory'"),
        (lambda s: _corrupt(s, "# version: 1", "# version: 2"), "unsupported version 2"),
        (lambda s: _corrupt(s, "# n_joints: 6", "# n_joints: 0"),
         "line 4: n_joints 0 is not a positive integer"),
        (lambda s: _corrupt(s, "# n_joints: 6\n", ""), "missing header key 'n_joints'"),
        (lambda s: _corrupt(s, "# n_joints: 6", "# n_joints: 5"),
         "line 8: bad column header \\(28 columns; n_joints 5 needs 26\\)"),
        (lambda s: _corrupt(s, "# n_joints: 6", "# n_joints: 10000000000"), "needs 20000000016"),
        (lambda s: _corrupt(s, ",q5,", ",q6,"), "line 8: bad column header \\(missing columns"),
        (lambda s: _corrupt(s, "# period: 0.008", "# period: \"8 ms\""),
         "line 3: period '8 ms' is not a number"),
        (lambda s: _corrupt(s, "# events: [", "# events: {"), "line 6: header 'events' is not"),
        (lambda s: _corrupt(s, "# events: []", "# events: [1]"), "events must be a JSON list"),
        (lambda s: _corrupt(s, ",0,", ",2,"), "line 9, column 'vibration': '2' is not 0 or 1"),
        (lambda s: _corrupt(s, ",approach\n", ",approach,extra\n"), "line 9: 29 fields"),
        (lambda s: s.split("\nt,")[0] + "\n", "no column header row"),
        (lambda s: "\n".join(s.splitlines()[:8]) + "\n", "no samples"),
        (lambda s: _corrupt(s, '# info: {', '# info: {"elbow": 1, '),
         "line 7: malformed info"),
    ],
)  # fmt: skip
def test_malformed_run_logs(tmp_path, edit, problem):
    log = synthetic_log("press", press_like(2.0), press_like(2.0))
    path = log.to_csv(tmp_path / "run.csv")
    path.write_text(edit(path.read_text()))
    with pytest.raises(FileFormatError, match=problem) as info:
        load_run_log(path)
    assert info.value.path == str(path)
    with pytest.raises(FileFormatError, match="does not exist"):
        load_run_log(tmp_path / "missing.csv")
