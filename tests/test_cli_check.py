"""``massage-opt check``: exit 0 for a valid trajectory file, 1 with the violations listed,
2 for a malformed file (through the dispatcher)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from massage_opt.cli import main
from massage_opt.model.limits import JointLimits
from massage_opt.timing.retime import retime
from massage_opt.timing.session import session

LIMITS = JointLimits(
    lower=np.full(3, -3.0),
    upper=np.full(3, 3.0),
    velocity=np.full(3, 2.0),
    acceleration=np.full(3, 8.0),
    jerk=np.full(3, 80.0),
)


@pytest.fixture()
def files(tmp_path):
    limits_file = tmp_path / "limits.json"
    limits_file.write_text(
        json.dumps(
            {
                "lower": LIMITS.lower.tolist(),
                "upper": LIMITS.upper.tolist(),
                "velocity": LIMITS.velocity.tolist(),
                "acceleration": LIMITS.acceleration.tolist(),
                "jerk": LIMITS.jerk.tolist(),
                "names": list(LIMITS.names),
            }
        )
    )
    cycle = retime(np.array([[0.0, 0.0, 0.0], [0.4, -0.2, 0.3], [0.0, 0.0, 0.0]]), LIMITS)
    traj = session(np.array([0.1, 0.1, 0.1]), cycle, 2, LIMITS)
    return traj, traj.to_csv(tmp_path / "ok.csv"), limits_file


def test_valid_file_passes(files, capsys):
    _, path, limits_file = files
    assert main(["check", str(path), "--limits", str(limits_file)]) == 0
    out = capsys.readouterr().out
    assert "OK" in out and "samples" in out


def test_violations_are_listed_with_exit_1(files, tmp_path, capsys):
    traj, _, limits_file = files
    k = traj.n_samples // 3
    traj.dq[k, 2] = 2.5  # above the 2 rad/s limit
    bad = traj.to_json(tmp_path / "bad.json")
    assert main(["check", str(bad), "--limits", str(limits_file)]) == 1
    out = capsys.readouterr().out
    assert "FAIL" in out
    row = [line for line in out.splitlines() if " velocity " in line and "joint_3" in line]
    assert row, out
    fields = row[0].split()
    assert int(fields[0]) == k and float(fields[-2]) == 2.5 and float(fields[-1]) == 2.0
    assert main(["check", str(bad), "--limits", str(limits_file), "--max-print", "0"]) == 1
    assert "more" in capsys.readouterr().out


def test_malformed_file_exits_2(files, tmp_path, capsys):
    _, path, limits_file = files
    lines = path.read_text().splitlines()
    broken = tmp_path / "broken.csv"
    broken.write_text("\n".join(lines[:-1] + ["1.0,2.0"]) + "\n")
    assert main(["check", str(broken), "--limits", str(limits_file)]) == 2
    err = capsys.readouterr().err
    assert "broken.csv" in err and "fields" in err
    assert main(["check", str(tmp_path / "nope.csv"), "--limits", str(limits_file)]) == 2


def test_a_single_sample_or_a_huge_value_is_refused_or_flagged_cleanly(files, tmp_path, capsys):
    """One row has no rate to check: an error, not OK. Values at the float range's edge are
    violations, printed without numpy's overflow warnings."""
    import warnings

    traj, _, limits_file = files
    one = traj.to_csv(tmp_path / "one.csv")
    lines = one.read_text().splitlines()
    header = [line for line in lines if line.startswith("#")]
    rows = [line for line in lines if not line.startswith("#")]
    one.write_text("\n".join(header + rows[:2]) + "\n")  # the column names and one sample
    assert main(["check", str(one), "--limits", str(limits_file)]) == 2
    assert "2 samples or more" in capsys.readouterr().err
    huge = traj.to_csv(tmp_path / "huge.csv")
    text = huge.read_text().splitlines()
    first = next(i for i, line in enumerate(text) if not line.startswith("#")) + 1
    for k, value in ((first + 3, "1e308"), (first + 4, "-1e308")):
        cells = text[k].split(",")
        cells[1] = value
        text[k] = ",".join(cells)
    huge.write_text("\n".join(text) + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an overflow warning fails the test
        assert main(["check", str(huge), "--limits", str(limits_file)]) == 1
    out = capsys.readouterr().out
    assert "position" in out and "1e+308" in out


def test_default_arm_limits_apply(tmp_path, capsys):
    from massage_opt.model.robot import load_robot

    robot = load_robot("zu7")
    q = np.array([robot.q_home, robot.q_home + 0.2, robot.q_home])
    traj = retime(q, robot.limits)
    path = traj.to_csv(tmp_path / "zu7.csv")
    assert main(["check", str(path)]) == 0
    # a 3-joint file is not a Zu7 trajectory: reported as an error naming the joints
    small = retime(np.array([[0.0, 0.0, 0.0], [0.3, 0.1, 0.0]]), LIMITS)
    assert main(["check", str(small.to_csv(tmp_path / "small.csv"))]) == 2
    assert "joint" in capsys.readouterr().err


@pytest.mark.parametrize("technique", ["press", "push"])
def test_every_planned_trajectory_passes_check(technique, tmp_path, capsys):
    """Issue 5: what ``massage-opt plan T --out X.csv`` writes passes ``massage-opt check``;
    issue 7: and it is within the near-body tool speed (checked before writing)."""
    from massage_opt.timing.trajectory import load_trajectory

    out = tmp_path / f"{technique}.csv"
    assert main(["plan", technique, "--knots", "30", "--cycles", "2", "--out", str(out)]) == 0
    assert "2 cycles" in capsys.readouterr().out
    assert main(["check", str(out)]) == 0
    assert "OK" in capsys.readouterr().out
    assert main(["check", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is True and report["violations"] == [] and report["samples"] > 100
    traj = load_trajectory(out)
    # a force-controlled technique (press, push) rests on the body before it ("contact")
    assert [p for p, _, _ in traj.phases()] == ["approach", "contact", "technique", "retract"]
    safety = traj.meta["safety"]
    assert safety["peak_speed_near_body"] > 0.0 and safety["speed_margin"] >= 0.0
    assert traj.meta["session"]["near_body"]["ok"]
