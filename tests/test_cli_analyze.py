"""``massage-opt analyze`` on library-written and hand-written files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from massage_opt.analysis.plots import plot_recordings
from massage_opt.analysis.recording import save_recording
from massage_opt.analysis.reference import EXPERT
from massage_opt.cli import main
from massage_opt.planner.plan import PlanInfo
from massage_opt.sim.log import RunLog
from massage_opt.techniques.recordings import synthesize_recording


@pytest.fixture(scope="module")
def press_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "press.csv"
    save_recording(synthesize_recording("press", rate=200.0, seed=4), path)
    return path


def test_table_and_comparison(press_csv, capsys):
    assert main(["analyze", str(press_csv), "--technique", "press"]) == 0
    out = capsys.readouterr().out
    assert "SYNTHETIC" in out and "kurtosis [-]" in out
    # 6/7: the press fit keeps 0.24 N above the min's tolerance, less than 0.1 N noise's
    # extremes over 70 s (the README's Profiles)
    assert "press vs expert (Table I)" in out and "score: 6/7" in out


def test_json(press_csv, capsys):
    assert main(["analyze", str(press_csv), "--json", "--technique", "press"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["synthetic"] is True
    assert data["features"]["frequency"] == pytest.approx(0.14, rel=0.02)
    assert data["comparison"]["score"] == 6 and data["comparison"]["total"] == 7
    assert data["units"]["kurtosis"] == "-"


def test_plot(press_csv, tmp_path, capsys):
    out = tmp_path / "plots" / "press.png"
    assert main(["analyze", str(press_csv), "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def figures(monkeypatch):
    """The figures ``analyze --plot`` draws (the real plot, also written)."""
    from massage_opt.cli import analyze

    drawn = []

    def keep(*args, **kwargs):
        drawn.append(plot_recordings(*args, **kwargs))
        return drawn[-1]

    monkeypatch.setattr(analyze, "plot_recordings", keep)
    return drawn


def labels(fig):
    """Every artist label of the figure's axes and of its legends."""
    # (an Axis's get_label is its label Text: only the artists' names count)
    found = {a.get_label() for ax in fig.axes for a in ax.get_children()}
    found = {label for label in found if isinstance(label, str)}
    return found | {t.get_text() for legend in fig.legends for t in legend.get_texts()}


def test_plot_with_technique_draws_the_expert_reference(tmp_path, capsys, figures):
    path = tmp_path / "mine.csv"  # a hand-written file: no technique in it
    t = np.arange(0, 8, 0.01)
    rows = "".join(f"{a:.2f},{20 + 3 * np.sin(2 * np.pi * 7.5 * a):.3f}\n" for a in t)
    path.write_text("time,force\n" + rows)
    out = tmp_path / "mine.png"
    assert main(["analyze", str(path), "--technique", "vibrate", "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    found = labels(figures[-1])
    assert {"expert Table I: min..max", "expert Table I: mean", "expert Table I 7.49 Hz"} <= found
    assert any(label.startswith("fundamental 7.5") for label in found)
    assert main(["analyze", str(path), "--plot", str(out)]) == 0  # no technique: no reference
    assert not any(label.startswith("expert") for label in labels(figures[-1]))


def test_hand_written_file(tmp_path, capsys):
    path = tmp_path / "mine.csv"
    t = np.arange(0, 4, 0.01)
    rows = "".join(f"{a:.2f},{20 + 3 * np.sin(2 * np.pi * 7.5 * a):.3f}\n" for a in t)
    path.write_text("time,force\n" + rows)
    assert main(["analyze", str(path), "--json", "--technique", "vibrate"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["synthetic"] is False
    assert data["features"]["frequency"] == pytest.approx(7.5, rel=0.01)
    cells = {c["feature"]: c["passed"] for c in data["comparison"]["cells"]}
    assert cells["frequency"] and cells["mean"] and not cells["kurtosis"]  # a pure sine


@pytest.mark.parametrize(
    "content, message",
    [
        ("", "empty file"),
        ("time_s,pressure\n0,1\n1,2\n", "missing force column"),
        ("time_s,force_N\n0,1\n1,2\n0.5,3\n", "does not increase"),
        ("time_s,force_N\n0,1\n1,NaN\n", "NaN"),
    ],
)
def test_malformed_file_exit_code_2(tmp_path, capsys, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    assert main(["analyze", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(path) in err


def test_unknown_technique_exit_code_2(press_csv, capsys):
    assert main(["analyze", str(press_csv), "--technique", "knead"]) == 2
    assert "unknown technique 'knead'" in capsys.readouterr().err


def test_short_record_warns_on_stderr(tmp_path, capsys):
    path = tmp_path / "short.csv"
    t = np.arange(0, 1.5, 0.01)
    path.write_text(
        "time_s,force_N\n" + "".join(f"{a:.2f},{5 + np.sin(2 * np.pi * a):.4f}\n" for a in t)
    )
    assert main(["analyze", str(path)]) == 0
    assert "cycles" in capsys.readouterr().err


# -- run logs --------------------------------------------------------------------------------
def press_run_log(duration=40.0, period=0.008, technique="press", events=()):
    """A small run log built from formulas (no simulation): 0.4 s of approach, a press-like
    force on the plate, the wrist reading 5 N more and the true force 1 N less."""
    rng = np.random.default_rng(3)
    n_app, n_tech = 50, int(duration / period)
    k = n_app + n_tech + 25
    t = np.arange(k) * period
    phase = np.array(["approach"] * n_app + ["technique"] * n_tech + ["retract"] * 25, object)
    tech = phase == "technique"
    f_d = np.where(tech, 25.0 + 17.0 * np.sin(2 * np.pi * 0.14 * (t - t[n_app])), 0.0)
    plate = np.where(tech, f_d + 0.2 * rng.standard_normal(k), 0.0)
    q = rng.normal(size=(k, 6))
    pose = np.column_stack([rng.normal(size=(k, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (k, 1))])
    return RunLog(
        t, q, q + 1e-3, pose, f_d, plate + 5.0, plate, rng.normal(size=k) * 1e-3,
        np.zeros(k), phase, np.zeros(k, bool), plate - 1.0, list(events),
        {"period": period}, PlanInfo(technique, "palm", "lumbar"),
    )  # fmt: skip


@pytest.fixture(scope="module")
def run_csv(tmp_path_factory):
    return press_run_log().to_csv(tmp_path_factory.mktemp("run") / "press_run.csv")


def test_run_log_is_analysed_as_simulated_with_its_technique(run_csv, capsys):
    assert main(["analyze", str(run_csv)]) == 0
    out = capsys.readouterr().out
    first = out.splitlines()[0]
    assert first.startswith(f"{run_csv}: SYNTHETIC data: simulated run (press), 5000 samples")
    assert "source: simulated run (PyBullet): plate force, phase 'technique'" in out
    assert "press vs expert (Table I)" in out and "score: " in out
    assert "safety:" not in out


def test_run_log_json_and_channels(run_csv, capsys):
    means = {}
    for channel in (None, "plate", "wrist", "true"):
        argv = ["analyze", str(run_csv), "--json"] + (["--channel", channel] if channel else [])
        assert main(argv) == 0
        data = json.loads(capsys.readouterr().out)
        assert data["kind"] == "run_log" and data["synthetic"] is True
        assert data["technique"] == "press" and data["channel"] == (channel or "plate")
        assert data["window"] == "phase 'technique'" and data["safety_events"] == 0
        assert data["features"]["n"] == 5000
        assert data["features"]["frequency"] == pytest.approx(0.14, rel=0.03)
        assert data["comparison"]["total"] == 7
        means[channel] = data["features"]["mean"]
    log = press_run_log()
    plate = log.plate_force[log.mask("technique")]
    assert means[None] == means["plate"] == pytest.approx(np.mean(np.round(plate, 4)))
    assert means["wrist"] == pytest.approx(means["plate"] + 5.0)
    assert means["true"] == pytest.approx(means["plate"] - 1.0)


def test_run_log_technique_option_overrides_the_header(run_csv, capsys):
    assert main(["analyze", str(run_csv), "--json", "--technique", "push"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["technique"] == "press"  # the log's
    assert {c["technique"] for c in data["comparison"]["cells"]} == {"push"}


def test_run_log_of_unknown_technique_and_safety_events(tmp_path, capsys):
    events = [{"t": 12.5, "kind": "safety", "cause": "force_limit", "values": {"force": 80.0}}]
    path = press_run_log(duration=20.0, technique="run", events=events).to_csv(tmp_path / "r.csv")
    assert main(["analyze", str(path)]) == 0
    out = capsys.readouterr().out
    assert "SYNTHETIC data: simulated run (run)" in out
    assert "safety: 1 event(s) in the run, the first at t = 12.500 s" in out
    assert "vs expert" not in out  # no Table I row of "run"


def test_run_log_plot(run_csv, tmp_path, capsys, figures):
    out = tmp_path / "run.png"
    assert main(["analyze", str(run_csv), "--channel", "wrist", "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ax = figures[-1].axes[0]
    assert ax.get_title() == "press (synthetic): force (window: phase 'technique')"
    by_label = {a.get_label(): a for a in ax.get_children()}
    log = press_run_log()
    np.testing.assert_allclose(
        by_label["desired f_d"].get_ydata(), log.f_d[log.mask("technique")], atol=1e-4
    )
    assert "force (wrist)" in by_label
    assert by_label["expert Table I: mean"].get_ydata()[0] == pytest.approx(EXPERT["press"].mean)


def test_run_log_plot_draws_the_row_compared_with(run_csv, tmp_path, capsys, figures):
    out = tmp_path / "run.png"
    assert main(["analyze", str(run_csv), "--technique", "push", "--plot", str(out)]) == 0
    fig = figures[-1]
    band = next(a for a in fig.axes[0].get_children() if a.get_label().endswith("min..max"))
    assert band.get_y() + band.get_height() == pytest.approx(EXPERT["push"].max)
    assert any(ln.get_label() == "expert Table I 0.36 Hz" for ax in fig.axes for ln in ax.lines)


def test_plot_to_an_unwritable_place_or_with_an_unknown_technique_exits_2(
    press_csv, tmp_path, capsys
):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    out = blocker / "press.png"
    assert main(["analyze", str(press_csv), "--technique", "press", "--plot", str(out)]) == 2
    assert f"cannot write {out}" in capsys.readouterr().err
    fresh = tmp_path / "press.png"
    assert main(["analyze", str(press_csv), "--technique", "knead", "--plot", str(fresh)]) == 2
    assert "unknown technique 'knead'" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["a_file"]


def test_channel_of_a_recording_or_unknown_exits_2(press_csv, run_csv, capsys):
    assert main(["analyze", str(press_csv), "--channel", "wrist"]) == 2
    assert "--channel" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:  # argparse: not one of the choices
        main(["analyze", str(run_csv), "--channel", "elbow"])
    assert info.value.code == 2


def test_malformed_run_log_exits_2(run_csv, tmp_path, capsys):
    lines = run_csv.read_text().splitlines()
    bad = tmp_path / "bad_run.csv"
    at = next(i for i, line in enumerate(lines) if not line.startswith("#")) + 3
    cells = lines[at].split(",")
    cells[2] = "oops"
    bad.write_text("\n".join(lines[:at] + [",".join(cells)] + lines[at + 1 :]) + "\n")
    assert main(["analyze", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: line {at + 1}, column 'q1': 'oops' is not a number" in err
