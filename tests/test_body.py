"""Body model: analytic surface and normals, tissue law and its inverse, regions and limits,
targets, and reachability of every target by the Zu7 with the hand (checked with IK)."""

from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from massage_opt.errors import InvalidInput, UnknownName
from massage_opt.model import footprint
from massage_opt.model.body import Tissue


def test_normal_matches_finite_differences(scene):
    rng = np.random.default_rng(0)
    for x, y in rng.uniform([0.02, -0.18], [0.78, 0.18], size=(20, 2)):
        e = 1e-6
        gx = (scene.surface_height(x + e, y) - scene.surface_height(x - e, y)) / (2 * e)
        gy = (scene.surface_height(x, y + e) - scene.surface_height(x, y - e)) / (2 * e)
        n = np.array([-gx, -gy, 1.0]) / np.linalg.norm([-gx, -gy, 1.0])
        np.testing.assert_allclose(scene.surface_normal(x, y), n, atol=1e-7)
        assert scene.surface_normal(x, y)[2] > 0.9  # a gently curved back


def test_surface_is_above_the_table_and_casadi_agrees(scene):
    xs, ys = np.meshgrid(np.linspace(0, 0.8, 9), np.linspace(-0.2, 0.2, 5))
    z = scene.surface_height(xs, ys)
    assert np.all(z > scene.table_height + 0.1)
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    f = ca.Function("h", [x, y], [scene.surface_height(x, y)])
    for xi, yi in [(0.1, 0.0), (0.45, 0.1), (0.7, -0.15)]:
        assert float(f(xi, yi)) == pytest.approx(scene.surface_height(xi, yi), abs=1e-14)


def test_tissue_matches_facts_and_inverts(scene):
    # docs/facts.md#soft-tissue: n = 1.5, about 2 N/mm at 5 mm, lam in 0.2-0.5 s/m
    for region in scene.regions.values():
        t = region.tissue
        assert t.exponent == 1.5 and 0.2 <= t.damping <= 0.5
        secant = t.force(0.005) / 0.005
        assert 1.8e3 <= secant <= 2.8e3
        # tangent stiffness at 20 mm: 6 N/mm (upper back, hip) to 8 N/mm (lumbar)
        assert 5.9e3 <= t.static_stiffness(0.020) <= 8.1e3
        f = np.array([0.0, 1.0, 20.0, 80.0])
        np.testing.assert_allclose(t.force(t.depth_for_force(f)), f, rtol=1e-12, atol=1e-12)
    lumbar = scene.regions["lumbar"].tissue
    assert lumbar.static_stiffness(0.020) == pytest.approx(8000.0)
    assert lumbar.force(0.01, rate=0.1) == pytest.approx(lumbar.force(0.01) * (1 + 0.3 * 0.1))
    assert lumbar.force(-0.01) == 0.0
    with pytest.raises(InvalidInput, match="force"):
        lumbar.depth_for_force(-1.0)
    with pytest.raises(InvalidInput, match="at most"):
        lumbar.depth_for_force(1e4)
    with pytest.raises(InvalidInput):
        Tissue(stiffness=-1.0)


def test_regions_limits_and_lookup(scene):
    assert {"upper_back", "lumbar", "hip"} <= set(scene.regions)
    # ISO/TS 15066 Annex A (docs/facts.md#safety-limits)
    assert scene.regions["upper_back"].max_force == 210.0
    assert scene.regions["upper_back"].max_pressure == 160.0
    assert scene.regions["lumbar"].max_pressure == 210.0
    assert scene.regions["hip"].max_force == 180.0
    assert scene.regions["hip"].max_pressure == 210.0
    assert scene.region_at(0.1, 0.0).name == "upper_back"
    assert scene.region_at(0.45, 0.05).name == "lumbar"
    assert scene.region_at(0.7, -0.1).name == "hip"
    with pytest.raises(InvalidInput, match="region"):
        scene.region_at(1.5, 0.0)
    with pytest.raises(UnknownName, match="known: hip, lumbar, upper_back"):
        scene.region("neck")


def test_targets_lie_on_the_skin_in_their_region(scene):
    assert {"shenshu", "dachangshu", "huantiao", "jianjing"} <= set(scene.targets)
    for t in scene.targets.values():
        x, y, z = t.position
        assert z == pytest.approx(scene.surface_height(x, y))
        np.testing.assert_allclose(t.normal, scene.surface_normal(x, y))
        assert scene.region_at(x, y).name == t.region
    with pytest.raises(UnknownName):
        scene.target("baihui")


def test_every_target_is_reachable_with_margin(scene):
    """IK of the Zu7 + hand for each target and each tool with the tool z along the inward
    normal: at rest, indented 20 mm and lifted 18 cm (the beat's stroke), inside the joint
    limits with >= 0.3 rad to spare and away from singularities."""
    from massage_opt.model.kinematics import frame_jacobian, solve_ik
    from massage_opt.model.robot import load_robot

    robot = load_robot()
    base_inv = scene.robot_base.inverse()
    lim = robot.limits
    # the single arm stands on the patient's left and reaches the right-side points; the
    # two-arm station's reach of both sides is tests/test_station.py's
    for t in (t for t in scene.targets.values() if not t.name.endswith("_left")):
        z = -t.normal
        x = np.array([0.0, 1.0, 0.0])
        x = x - z * (z @ x)
        x /= np.linalg.norm(x)
        R = np.column_stack([x, np.cross(z, x), z])
        for frame in ("palm", "fist", "vibration_head"):
            for offset in (0.0, -0.02, 0.18):
                p = t.position + np.array([0.0, 0.0, offset])
                res = solve_ik(robot, base_inv * pin.SE3(R, p), frame, restarts=4)
                assert res.position_error < 1e-5
                margin = min(np.min(res.q - lim.lower), np.min(lim.upper - res.q))
                assert margin > 0.3, (t.name, frame, offset, margin)
                sv = np.linalg.svd(frame_jacobian(robot, res.q, frame), compute_uv=False)
                assert sv.min() > 0.05, (t.name, frame, offset, sv.min())


@settings(max_examples=60, deadline=None)
@given(
    k=st.floats(5e3, 1e5),
    n=st.floats(1.0, 2.5),
    fraction=st.floats(0.0, 1.0),
)
def test_depth_for_force_inverts_force(k, n, fraction):
    tissue = Tissue(stiffness=k, exponent=n, damping=0.3, thickness=0.04)
    f = fraction * tissue.force(tissue.thickness)
    depth = tissue.depth_for_force(f)
    assert 0.0 <= depth <= tissue.thickness + 1e-12
    assert tissue.force(depth) == pytest.approx(f, rel=1e-9, abs=1e-9)


# -- the tool's footprint on a curved body --------------------------------------------------
def test_a_flat_palm_meets_the_lumbar_hollow_before_its_centre(scene):
    """The sag of the palm's face: about 5 mm in the lumbar hollow (BL23), under 2 mm on
    the flatter BL26, never negative, none for a point tool, and more for a wider face."""
    from massage_opt.model import footprint

    xs, ys = np.array([0.40, 0.53, 0.66]), np.array([0.05, 0.05, 0.12])
    sag = footprint.sag(scene, "palm", xs, ys)
    assert 4e-3 < sag[0] < 7e-3 and sag[1] < 2e-3 and np.all(sag >= 0.0)
    assert np.all(footprint.sag(scene, "fist", xs, ys) == 0.0)
    # brute force: the highest skin point over the face, above the tangent plane
    n = scene.surface_normal(0.40, 0.05)
    p0 = np.array([0.40, 0.05, scene.surface_height(0.40, 0.05)])
    g = np.linspace(-0.0475, 0.0475, 81)
    u, v = np.meshgrid(g, g)
    disc = u**2 + v**2 <= 0.0475**2
    e1 = np.cross(n, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    pts = p0 + u[disc, None] * e1 + v[disc, None] * e2
    rise = (scene.surface_height(pts[:, 0], pts[:, 1]) - pts[:, 2]) * n[2]
    assert sag[0] == pytest.approx(rise.max(), abs=2e-4)
    wider = dict(footprint.FOOTPRINT_RADIUS, palm=0.06)
    monkey = pytest.MonkeyPatch()
    monkey.setattr(footprint, "FOOTPRINT_RADIUS", wider)
    try:
        assert footprint.sag(scene, "palm", 0.40, 0.05) > sag[0]
    finally:
        monkey.undo()


def test_tissues_sharing_a_footprint_give_the_force_together():
    """The depth at which two tissues, each over its share, give a force together: one
    power law when their exponents agree, a bisection when they differ; capped at the
    thickness of the thinner one with a share there."""
    first = Tissue(stiffness=30000.0, exponent=1.5, damping=0.3, thickness=0.04)
    laws = {"first": first}
    scene = SimpleNamespace(region=lambda name: SimpleNamespace(tissue=laws[name]))
    w = np.array([0.0, 0.3, 0.7, 1.0])
    for second in (first.scaled(0.5), Tissue(stiffness=5000.0, exponent=1.2, damping=0.3,
                                             thickness=0.03)):  # fmt: skip
        laws["second"] = second
        depth = footprint.shared_depth(scene, {"first": 1.0 - w, "second": w}, 25.0)
        together = (1.0 - w) * first.force(depth) + w * second.force(depth)
        np.testing.assert_allclose(together, 25.0, rtol=1e-9)
        deep = footprint.shared_depth(scene, {"first": 1.0 - w, "second": w}, 1e5)
        thin = second.thickness
        np.testing.assert_allclose(deep, [0.04, min(thin, 0.04), min(thin, 0.04), thin])


def test_a_palm_across_a_region_boundary_meets_both_tissues(scene):
    """Each region's share of the palm's footprint: whole inside a region, about half
    each with the centre on the lumbar/hip boundary, the area of a disc's segment
    between, summing to 1 everywhere; a point tool: the region under it."""
    y = 0.05
    xs = np.linspace(0.40, 0.66, 2601)
    names = scene.region_names(xs, np.full_like(xs, y))
    edge = float(xs[np.flatnonzero(names == "hip")[0]])  # the first hip sample
    r = footprint.FOOTPRINT_RADIUS["palm"]
    at = np.array([0.40, edge - 0.5 * r, edge, edge + 0.5 * r, 0.64])
    shares = footprint.region_shares(scene, "palm", at, np.full_like(at, y), "lumbar")
    total = sum(shares.values())
    np.testing.assert_allclose(total, 1.0)
    hip = shares["hip"]
    assert hip[0] == 0.0 and hip[-1] == pytest.approx(1.0) and abs(hip[2] - 0.5) < 0.05
    # a disc's segment beyond a line at distance r/2 from its centre: 19.6 % of its area
    segment = (np.arccos(0.5) - 0.5 * np.sqrt(0.75)) / np.pi
    assert abs(hip[1] - segment) < 0.03 and abs(hip[3] - (1.0 - segment)) < 0.03
    point = footprint.region_shares(scene, "fist", at, np.full_like(at, y), "lumbar")
    np.testing.assert_array_equal(point["hip"], [0.0, 0.0, 1.0, 1.0, 1.0])
