"""Kinematics: Pinocchio FK/Jacobians, the CasADi twin against Pinocchio, inverse kinematics."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from massage_opt.errors import ConfigurationError, UnknownFrame, UnreachablePose
from massage_opt.model.kinematics import frame_jacobian, frame_pose, solve_ik
from massage_opt.model.robot import load_robot
from massage_opt.model.twin import CasadiKinematics, check_twin

FRAMES = ("palm", "fist", "thumb", "vibration_head", "ft_sensor", "flange")


@pytest.fixture(scope="module")
def zu7():
    return load_robot()


@pytest.fixture(scope="module", params=["ur5", "panda"])
def other(request, tmp_path_factory):
    return load_robot(request.param, cache_dir=tmp_path_factory.mktemp("cache"))


def _random_q(robot, n, seed=0, model=None):
    model = model or robot.model
    rng = np.random.default_rng(seed)
    lo = np.maximum(model.lowerPositionLimit, -np.pi)
    hi = np.minimum(model.upperPositionLimit, np.pi)
    return rng.uniform(lo, hi, (n, model.nq))


def _well_conditioned(robot, qs, frame):
    """Configurations away from singularities (the workspace boundary, aligned wrist axes),
    where a pose is reachable with margin."""
    return [q for q in qs if np.linalg.cond(frame_jacobian(robot, q, frame)) < 100]


def _twin_errors(robot, frames, qs, model=None):
    model = model or robot.model
    data = model.createData()
    twin = CasadiKinematics(robot, model)
    worst_p = worst_r = 0.0
    for frame in frames:
        p, r = twin.function(frame).map(len(qs))(qs.T)
        p, r = np.array(p), np.array(r)
        fid = model.getFrameId(frame)
        for k, q in enumerate(qs):
            pin.framesForwardKinematics(model, data, q)
            worst_p = max(worst_p, np.abs(p[:, k] - data.oMf[fid].translation).max())
            worst_r = max(worst_r, np.abs(r[:, 3 * k : 3 * k + 3] - data.oMf[fid].rotation).max())
    return worst_p, worst_r


def test_twin_matches_pinocchio_on_1000_configurations(zu7):
    worst_p, worst_r = _twin_errors(zu7, FRAMES, _random_q(zu7, 1000))
    assert worst_p < 1e-9 and worst_r < 1e-9


def test_twin_matches_pinocchio_on_other_arms(other):
    worst_p, worst_r = _twin_errors(other, ("palm", "vibration_head"), _random_q(other, 200))
    assert worst_p < 1e-9 and worst_r < 1e-9


def test_twin_of_the_full_model_moves_the_hand_joints(zu7):
    # prismatic vibration head and revolute kneading thumb, as in Pinocchio
    qs = _random_q(zu7, 100, seed=3, model=zu7.full_model)
    frames = ("vibration_head", "vibration_head_link", "kneading_thumb", "palm")
    worst_p, worst_r = _twin_errors(zu7, frames, qs, model=zu7.full_model)
    assert worst_p < 1e-9 and worst_r < 1e-9


def test_twin_takes_mx_symbols(zu7):
    twin = CasadiKinematics(zu7)
    q = ca.MX.sym("q", zu7.nq)
    p, r = twin.frame_pose(q, "palm")
    f = ca.Function("f", [q], [p, r])
    for q_num in _random_q(zu7, 5, seed=7):
        pose = frame_pose(zu7, q_num, "palm")
        p_num, r_num = f(q_num)
        np.testing.assert_allclose(np.array(p_num).ravel(), pose.translation, atol=1e-12)
        np.testing.assert_allclose(np.array(r_num), pose.rotation, atol=1e-12)


def test_twin_function_is_named_and_has_no_free_symbols(zu7):
    f = CasadiKinematics(zu7).function("thumb")
    assert f.name() == "fk_thumb" and f.n_in() == 1 and f.n_out() == 2
    assert f.size_in(0) == (zu7.nq, 1)
    assert not f.has_free()


def test_twin_jacobian_by_ad_matches_pinocchio(zu7):
    twin = CasadiKinematics(zu7)
    q = ca.SX.sym("q", zu7.nq)
    for frame in ("palm", "fist"):
        p, r = twin.frame_pose(q, frame)
        jp = ca.Function("jp", [q], [ca.jacobian(p, q)])
        jr = ca.Function("jr", [q], [ca.jacobian(ca.vec(r), q), r])
        jfull = ca.Function("j", [q], [twin.frame_jacobian(q, frame)])
        for q_num in _random_q(zu7, 50, seed=11):
            expected = frame_jacobian(zu7, q_num, frame)
            np.testing.assert_allclose(np.array(jp(q_num)), expected[:3], atol=1e-10)
            # angular part: dR/dq_k R^T is the skew matrix of column k
            d_r, r_num = (np.array(x) for x in jr(q_num))
            for k in range(zu7.nq):
                s = d_r[:, k].reshape(3, 3, order="F") @ r_num.T
                np.testing.assert_allclose(s, -s.T, atol=1e-10)
                np.testing.assert_allclose(
                    [s[2, 1], s[0, 2], s[1, 0]], expected[3:, k], atol=1e-10
                )
            np.testing.assert_allclose(np.array(jfull(q_num)), expected, atol=1e-10)


def test_frame_jacobian_is_the_derivative_of_frame_pose(zu7):
    q = zu7.q_home + 0.1
    jac = frame_jacobian(zu7, q, "palm")
    assert jac.shape == (6, zu7.nq)
    h = 1e-6
    for k in range(zu7.nq):
        dq = np.zeros(zu7.nq)
        dq[k] = h
        a, b = frame_pose(zu7, q + dq, "palm"), frame_pose(zu7, q - dq, "palm")
        np.testing.assert_allclose(
            (a.translation - b.translation) / (2 * h), jac[:3, k], atol=1e-6
        )
        omega = pin.log3(a.rotation @ b.rotation.T) / (2 * h)
        np.testing.assert_allclose(omega, jac[3:, k], atol=1e-6)


def test_ik_round_trip_on_reachable_poses(zu7):
    samples = _well_conditioned(zu7, _random_q(zu7, 40, seed=5), "palm")
    assert len(samples) >= 20
    for q_true in samples:
        target = frame_pose(zu7, q_true, "palm")
        result = solve_ik(zu7, target, "palm")
        assert result.success
        assert result.position_error <= 1e-6 and result.rotation_error <= 1e-6
        assert np.all(result.q >= zu7.limits.lower) and np.all(result.q <= zu7.limits.upper)
        reached = frame_pose(zu7, result.q, "palm")
        assert np.linalg.norm(reached.translation - target.translation) <= 1e-6
        assert result.iterations > 0 and result.solve_time > 0


def test_ik_round_trip_other_arms(other):
    for q_true in _well_conditioned(other, _random_q(other, 10, seed=6), "thumb"):
        target = frame_pose(other, q_true, "thumb")
        result = solve_ik(other, target, "thumb")
        assert result.position_error <= 1e-6 and result.rotation_error <= 1e-6
        assert np.all(result.q >= other.limits.lower) and np.all(result.q <= other.limits.upper)


def test_ik_respects_tightened_joint_limits(zu7):
    # a pose that needs joint 1 < 0 is unreachable when joint 1 is held in [0, 1] rad
    from dataclasses import replace

    limits = replace(
        zu7.limits, lower=np.r_[0.0, zu7.limits.lower[1:]], upper=np.r_[1.0, zu7.limits.upper[1:]]
    )
    tight = replace(zu7, limits=limits, q_home=np.clip(zu7.q_home, limits.lower, limits.upper))
    target = frame_pose(zu7, zu7.q_home, "palm")
    target.translation = target.translation + np.array([0.0, -0.25, 0.0])
    result = solve_ik(zu7, target, "palm")
    assert result.q[0] < 0
    with pytest.raises(UnreachablePose):
        solve_ik(tight, target, "palm", restarts=3)


def test_ik_raises_for_a_pose_3_m_away(zu7):
    target = pin.SE3(np.diag([1.0, -1.0, -1.0]), np.array([3.0, 0.0, 0.2]))
    with pytest.raises(UnreachablePose) as info:
        solve_ik(zu7, target, "palm", restarts=3)
    assert info.value.frame == "palm"
    assert info.value.position_error > 2.0
    assert "palm" in str(info.value)


def test_unknown_frame_lists_the_known_frames(zu7):
    for call in (
        lambda: frame_pose(zu7, zu7.q_home, "hand"),
        lambda: frame_jacobian(zu7, zu7.q_home, "hand"),
        lambda: solve_ik(zu7, pin.SE3.Identity(), "hand"),
        lambda: CasadiKinematics(zu7).function("hand"),
    ):
        with pytest.raises(UnknownFrame) as info:
            call()
        assert info.value.name == "hand"
        assert {"palm", "fist", "thumb", "vibration_head", "ft_sensor", "flange"} <= set(
            info.value.known
        )
        assert "palm" in str(info.value)


@pytest.mark.parametrize(
    "q", [np.zeros(5), np.zeros((6, 1)), np.r_[0.0, 0.0, np.nan, 0.0, 0.0, 0.0], "abc"]
)
def test_bad_configurations_raise(zu7, q):
    for call in (
        lambda: frame_pose(zu7, q, "palm"),
        lambda: frame_jacobian(zu7, q, "palm"),
        lambda: solve_ik(zu7, frame_pose(zu7, zu7.q_home, "palm"), "palm", q0=q),
    ):
        with pytest.raises(ConfigurationError):
            call()
    with pytest.raises(ConfigurationError):
        CasadiKinematics(zu7).frame_pose(ca.SX.sym("q", 5), "palm")
    with pytest.raises(ConfigurationError):
        CasadiKinematics(zu7).frame_pose(q, "palm")


def test_twin_accepts_numbers(zu7):
    p, r = CasadiKinematics(zu7).frame_pose(zu7.q_home, "palm")
    pose = frame_pose(zu7, zu7.q_home, "palm")
    np.testing.assert_allclose(np.array(p).ravel(), pose.translation, atol=1e-12)
    np.testing.assert_allclose(np.array(r), pose.rotation, atol=1e-12)


def test_check_twin_reports_agreement(zu7):
    check = check_twin(zu7, samples=50, frames=("palm",))
    assert check.samples == 50 and check.frames == ("palm",)
    assert check.max_position_error < 1e-9 and check.max_rotation_error < 1e-9
    assert check.max_jacobian_error < 1e-9
    with pytest.raises(UnknownFrame):
        check_twin(zu7, samples=5, frames=("nope",))


def test_ik_rejects_bad_arguments(zu7):
    from massage_opt.errors import InvalidInput

    target = frame_pose(zu7, zu7.q_home, "palm")
    for kwargs in ({"restarts": -1}, {"max_iterations": 0}, {"position_tolerance": 0.0}):
        with pytest.raises(InvalidInput):
            solve_ik(zu7, target, "palm", **kwargs)
    with pytest.raises(InvalidInput):
        solve_ik(zu7, np.eye(4), "palm")
