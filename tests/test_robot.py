"""The robot model: URDF files, the combined arm + sensor + hand, load_robot()."""

from __future__ import annotations

import ctypes
import json
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from massage_opt.errors import FileFormatError, InvalidInput, MassageOptError, UnknownName
from massage_opt.model.assembly import (
    HAND_URDF,
    ZU7_MASSAGE_URDF,
    ZU7_URDF,
    mount_hand,
    zu7_massage_text,
)
from massage_opt.model.kinematics import frame_pose
from massage_opt.model.robot import (
    DEFAULT_ACCELERATION,
    DEFAULT_JERK,
    HOME_PALM_POSITION,
    KNOWN_ARMS,
    load_robot,
)

# docs/facts.md#zu7-arm (manufacturer's ROS description): joint, parent, child, xyz, rpy, limits
ZU7_TABLE = [
    ("joint_1", "Link_0", "Link_1", (0, 0, 0.12015), (0, 0, 0), -6.28, 6.28),
    ("joint_2", "Link_1", "Link_2", (0, 0, 0), (1.5708, 0, 0), -1.48, 4.62),
    ("joint_3", "Link_2", "Link_3", (0.36, 0, 0), (0, 0, 0), -3.05, 3.05),
    ("joint_4", "Link_3", "Link_4", (0.30353, 0, -0.11501), (0, 0, 0), -1.48, 4.62),
    ("joint_5", "Link_4", "Link_5", (0, -0.1135, 0), (1.5708, 0, 0), -6.28, 6.28),
    ("joint_6", "Link_5", "Link_6", (0, 0.107, 0), (-1.5708, 0, 0), -6.28, 6.28),
]


@pytest.fixture(scope="module")
def zu7():
    return load_robot()


@pytest.fixture(scope="module", params=["ur5", "panda"])
def other(request, tmp_path_factory):
    return load_robot(request.param, cache_dir=tmp_path_factory.mktemp("cache"))


def test_zu7_urdf_joints_match_the_manufacturer_table():
    root = ET.parse(ZU7_URDF).getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}
    assert sorted(joints) == [row[0] for row in ZU7_TABLE]
    for name, parent, child, xyz, rpy, lower, upper in ZU7_TABLE:
        j = joints[name]
        assert j.get("type") == "revolute"
        assert j.find("parent").get("link") == parent
        assert j.find("child").get("link") == child
        np.testing.assert_allclose([float(v) for v in j.find("origin").get("xyz").split()], xyz)
        np.testing.assert_allclose([float(v) for v in j.find("origin").get("rpy").split()], rpy)
        assert j.find("axis").get("xyz").split() == ["0", "0", "1"]
        limit = j.find("limit")
        assert (float(limit.get("lower")), float(limit.get("upper"))) == (lower, upper)
        assert float(limit.get("velocity")) == 3.14


def test_zu7_model_placements_are_the_table(zu7):
    for i, (name, _, _, xyz, rpy, _, _) in enumerate(ZU7_TABLE, start=1):
        assert zu7.model.names[i] == name
        placement = zu7.model.jointPlacements[i]
        np.testing.assert_allclose(placement.translation, xyz, atol=1e-12)
        np.testing.assert_allclose(placement.rotation, pin.rpy.rpyToMatrix(*rpy), atol=1e-12)
        assert zu7.model.joints[i].shortname() == "JointModelRZ"


def test_zu7_arm_mass_is_about_the_datasheet_22_kg():
    arm = pin.buildModelFromUrdf(str(ZU7_URDF))
    masses = [inertia.mass for inertia in arm.inertias]
    assert 20.0 <= sum(masses) <= 24.0
    for inertia in arm.inertias[1:]:  # physically valid inertias (positive definite)
        assert inertia.mass > 0
        assert np.all(np.linalg.eigvalsh(inertia.inertia) > 0)


def test_hand_has_sensor_tool_frames_and_driven_joints():
    hand = pin.buildModelFromUrdf(str(HAND_URDF))
    names = {f.name for f in hand.frames}
    assert {"ft_sensor", "palm", "fist", "thumb", "vibration_head", "knead"} <= names
    assert set(hand.names[1:]) == {"kneading_joint", "vibration_joint"}
    vib = hand.joints[hand.getJointId("vibration_joint")]
    assert vib.shortname().startswith("JointModelP")
    assert hand.lowerPositionLimit[vib.idx_q] == pytest.approx(-0.002)
    assert hand.upperPositionLimit[vib.idx_q] == pytest.approx(0.002)
    root = ET.parse(HAND_URDF).getroot()
    sensor = next(link for link in root.findall("link") if link.get("name") == "ft300")
    assert float(sensor.find("inertial/mass").get("value")) == pytest.approx(0.3)
    data = hand.createData()
    pin.framesForwardKinematics(hand, data, pin.neutral(hand))
    sensor_face = data.oMf[hand.getFrameId("ft_sensor")].translation
    np.testing.assert_allclose(sensor_face, [0, 0, 0.0375], atol=1e-12)


def test_committed_combined_urdf_is_what_the_generator_makes():
    assert ZU7_MASSAGE_URDF.read_text(encoding="utf-8") == zu7_massage_text()


def test_load_robot_zu7(zu7):
    assert zu7.name == "zu7" and zu7.nq == 6 and zu7.model.nv == 6
    assert zu7.joint_names == tuple(f"joint_{i}" for i in range(1, 7))
    assert set(zu7.hand_joint_names) == {"vibration_joint", "kneading_joint"}
    assert zu7.full_model.nq == 8
    assert zu7.urdf_path == ZU7_MASSAGE_URDF
    for frame in (*zu7.tool_frames, zu7.sensor_frame, zu7.flange_frame):
        assert zu7.model.existFrame(frame)
    assert {"palm", "fist", "thumb", "vibration_head"} <= set(zu7.tool_frames)
    np.testing.assert_array_equal(zu7.limits.lower, [row[5] for row in ZU7_TABLE])
    np.testing.assert_array_equal(zu7.limits.upper, [row[6] for row in ZU7_TABLE])
    np.testing.assert_array_equal(zu7.limits.velocity, 3.14)
    np.testing.assert_array_equal(zu7.limits.acceleration, DEFAULT_ACCELERATION)
    np.testing.assert_array_equal(zu7.limits.jerk, DEFAULT_JERK)


def test_home_configuration_points_the_palm_down(zu7):
    q = zu7.q_home
    assert np.all(q > zu7.limits.lower) and np.all(q < zu7.limits.upper)
    palm = frame_pose(zu7, q, "palm")
    np.testing.assert_allclose(palm.translation, HOME_PALM_POSITION, atol=1e-6)
    np.testing.assert_allclose(palm.rotation[:, 2], [0, 0, -1], atol=1e-6)
    # the other tools point downwards too (45 deg off the palm normal) and lie above the palm
    for frame in ("fist", "thumb", "vibration_head"):
        pose = frame_pose(zu7, q, frame)
        assert pose.rotation[2, 2] == pytest.approx(-np.sqrt(0.5), abs=1e-6)
        assert pose.translation[2] > palm.translation[2] + 0.005
    # the sensor sits 37.5 mm above the flange face, along the tool axis
    flange = frame_pose(zu7, q, "flange")
    sensor = frame_pose(zu7, q, "ft_sensor")
    np.testing.assert_allclose(flange.actInv(sensor).translation, [0, 0, 0.0375], atol=1e-12)
    # away from singularities
    jac = pin.computeFrameJacobian(
        zu7.model, zu7.data, q, zu7.model.getFrameId("palm"), pin.LOCAL_WORLD_ALIGNED
    )
    assert np.linalg.cond(jac) < 30


def test_limits_can_be_overridden():
    robot = load_robot(velocity=1.0, acceleration=[1, 2, 3, 4, 5, 6], jerk=50.0)
    np.testing.assert_array_equal(robot.limits.velocity, 1.0)
    np.testing.assert_array_equal(robot.limits.acceleration, [1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(robot.limits.jerk, 50.0)
    for bad in ({"velocity": -1.0}, {"jerk": float("nan")}, {"acceleration": [1.0, 2.0]}):
        with pytest.raises(InvalidInput):
            load_robot(**bad)


def test_unknown_arm_lists_the_known_ones():
    with pytest.raises(UnknownName) as info:
        load_robot("kuka")
    assert isinstance(info.value, MassageOptError)
    for arm in KNOWN_ARMS:
        assert arm in str(info.value)


def test_full_configuration(zu7):
    q = zu7.full_configuration(zu7.q_home, {"vibration_joint": 0.001})
    assert q.shape == (zu7.full_model.nq,)
    data = zu7.full_model.createData()
    pin.framesForwardKinematics(zu7.full_model, data, q)
    head = data.oMf[zu7.full_model.getFrameId("vibration_head")]
    rest = frame_pose(zu7, zu7.q_home, "vibration_head")
    np.testing.assert_allclose(head.translation - rest.translation, 0.001 * rest.rotation[:, 2])
    with pytest.raises(UnknownName):
        zu7.full_configuration(zu7.q_home, {"gripper": 0.0})


def test_other_arms_carry_the_same_hand(other):
    assert other.nq == (7 if other.name == "panda" else 6)
    assert other.full_model.nq == other.nq + 2
    assert not any("finger" in name for name in other.full_model.names)
    assert other.urdf_path.is_file() and "package://" not in other.urdf_path.read_text()
    palm = frame_pose(other, other.q_home, "palm")
    np.testing.assert_allclose(palm.translation, HOME_PALM_POSITION, atol=1e-6)
    np.testing.assert_allclose(palm.rotation[:, 2], [0, 0, -1], atol=1e-6)
    flange = frame_pose(other, other.q_home, "flange")
    np.testing.assert_allclose(flange.actInv(palm).translation, [0, 0, 0.1225], atol=1e-9)


def test_mount_hand_rejects_unknown_links():
    with pytest.raises(UnknownName):
        mount_hand(ZU7_URDF, "Link_9")
    with pytest.raises(UnknownName):
        mount_hand(ZU7_URDF, "Link_6", drop_links=("gripper",))


def test_pybullet_loads_the_combined_urdfs_cleanly(zu7, other, capfd):
    import pybullet as p

    for robot in (zu7, other):
        capfd.readouterr()
        pin.buildModelFromUrdf(str(robot.urdf_path))
        client = p.connect(p.DIRECT)
        try:
            body = p.loadURDF(str(robot.urdf_path), useFixedBase=True, physicsClientId=client)
            ctypes.CDLL(None).fflush(None)  # PyBullet's C stdout is block-buffered
            out = capfd.readouterr()
            text = (out.out + out.err).lower()
            assert "warning" not in text and "error" not in text and "fail" not in text, text
            infos = [p.getJointInfo(body, j, client) for j in range(p.getNumJoints(body, client))]
            movable = [i[1].decode() for i in infos if i[2] != p.JOINT_FIXED]
            assert movable[: robot.nq] == list(robot.joint_names)
            assert set(movable[robot.nq :]) == set(robot.hand_joint_names)
            links = {i[12].decode() for i in infos}
            assert {*robot.tool_frames, robot.sensor_frame, robot.flange_frame} <= links
            # the same masses as the URDF; PyBullet reports 0 kg for the fixed base link
            masses = sum(p.getDynamicsInfo(body, j, client)[0] for j in range(len(infos)))
            assert masses == pytest.approx(_urdf_mass(robot.urdf_path, skip_root=True), rel=1e-9)
        finally:
            p.disconnect(client)


def _urdf_mass(path, skip_root: bool = False) -> float:
    root = ET.parse(path).getroot()
    children = {j.find("child").get("link") for j in root.findall("joint")}
    total = 0.0
    for link in root.findall("link"):
        mass = link.find("inertial/mass")
        if mass is not None and not (skip_root and link.get("name") not in children):
            total += float(mass.get("value"))
    return total


def test_pybullet_loads_the_hand_alone(capfd):
    import pybullet as p

    capfd.readouterr()
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(HAND_URDF), useFixedBase=True, physicsClientId=client)
        ctypes.CDLL(None).fflush(None)
        out = capfd.readouterr()
        assert "warning" not in (out.out + out.err).lower()
        assert p.getNumJoints(body, client) > 10
    finally:
        p.disconnect(client)


def test_mount_hand_rewrites_meshes(tmp_path):
    pkg = tmp_path / "pkgs" / "arm_description" / "meshes"
    pkg.mkdir(parents=True)
    (pkg / "link.stl").write_text("solid x\nendsolid x\n")
    (pkg / "link.ply").write_text("ply\n")
    arm = tmp_path / "arm.urdf"
    arm.write_text(
        """<robot name="arm">
  <link name="base"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1"
    iyz="0" izz="1"/></inertial>
    <visual><geometry><mesh filename="package://arm_description/meshes/link.ply"/></geometry>
    </visual>
    <collision><geometry><mesh filename="package://arm_description/meshes/link.stl"/>
    </geometry></collision>
  </link>
</robot>"""
    )
    text = mount_hand(arm, "base", package_dirs=[tmp_path / "pkgs"])
    root = ET.fromstring(text)
    base = next(link for link in root.findall("link") if link.get("name") == "base")
    stl = str((pkg / "link.stl").resolve())
    assert base.find("visual/geometry/mesh").get("filename") == stl  # .ply: unreadable
    assert base.find("collision/geometry/mesh").get("filename") == stl
    assert "package://" not in text
    joint = next(j for j in root.findall("joint") if j.get("name") == "base_to_flange")
    assert joint.find("parent").get("link") == "base"
    kept = mount_hand(arm, "base", package_dirs=[tmp_path / "pkgs"], for_pybullet=False)
    assert "link.ply" in kept
    with pytest.raises(FileFormatError):
        mount_hand(arm, "base", package_dirs=[tmp_path])  # mesh not found
    with pytest.raises(FileFormatError):
        mount_hand(tmp_path / "missing.urdf", "base")


def test_cli_info_prints_the_model_and_the_twin_check(capsys):
    from massage_opt.cli import main

    assert main(["info"]) == 0
    out = capsys.readouterr().out
    for word in ("joint_6", "palm", "vibration_head", "ft_sensor", "IK"):
        assert word in out
    assert "twin" not in out  # the CasADi check only when asked for
    assert main(["info", "--twin", "--samples", "20"]) == 0
    out = capsys.readouterr().out
    assert "CasADi twin vs Pinocchio on 20 random configurations" in out
    assert main(["info", "--arm", "kuka"]) == 2
    assert "known: panda, ur5, zu7" in capsys.readouterr().err
    # -v and --json after the command, as on every command: stdout is the JSON alone
    assert main(["info", "-v", "--json"]) == 0
    captured = capsys.readouterr()
    info = json.loads(captured.out)
    assert [j["name"] for j in info["joints"]] == [f"joint_{i}" for i in range(1, 7)]
    assert info["units"]["velocity"] == "rad/s" and info["twin"] is None
    assert "palm" in info["frames_at_home"] and "IK of the palm" in captured.err


@pytest.mark.parametrize(
    "body, problem",
    [
        ('<link name="a"/><link/>', "no name"),
        (
            '<link name="a"/><link name="b"/><joint name="j" type="fixed"><parent link="a"/>'
            "</joint>",
            "no <child",
        ),
        ('<link name="a"><inertial><mass value="heavy"/></inertial></link>', "numeric"),
    ],
)
def test_malformed_arm_urdf_is_a_file_format_error(tmp_path, body, problem):
    from massage_opt.errors import FileFormatError
    from massage_opt.model.assembly import mount_hand

    bad = tmp_path / "arm.urdf"
    bad.write_text(f'<robot name="arm">{body}</robot>')
    with pytest.raises(FileFormatError, match=problem):
        mount_hand(bad, "a")
