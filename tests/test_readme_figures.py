"""``benchmarks/readme_figures.py``: the README's reproduce figures are rendered from a
report.json into marked blocks; ``--check`` fails on a mismatch and passes after ``--write``.
A small hand-made report (no reproduce run) on a temporary copy of the README."""

from __future__ import annotations

import copy
import importlib.util
import json
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "readme_figures.py"


@pytest.fixture(scope="module")
def figures():
    spec = importlib.util.spec_from_file_location("readme_figures", SCRIPT)
    assert spec is not None and spec.loader is not None, f"{SCRIPT} is missing"
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _tracking(rms, mx, rms_s, mx_s):
    return {"rms": rms, "max": mx, "rms_settled": rms_s, "max_settled": mx_s, "n": 100}


def _report():
    """The fields of a full reproduce report that the README quotes (made-up values)."""
    techniques = {}
    for name, ours, paper in (("beat", 1, 2), ("press", 7, 3), ("push", 4, 4), ("vibrate", 5, 4)):
        techniques[name] = {
            "scores": {
                w: {src: {"score": max(ours - k - (w == "settled"), 0)}
                    for k, src in enumerate(("f_d", "plate", "wrist"))}
                for w in ("whole", "settled")
            },
            "features": {"whole": {"plate": {"frequency": 2.7781}}},
            "expert": {"score": ours, "total": 7},
            "paper_robot": {"score": paper, "total": 7},
            "tracking": {},
            "safety_events": [],
            "meta": {"real_time_factor": 2.5, "tissue": "patches", "tissue_patches": 42},
        }
    techniques["press"]["tracking"] = {
        "plate": _tracking(1.5, 20.25, 0.31, 0.77),
        "wrist": _tracking(1.62, 21.0, 0.35, 0.9),
    }
    techniques["push"]["tracking"] = {
        "plate": _tracking(4.0, 30.0, 3.5, 29.0),
        "wrist": _tracking(4.05, 31.0, 3.6, 29.5),
    }
    techniques["vibrate"]["tracking"] = {
        "plate": _tracking(5.0, 15.0, 4.5, 14.0),
        "wrist": _tracking(5.1, 15.5, 4.4, 14.2),
        "plate_mean": _tracking(3.9, 11.0, 3.1, 9.0),
    }
    plan = {"meta": {"accepted_nearest": False}}
    return {
        "format": "massage_opt.reproduce",
        "quick": False,
        "score": 17,
        "paper_score": 13,
        "total": 28,
        "watchdog": True,
        "safety_events_total": 0,
        "techniques": techniques,
        "plans": {
            "beat": {
                "meta": {
                    "accepted_nearest": True,
                    "requested": {"frequency": 2.79, "amplitude": 0.165},
                    "used": {"frequency": 1.5, "amplitude": 0.165},
                }
            },
            "press": plan,
            "push": plan,
            "vibrate": plan,
        },
        "stations": {
            "beat": {
                "layout": "dual",
                "planned_rate": 2.7778,
                "per_arm_frequency": {"left": 1.3889, "right": 1.3889},
                "hands": {
                    h: {"rate": 1.389, "contact_fraction": 0.21, "peak": 76.0,
                        "window": "technique"}
                    for h in ("left", "right")
                },
                "min_distance": 0.03,
                "distances": {
                    "arm_arm": {"distance": 0.0412}, "arm_table": {"distance": 0.149},
                    "arm_body": {"distance": 0.0898},
                },
                "run_distances": {"arm_arm": {"distance": 0.0398}},
            }
        },
        "wall_time": 123.4,
        "provenance": {
            "version": "0.1.0",
            "git": {"commit": "0123456789abcdef0123456789abcdef01234567", "dirty": False},
            "date": "2030-01-02T03:04:05+00:00",
            "platform": {"platform": "Testix-1.0", "python": "3.11.0", "cpus": 2},
        },
    }


@pytest.fixture
def files(tmp_path):
    readme = tmp_path / "README.md"
    shutil.copyfile(ROOT / "README.md", readme)
    report = tmp_path / "report.json"
    report.write_text(json.dumps(_report()))
    return readme, report


def _outside(figures, text):
    """The README without the content of the generated blocks."""
    for name in figures.BLOCKS:
        a, b = figures._span(text, name, "README.md")
        text = text[:a] + text[b:]
    return text


def test_render_quotes_the_report(figures):
    blocks = figures.render(_report())
    text = blocks["reproduce"]
    assert "| desired force f_d, whole technique phase | 1 | 7 | 4 | 5 | 17 / 28 |" in text
    assert "| wrist FT 300-S, settled window | 0 | 4 | 1 | 2 | 7 / 28 |" in text
    assert "| the paper's robot (its Table II) | 2 | 3 | 4 | 4 | 13 / 28 |" in text
    assert "| press | 1.50 / 20.2 | 0.31 / 0.77 |" in text
    assert "| vibrate (vs the vibration-period mean of f_d) | 3.90 / 11.0 | 3.10 / 9.00 |" in text
    assert "within 0.2 N" in text  # largest wrist-plate RMS gap 0.12 N, rounded up
    flat = " ".join(text.split())  # the prose is wrapped
    assert "beat is planned at 1.5 Hz instead of the requested 2.79 Hz" in flat
    assert "at the requested 16.5 cm stroke" in flat
    assert "Safety events under the watchdog (ISO/TS 15066 limits): 0." in flat
    assert "The beat runs on two arms (dual layout), each at 1.389 Hz" in flat
    assert "2.778 Hz planned at the station, 2.778 Hz measured at the plate" in flat
    assert "left 1.389 Hz, in contact 21 %" in flat
    assert "arm-arm 4.1 cm (4.0 cm in the run), arm-table 14.9 cm," in flat
    # the machine-dependent figures are only in the unchecked block, labelled
    assert "123" not in text and "2.5" not in text
    timing = " ".join(blocks["reproduce-timing"].split())
    assert "Measured on Testix-1.0, 2 cores" in timing and "at 0123456," in timing
    assert "whole run took 123 s" in timing and "push 2.50 (42 tissue patches" in timing
    assert "on the patch layer" in timing and "plan cache" not in timing  # some plans solved
    skin = copy.deepcopy(_report())
    for name in figures.TECHNIQUES:
        skin["techniques"][name]["meta"]["tissue"] = "surface"  # probes, not patches
        skin["plans"][name]["from_cache"] = True
    timing = " ".join(figures.render(skin)["reproduce-timing"].split())
    assert "took 123 s with every plan from the plan cache; on the analytic skin" in timing
    assert "tissue patches" not in timing
    assert not figures.BLOCKS["reproduce-timing"] and figures.BLOCKS["reproduce"]


def test_check_fails_on_mismatch_and_passes_after_write(figures, files, capsys):
    readme, report = files
    before = readme.read_text()
    assert figures.main(["--report", str(report), "--readme", str(readme)]) == 1
    out = capsys.readouterr().out
    assert out.startswith("---") and "+| plate, whole technique phase | 0 | 6 | 3 | 4 |" in out
    assert readme.read_text() == before  # --check writes nothing
    assert figures.main(["--report", str(report), "--readme", str(readme), "--write"]) == 0
    after = readme.read_text()
    assert after != before and _outside(figures, after) == _outside(figures, before)
    assert "| press | 1.50 / 20.2 | 0.31 / 0.77 |" in after
    assert figures.main(["--report", str(report), "--readme", str(readme), "--check"]) == 0
    # idempotent: a second --write changes nothing
    assert figures.main(["--report", str(report), "--readme", str(readme), "--write"]) == 0
    assert readme.read_text() == after


def test_write_keeps_an_edit_made_during_the_run(figures, files, monkeypatch):
    """A full run takes minutes: --write updates the README as it is when the run ends,
    not as it was read at the start."""
    readme, report = files
    render = figures.render

    def edit_then_render(*args, **kwargs):
        readme.write_text(readme.read_text() + "\nAn edit made during the run.\n")
        return render(*args, **kwargs)

    monkeypatch.setattr(figures, "render", edit_then_render)
    assert figures.main(["--report", str(report), "--readme", str(readme), "--write"]) == 0
    after = readme.read_text()
    assert after.endswith("An edit made during the run.\n")
    assert "| press | 1.50 / 20.2 | 0.31 / 0.77 |" in after


def test_timing_is_not_checked_but_a_cell_is(figures, files):
    readme, report = files
    assert figures.main(["--report", str(report), "--readme", str(readme), "--write"]) == 0
    other = copy.deepcopy(_report())
    other["wall_time"] = 999.0  # another machine: only the unchecked block differs
    other["techniques"]["press"]["meta"]["real_time_factor"] = 0.5
    report.write_text(json.dumps(other))
    assert figures.main(["--report", str(report), "--readme", str(readme)]) == 0
    other["techniques"]["push"]["scores"]["whole"]["plate"]["score"] = 2
    report.write_text(json.dumps(other))
    assert figures.main(["--report", str(report), "--readme", str(readme)]) == 1


@pytest.mark.parametrize(
    "change", ["quick", "missing technique", "not a report", "no markers", "bad json"]
)
def test_unusable_input_exits_2(figures, files, change, capsys):
    readme, report = files
    doc = _report()
    if change == "quick":
        doc["quick"] = True
    elif change == "missing technique":
        del doc["techniques"]["push"]
    elif change == "not a report":
        doc["format"] = "something else"
    elif change == "no markers":
        readme.write_text(readme.read_text().replace("<!-- figures:reproduce:end -->", ""))
    report.write_text("{not json" if change == "bad json" else json.dumps(doc))
    before = readme.read_text()
    assert figures.main(["--report", str(report), "--readme", str(readme), "--write"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("readme_figures: error: ") and err.count("\n") == 1
    assert readme.read_text() == before


def test_the_project_readme_has_the_blocks(figures):
    text = (ROOT / "README.md").read_text()
    for name in figures.BLOCKS:
        figures._span(text, name, "README.md")  # raises if a marker is missing
