"""The analytic skin (``World(tissue="surface")``): the region law from the depth of the
hand's own collision geometry under the scene's surface, felt by the hand and the plate;
its faults; and the old patch layer beside it on a press and a push."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from massage_opt.errors import UnknownName
from massage_opt.model.kinematics import solve_ik
from massage_opt.pipeline import run
from massage_opt.sim.world import DEFAULT_TISSUE, TISSUE_MODELS, World

SPOT = (0.40, 0.05)  # [m] shenshu, lumbar: a concave spot, where the palm's sag is largest


def _tool_pose(scene, tool: str, x: float, y: float, depth: float) -> pin.SE3:
    """World pose of ``tool`` at (x, y) [m], ``depth`` [m] into the skin along the inward
    normal, its z along that normal."""
    z = -scene.surface_normal(x, y)
    ax = np.array([1.0, 0.0, 0.0]) - z * z[0]
    ax /= np.linalg.norm(ax)
    return pin.SE3(np.column_stack([ax, np.cross(z, ax), z]),
                   scene.surface_point(x, y) + depth * z)  # fmt: skip


def _place(world: World, tool: str, depth: float, spot=SPOT, q0=None) -> np.ndarray:
    """Put the first arm (reset, no motion) with ``tool`` ``depth`` [m] into the skin at
    ``spot`` (x, y) [m]; its joint configuration."""
    robot, scene = world.robot, world.scene
    target = scene.robot_base.inverse() * _tool_pose(scene, tool, *spot, depth)
    q = solve_ik(robot, target, tool, q0=q0, restarts=4).q
    for j, qi in zip(world.arm_joints, q, strict=True):
        pb.resetJointState(world.body, j, float(qi), 0.0, physicsClientId=world.client)
    return q


@pytest.fixture
def world(robot, scene):
    with World(robot, scene, tissue="surface") as w:
        yield w


@pytest.mark.parametrize("tool", ["palm", "fist", "vibration_head"])
@pytest.mark.parametrize("depth", [0.004, 0.012])
def test_skin_is_the_region_law_at_the_tools_deepest_point(world, scene, tool, depth):
    """The indentation is the deepest point of the tool's own geometry, checked against a
    1 mm grid over it (the probes are a 1 cm grid): the flat palm's 90 x 100 mm face and
    the fist's 90 mm bar (a 20 mm radius along its axis) rest on the lumbar hollow's rim,
    deeper than their frame by the skin's rise under them; the vibration head's sphere
    meets it at its frame. The plate reads the region law at it, and the hand is pushed
    along the skin normal."""
    _place(world, tool, depth)
    world.tissue.step()
    state = world.tissue.step()  # a second read: the hand has not moved, the rate is 0
    pose = world.frame_pose(tool)
    x_axis, y_axis, z_axis = pose.rotation.T
    if tool == "palm":  # the face, at the frame
        u, v = np.meshgrid(np.linspace(-0.045, 0.045, 91), np.linspace(-0.05, 0.05, 101))
        points = pose.translation + u.reshape(-1, 1) * x_axis + v.reshape(-1, 1) * y_axis
        radius = 0.0
    else:  # the rounded tool's axis (a point for the sphere), its radius behind the frame
        radius, half = {"fist": (0.02, 0.045), "vibration_head": (0.015, 0.0)}[tool]
        s = np.linspace(-half, half, 91).reshape(-1, 1)
        points = pose.translation - radius * z_axis + s * x_axis
    gx, gy = scene.surface_gradient(points[:, 0], points[:, 1])
    clearance = (points[:, 2] - scene.surface_height(points[:, 0], points[:, 1])) / np.sqrt(
        1 + gx**2 + gy**2
    )
    expected = float(np.max(radius - clearance))
    if tool != "vibration_head":
        assert expected > depth + 0.003  # the hollow's rise under a flat pad or a long bar
    assert state.depth[0] == pytest.approx(expected, abs=2e-4)
    law = scene.region_at(*SPOT).tissue.force(state.depth[0])
    assert world.tissue.plate_force == pytest.approx(law, rel=1e-9)
    force = np.array(world.tissue.contact_force(world.body))
    assert np.linalg.norm(force) == pytest.approx(law, rel=1e-9)
    normal = scene.surface_normal(*SPOT)
    assert force @ normal / np.linalg.norm(force) > 0.995  # outward, near the spot's normal


def test_the_hand_and_the_wrist_feel_it_steadily(world, scene):
    """Tared 2 cm above the skin, moved 8 mm into the lumbar hollow in 0.4 s under the
    servo and held: the contact settles without chatter and the wrist reads the plate's
    force (body on the hand: +z)."""
    robot = world.robot
    q_up = _place(world, "palm", -0.02)
    world.command(q_up)
    world.tare()
    target = scene.robot_base.inverse() * _tool_pose(scene, "palm", *SPOT, 0.008)
    q_in = solve_ik(robot, target, "palm", q0=q_up).q
    for k in range(1, 51):
        world.command(q_up + k / 50 * (q_in - q_up))
        world.step()
    readings = []
    for _ in range(40):
        res = world.step()
        readings.append((res.plate, res.true_contact, res.wrist.force[2]))
    plate, true, wrist = np.array(readings[-20:]).T
    assert np.all(plate > 10.0)
    assert np.std(true) < 0.01 * np.mean(true)
    assert abs(np.mean(plate) - np.mean(true)) < 0.01 * np.mean(true)
    assert abs(np.mean(wrist) - np.mean(true)) < 0.05 * np.mean(true)


def test_a_palm_across_a_region_boundary_meets_both_laws(world, scene):
    """Slid in 5 mm steps from the lumbar region over its boundary with the softer hip
    (x = 0.54 m), the palm's force over the lumbar law at its indentation goes from 1 to
    the hip's ratio (0.75) gradually: the palm meets each law with the
    share of the probes over its region. (Before, the region under the deepest probe gave
    the whole law, and the push stroke's force stepped by 25 % as it crossed.)"""
    lumbar, hip = scene.region("lumbar"), scene.region("hip")
    assert lumbar.x_range[1] == hip.x_range[0] == 0.54
    ratio, q = [], None
    for x in np.arange(0.46, 0.6201, 0.005):  # the hand (palm and fingers) spans 16 cm
        q = _place(world, "palm", 0.008, (x, 0.05), q)
        for _ in range(_FULL_STEPS):  # a full evaluation at this place, then a steady read
            state = world.tissue.step()
        assert state.force[0] > 10.0
        ratio.append(state.force[0] / lumbar.tissue.force(state.depth[0]))
    ratio = np.array(ratio)
    soft = hip.tissue.stiffness / lumbar.tissue.stiffness
    assert ratio[0] == pytest.approx(1.0, rel=1e-9)
    assert ratio[-1] == pytest.approx(soft, rel=1e-9)
    # the probes are a 1 cm grid: the share moves in steps, up by 1e-3 where the depths
    # under a row shift, but never by more than a fraction of the laws' difference
    assert np.all(np.diff(ratio) < 0.01)
    assert np.max(np.abs(np.diff(ratio))) < 0.2 * (1.0 - soft)


def test_stiffness_shift_and_removal(world, scene):
    _place(world, "palm", 0.01)
    world.tissue.step()
    base = world.tissue.step().force[0]
    world.set_region_stiffness("lumbar", 2.0)
    world.tissue.step()
    assert world.tissue.step().force[0] == pytest.approx(2 * base, rel=1e-9)
    assert world.tissue.region_stiffness_factor("lumbar") == 2.0
    world.set_region_stiffness("lumbar", 1.0)
    world.shift_body([0.0, 0.0, -0.004])  # the patient sinks 4 mm: less indentation
    world.tissue.step()
    assert 0.0 < world.tissue.step().force[0] < 0.8 * base
    world.remove_contact()
    for _ in range(_FULL_STEPS):
        state = world.tissue.step()
    assert state.force[0] == 0.0 and world.tissue.plate_force == 0.0
    with pytest.raises(UnknownName):
        world.set_region_stiffness("nowhere", 2.0)


_FULL_STEPS = 9  # more than one full evaluation of the probes (8 physics steps)


def test_lift_off_and_a_body_rising_into_the_hand_act_at_once(world, scene):
    """Between two full evaluations the contact is tracked: a hand lifted off feels no
    force from the next step on, and a hand clear of the skin, which is looked at only as
    often as it could reach it, feels the body that rises into it at the next step."""
    _place(world, "palm", 0.01)
    world.tissue.step()
    assert world.tissue.step().force[0] > 10.0
    _place(world, "palm", -0.02)  # 2 cm up, within one full evaluation's window
    assert world.tissue.step().force[0] == 0.0
    assert world.tissue.contact_force(world.body) == (0.0, 0.0, 0.0)
    for _ in range(_FULL_STEPS):  # clear of the skin: the hand is looked at less often
        world.tissue.step()
    world.shift_body([0.0, 0.0, 0.03])  # the patient rises 3 cm (into the palm)
    assert world.tissue.step().force[0] > 10.0


def test_unknown_tissue_model_is_named(robot, scene):
    with pytest.raises(UnknownName, match="surface"):
        World(robot, scene, tissue="gel")
    assert TISSUE_MODELS == ("patches", "surface")


# Side by side: each technique's first seconds of contact on both models, at the suite's
# 30 knots. The tolerances hold what was measured with margin (press: the plates differ
# by 0.42 N RMS, tracking 0.36 N on the skin against 0.18 N on the patches; push: 3.2 N,
# 6.3 N against 6.5 N; before the skin's probes met each region's law its force stepped
# at the lumbar/hip boundary: 5.1 N, 7.7 N): the patch layer's caps are up to 1 mm bumpy
# and each patch carries 50 g; the skin is smooth and massless, and its flat palm in the
# lumbar hollow is pushed along the rim's skin normal, a few degrees off the palm's (the
# plate reads the law, the wrist its share along the palm's normal).
SIDE_BY_SIDE = {
    # technique: (simulated time [s], plate RMS difference [N], tracking margin [N])
    "press": (10.0, 0.75, 0.3),
    "push": (7.5, 4.5, 1.0),
}


def test_a_simulation_runs_on_the_skin_unless_told(prepared):
    """The analytic skin is the default tissue model; the patch layer is there on request."""
    assert DEFAULT_TISSUE == "surface"
    assert run(prepared["press"], duration=0.2).meta["tissue"] == "surface"
    assert run(prepared["press"], duration=0.2, tissue="patches").meta["tissue"] == "patches"


@pytest.mark.parametrize("technique", sorted(SIDE_BY_SIDE))
def test_surface_and_patches_agree_on_the_plate(prepared, technique):
    duration, rms_tolerance, margin = SIDE_BY_SIDE[technique]
    logs = {kind: run(prepared[technique], tissue=kind, duration=duration)
            for kind in TISSUE_MODELS}  # fmt: skip
    patches, surface = logs["patches"], logs["surface"]
    assert surface.meta["tissue"] == "surface" and patches.meta["tissue"] == "patches"
    phase = patches.mask("technique")
    assert phase.sum() > 400  # the comparison covers seconds of the technique
    assert np.array_equal(phase, surface.mask("technique"))
    diff = surface.plate_force[phase] - patches.plate_force[phase]
    assert np.sqrt(np.mean(diff**2)) < rms_tolerance
    for channel in ("plate_force", "wrist_force"):
        track = {k: np.sqrt(np.mean((getattr(lg, channel) - lg.f_d)[phase] ** 2))
                 for k, lg in logs.items()}  # fmt: skip
        assert track["surface"] <= track["patches"] + margin, (channel, track)
