"""Force/spectrum plots: layout, synthetic labels, atomic files, and what a reader checks by
eye: the desired force, the expert's Table I band, the evaluation window, the zoom on a few
strikes, the fundamental and the expert frequency (the Figure's artists, not its pixels)."""

from __future__ import annotations

import numpy as np
import pytest

from massage_opt.analysis.evaluate import window_mask
from massage_opt.analysis.features import features, spectrum
from massage_opt.analysis.plots import ForceTrace, plot_recordings, run_trace
from massage_opt.analysis.recording import Recording
from massage_opt.analysis.reference import EXPERT
from massage_opt.errors import InvalidInput, OutputError, UnknownTechnique
from massage_opt.planner.plan import PlanInfo
from massage_opt.sim.log import RunLog
from massage_opt.techniques.recordings import synthesize_recording

BAND, MEAN = "expert Table I: min..max", "expert Table I: mean"


def axis(fig, title):
    """The axes whose title holds ``title``."""
    found = [ax for ax in fig.axes if title in ax.get_title()]
    assert len(found) == 1, [ax.get_title() for ax in fig.axes]
    return found[0]


def artist(ax, label):
    """The artist of ``ax`` labelled ``label`` (one of them)."""
    found = [a for a in ax.get_children() if a.get_label() == label]
    assert found, sorted({str(a.get_label()) for a in ax.get_children()})
    return found[0]


def line_at(ax, prefix):
    """x of the vertical line whose label starts with ``prefix``, None if there is none."""
    lines = [ln for ln in ax.lines if ln.get_label().startswith(prefix)]
    return float(lines[0].get_xdata()[0]) if lines else None


def vibrate_log(period=0.008, bursts=4):
    """A vibrate-like run log from formulas (no simulation): 0.5 s of approach, bursts of
    1.5 s of a 7.49 Hz vibration around f_d = 20 N with 1 s pauses at 20 N between them."""
    rng = np.random.default_rng(5)
    n_app, n_tech, n_ret = 62, int((bursts * 2.5 + 1.0) / period), 25
    k = n_app + n_tech + n_ret
    t = np.arange(k) * period
    phase = np.array(["approach"] * n_app + ["technique"] * n_tech + ["retract"] * n_ret, object)
    tech = phase == "technique"
    since = t - t[n_app]
    vibration = tech & (since >= 1.0) & ((since - 1.0) % 2.5 < 1.5) & (since < 1.0 + 2.5 * bursts)
    f_d = np.where(tech, 20.0, 0.0)
    plate = f_d + np.where(vibration, 3.5 * np.sin(2 * np.pi * 7.49 * t), 0.0)
    plate = plate + 0.05 * rng.standard_normal(k)
    q = np.zeros((k, 6))
    pose = np.tile([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], (k, 1))
    return RunLog(
        t, q, q, pose, f_d, plate, plate, np.zeros(k), np.zeros(k), phase, vibration, plate,
        [], {"period": period}, PlanInfo("vibrate", "palm", "lumbar"),
    )  # fmt: skip


def test_one_row_per_technique_and_synthetic_titles(tmp_path):
    recs = {k: synthesize_recording(k, duration=20.0, rate=200.0) for k in ("press", "vibrate")}
    path = tmp_path / "fig.png"
    fig = plot_recordings(recs, path, reference=EXPERT, time_window=5.0)
    titles = [ax.get_title() for ax in fig.axes]
    # press: force, spectrum; vibrate (37 cycles in 5 s): force, zoom, spectrum
    assert len(fig.axes) == 5 and sum(t.startswith("zoom") for t in titles) == 1
    assert "synthetic" in fig._suptitle.get_text()
    assert titles[0] == "press (synthetic): force" and titles[1] == "press (synthetic): spectrum"
    assert max(artist(fig.axes[0], "force").get_xdata()) <= 5.0
    spec = axis(fig, "vibrate (synthetic): spectrum")
    legend = [t.get_text() for t in spec.get_legend().get_texts()]
    assert "expert Table I 7.49 Hz" in legend
    assert any(t.startswith("fundamental 7.4") for t in legend)
    assert path.read_bytes()[:4] == b"\x89PNG"
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]


def test_measured_recording_is_not_called_synthetic():
    t = np.arange(0, 10, 0.01)
    rec = Recording(t=t, force=10 + np.sin(2 * np.pi * t), technique="press")
    fig = plot_recordings(rec)
    assert "synthetic" not in fig._suptitle.get_text()
    assert "synthetic" not in fig.axes[0].get_title()


def test_run_log_figure_has_f_d_band_window_and_expert_line():
    log = vibrate_log()
    trace = run_trace(log)
    tech = log.mask("technique")
    mask, name = window_mask(log, "vibrate")
    assert name == "vibration on"
    fig = plot_recordings({"vibrate": trace}, reference=EXPERT)
    ax = axis(fig, "vibrate (synthetic): force (window: vibration on)")
    # the whole technique phase against real time: contiguous, nothing spliced
    force = artist(ax, "force (plate)")
    np.testing.assert_array_equal(force.get_xdata(), log.t[tech])
    np.testing.assert_array_equal(artist(ax, "desired f_d").get_ydata(), log.f_d[tech])
    band = artist(ax, BAND)
    expert = EXPERT["vibrate"]
    assert band.get_y() == pytest.approx(expert.min)
    assert band.get_y() + band.get_height() == pytest.approx(expert.max)
    assert artist(ax, MEAN).get_ydata()[0] == pytest.approx(expert.mean)
    # one shaded span per burst of the window, each inside its burst: the pauses unshaded
    spans = [p for p in ax.patches if p.get_label() in ("evaluation window", "_window")]
    assert len(spans) == 4
    for span in spans:
        inside = (log.t >= span.get_x()) & (log.t <= span.get_x() + span.get_width())
        assert mask[inside].all()
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert {"evaluation window", BAND, MEAN, "desired f_d", "force (plate)"} <= set(legend)
    # the spectrum is the window's, so its fundamental is the table's frequency cell
    spec = axis(fig, "vibrate (synthetic): spectrum (vibration on, 4 segments)")
    table = features(log.plate_force, log.rate, mask=mask)
    assert line_at(spec, "fundamental") == pytest.approx(table.frequency)
    assert line_at(spec, "expert Table I") == pytest.approx(7.49)
    assert line_at(spec, "largest peak") is None  # the same peak: marked once


def test_a_gap_in_the_record_is_not_joined():
    t = np.r_[np.arange(0, 5, 0.01), np.arange(10, 15, 0.01)]
    rec = Recording(t=t, force=10 + np.sin(2 * np.pi * t), technique="press")
    line = artist(plot_recordings(rec, zoom=False).axes[0], "force")
    x = np.asarray(line.get_xdata(), dtype=float)
    assert np.isnan(x).sum() == 1 and x[np.flatnonzero(np.isnan(x))[0] - 1] < 5 < 10 <= x[-1]


def test_beat_gets_a_zoom_on_a_few_strikes():
    rec = synthesize_recording("beat", duration=20.0, rate=500.0)
    fig = plot_recordings({"beat": rec}, reference=EXPERT)
    f0 = spectrum(rec.force, t=rec.t).fundamental
    zoom = axis(fig, "zoom: 4 cycles")
    low, high = zoom.get_xlim()
    assert 4.0 / f0 <= high - low <= 4.5 / f0 and high - low < 2.0  # ~1.5 s at 2.79 Hz
    assert rec.t[0] < low < high < rec.t[-1]
    # the expert-like beat stays on the body between brief lifts: 4 whole strikes in the
    # zoom are bounded by 5 lifts below half the expert's max, with a margin at each edge
    shown = (rec.t >= low) & (rec.t <= high)
    above = rec.force[shown] > 0.5 * EXPERT["beat"].max
    assert above[0] and above[-1] and np.sum(above[:-1] & ~above[1:]) == 5
    assert {BAND, MEAN} <= {a.get_label() for a in zoom.get_children()}
    assert zoom.get_shared_y_axes().joined(zoom, axis(fig, "beat (synthetic): force"))
    press = synthesize_recording("press", duration=60.0, rate=100.0)
    assert not any("zoom" in ax.get_title() for ax in plot_recordings(press).axes)
    assert any("zoom" in ax.get_title() for ax in plot_recordings(press, zoom=True).axes)


def test_fundamental_marked_when_the_largest_peak_is_a_harmonic():
    t = np.arange(0, 20, 0.005)
    force = 10 + 1.0 * np.sin(2 * np.pi * 1.0 * t) + 2.5 * np.sin(2 * np.pi * 3.0 * t)
    rec = Recording(t=t, force=force, technique="push")
    spec = spectrum(force, t=t)
    assert spec.peak == pytest.approx(3.0, abs=0.01) and spec.fundamental < 1.5
    ax = axis(plot_recordings(rec, reference=EXPERT), "push: spectrum")
    assert (
        line_at(ax, "fundamental")
        == pytest.approx(spec.fundamental)
        == pytest.approx(1.0, abs=0.01)
    )
    assert line_at(ax, "largest peak") == pytest.approx(3.0, abs=0.01)
    assert line_at(ax, "expert Table I") == pytest.approx(EXPERT["push"].frequency)
    assert ax.get_xlim()[1] > 3.0  # the largest peak is on the axes


def test_trace_reference_row_overrides_the_record_technique():
    rec = synthesize_recording("press", duration=30.0, rate=100.0)
    rec.technique = None
    assert not any(
        a.get_label() == BAND
        for a in plot_recordings(rec, reference=EXPERT).axes[0].get_children()
    )
    fig = plot_recordings(ForceTrace(rec, technique="push"), reference=EXPERT)
    band = artist(axis(fig, "push (synthetic): force"), BAND)
    assert band.get_y() + band.get_height() == pytest.approx(EXPERT["push"].max)


def test_bad_input(tmp_path):
    rec = synthesize_recording("press", duration=30.0, rate=100.0)
    with pytest.raises(InvalidInput):
        plot_recordings([])
    with pytest.raises(InvalidInput):
        plot_recordings({"x": np.zeros(3)})
    with pytest.raises(InvalidInput, match="f_d"):
        ForceTrace(rec, f_d=np.zeros(3))
    with pytest.raises(InvalidInput, match="window"):
        ForceTrace(rec, window=np.ones(rec.t.size))
    with pytest.raises(InvalidInput, match="zoom_cycles"):
        plot_recordings(rec, zoom_cycles=0)
    with pytest.raises(UnknownTechnique, match="knead"):
        run_trace(vibrate_log(bursts=1), "knead")
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(OutputError, match="not a folder"):
        plot_recordings(rec, blocker / "fig.png")
    with pytest.raises(OutputError, match="unknown format"):
        plot_recordings(rec, tmp_path / "fig.xyz")
    assert [p.name for p in tmp_path.iterdir()] == ["a_file"]
