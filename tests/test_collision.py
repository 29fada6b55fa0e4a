"""Collision distances of a station (arms, table, body) and the arms' sphere covers."""

from __future__ import annotations

import json
import math

import coal
import numpy as np
import pinocchio as pin
import pytest

from massage_opt.errors import CollisionError, InvalidInput
from massage_opt.model.body import default_scene
from massage_opt.model.collision import (
    HAND_LINK_PREFIXES,
    MIN_DISTANCE,
    StationGeometry,
    _body_mesh,
    _tiles,
    hand_links,
)
from massage_opt.model.kinematics import solve_ik
from massage_opt.model.robot import load_robot
from massage_opt.model.spheres import SphereCover

LEFT = pin.SE3(pin.utils.rpyToMatrix(0, 0, math.pi / 2), np.array([0.38, -0.55, 1.05]))
RIGHT = pin.SE3(pin.utils.rpyToMatrix(0, 0, -math.pi / 2), np.array([0.38, 0.55, 1.05]))
# the same bases 0.5 m further apart: at home the two palms are 0.6 m apart
FAR_LEFT = pin.SE3(LEFT.rotation, np.array([0.38, -0.80, 1.05]))
FAR_RIGHT = pin.SE3(RIGHT.rotation, np.array([0.38, 0.80, 1.05]))


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def scene():
    return default_scene()


@pytest.fixture(scope="module")
def station(robot, scene):
    return StationGeometry([("left", robot, FAR_LEFT), ("right", robot, FAR_RIGHT)], scene)


def _world_geometry(robot, base, q):
    """(link name, shape, world transform) of every collision primitive, built independently."""
    geom = pin.buildGeomFromUrdf(robot.model, str(robot.urdf_path), pin.GeometryType.COLLISION)
    data, gdata = robot.model.createData(), geom.createData()
    pin.updateGeometryPlacements(robot.model, data, geom, gdata, q)
    return [
        (robot.model.frames[o.parentFrame].name, o.geometry, base * gdata.oMg[i])
        for i, o in enumerate(geom.geometryObjects)
    ]


def _distance(a, ta, b, tb) -> float:
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    pose_a = coal.Transform3s(ta.rotation, ta.translation)
    pose_b = coal.Transform3s(tb.rotation, tb.translation)
    return coal.distance(a, pose_a, b, pose_b, req, res)


def _cover_distance(a: SphereCover, qa, b: SphereCover, qb) -> float:
    ca, cb = a.centers(qa), b.centers(qb)
    gaps = np.linalg.norm(ca[:, None] - cb[None], axis=-1) - a.radii[:, None] - b.radii[None]
    return float(gaps.min())


def test_hand_links_are_the_tool_side(robot):
    links = hand_links(robot)
    assert links == frozenset(HAND_LINK_PREFIXES)
    assert {"flange", "ft300", "palm_module", "kneading_thumb", "vibration_head_link"} <= links
    assert not links & {f"Link_{i}" for i in range(7)}


def test_far_arms_match_brute_force(robot, scene, station):
    q_right = robot.q_home + np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
    d = station.distances([robot.q_home, q_right])
    left = _world_geometry(robot, FAR_LEFT, robot.q_home)
    right = _world_geometry(robot, FAR_RIGHT, q_right)
    brute = min(
        (_distance(ga, ta, gb, tb), f"left/{la}", f"right/{lb}")
        for la, ga, ta in left
        for lb, gb, tb in right
    )
    assert d.arm_arm > 0
    assert d.arm_arm == pytest.approx(brute[0], abs=1e-6)
    assert d.pairs["arm_arm"] == brute[1:]
    assert d.arm_table > MIN_DISTANCE and d.arm_body > MIN_DISTANCE
    assert d.pairs["arm_table"][1] == "table" and d.pairs["arm_body"][1] == "body"
    assert d.minimum == min(d.arm_arm, d.arm_table, d.arm_body)
    # the hand presses the body, so it is not in the arm-body pairs
    assert not d.pairs["arm_body"][0].split("/")[1].startswith(HAND_LINK_PREFIXES)


def test_body_distance_matches_brute_force(robot, scene, station):
    """The nearest-first search over the body mesh finds the same least distance as all
    pairs, with the arms far from the body and with one pressing it (its links a few cm
    above the skin); the palm pressing the skin (a hand link) does not count."""
    body = _body_mesh(scene.skin_grid(0.02), scene.table_height)
    tool = hand_links(robot)
    rng = np.random.default_rng(1)
    press = pin.SE3(np.diag([1.0, -1.0, -1.0]), scene.target("shenshu").position - [0, 0, 0.01])
    low = solve_ik(robot, scene.robot_base.inverse() * press, "palm").q
    near = StationGeometry([("arm", robot, scene.robot_base)], scene)
    cases = [(station, [(q, FAR_LEFT), (robot.q_home, FAR_RIGHT)])
             for q in robot.q_home + rng.uniform(-0.4, 0.4, (5, 6))]  # fmt: skip
    cases += [(near, [(q, scene.robot_base)]) for q in low + rng.uniform(-0.1, 0.1, (5, 6))]
    for geometry, arms in cases:
        d = geometry.distances([q for q, _ in arms])
        brute = min(
            _distance(g, t, body, pin.SE3.Identity())
            for qq, base in arms
            for link, g, t in _world_geometry(robot, base, qq)
            if link not in tool
        )
        assert d.arm_body == pytest.approx(brute, abs=1e-6)


def test_a_checked_path_carries_its_bounds_and_finds_every_samples_distance(robot, scene):
    """``check`` carries each primitive's bound from one configuration to the next, less
    how far it moved: along a smooth path near the body, with jumps in it, every
    sample's least body distance is the one measured afresh (to coal's tolerance), with
    far fewer exact distances."""
    geometry = StationGeometry([("arm", robot, scene.robot_base)], scene)
    press = pin.SE3(np.diag([1.0, -1.0, -1.0]), scene.target("shenshu").position - [0, 0, 0.01])
    low = solve_ik(robot, scene.robot_base.inverse() * press, "palm").q
    s = np.linspace(0.0, 1.0, 120)[:, None]
    path = low + 0.15 * np.sin(2 * np.pi * s * np.arange(1, 7)) * np.array([1, -1, 1, -1, 1, -1])
    path[60:75] += 0.3  # a jump there and back: the bound must follow it
    checked = geometry.check([path]).arm_body
    afresh = np.array([geometry.distances([q]).arm_body for q in path])
    np.testing.assert_allclose(checked, afresh, atol=1e-9)
    assert checked.min() < 0.2  # the path comes near the body


def test_the_body_tiles_hold_every_triangle_of_its_mesh(scene):
    """The search's lower bound is the distance to the union of the tiles: each triangle
    of the body's mesh (skin, walls, bottom) lies in one tile box, so the bound is never
    above the true distance."""
    grid = scene.skin_grid(0.02)
    mesh = _body_mesh(grid, scene.table_height)
    lo, hi = _tiles(grid, scene.table_height)
    vertices = mesh.vertices()
    triangles = [[mesh.tri_indices(k)[c] for c in range(3)] for k in range(mesh.num_tris)]
    corners = vertices[np.array(triangles)]  # (T, 3, 3)
    inside = np.all((corners[:, None] >= lo[None, :, None] - 1e-12)
                    & (corners[:, None] <= hi[None, :, None] + 1e-12), axis=(2, 3))  # fmt: skip
    assert inside.any(axis=1).all()
    assert len(lo) > 20  # a tiling, not the body's one box


def test_one_arm_has_no_arm_arm_distance(robot, scene):
    st = StationGeometry([("left", robot, LEFT)], scene)
    d = st.distances([robot.q_home])
    assert d.arm_arm == math.inf and "arm_arm" not in d.pairs
    check = st.check([np.tile(robot.q_home, (3, 1))])
    assert check.ok and check.as_dict()["arm_arm"] is None
    json.dumps(check.as_dict())


def test_close_bases_collide(robot, scene):
    # both bases near y = 0 at the same x, 0.1 m apart, arms folded towards each other
    a = pin.SE3(np.eye(3), np.array([0.38, -0.05, 1.05]))
    b = pin.SE3(np.eye(3), np.array([0.38, 0.05, 1.05]))
    st = StationGeometry([("left", robot, a), ("right", robot, b)], scene)
    d = st.distances([robot.q_home, robot.q_home])
    assert d.arm_arm < MIN_DISTANCE
    traj = [np.tile(robot.q_home, (4, 1))] * 2
    check = st.check(traj, t=np.arange(4) * 0.1)
    assert not check.ok
    assert check.arm_arm.shape == (4,)
    with pytest.raises(CollisionError) as info:
        check.raise_if_below()
    err = info.value
    assert err.pair[0].startswith("left/") and err.pair[1].startswith("right/")
    assert err.distance == pytest.approx(check.arm_arm.min())
    assert err.distance == check.worst["arm_arm"][0]
    assert err.minimum == MIN_DISTANCE


def test_arm_in_the_table(robot, scene):
    # the arm reaching down beside the table's long side: Link_4 dips into the table top
    q = np.array([-1.1, -0.9, -0.7, 0.7, 0.9, 2.4])
    st = StationGeometry([("left", robot, LEFT)], scene)
    d = st.distances([q])
    assert -0.03 < d.arm_table < 0
    assert d.pairs["arm_table"] == ("left/Link_4", "table")
    assert d.arm_body > MIN_DISTANCE
    with pytest.raises(CollisionError) as info:
        st.check([np.stack([robot.q_home, q])], t=np.array([0.0, 0.5])).raise_if_below()
    assert info.value.pair == ("left/Link_4", "table")
    assert info.value.distance == pytest.approx(d.arm_table) and info.value.where == "at t=0.500 s"


def test_arm_link_inside_the_body(robot, scene):
    # base sunk into the body: Link_0's origin lies under the skin, the mesh alone would
    # measure it as clear (it is a shell)
    base = pin.SE3(np.eye(3), np.array([0.40, 0.0, scene.table_height + 0.02]))
    st = StationGeometry([("left", robot, base)], scene)
    d = st.distances([robot.q_home])
    assert d.arm_body < -0.1
    assert d.pairs["arm_body"][1] == "body"


def test_palm_pressing_the_skin_is_clear(robot, scene):
    """The hand is the tool: pressing 1 cm into the skin leaves the arm's links clear."""
    st = StationGeometry([("left", robot, scene.robot_base)], scene)
    for name in ("shenshu", "jianjing_left"):
        press = pin.SE3(np.diag([1.0, -1.0, -1.0]), scene.target(name).position - [0, 0, 0.01])
        q = solve_ik(robot, scene.robot_base.inverse() * press, "palm").q
        d = st.distances([q])
        assert d.arm_body > MIN_DISTANCE and d.arm_table > MIN_DISTANCE
        assert d.pairs["arm_body"] == ("left/Link_6", "body")


def test_sphere_cover_is_conservative(robot, scene):
    # bases 0.6 m apart: random configurations bring the arms close or into each other
    near_left = pin.SE3(LEFT.rotation, np.array([0.38, -0.30, 1.05]))
    near_right = pin.SE3(RIGHT.rotation, np.array([0.38, 0.30, 1.05]))
    left, right = SphereCover(robot, near_left, "left"), SphereCover(robot, near_right, "right")
    st = StationGeometry([("left", robot, near_left), ("right", robot, near_right)], scene)
    assert left.radii.shape == (len(left.spheres),) and np.all(left.radii > 0)
    assert any(s.hand for s in left.spheres) and any(not s.hand for s in left.spheres)
    assert {s.link for s in left.spheres if s.hand} <= hand_links(robot)
    rng = np.random.default_rng(0)
    lo, hi = robot.limits.lower, robot.limits.upper
    floor = coal.Box(10.0, 10.0, 1.0)  # top at z = -1 m, far below everything
    floor_pose = pin.SE3(np.eye(3), np.array([0.0, 0.0, -1.5]))
    touching, close = 0, 0
    for _ in range(60):
        qa, qb = rng.uniform(lo, hi), rng.uniform(lo, hi)
        true = st.distances([qa, qb]).arm_arm
        cover = _cover_distance(left, qa, right, qb)
        if true >= 0:
            assert cover <= true + 1e-9
            close += true < 0.1
        else:  # penetration: the covers overlap too
            assert cover < 0
            touching += 1
        lowest = min(
            -1.0 + _distance(g, t, floor, floor_pose)
            for _, g, t in _world_geometry(robot, near_left, qa)
        )
        assert np.min(left.centers(qa)[:, 2] - left.radii) <= lowest + 1e-9
    assert touching > 0 and close > 0  # both cases were exercised


def test_casadi_centers_match(robot):
    cover = SphereCover(robot, LEFT, "left")
    f = cover.casadi_centers()
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = rng.uniform(robot.limits.lower, robot.limits.upper)
        assert np.allclose(np.array(f(q)).T, cover.centers(q), atol=1e-9, rtol=0)


def test_check_of_two_arms_is_fast(robot, station):
    k = 200
    traj = [np.linspace(robot.q_home, robot.q_home + 0.4, k)] * 2
    check = station.check(traj)
    assert check.t.shape == (k,) and check.t[1] == pytest.approx(0.008)
    assert check.ok
    summary = check.as_dict()
    assert summary["ok"] and summary["minimum"] == MIN_DISTANCE
    assert set(summary["arm_table"]) == {"distance", "time", "pair"}
    json.dumps(summary)


def test_bad_input(robot, scene, station):
    with pytest.raises(InvalidInput, match="one configuration per arm"):
        station.distances([robot.q_home])
    with pytest.raises(InvalidInput, match="one configuration per arm"):
        station.distances(robot.q_home)
    with pytest.raises(InvalidInput, match="shape"):
        station.distances([robot.q_home, robot.q_home[:5]])
    with pytest.raises(InvalidInput, match="finite"):
        station.distances([robot.q_home, np.full(6, np.nan)])
    with pytest.raises(InvalidInput):
        station.check([np.zeros((3, 6)), np.zeros((4, 6))])
    with pytest.raises(InvalidInput):
        station.check([np.zeros((3, 6))])
    with pytest.raises(InvalidInput):
        station.check([np.zeros((3, 6))] * 2, t=np.zeros(2))
    with pytest.raises(InvalidInput, match="unique"):
        StationGeometry([("a", robot, LEFT), ("a", robot, RIGHT)], scene)
    with pytest.raises(InvalidInput):
        StationGeometry([], scene)
    with pytest.raises(InvalidInput):
        SphereCover(robot, np.eye(4), "left")
    with pytest.raises(InvalidInput):
        SphereCover(robot, LEFT).centers(np.full(6, np.nan))
