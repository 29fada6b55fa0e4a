"""The numbered examples run as smoke tests (ruckig style): each must finish cleanly and
write what it says it writes. Arguments keep them short where they take a size."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

# example file -> extra arguments ({out} is a temporary folder)
ARGS: dict[str, list[str]] = {
    "01_robot_model.py": [],
    "02_technique_features.py": ["{out}"],
    "03_plan_techniques.py": ["--knots", "20", "--out", "{out}"],
    "04_retime_and_export.py": ["{out}"],
    "05_simulate_press.py": ["{out}", "--knots", "30"],
    "06_controller_loop.py": ["--duration", "3"],
    "07_plan_for_the_patient.py": ["{out}", "--knots", "30"],
}


def test_every_example_is_listed():
    assert sorted(p.name for p in EXAMPLES.glob("[0-9][0-9]_*.py")) == sorted(ARGS)


@pytest.mark.parametrize("name", sorted(ARGS))
def test_example_runs(name, tmp_path):
    if not (EXAMPLES / name).exists():
        pytest.fail(f"{name} is missing")
    args = [a.format(out=tmp_path) for a in ARGS[name]]
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip(), "an example prints what it did"
    if "{out}" in ARGS[name]:
        assert any(tmp_path.iterdir()), "the example wrote no file"
