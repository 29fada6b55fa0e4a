"""The dual-arm station: layout and reach, the per-arm problems, the two-arm beat's plan
(distances at every sample, checked independently of the OCP), its sessions on one clock,
and its simulation (the plate's combined rate, each hand's own)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from massage_opt.analysis.evaluate import hands_summary, window_mask
from massage_opt.analysis.features import features
from massage_opt.errors import CollisionError, InvalidInput, UnknownName
from massage_opt.model.collision import StationGeometry
from massage_opt.model.kinematics import frame_jacobian, frame_pose, solve_ik
from massage_opt.model.station import load_station
from massage_opt.ocp.pair import KNOT_MARGIN, couple, cover_distances, pair_covers
from massage_opt.pipeline import prepare_station, run_station
from massage_opt.planner import feasibility
from massage_opt.planner.plan import plan
from massage_opt.planner.station import arm_problems, plan_station, station_feasibility
from massage_opt.problem import load_problem
from massage_opt.safety import SafetyLimits
from massage_opt.sim.faults import StiffnessStep

# the two-arm beat is planned once per worker: keep its tests on one (pytest-xdist)
pytestmark = pytest.mark.xdist_group("station")

KNOTS = 30  # as the shared fixtures (conftest.py)


def test_single_layout_is_todays_arm(robot, scene):
    one = load_station(1, robot=robot, scene=scene)
    (arm,) = one.arms
    assert arm.base.isApprox(scene.robot_base)
    np.testing.assert_array_equal(arm.home, robot.q_home)
    assert arm.target("shenshu") == "shenshu"  # it reaches across to the right side


def test_dual_layout_reaches_every_own_side_target_with_margin(station):
    """Each arm, every target on its side, every tool along the inward normal: at rest,
    indented 20 mm and lifted 18 cm, >= 0.3 rad inside the joint limits, away from
    singularities (the scan that chose the single arm's base, per arm)."""
    for arm in station:
        base_inv, lim = arm.base.inverse(), arm.robot.limits
        own = [t for t in arm.scene.targets.values() if arm.target(t.name) == t.name]
        assert len(own) == 7
        for t in own:
            z = -t.normal
            for frame in ("palm", "fist", "vibration_head"):
                for offset in (0.0, -0.02, 0.18):
                    p = t.position + np.array([0.0, 0.0, offset])
                    best = max(_reach(arm, base_inv * pin.SE3(R, p), frame, lim)
                               for R in _tool_rotations(z, arm.side))  # fmt: skip
                    assert best[0] > 0.3, (arm.name, t.name, frame, offset, best)
                    assert best[1] > 0.05, (arm.name, t.name, frame, offset, best)


def _tool_rotations(z: np.ndarray, side: int) -> list[np.ndarray]:
    """The tool along ``z`` with its x axis across the body, either way (the hand's turn
    about its axis is free: the beat's OCP leaves it so)."""
    out = []
    for sign in (1.0, -1.0):
        x = np.array([0.0, -sign * side, 0.0])
        x = x - z * (z @ x)
        x /= np.linalg.norm(x)
        out.append(np.column_stack([x, np.cross(z, x), z]))
    return out


def _reach(arm, target: pin.SE3, frame: str, lim) -> tuple[float, float]:
    """(joint margin [rad], smallest singular value of the tool Jacobian) of an IK."""
    res = solve_ik(arm.robot, target, frame, restarts=4)
    margin = min(np.min(res.q - lim.lower), np.min(lim.upper - res.q))
    sv = np.linalg.svd(frame_jacobian(arm.robot, res.q, frame), compute_uv=False)
    return float(margin), float(sv.min())


def test_bad_station_requests_are_rejected(robot, scene, station):
    with pytest.raises(InvalidInput, match="arms"):
        load_station(3, robot=robot, scene=scene)
    with pytest.raises(UnknownName, match="left, right"):
        station.arm("middle")
    with pytest.raises(InvalidInput, match="bases"):
        load_station(2, robot=robot, scene=scene, bases={"middle": pin.SE3.Identity()})


def test_a_station_whose_arms_collide_is_rejected_naming_the_pair(robot, scene):
    # the right arm's base moved to the left side, 25 cm from the left one
    near = pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, -math.pi / 2), np.array([0.38, -0.30, 1.05]))
    with pytest.raises(CollisionError) as info:
        load_station(2, robot=robot, scene=scene, bases={"right": near})
    err = info.value
    assert err.pair[0].startswith("left/") and err.pair[1].startswith("right/")
    assert err.distance < err.minimum == pytest.approx(0.03)
    assert "at rest" in str(err) and err.pair[0] in str(err)


def test_arm_problems_share_the_rate_half_a_cycle_apart(station):
    beat = load_problem("beat")
    mine = arm_problems(beat, station)
    assert set(mine) == {"left", "right"}
    left, right = mine["left"], mine["right"]
    for p in (left, right):
        assert p.timing.frequency == pytest.approx(beat.timing.frequency / 2)
    assert (left.timing.phase, right.timing.phase) == (0.0, 0.5)
    assert (left.target, right.target) == ("zhishi_left", "zhishi")
    # each hand tilts away from the other
    assert left.motion.rotation == -right.motion.rotation == beat.motion.rotation
    press = arm_problems(load_problem("press"), station)
    assert list(press) == ["right"] and press["right"].target == "shenshu"


def test_two_arm_beat_plan_keeps_its_distances_at_every_sample(station, station_beat):
    """The sessions checked again, independently of the OCP and of prepare_station's own
    check, with a fresh geometry: every 8 ms sample keeps 3 cm between the arms, and from
    the table and the body."""
    sessions = station_beat.sessions
    lengths = {s.n_samples for s in sessions.values()}
    assert len(lengths) == 1
    geometry = StationGeometry([(a.name, a.robot, a.base) for a in station], station.scene)
    check = geometry.check([sessions[a.name].q for a in station], minimum=0.03)
    assert check.ok, check.as_dict()
    for kind in ("arm_arm", "arm_table", "arm_body"):
        assert np.all(getattr(check, kind) >= 0.03), kind
    assert station_beat.plan.pair is not None and station_beat.plan.pair.template_met
    for p in station_beat.plan.plans.values():
        if "feasibility" in p.meta:  # a fit that missed: feasible by the minimum period alone
            assert p.meta["feasibility"]["status"]["amplitude"] == "not needed"
        assert p.max_violation < 1e-6
        assert p.amplitude == pytest.approx(0.165)
    assert station_beat.rate == pytest.approx(2.79, rel=0.01)


def test_two_arm_beat_sessions_alternate_on_one_clock(station, station_beat):
    """While one fist is at the bottom of its strike the other is near the top: the tool
    heights of the two arms, over the technique, are half a cycle apart."""
    heights = {}
    for arm in station:
        s = station_beat.sessions[arm.name]
        z = np.array([(arm.base * frame_pose(arm.robot, q, "fist")).translation[2]
                      for q in s.q])  # fmt: skip
        heights[arm.name] = z
    phases = [station_beat.sessions[a.name].phase for a in station]
    both = (phases[0] == "technique") & (phases[1] == "technique")
    left, right = heights["left"][both], heights["right"][both]
    lo, hi = np.argmin(left), np.argmax(left)
    assert right[lo] > right.min() + 0.12  # the right fist is up while the left strikes
    assert right[hi] < right.min() + 0.05  # and down while the left is up
    assert np.corrcoef(left, right)[0, 1] < -0.8


def test_two_arm_beat_runs_with_the_combined_rate_at_the_plate(station_beat_run, station_beat):
    run = station_beat_run
    assert set(run.logs) == {"left", "right"} and run.idle == ()
    combined = run.combined
    mask, window = window_mask(combined, "beat")
    assert window == "technique" and mask.sum() > 200
    plate = features(combined.plate_force[mask], combined.rate)
    per_arm = station_beat.plan.plans["left"].frequency
    assert plate.frequency == pytest.approx(2 * per_arm, rel=0.03)
    hands = hands_summary(run.logs, combined, "beat")
    for name, hand in hands.items():
        assert hand.rate == pytest.approx(per_arm, rel=0.03), name
        assert 0.05 < hand.contact_fraction < 0.6, name
        assert 30.0 < hand.peak < 180.0, name  # strikes, under the lumbar limit
    # the plate reads both hands: its largest value is each hand's strike, not their sum
    assert np.max(combined.plate_force) < 1.3 * max(h.peak for h in hands.values())
    assert combined.meta["safety_events"] == 0


def test_the_two_arm_beat_replays_each_arm_at_its_base(station, station_beat, station_beat_run,
                                                       tmp_path):  # fmt: skip
    """What reproduce writes for the beat: each arm's log says where its arm stands, the
    replay draws both, and the joints figure takes the arm's own scene."""
    from massage_opt.analysis.plots import plot_joints
    from massage_opt.analysis.replay import replay_run

    for arm in station:
        base = pin.XYZQUATToSE3(np.asarray(station_beat_run.logs[arm.name].meta["base"]))
        assert base.isApprox(arm.base) and station_beat_run.logs[arm.name].meta["arm"] == arm.name
    replay = replay_run(station_beat_run.logs, tmp_path / "beat.html")
    assert replay.arms == ("left", "right") and replay.frames > 25 and replay.peak_force > 30.0
    text = (tmp_path / "beat.html").read_text()
    assert "MeshCat.Viewer" in text and "Simulated beat (left, right)" in text
    left = station.arm("left")
    figure = plot_joints(station_beat.plan.plans["left"], left.robot, left.scene,
                         tmp_path / "joints.png")  # fmt: skip
    assert (tmp_path / "joints.png").stat().st_size > 10_000
    assert "at most" in figure.axes[1].get_title(loc="left")  # each panel names its worst fraction


def test_one_arms_stop_stops_both(station, station_beat):
    """A stiffness step trips the left arm's watchdog (or the pair's total): both arms end
    in their protective stop."""
    left = station_beat.sessions["left"]
    start = float(left.t[left.phase == "technique"][0])
    run = run_station(station_beat, watchdog=True, duration=start + 2.0,
                      faults=[StiffnessStep(at=start + 0.5, factor=8.0)])  # fmt: skip
    for name, log in run.logs.items():
        assert "protective_stop" in set(log.phase.tolist()), name
    events = [e for lg in run.logs.values() for e in lg.events if e.get("kind") == "safety"]
    assert events


def test_one_handed_technique_on_two_arms_parks_the_other(station):
    """A press on the dual station: the right arm (the shenshu side) presses, the left holds
    its rest pose; the pair is still checked at every sample."""
    problem = load_problem("press").with_solver(knots=KNOTS)
    ready = prepare_station(problem, station, cycles=1)
    assert list(ready.plan.plans) == ["right"] and set(ready.plan.parked) == {"left"}
    hold = ready.sessions["left"]
    np.testing.assert_array_equal(hold.q, np.tile(station.arm("left").home, (hold.n_samples, 1)))
    assert ready.sessions["right"].n_samples == hold.n_samples
    assert ready.distances.ok and not ready.plan.alternate
    assert ready.rate == pytest.approx(ready.plan.plans["right"].frequency)
    run = run_station(ready, duration=3.0)
    assert run.idle == ("left",) and list(run.logs) == ["right"]


def test_bilateral_press_moves_both_palms_in_step(station):
    """Both palms on the Jianjing pair (GB21, 13 cm either side of the spine, on the
    shoulders), in step. The mirrored hands' side modules face each other across the
    spine: planned alone they keep 3.0 cm there; the two approach moves (Ruckig, not
    planned against the other arm) can bring them within 1 cm (they did before the rest
    on the body moved the approach's end), and the session check then says so, naming
    the pair."""
    problem = dataclasses.replace(load_problem("press").with_solver(knots=KNOTS),
                                  hands="together", bilateral="jianjing", region="")  # fmt: skip
    sp = plan_station(problem, station, min_distance=0.015)
    plans = sp.plans
    assert set(plans) == {"left", "right"} and not sp.alternate
    assert plans["left"].period == pytest.approx(plans["right"].period)
    assert {p.info.target for p in plans.values()} == {"jianjing", "jianjing_left"}
    # in step: both palms press deepest at the same knots
    depth = {n: p.template.position[:, 2] for n, p in plans.items()}
    assert np.corrcoef(depth["left"], depth["right"])[0, 1] > 0.99
    assert sp.pair is not None and sp.pair.knot_distance >= 0.015
    # the approach moves are checked, not planned against the other arm: the session
    # check either passes (every sample keeps the distance) or names the pair
    try:
        prepared = prepare_station(problem, station, cycles=1, min_distance=0.015)
    except CollisionError as exc:
        assert {p.split("/")[0] for p in exc.pair} == {"left", "right"}
        assert exc.distance < 0.015
    else:
        assert prepared.distances.ok and prepared.distances.minimum == 0.015
        assert float(np.min(prepared.distances.arm_arm)) >= 0.015


def test_a_sphere_pair_left_out_that_comes_too_close_gets_its_constraint(station):
    """The pair OCP constrains a sphere pair only at the knots where the starting paths
    bring it near; a pair left out that the solution brings closer than the least distance
    gets its constraint and the pair is solved again. Here none is near at first (near =
    0): the bilateral press's palms, each arm planned alone, are 2.5 cm apart, and the
    pair must keep 2.1 cm plus the knot margin."""
    problem = dataclasses.replace(load_problem("press").with_solver(knots=KNOTS),
                                  hands="together", bilateral="jianjing", region="")  # fmt: skip
    problems = arm_problems(problem, station)
    a, b = tuple(problems)
    arms = tuple((station.arm(n).robot, station.arm(n).scene, n) for n in (a, b))
    starts = tuple(plan(problems[n], r, sc).solution for r, sc, n in arms)
    least = 0.021
    alone = cover_distances(pair_covers(arms), (starts[0].q, starts[1].q)).min()
    assert alone < least + KNOT_MARGIN  # apart, the arms break the constraint
    pair, solved = couple((problems[a], problems[b]), arms, starts, hold=True, knots=KNOTS,
                          min_distance=least, near=0.0)  # fmt: skip
    assert solved.success and len(pair.pairs) > 0  # solved again, with the pairs that came near
    assert solved.knot_distance >= least + KNOT_MARGIN - 1e-4
    assert float(pair.knot_distances(solved.solutions).min()) == solved.knot_distance


def test_the_pairs_feasibility_is_the_combined_rate(station, monkeypatch):
    """Both arms in one minimum-period OCP (one shared period, 3 cm apart) from each arm's
    own optimum: the station strikes faster than the expert's 2.79 Hz at the full stroke,
    and no faster than twice the slower arm alone. (Each arm from 2 of the 8 cold starts,
    for the suite's time; test_ocp checks the starts across knot counts.)"""
    monkeypatch.setattr(feasibility, "START_YAWS", (0.0, 180.0))
    limits = SafetyLimits.from_scene(station.scene)
    found = station_feasibility(load_problem("beat"), station, knots=20,
                                tool_speed=limits.contact_speed("lumbar"),
                                near_distance=limits.near_distance)  # fmt: skip
    alone = min(a.max_frequency_at_amplitude for a in found.per_arm.values())
    assert set(found.per_arm) == {"left", "right"}
    assert 2.79 < found.max_rate_at_amplitude <= 2 * alone * (1 + 1e-6)
    assert found.max_amplitude_at_rate == pytest.approx(0.165)
    assert found.status == {"frequency": "Solve_Succeeded", "amplitude": "Solve_Succeeded"}
