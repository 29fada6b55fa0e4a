"""``massage-opt analyze`` on library-written and hand-written files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from massage_opt.cli import main
from massage_opt.recording import save_recording, synthesize_recording


@pytest.fixture(scope="module")
def press_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "press.csv"
    save_recording(synthesize_recording("press", rate=200.0, seed=4), path)
    return path


def test_table_and_comparison(press_csv, capsys):
    assert main(["analyze", str(press_csv), "--technique", "press"]) == 0
    out = capsys.readouterr().out
    assert "SYNTHETIC" in out and "kurtosis [-]" in out
    assert "press vs expert (Table I)" in out and "score: 5/7" in out


def test_json(press_csv, capsys):
    assert main(["analyze", str(press_csv), "--json", "--technique", "press"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["synthetic"] is True
    assert data["features"]["frequency"] == pytest.approx(0.14, rel=0.02)
    assert data["comparison"]["score"] == 5 and data["comparison"]["total"] == 7
    assert data["units"]["kurtosis"] == "-"


def test_plot(press_csv, tmp_path, capsys):
    out = tmp_path / "plots" / "press.png"
    assert main(["analyze", str(press_csv), "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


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
