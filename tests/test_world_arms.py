"""The PyBullet world with two arms on one mannequin (a dual-arm station): each arm follows
its own command, has its own wrist sensor and vibration module, and the force plate reads
the sum of both hands' forces. The single-arm API stays the first arm's."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from massage_opt.errors import InvalidInput, UnknownName
from massage_opt.model.body import default_scene
from massage_opt.model.kinematics import solve_ik
from massage_opt.model.robot import load_robot
from massage_opt.sim.world import ArmHandle, ArmStep, World

# One arm on each side of the table, facing each other across it (0.35 m above the top).
LEFT_BASE = pin.SE3(pin.utils.rpyToMatrix(0, 0, math.pi / 2), np.array([0.38, -0.55, 1.05]))
RIGHT_BASE = pin.SE3(pin.utils.rpyToMatrix(0, 0, -math.pi / 2), np.array([0.38, 0.55, 1.05]))
# Where each palm presses (world x, y) [m]: the upper back left of the spine, the lumbar
# region right of it, far enough apart for the hands not to meet.
LEFT_SPOT = (0.25, -0.06)
RIGHT_SPOT = (0.50, 0.06)
BOUNDS = ((0.15, 0.60), (-0.16, 0.16))  # [m] tissue under both spots
PATCH = 0.04  # [m] coarse: fast, and the palm covers a few patches
LIFT = 0.05  # [m] palm above the skin, out of contact
DEPTH = 0.01  # [m] palm below the skin at rest when pressing
RAMP = 50  # control periods to press in (0.4 s: no impact)
HOLD = 40  # control periods held before reading


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def scene(robot):
    return dataclasses.replace(default_scene(robot), robot_base=LEFT_BASE)


def _palm_pose(scene, x: float, y: float, depth: float) -> pin.SE3:
    """World pose of the palm at (x, y) [m], ``depth`` [m] into the skin along the inward
    normal, tool z along that normal (pointing down into the body)."""
    z = -scene.surface_normal(x, y)
    ax = np.array([1.0, 0.0, 0.0])
    ax -= z * (z @ ax)
    ax /= np.linalg.norm(ax)
    return pin.SE3(
        np.column_stack([ax, np.cross(z, ax), z]), scene.surface_point(x, y) + depth * z
    )


@pytest.fixture(scope="module")
def configs(robot, scene):
    """Joint configurations [rad]: (left up, left pressing, right up, right pressing)."""

    def ik(base, spot, depth, q0=None):
        target = base.inverse() * _palm_pose(scene, *spot, depth)
        return solve_ik(robot, target, "palm", q0=q0, restarts=4).q

    left_up = ik(LEFT_BASE, LEFT_SPOT, -LIFT)
    right_up = ik(RIGHT_BASE, RIGHT_SPOT, -LIFT)
    # start the pressing IK from the lifted pose: the same branch, a short straight move
    return (
        left_up,
        ik(LEFT_BASE, LEFT_SPOT, DEPTH, left_up),
        right_up,
        ik(RIGHT_BASE, RIGHT_SPOT, DEPTH, right_up),
    )


@pytest.fixture
def station(robot, scene, configs):
    """A tared two-arm world, both palms above the skin."""
    left_up, _, right_up, _ = configs
    world = World(
        robot,
        scene,
        tissue_bounds=BOUNDS,
        patch_size=PATCH,
        q0=left_up,
        seed=3,
        more_arms=[("right", robot, RIGHT_BASE, right_up)],
        first_arm_name="left",
    )
    world.arm("left").command(left_up)
    world.arm("right").command(right_up)
    world.tare()
    yield world
    world.close()


def _ramp(world: World, moves: dict[str, tuple[np.ndarray, np.ndarray]], periods: int = RAMP):
    """Move the named arms from their first to their second configuration in ``periods``
    control periods, then hold for :data:`HOLD` periods; the last StepResult."""
    for k in range(1, periods + 1):
        s = k / periods
        for name, (q_a, q_b) in moves.items():
            world.arm(name).command((1 - s) * q_a + s * q_b)
        world.step()
    for _ in range(HOLD):
        res = world.step()
    return res


def _close(a: float, b: float) -> bool:
    """Within 3 N or 10 %."""
    return abs(a - b) <= max(3.0, 0.1 * max(abs(a), abs(b)))


def test_single_arm_world_is_the_first_arm(robot):
    with World(robot, default_scene(robot)) as world:
        (arm,) = world.arms
        assert isinstance(arm, ArmHandle) and arm.name == "arm" and world.arm("arm") is arm
        assert world.body == arm.body and world.arm_joints == arm.arm_joints
        assert world.hand_joints == arm.hand_joints and world.payload_mass == arm.payload_mass
        assert world.wrist is arm.wrist and world.robot is robot
        world.command(robot.q_home)
        res = world.step()
        (step,) = res.arms
        assert isinstance(step, ArmStep) and step.name == "arm"
        assert np.array_equal(step.q, res.q) and step.wrist is res.wrist
        assert np.allclose(
            world.frame_pose("palm").homogeneous, arm.frame_pose("palm").homogeneous
        )


def test_the_tare_zeroes_the_wrist_to_within_its_noise(robot):
    """Out of contact and at rest after :meth:`World.tare`, 2 s of wrist readings average
    to within 0.04 N of zero on every axis, for 8 noise seeds: the bias is the mean of
    TARE_AVERAGE (0.5 s, 50 samples of 0.1 N noise: 0.014 N per axis; measured at most
    0.028 N). Over 0.1 s (0.032 N per axis) 4 of the 8 seeds leave an axis 0.044-0.052 N
    off, and a press then pressed that much less than it read."""
    worst = []
    for seed in range(1, 9):
        with World(robot, default_scene(robot), seed=seed) as world:
            world.command(robot.q_home)
            world.tare()
            periods = int(round(2.0 / world.control_period))
            readings = [world.step().wrist.force for _ in range(periods)]
        worst.append(np.abs(np.mean(readings, axis=0)).max())
    assert max(worst) < 0.04, worst


def test_arm_entries_are_checked(robot, scene):
    with pytest.raises(InvalidInput):  # two arms of one name
        World(robot, scene, more_arms=[("arm", robot, RIGHT_BASE, None)])
    with pytest.raises(InvalidInput):  # a base that is not a pose
        World(robot, scene, more_arms=[("right", robot, np.eye(4), None)])
    with pytest.raises(InvalidInput):  # not a (name, robot, base, q0) entry
        World(robot, scene, more_arms=[("right", robot)])
    with pytest.raises(InvalidInput):  # a q0 of the wrong size
        World(robot, scene, more_arms=[("right", robot, RIGHT_BASE, np.zeros(3))])


def test_each_arm_has_its_own_handle(station, configs):
    left_up, _, right_up, _ = configs
    left, right = station.arms
    assert station.arm("right") is right and station.arm("left") is left
    with pytest.raises(UnknownName):
        station.arm("middle")
    assert right.body != left.body and right.wrist is not left.wrist
    assert station.wrist is left.wrist  # the single-arm API is the first arm's
    assert right.wrist.calibrated and left.wrist.calibrated  # tare() tared both
    res = station.step()
    assert [a.name for a in res.arms] == ["left", "right"]
    assert np.array_equal(res.q, res.arms[0].q)
    # each arm's forward kinematics starts from its own base
    for arm, q in ((left, left_up), (right, right_up)):
        assert np.max(np.abs(arm.joint_state()[0] - q)) < 1e-3
        model, data = arm.robot.model, arm.robot.model.createData()
        pin.framesForwardKinematics(model, data, q)
        expected = arm.base * data.oMf[model.getFrameId("palm")]
        assert np.allclose(arm.frame_pose("palm", q).homogeneous, expected.homogeneous)
    assert not np.allclose(
        left.frame_pose("palm").translation, right.frame_pose("palm").translation
    )


def test_commanding_one_arm_does_not_move_the_other(station, configs):
    left_up, _, right_up, _ = configs
    right_to = right_up + np.array([0.15, -0.05, 0.05, 0.0, 0.0, 0.1])
    res = _ramp(station, {"right": (right_up, right_to)})
    left, right = res.arms
    assert np.max(np.abs(right.q - right_to)) < 1e-3  # the commanded arm got there
    assert np.max(np.abs(left.q - left_up)) < 1e-4  # the other held still
    assert np.max(np.abs(left.dq)) < 1e-3


def test_one_hand_pressing_shows_on_that_arm_and_the_plate(station, configs):
    left_up, left_in, right_up, _ = configs
    res = _ramp(station, {"left": (left_up, left_in)})
    left, right = res.arms
    assert np.max(np.abs(left.q - left_in)) < 1e-3 and np.max(np.abs(right.q - right_up)) < 1e-3
    assert left.contact > 10.0 and right.contact == 0.0
    assert _close(res.plate, left.contact), (res.plate, left.contact)
    # the pressing arm's wrist reads the push (body on the hand: +z), the other arm's nothing
    assert _close(left.wrist.force[2], left.contact)
    assert np.linalg.norm(right.wrist.force) < 1.0
    assert np.allclose(station.arm("left").contact_force(), station.contact_force())


def test_both_hands_pressing_add_up_on_the_plate(station, configs):
    left_up, left_in, right_up, right_in = configs
    res = _ramp(station, {"left": (left_up, left_in), "right": (right_up, right_in)})
    left, right = res.arms
    assert left.contact > 5.0 and right.contact > 5.0
    assert _close(res.plate, left.contact + right.contact), (
        res.plate,
        left.contact,
        right.contact,
    )
    assert _close(res.true_contact, left.contact + right.contact)
    for arm in (left, right):
        assert _close(arm.wrist.force[2], arm.contact)


def test_two_hands_each_feel_their_own_tissue_law(robot, scene, configs):
    left_up, left_in, right_up, right_in = configs
    alone = {}
    for name, moves in (
        ("left", {"left": (left_up, left_in)}),
        ("right", {"right": (right_up, right_in)}),
        ("both", {"left": (left_up, left_in), "right": (right_up, right_in)}),
    ):
        with World(
            robot, scene, tissue_bounds=BOUNDS, patch_size=PATCH, q0=left_up,
            more_arms=[("right", robot, RIGHT_BASE, right_up)], first_arm_name="left",
        ) as world:  # fmt: skip
            alone[name] = [a.contact for a in _ramp(world, moves).arms]
    both = alone["both"]
    assert _close(both[0], alone["left"][0]) and _close(both[1], alone["right"][1]), alone


def test_each_arm_vibrates_on_its_own(station, robot, configs):
    p = station._p
    left, right = station.arms
    right.vibrate(True, frequency=10.0, amplitude=0.0015)
    assert right.vibrating and not left.vibrating and not station.vibrating
    travel = {"left": [], "right": []}
    for _ in range(20):  # 0.16 s: more than a vibration period
        station.step()
        for arm in (left, right):
            j = arm.hand_joints["vibration_joint"]
            travel[arm.name].append(
                p.getJointState(arm.body, j, physicsClientId=station.client)[0]
            )
    assert np.ptp(travel["right"]) > 0.002  # about twice the amplitude
    assert np.ptp(travel["left"]) < 1e-4


def test_runs_are_reproducible(robot, scene, configs):
    left_up, left_in, right_up, _ = configs

    def run():
        with World(
            robot, scene, tissue_bounds=BOUNDS, patch_size=PATCH, q0=left_up, seed=5,
            more_arms=[("right", robot, RIGHT_BASE, right_up)],
        ) as world:  # fmt: skip
            world.command(left_up)
            world.tare()
            res = _ramp(world, {"arm": (left_up, left_in)}, periods=20)
            return [a.wrist.force.copy() for a in res.arms], res.plate

    (first, plate_a), (second, plate_b) = run(), run()
    assert plate_a == plate_b
    assert all(np.array_equal(a, b) for a, b in zip(first, second, strict=True))
    # the idle arm's sensor reads its own noise (0.1 N per axis), nothing of the press
    assert 0.0 < np.linalg.norm(first[1]) < 1.0
