"""The beat's strike corrections (control/correction.py): the paper's eq. 4 as printed (a
turn of cos(wt) + delta [deg] in movement 2) beside the project's depth correction, the
problem-file key that picks one, and a short simulated beat with each within the joint
limits. Unit-level except the last test, which reuses the suite's beat plan."""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
import pytest

from massage_opt.control.correction import (
    CORRECTIONS,
    K_NOMINAL,
    BeatCorrection,
    PaperEq4Correction,
    StrikeCorrection,
    StrokePlan,
    eq4_angle,
    make_correction,
)
from massage_opt.errors import ProblemError, UnknownName
from massage_opt.problem import CORRECTION_NAMES, PROBLEMS_DIR, parse_problem

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PERIOD = 0.01  # [s] of the synthetic strikes


def _cycle(n=100, contact=20, m2_start=60):
    """One synthetic cycle of ``n`` samples: contact first, then the lift, then movement 2
    from ``m2_start`` to the end."""
    mask = np.zeros(n, dtype=bool)
    mask[m2_start:] = True
    return mask, contact


def test_registry_and_problem_names_agree():
    assert tuple(sorted(CORRECTIONS)) == tuple(sorted(CORRECTION_NAMES))
    for name, kind in CORRECTIONS.items():
        corr = make_correction(name)
        assert isinstance(corr, StrikeCorrection) and isinstance(corr, kind)
        assert corr.name == name and corr.delta_unit in ("m", "deg")
    with pytest.raises(UnknownName, match="depth, paper-eq4"):
        make_correction("eq5")


def test_eq4_angle_is_cos_plus_delta_in_movement2_and_zero_elsewhere():
    n = 100
    mask, contact = _cycle(n)
    stroke = StrokePlan(cycle=n * PERIOD, movement2=np.tile(mask, 2), lever=0.14)
    corr = PaperEq4Correction()
    corr.bind(stroke)
    angles, depths = [], []
    for k in range(2 * n):
        j = k % n
        f_d = 70.0 if j < contact else 0.0
        cmd = corr.command(k, k * PERIOD, f_d, 60.0 if f_d else 0.0)  # 10 N too weak
        angles.append(cmd.angle)
        depths.append(cmd.depth)
    angles = np.degrees(angles)
    assert np.all(np.asarray(depths) == 0.0)  # a turn, never a depth
    # after the first strike: delta = (180/pi) gain * 10 N / (k_nominal * lever)
    delta = math.degrees(0.6 * 10.0 / (K_NOMINAL * 0.14))
    assert corr.strikes[0].delta == pytest.approx(delta)
    assert corr.delta == pytest.approx(2 * delta)  # the second strike learned again
    omega = 2 * math.pi / (n * PERIOD)
    for k in range(n):
        tau = (k - 60) * PERIOD
        expected = eq4_angle(tau, omega, delta) if mask[k] else 0.0
        assert angles[k] == pytest.approx(expected, abs=1e-9)
    # the second cycle's movement 2 starts its own tau, with the new delta
    assert angles[n + 60] == pytest.approx(1.0 + 2 * delta)
    assert np.all(angles[~np.tile(mask, 2)] == 0.0)


@pytest.mark.parametrize("k_true", [4000.0, 8000.0, 16000.0])  # 0.5x, 1x, 2x the nominal
def test_eq4_delta_reduces_the_peak_error(k_true):
    # the mapping's own plant: the whole swing lever * theta goes into the body
    lever = 0.14
    n, contact = 100, 20
    mask, _ = _cycle(n, contact)
    corr = PaperEq4Correction()
    corr.bind(StrokePlan(cycle=n * PERIOD, movement2=np.tile(mask, 15), lever=lever))
    for k in range(15 * n):
        theta = math.radians(corr.delta)
        peak = 55.0 + k_true * lever * theta  # a deeper turn strikes harder
        f_d = 70.0 if k % n < contact else 0.0
        corr.command(k, k * PERIOD, f_d, peak if f_d else 0.0)
    errors = [abs(s.desired_peak - s.measured_peak) for s in corr.strikes]
    assert corr.strikes[0].delta > 0  # too weak: the turn goes into the body
    assert errors[0] == pytest.approx(15.0)
    assert all(b <= a + 1e-9 for a, b in zip(errors, errors[1:], strict=False))
    assert errors[-1] < 1.0


def test_depth_correction_command_is_its_step():
    a, b = BeatCorrection(), BeatCorrection()
    b.bind(StrokePlan(return_time=0.05))
    for k in range(60):
        f_d = 70.0 if k % 20 < 10 else 0.0
        x = a.step(k * PERIOD, f_d, 50.0 if f_d else 0.0, return_time=0.05)
        cmd = b.command(k, k * PERIOD, f_d, 50.0 if f_d else 0.0)
        assert cmd.depth == x and cmd.angle == 0.0


def _beat_problem(**control):
    data = tomllib.loads((PROBLEMS_DIR / "beat.toml").read_text())
    if control:
        data["control"] = control
    return parse_problem(data, "beat.toml")


def test_problem_file_key_selects_and_validates_the_correction():
    assert _beat_problem().control.correction == "depth"
    assert _beat_problem(correction="paper-eq4").control.correction == "paper-eq4"
    with pytest.raises(ProblemError) as info:
        _beat_problem(correction="paper-eq5")
    message = str(info.value)
    assert "control.correction" in message and "'depth'" in message and "'paper-eq4'" in message
    with pytest.raises(ProblemError, match="control.gain"):
        _beat_problem(gain=0.5)


def test_short_beat_with_each_correction_keeps_the_joint_limits(prepared):
    from massage_opt.control.controller import stroke_plan
    from massage_opt.pipeline import compare_corrections, session_of

    beat = prepared["beat"]
    robot, scene = beat.robot, beat.scene
    short = dataclasses.replace(beat, session=session_of(beat.cycle, robot, scene, cycles=2))
    runs = compare_corrections(short, watchdog=True)
    assert set(runs) == set(CORRECTIONS)
    stroke, _ = stroke_plan(short.session, robot, scene, "fist")
    lim = robot.limits
    for name, r in runs.items():
        log = r.log
        assert log.meta["beat_correction"] == name
        assert log.meta["controller"]["mode"] == f"position+{name}"
        assert log.meta["safety_events"] == 0  # the watchdog screened every command
        assert len(r.strikes) >= 2 and r.evaluation.expert.total == 7
        q = log.q_command
        assert np.all(q >= lim.lower) and np.all(q <= lim.upper)  # every sample
        speed = np.abs(np.diff(q, axis=0)) / log.period
        assert np.all(speed <= lim.velocity * (1 + 1e-9))
        turned = np.abs(q - short.session.q[: len(q)]).max(axis=1)
        if name == "paper-eq4":  # the turn acts in movement 2 (lagging through the filter)
            assert turned[stroke.movement2[: len(q)]].max() > 5e-3
        else:
            assert r.summary()["delta_unit"] == "m"


def test_the_corrections_line_of_the_table_has_no_wall_time(prepared):
    """Each strike correction is a task of reproduce's run (the two-arm beat's, on a
    worker of its own): its entry carries its run's wall time, and the table's line the
    entries join into has none, so that two runs write the same table; the report's
    wall time is the runs' sum."""
    from massage_opt.pipeline import session_of
    from massage_opt.reproduce import _correction, _Planned, corrections_report

    beat = prepared["beat"]
    short = dataclasses.replace(beat, session=session_of(beat.cycle, beat.robot, beat.scene,
                                                         cycles=2))  # fmt: skip
    planned = _Planned("beat", short.plan, short.scene, short, None, {}, False)
    entries = {name: _correction(planned, name, beat.robot, beat.scene, watchdog=True,
                                 tissue="surface")
               for name in reversed(tuple(CORRECTIONS))}  # fmt: skip
    assert all(e["wall_time"] > 0 and e["reused"] is False for e in entries.values())
    out = corrections_report(entries)
    assert list(out)[: len(CORRECTIONS)] == list(CORRECTIONS)  # the registry's order
    assert all(f"{name} " in out["line"] for name in CORRECTIONS)
    assert "s added" not in out["line"] and "wall" not in str(out["depth"])
    assert out["wall_time"] == pytest.approx(sum(e["wall_time"] for e in entries.values()))
