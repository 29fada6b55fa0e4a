"""Timing: TOPPRA and Ruckig retiming, the trajectory check, sessions and file round trips.

Tolerance: every limit must hold at every sample within a relative 1e-6
(``Trajectory.check(limits, tol=1e-6)``): the numerical noise of the solvers.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import ruckig
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st

from massage_opt.control.controller import correction_room
from massage_opt.errors import FileFormatError, InexactTiming, InfeasibleTechnique, InvalidInput
from massage_opt.model.limits import JointLimits
from massage_opt.planner.plan import PlanInfo
from massage_opt.timing.path import JointPath
from massage_opt.timing.retime import retime
from massage_opt.timing.ruckig_retime import (
    JointState,
    OnlineFilter,
    point_to_point,
    through_waypoints,
)
from massage_opt.timing.session import session
from massage_opt.timing.toppra_retime import ToolSpeedLimit, min_duration, parameterize, sample
from massage_opt.timing.trajectory import Trajectory, load_trajectory, validate_period

TOL = 1e-6
PERIOD = 0.008
RUCKIG_PRECISION = 1e-8  # [rad], [rad/s]: the precision of Ruckig's profiles
# no shrinking phase: a failure is reported as drawn, so a failing run stays short
SETTINGS = settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    phases=[Phase.explicit, Phase.reuse, Phase.generate],
)


def make_limits(n=6, v=3.14, a=10.0, j=100.0, bound=6.0):
    return JointLimits(
        lower=np.full(n, -bound),
        upper=np.full(n, bound),
        velocity=np.full(n, v),
        acceleration=np.full(n, a),
        jerk=np.full(n, j),
    )


@st.composite
def limits_and_path(draw):
    n = draw(st.integers(2, 6))
    floats = st.floats
    v = np.array(draw(st.lists(floats(0.5, 4.0), min_size=n, max_size=n)))
    a = np.array(draw(st.lists(floats(2.0, 20.0), min_size=n, max_size=n)))
    j = np.array(draw(st.lists(floats(20.0, 500.0), min_size=n, max_size=n)))
    limits = JointLimits(
        lower=np.full(n, -10.0), upper=np.full(n, 10.0), velocity=v, acceleration=a, jerk=j
    )
    m = draw(st.integers(2, 7))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1, 1, n) + np.cumsum(rng.normal(0.0, 0.4, (m, n)), axis=0)
    q[1:] += 0.05  # avoid (practically) repeated waypoints
    return limits, q


def assert_sampled(traj: Trajectory, period=PERIOD):
    assert np.all(np.isfinite(traj.q)) and np.all(np.isfinite(traj.dq))
    assert np.all(np.isfinite(traj.ddq)) and np.all(np.isfinite(traj.f_d))
    assert traj.t[0] == 0.0 and traj.duration >= 0.0
    np.testing.assert_allclose(np.diff(traj.t), period, atol=1e-12)
    k = traj.duration / period
    assert abs(k - round(k)) < 1e-9


# -- TOPPRA --------------------------------------------------------------------------------
@SETTINGS
@given(limits_and_path())
def test_toppra_holds_every_limit_at_every_sample(case):
    limits, q = case
    traj = retime(q, limits, method="toppra")
    result = traj.check(limits, tol=TOL)
    assert result.ok, [str(v) for v in result.violations[:5]]
    assert_sampled(traj)
    # endpoints exact, at rest
    np.testing.assert_array_equal(traj.q[0], q[0])
    np.testing.assert_array_equal(traj.q[-1], q[-1])
    for state in (traj.dq, traj.ddq):
        assert not np.any(state[0]) and not np.any(state[-1])
    assert traj.duration >= min_duration(q, limits) - 1e-9
    assert traj.meta["timing"]["jerk_limited"] is True


@SETTINGS
@given(limits_and_path(), st.sampled_from([100, 500]))
def test_unsmoothed_toppra_is_verified_and_tightened(case, n_grid):
    limits, q = case
    traj = retime(q, limits, smooth=False, n_grid=n_grid)
    assert traj.check(limits, tol=TOL, jerk=False).ok
    assert np.max(np.abs(traj.ddq) / limits.acceleration) <= 1 + TOL
    assert traj.meta["timing"]["jerk_limited"] is False
    optimum = min_duration(q, limits, n_grid=n_grid)
    assert traj.duration >= optimum - 1e-9
    # when the raw TOPPRA samples already hold, the result is the optimum rounded up to
    # the period (no needless slow-down)
    path = JointPath(q=q)
    t, _, q_raw, dq_raw, ddq_raw, _ = sample(
        parameterize(path, limits, n_grid=n_grid), PERIOD, path
    )
    k = len(t)
    raw = Trajectory(t, q_raw, dq_raw, ddq_raw, np.zeros(k), ["x"] * k, PERIOD, limits.names)
    if raw.check(limits, tol=1e-9, jerk=False).ok:
        assert traj.duration < optimum + PERIOD + 1e-9


def test_coarse_grid_overshoots_and_is_tightened():
    """docs/measurements.md#toppra: TOPPRA enforces acceleration at grid points only."""
    from massage_opt.timing.toppra_retime import toppra_samples

    limits = make_limits(n=3)
    rng = np.random.default_rng(3)
    q = np.cumsum(rng.normal(0, 0.5, (6, 3)), axis=0)
    path = JointPath(q=q)
    raw = parameterize(path, limits, n_grid=20)
    _, _, _, _, ddq, rounding = sample(raw, PERIOD, path)
    assert np.max(np.abs(ddq) / limits.acceleration) > 1.0 + 1e-3  # the solver's status is Ok
    fixed = toppra_samples(path, limits, PERIOD, n_grid=20, jerk=False)
    assert fixed.rounds >= 1 or fixed.stretch > rounding + 1e-6
    assert fixed.max_ratio["acceleration"] <= 1.0 + 1e-9


def test_jerk_smoothing_keeps_the_motion_on_the_path():
    limits = make_limits(n=3)
    a, b = np.array([0.1, -0.2, 0.3]), np.array([1.1, 0.6, -0.5])
    traj = retime(np.array([a, b]), limits)  # a straight segment in joint space
    assert traj.meta["timing"]["smoothing_window"] > 0
    u = b - a
    along = (traj.q - a) @ u / (u @ u)
    off = traj.q - a - along[:, None] * u
    assert np.max(np.abs(off)) < 1e-12
    assert np.all(np.diff(along) >= -1e-12) and along[0] == 0 and along[-1] == 1


def test_toppra_specified_duration():
    limits = make_limits()
    q = np.array([np.zeros(6), np.full(6, 0.5), np.linspace(-0.3, 0.3, 6)])
    fastest = min_duration(q, limits)
    want = 2.0 * fastest + 0.5
    traj = retime(q, limits, duration=want)
    assert traj.check(limits, tol=TOL).ok
    assert abs(traj.duration - want) <= 2 * PERIOD
    with pytest.raises(InfeasibleTechnique) as err:
        retime(q, limits, duration=0.5 * fastest)
    assert err.value.achievable["duration"] == pytest.approx(fastest)
    nearest = retime(q, limits, duration=0.5 * fastest, accept_nearest=True)
    assert nearest.duration >= fastest


def test_tool_speed_limit_is_enforced_near_the_body():
    n = 3
    limits = make_limits(n=n)
    jac = np.array([[0.5, 0.3, 0.1], [0.0, 0.4, 0.2], [0.1, 0.0, 0.3]])  # [m/rad]
    q = np.array([[0.0, 0.0, 0.0], [0.8, -0.4, 0.6], [1.2, 0.3, -0.2]])
    free = retime(q, limits)
    speed = np.linalg.norm(free.dq @ jac.T, axis=1)
    vmax = 0.5 * speed.max()
    near = ToolSpeedLimit(lambda _q: jac, vmax, active=lambda qk: qk[0] > 0.4)
    traj = retime(q, limits, tool_speed=near)
    v = np.linalg.norm(traj.dq @ jac.T, axis=1)
    active = traj.q[:, 0] > 0.4
    assert np.max(v[active]) <= vmax * (1 + 1e-9)
    assert np.max(v[~active]) > vmax  # far from the body the tool may go faster
    assert traj.duration > free.duration
    assert traj.check(limits, tol=TOL).ok
    with pytest.raises(InvalidInput, match="toppra"):
        retime(q, limits, method="ruckig", tool_speed=near)


def test_desired_force_follows_the_path():
    limits = make_limits(n=2)
    q = np.array([[0.0, 0.0], [0.3, 0.1], [0.6, 0.4]])
    f = np.array([0.0, 20.0, 5.0])
    traj = retime(JointPath(q=q, f_d=f), limits)
    assert traj.f_d[0] == 0.0 and traj.f_d[-1] == 5.0
    assert 0.0 <= traj.f_d.min() and traj.f_d.max() <= 20.0
    assert np.any(traj.f_d > 19.0)


def test_period_must_be_a_multiple_of_8ms():
    assert validate_period(0.016) == pytest.approx(0.016)
    for bad in (0.01, 0.0, -0.008, float("nan"), "x"):
        with pytest.raises(InvalidInput, match="8 ms"):
            validate_period(bad)
    limits = make_limits(n=2)
    q = np.array([[0.0, 0.0], [0.5, 0.2]])
    traj = retime(q, limits, period=0.016)
    assert_sampled(traj, 0.016)
    with pytest.raises(InvalidInput, match="8 ms"):
        retime(q, limits, period=0.005)


def test_bad_paths_are_rejected():
    limits = make_limits(n=2)
    with pytest.raises(InvalidInput):
        retime(np.array([[0.0, np.nan], [1.0, 1.0]]), limits)
    with pytest.raises(InvalidInput):
        retime(np.zeros((1, 2)), limits)
    with pytest.raises(InvalidInput, match="distinct"):
        retime(np.zeros((4, 2)), limits)
    with pytest.raises(InvalidInput):
        retime(np.zeros((3, 3)), limits)  # 3 joints against 2
    with pytest.raises(InvalidInput):
        retime(np.array([[0.0, 0.0], [1.0, 1.0]]), limits, method="spline")


# -- Ruckig --------------------------------------------------------------------------------
@st.composite
def limits_and_states(draw):
    limits, q = draw(limits_and_path())
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    frac = lambda: rng.uniform(-0.5, 0.5, limits.n)  # noqa: E731
    # states the arm can leave within its limits: braking the acceleration to 0 at the
    # jerk limit adds a^2 / (2 j) to the velocity
    a_safe = np.minimum(limits.acceleration, np.sqrt(0.8 * limits.velocity * limits.jerk))
    start = JointState(q[0], frac() * limits.velocity, frac() * a_safe)
    goal = JointState(q[-1], frac() * limits.velocity, np.zeros(limits.n))
    return limits, start, goal


@SETTINGS
@given(limits_and_states())
def test_ruckig_jerk_and_endpoints(case):
    limits, start, goal = case
    traj = point_to_point(start, goal, limits, PERIOD)
    result = traj.check(limits, tol=TOL)
    assert result.ok, [str(v) for v in result.violations[:5]]
    assert result.max_ratio["jerk"] <= 1 + TOL
    assert_sampled(traj)
    for got, want in zip((traj.q[-1], traj.dq[-1], traj.ddq[-1]), goal, strict=True):
        np.testing.assert_array_equal(got, want)
    for got, want in zip((traj.q[0], traj.dq[0], traj.ddq[0]), start, strict=True):
        np.testing.assert_array_equal(got, want)


def test_through_waypoints_stops_at_each_waypoint():
    limits = make_limits(n=3)
    wp = np.array([[0.0, 0.0, 0.0], [0.5, -0.2, 0.1], [0.1, 0.4, -0.3], [0.0, 0.0, 0.0]])
    traj = through_waypoints(wp, limits, PERIOD)
    assert traj.check(limits, tol=TOL).ok
    for w in wp:
        k = int(np.argmin(np.linalg.norm(traj.q - w, axis=1)))
        assert np.linalg.norm(traj.q[k] - w) < 1e-12 and not np.any(traj.dq[k])
    slow = through_waypoints(wp, limits, PERIOD, duration=2 * traj.duration)
    assert slow.duration >= 2 * traj.duration - 1e-9
    assert slow.check(limits, tol=TOL).ok


def sine_plan(n, amplitude, frequency, cycles=1.0, knots=60):
    class Plan:  # duck-typed like the planner's Plan
        pass

    plan = Plan()
    w = 2 * math.pi * frequency
    plan.t = np.linspace(0.0, cycles / frequency, knots)
    phase = w * plan.t[:, None]
    offset = np.linspace(-0.5, 0.5, n)
    plan.q = offset + amplitude * np.sin(phase) * np.ones(n)
    plan.dq = amplitude * w * np.cos(phase) * np.ones(n)
    plan.ddq = -amplitude * w**2 * np.sin(phase) * np.ones(n)
    plan.f_d = 20.0 + 10.0 * np.sin(w * plan.t)
    plan.meta = {"technique": "press", "amplitude": np.float64(amplitude)}
    return plan


def test_ruckig_tracks_a_feasible_plan_exactly():
    limits = make_limits(n=4)
    plan = sine_plan(4, 0.1, 1.25)  # 0.8 s: 100 periods
    traj = retime(plan, limits, method="ruckig")
    info = traj.meta["timing"]
    assert info["settle_samples"] == 0 and info["exact"]
    assert traj.duration == pytest.approx(0.8)
    w = 2 * math.pi * 1.25
    expected = np.linspace(-0.5, 0.5, 4) + 0.1 * np.sin(w * traj.t)[:, None]
    np.testing.assert_allclose(traj.q, expected, atol=1e-6)
    np.testing.assert_allclose(traj.f_d, 20 + 10 * np.sin(w * traj.t), atol=0.05)
    assert traj.check(limits, tol=TOL).ok
    assert traj.meta["technique"] == "press" and traj.meta["amplitude"] == 0.1


def test_ruckig_keeps_limits_on_an_infeasible_plan():
    limits = make_limits(n=2, v=1.0, a=5.0, j=50.0)
    plan = sine_plan(2, 0.3, 2.0, cycles=2)  # needs 3.8 rad/s and 47 rad/s^2
    with pytest.raises(InexactTiming, match="allow_stretch"):
        retime(plan, limits, method="ruckig")
    traj = retime(plan, limits, method="ruckig", allow_stretch=True)
    assert traj.check(limits, tol=TOL).ok
    assert traj.meta["timing"]["max_lag"] > 0.01
    np.testing.assert_allclose(traj.q[-1], plan.q[-1], atol=1e-12)
    # the plan ends faster than the arm may move: the output settles on its last position
    assert traj.meta["timing"]["end_at_rest"]
    assert not np.any(traj.dq[-1]) and not np.any(traj.ddq[-1])


def test_ruckig_plan_duration_rescales_time():
    limits = make_limits(n=2)
    plan = sine_plan(2, 0.1, 1.0)
    traj = retime(plan, limits, method="ruckig", duration=2.0)
    assert traj.duration == pytest.approx(2.0)
    slow = np.linspace(-0.5, 0.5, 2) + 0.1 * np.sin(np.pi * traj.t)[:, None]  # 0.5 Hz now
    np.testing.assert_allclose(traj.q, slow, atol=1e-6)


@SETTINGS
@given(limits_and_path(), st.integers(0, 2**31 - 1))
@example(case=(JointLimits(lower=np.full(3, -10.0), upper=np.full(3, 10.0),
                           velocity=np.array([2.67730959, 1.90828406, 1.0450996]),
                           acceleration=np.array([12.0, 2.0, 19.71672499]),
                           jerk=np.array([360.80231662, 52.70473722, 28.94])), None),
         seed=8990350)  # stops 8.5e-9 rad short of the target, Finished  # fmt: skip
def test_online_filter_keeps_streamed_commands_within_limits(case, seed):
    limits, _ = case
    rng = np.random.default_rng(seed)
    filt = OnlineFilter(limits, PERIOD)
    filt.reset(np.zeros(limits.n))
    states = [filt.state]
    target = rng.uniform(-1.0, 1.0, limits.n)
    for k in range(150):
        if k % 15 == 0:  # jumps like a noisy admittance correction would make
            target = target + rng.normal(0.0, 0.3, limits.n)
        states.append(filt.step(target))
    q, dq, ddq = (np.array(x) for x in zip(*states, strict=True))
    traj = Trajectory(
        t=np.arange(len(q)) * PERIOD,
        q=q,
        dq=dq,
        ddq=ddq,
        f_d=np.zeros(len(q)),
        phase=["technique"] * len(q),
        period=PERIOD,
        joint_names=limits.names,
    )
    assert traj.check(limits, tol=TOL).ok
    # a fixed target is reached to Ruckig's position precision (its profiles' p_precision,
    # 1e-8: one drawn case stopped 8.5e-9 short, reported Finished)
    for _ in range(2000):
        state = filt.step(target)
        if filt.last_result == ruckig.Result.Finished:
            break
    np.testing.assert_allclose(state.q, target, rtol=0, atol=RUCKIG_PRECISION)
    np.testing.assert_allclose(state.dq, 0.0, atol=RUCKIG_PRECISION)


def test_online_filter_takes_new_limits_and_keeps_within_them():
    """The controller's correction filter gets the room the plan leaves at each sample
    (``OnlineFilter.set_limits``): a move after the change keeps the new limits at every
    step, a state beyond them is braked back, and limits of another arm are refused."""
    wide, narrow = make_limits(n=3), make_limits(n=3, v=0.5, a=2.0, j=20.0)
    filt = OnlineFilter(wide, PERIOD)
    filt.reset(np.zeros(3))
    for _ in range(20):  # under way at the wide limits
        filt.step(np.full(3, 2.0))
    assert np.max(np.abs(filt.state.dq)) > narrow.velocity[0]
    filt.set_limits(narrow)
    assert filt.limits is narrow
    states = [filt.step(np.full(3, 2.0)) for _ in range(1500)]
    dq = np.abs(np.array([s.dq for s in states]))
    # braked back within the new velocity limit, then kept there to the target
    inside = np.flatnonzero(np.all(dq <= narrow.velocity * (1 + 1e-9), axis=1))
    assert inside.size and np.all(np.diff(inside) == 1) and inside[-1] == len(states) - 1
    np.testing.assert_allclose(states[-1].q, 2.0, atol=1e-9)
    with pytest.raises(InvalidInput, match="3 joints"):
        filt.set_limits(make_limits(n=2))


def test_online_filter_needs_reset():
    filt = OnlineFilter(make_limits(n=2))
    with pytest.raises(InvalidInput, match="reset"):
        filt.step(np.zeros(2))


# -- sessions ------------------------------------------------------------------------------
def test_session_is_one_checked_trajectory():
    limits = make_limits(n=4)
    cycle = retime(sine_plan(4, 0.1, 1.25), limits, method="ruckig")
    home = np.zeros(4)
    full = session(home, cycle, 3, limits)
    assert full.check(limits, tol=TOL).ok
    labels = [label for label, _, _ in full.phases()]
    assert labels == ["approach", "technique", "retract"]
    runs = {label: (a, b) for label, a, b in full.phases()}
    a, b = runs["technique"]
    assert b - a == 3 * (cycle.n_samples - 1)
    np.testing.assert_array_equal(full.q[0], home)
    np.testing.assert_array_equal(full.q[-1], home)
    assert not np.any(full.dq[[0, -1]]) and not np.any(full.ddq[[0, -1]])
    # the approach ends in the cycle's (moving) start state
    np.testing.assert_array_equal(full.dq[a], cycle.dq[0])
    assert np.all(full.f_d[full.phase_mask("approach")] == 0)
    assert np.all(full.f_d[full.phase_mask("retract")][1:] == 0)
    assert full.meta["session"]["n_cycles"] == 3 and full.meta["session"]["periodic"]
    # gentler moves near the patient: the approach and retract keep the reduced limits
    gentle = limits.scaled(0.5, 0.3, 0.3)
    soft = session(home, cycle, 1, limits, move_limits=gentle)
    moves = soft.phase_mask("approach") | soft.phase_mask("retract")
    assert np.all(np.abs(soft.dq[moves]) <= gentle.velocity * (1 + TOL))
    assert np.all(np.abs(soft.ddq[moves]) <= gentle.acceleration * (1 + TOL))
    assert soft.meta["session"]["approach_duration"] > full.meta["session"]["approach_duration"]
    with pytest.raises(InvalidInput, match="move_limits"):
        session(home, cycle, 1, gentle, move_limits=limits)


def test_session_rests_in_contact_before_the_technique():
    """A dwell: the cycle is started at a contact sample where the arm is slowest, the
    approach ends there at rest, the tool rests ``dwell`` s at that sample's force (phase
    "contact"), and a Ruckig move brings it into the cycle's state; every limit holds."""
    limits = make_limits(n=4)
    cycle = retime(sine_plan(4, 0.1, 1.25), limits, method="ruckig")
    home = np.zeros(4)
    full = session(home, cycle, 2, limits, dwell=0.5)
    assert full.check(limits, tol=TOL).ok
    labels = [label for label, _, _ in full.phases()]
    assert labels == ["approach", "contact", "technique", "retract"]
    runs = {label: (a, b) for label, a, b in full.phases()}
    a, b = runs["contact"]
    rest = slice(a, a + int(round(0.5 / full.period)))
    assert not np.any(full.dq[rest]) and np.ptp(full.q[rest], axis=0).max() == 0.0
    assert np.all(full.f_d[a:b] == full.f_d[a])  # the force the technique starts with
    start = runs["technique"][0]
    speeds = np.linalg.norm(cycle.dq[:-1], axis=1)
    assert np.linalg.norm(full.dq[start]) <= speeds.min() + 1e-3 + 1e-9
    assert full.f_d[a] == pytest.approx(full.f_d[start])
    assert full.meta["session"]["dwell_duration"] >= 0.5
    # no dwell without contact
    no_force = dataclasses.replace(cycle, f_d=np.zeros(cycle.n_samples))
    assert "contact" not in {lab for lab, _, _ in session(home, no_force, 1, limits,
                                                          dwell=0.5).phases()}


def test_session_joins_a_non_periodic_cycle_with_transitions():
    limits = make_limits(n=3)
    cycle = retime(np.array([[0.0, 0.0, 0.0], [0.3, 0.2, -0.1]]), limits)
    full = session(np.zeros(3), cycle, 2, limits)
    assert [x for x, _, _ in full.phases()] == ["technique", "transition", "technique", "retract"]
    assert full.check(limits, tol=TOL).ok
    with pytest.raises(InvalidInput):
        session(np.zeros(3), cycle, 0, limits)
    with pytest.raises(InvalidInput):
        session(np.zeros(3), cycle, 2, limits, period=0.016)


# -- check ---------------------------------------------------------------------------------
def simple_trajectory(limits=None):
    limits = limits or make_limits(n=2)
    return retime(np.array([[0.0, 0.0], [0.4, -0.3]]), limits), limits


def test_check_reports_each_kind_of_violation():
    traj, limits = simple_trajectory()
    assert traj.check(limits).ok
    k = traj.n_samples // 2
    fast = simple_trajectory()[0]
    fast.dq[k, 1] = 1.5 * limits.velocity[1]
    found = {(v.sample, v.joint, v.quantity) for v in fast.check(limits).violations}
    assert (k, "joint_2", "velocity") in found
    bad = fast.check(limits).violations[0]
    assert "exceeds" in str(bad)
    nan = simple_trajectory()[0]
    nan.q[3, 0] = np.nan
    assert any(v.quantity == "nan" and v.sample == 3 for v in nan.check(limits).violations)
    late = simple_trajectory()[0]
    late.t[5] = late.t[4]
    quantities = {v.quantity for v in late.check(limits).violations}
    assert {"time", "period"} <= quantities
    odd = simple_trajectory()[0]
    odd.period, odd.t = 0.01, odd.t * 1.25
    assert any(v.quantity == "period" for v in odd.check(limits).violations)
    jumpy = simple_trajectory()[0]
    jumpy.q[k:, 0] += 0.05
    quantities = {v.quantity for v in jumpy.check(limits).violations}
    assert "position jump" in quantities or "velocity consistency" in quantities
    out = simple_trajectory()[0]
    out.q[:, 0] += 10.0
    assert any(v.quantity == "position" for v in out.check(limits).violations)
    jerky = simple_trajectory()[0]
    jerky.ddq[k, 0] += 0.5 * limits.acceleration[0]
    quantities = {v.quantity for v in jerky.check(limits).violations}
    assert "jerk" in quantities
    assert "jerk" not in {v.quantity for v in jerky.check(limits, jerk=False).violations}


# -- files ---------------------------------------------------------------------------------
@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from(["csv", "json"]))
def test_file_round_trip_is_exact(tmp_path_factory, seed, fmt):
    rng = np.random.default_rng(seed)
    k, n = int(rng.integers(1, 40)), int(rng.integers(1, 7))
    traj = Trajectory(
        t=np.arange(k) * PERIOD,
        q=rng.normal(size=(k, n)),
        dq=rng.normal(size=(k, n)),
        ddq=rng.normal(size=(k, n)) * 1e-7,
        f_d=rng.uniform(0, 50, k),
        phase=rng.choice(["approach", "technique", "retract"], k),
        period=PERIOD,
        joint_names=[f"j{i}" for i in range(n)],
        meta={"technique": "beat", "region": "lumbar", "nested": {"x": [1, 2.5]}},
    )
    path = tmp_path_factory.mktemp("rt") / f"traj.{fmt}"
    (traj.to_csv if fmt == "csv" else traj.to_json)(path)
    back = load_trajectory(path)
    assert back.equals(traj) and traj.equals(back)
    other = load_trajectory(path)
    other.q[0, 0] += 1e-9
    assert not other.equals(traj) and other.allclose(traj, rtol=0, atol=1e-8)


def test_retimed_session_survives_csv_and_json(tmp_path):
    limits = make_limits(n=4)
    cycle = retime(sine_plan(4, 0.1, 1.25), limits, method="ruckig")
    full = session(np.zeros(4), cycle, 2, limits)
    for name in ("s.csv", "s.json"):
        path = (
            full.to_csv(tmp_path / name) if name.endswith("csv") else full.to_json(tmp_path / name)
        )
        back = load_trajectory(path)
        assert back.equals(full)
        assert back.check(limits, tol=TOL).ok
    text = (tmp_path / "s.csv").read_text().splitlines()
    header = [line for line in text if not line.startswith("#")][0].split(",")
    assert header[:2] == ["t", "q_joint_1"] and header[-2:] == ["f_d", "phase"]
    assert "dq_joint_4" in header and "ddq_joint_1" in header
    assert not list(tmp_path.glob(".*.tmp"))  # atomic write left nothing behind


@pytest.mark.parametrize(
    "corrupt, problem",
    [
        (lambda lines: lines[:-1] + [lines[-1].rsplit(",", 3)[0]], "fields"),
        (
            lambda lines: [
                x.replace("technique", "technique,x", 1)
                if not x.startswith("#") and x[0].isdigit()
                else x
                for x in lines
            ],
            "fields",
        ),
        (
            lambda lines: (
                lines[:-2] + [",".join(["0.1", "abc"] + lines[-2].split(",")[2:])] + lines[-1:]
            ),
            "not a number",
        ),
        (lambda lines: [x for x in lines if not x.startswith("# period")], "period"),
        (
            lambda lines: [x.replace("1", "7") if x.startswith("# version") else x for x in lines],
            "version",
        ),
        (
            lambda lines: [
                x.replace("q_joint_1", "q_jointX") if x.startswith("t,") else x for x in lines
            ],
            "column",
        ),
        (lambda lines: [x for x in lines if x.startswith("#")], "column header"),
        (lambda lines: ["# meta: {oops"] + lines, "JSON"),
    ],
)
def test_corrupted_csv_is_reported(tmp_path, corrupt, problem):
    traj, _ = simple_trajectory()
    path = traj.to_csv(tmp_path / "t.csv")
    lines = path.read_text().splitlines()
    path.write_text("\n".join(corrupt(lines)) + "\n")
    with pytest.raises(FileFormatError, match=problem):
        load_trajectory(path)


#: A trajectory file as massage_opt has always written it (the shared CSV dialect).
OLD_FILE = """\
# format: "massage_opt.trajectory"
# version: 1
# period: 0.008
# joint_names: ["a", "b"]
# meta: {"nested": {"x": [1, 2.5]}, "technique": "press"}
t,q_a,q_b,dq_a,dq_b,ddq_a,ddq_b,f_d,phase
0.0,0.1,-0.2,0.0,0.0,0.0,0.0,0.0,approach
0.008,0.1,-0.2,0.0,0.0,0.0,0.0,12.5,technique
0.016,0.1,-0.2,0.0,0.0,0.0,0.0,nan,retract
"""


def test_trajectory_file_format_is_unchanged(tmp_path):
    path = tmp_path / "old.csv"
    path.write_text(OLD_FILE)
    traj = load_trajectory(path)
    assert traj.joint_names == ("a", "b") and traj.period == 0.008
    assert traj.meta == {"nested": {"x": [1, 2.5]}, "technique": "press"}
    assert list(traj.phase) == ["approach", "technique", "retract"]
    assert traj.f_d[1] == 12.5 and math.isnan(traj.f_d[2])
    assert traj.to_csv(tmp_path / "new.csv").read_text() == OLD_FILE  # byte for byte


@pytest.mark.parametrize(
    "edit, problem",
    [
        (lambda s: s.replace("# version: 1\n", "# version: 1\n# version: 1\n"),
         "line 3: header 'version' repeated \\(first on line 2\\)"),
        (lambda s: s.replace("# period: 0.008", "# period 0.008"),
         "line 3: header line without 'key: value'"),
        (lambda s: s.replace('"massage_opt.trajectory"', '"massage_opt.run_log"'),
         "not a trajectory file: format is 'massage_opt.run_log'"),
        (lambda s: s.replace("# joint_names: [\"a\", \"b\"]", "# joint_names: []"),
         "joint_names must be a non-empty list"),
        (lambda s: s.replace("12.5,technique", "12.5"), "line 8: 8 fields, expected 9"),
        (lambda s: s.replace("0.008,0.1", "0.008,x"), "line 8, column 'q_a': 'x' is not a number"),
        (lambda s: s.split("t,q_a")[0] + "t,q_a,q_b,dq_a,dq_b,ddq_a,ddq_b,f_d,phase\n",
         "no samples"),
        (lambda s: "\n" + s, "not a trajectory file: format is None"),
    ],
)  # fmt: skip
def test_trajectory_file_errors_name_line_and_column(tmp_path, edit, problem):
    path = tmp_path / "bad.csv"
    path.write_text(edit(OLD_FILE))
    with pytest.raises(FileFormatError, match=problem):
        load_trajectory(path)


def test_corrupted_json_is_reported(tmp_path):
    traj, _ = simple_trajectory()
    path = traj.to_json(tmp_path / "t.json")
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(FileFormatError, match="not valid JSON"):
        load_trajectory(path)
    doc = json.loads(text)
    doc["q"] = [row[:1] for row in doc["q"]]
    path.write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match="shape"):
        load_trajectory(path)
    del doc["dq"]
    path.write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match="dq"):
        load_trajectory(path)
    with pytest.raises(FileFormatError, match="does not exist"):
        load_trajectory(tmp_path / "missing.csv")


def test_loaded_nan_is_reported_not_hidden(tmp_path):
    traj, limits = simple_trajectory()
    traj.dq[2, 1] = np.nan
    back = load_trajectory(traj.to_csv(tmp_path / "nan.csv"))
    assert back.equals(traj)
    assert any(v.quantity == "nan" for v in back.check(limits).violations)


# -- sessions near the body (the real arm) ---------------------------------------------------
@pytest.fixture(scope="module")
def arm_cycle():
    """A synthetic press-like cycle on the Zu7: the palm 5 mm into the skin over the lumbar
    target, rocking about it (periodic, moving at its start), f_d 20-30 N."""
    import pinocchio as pin

    from massage_opt.model.body import default_scene
    from massage_opt.model.kinematics import solve_ik
    from massage_opt.model.robot import load_robot

    robot = load_robot()
    scene = default_scene(robot)
    target = scene.target("shenshu")
    down = np.diag([1.0, -1.0, -1.0])  # palm z into the body, x along the spine
    pose = pin.SE3(down, target.position - 0.005 * target.normal)
    q_contact = solve_ik(robot, scene.robot_base.inverse() * pose, "palm").q
    plan = sine_plan(6, 0.02, 0.5)
    plan.q = q_contact + (plan.q - plan.q[0]) * np.r_[1.0, 0, 0, 0, 0, 0]
    plan.dq = plan.dq * np.r_[1.0, 0, 0, 0, 0, 0]
    plan.ddq = plan.ddq * np.r_[1.0, 0, 0, 0, 0, 0]
    cycle = retime(plan, robot.limits, method="ruckig")
    cycle.info = PlanInfo("press", "palm", "lumbar")  # what a planned cycle carries
    return robot, scene, cycle


def _tool_speed_and_clearance(robot, scene, traj, frame="palm"):
    """Independent of the library: Pinocchio frame velocity and the scene's clearance."""
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId(frame)
    speed, clearance = [], []
    for q, dq in zip(traj.q, traj.dq, strict=True):
        pin.forwardKinematics(model, data, q, dq)
        pin.updateFramePlacement(model, data, fid)
        p = scene.robot_base.act(data.oMf[fid].translation)
        v = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
        speed.append(np.linalg.norm(v))
        clearance.append(p[2] - scene.surface_height(p[0], p[1]))
    return np.array(speed), np.array(clearance)


def test_session_keeps_the_near_body_speed_limit(arm_cycle):
    from massage_opt.errors import SpeedLimitExceeded
    from massage_opt.safety import SafetyLimits, check_plan

    robot, scene, cycle = arm_cycle
    limits = robot.limits
    assert cycle.meta["timing"]["exact"] and np.any(cycle.dq[0])  # starts in motion
    safety = SafetyLimits.from_scene(scene)
    # without the robot: one time-optimal move each way, far too fast at the skin
    fast = session(robot.q_home, cycle, 2, limits)
    with pytest.raises(SpeedLimitExceeded, match="lumbar") as info:
        check_plan(fast, safety, scene, robot)
    assert info.value.limit == pytest.approx(0.25) and info.value.requested > 0.4

    safe = session(robot.q_home, cycle, 2, limits, robot=robot, scene=scene)
    assert safe.check(limits, tol=TOL).ok
    assert [x for x, _, _ in safe.phases()] == ["approach", "technique", "retract"]
    np.testing.assert_array_equal(safe.q[[0, -1]], [robot.q_home, robot.q_home])
    assert not np.any(safe.dq[[0, -1]]) and not np.any(safe.ddq[[0, -1]])
    a, b = [(x, y) for label, x, y in safe.phases() if label == "technique"][0]
    np.testing.assert_array_equal(
        safe.q[a : b + 1 : cycle.n_samples - 1][:3], cycle.q[[0, -1, -1]]
    )
    np.testing.assert_array_equal(safe.dq[a], cycle.dq[0])
    speed, clearance = _tool_speed_and_clearance(robot, scene, safe)
    moves = ~safe.phase_mask("technique")
    near = moves & (clearance < 0.05)
    assert near.sum() > 20  # the descent and the ascent pass through the zone
    assert np.max(speed[near]) <= 0.25
    assert np.max(speed[moves]) > 0.4  # far from the body the moves keep the full limits
    # both moves stop at the 6 cm standoff above the skin over the cycle's ends
    stops = np.flatnonzero(moves & (np.linalg.norm(safe.dq, axis=1) == 0))
    assert np.sum(np.abs(clearance[stops] - 0.06) < 1e-3) == 2  # the skin curves
    report = check_plan(safe, safety, scene, robot)
    assert report.peak_speed_near_body <= 0.25 and report.speed_margin >= 0.0
    nb = safe.meta["session"]["near_body"]
    assert nb["ok"] and nb["approach"]["slow"]["peak_speed"] <= 0.225 + 1e-9
    assert safe.duration > fast.duration  # the price: the slow last stretch each way
    # without a scene: normal = palm -z, clearance measured from the cycle's tool points
    plain = session(robot.q_home, cycle, 1, limits, robot=robot)
    check_plan(plain, safety, scene, robot)
    with pytest.raises(InvalidInput, match="standoff"):
        session(robot.q_home, cycle, 1, limits, robot=robot, standoff=-0.1)


def test_toppra_retimes_a_path_with_holds():
    """A timed path that holds still (a press at its peak) has no geometry to parameterize
    over the hold; TOPPRA retiming collapses the hold and keeps the endpoints exact."""
    limits = JointLimits([-3] * 3, [3] * 3, 3.0, 10.0, 100.0)
    t = np.linspace(0.0, 3.0, 31)
    stroke = np.clip(np.sin(np.pi * t / 3.0) * 1.5, 0.0, 1.0)  # rises, holds at 1, falls
    q = np.outer(stroke, [0.3, -0.2, 0.1]) + 1e-9 * np.sin(40 * t)[:, None]  # solver wobble
    path = JointPath(q=q, t=t)
    collapsed = path.without_holds()
    assert collapsed.n_points < path.n_points and not collapsed.timed
    assert np.array_equal(collapsed.q[[0, -1]], q[[0, -1]])
    traj = retime(path, limits, method="toppra")
    assert traj.check(limits).ok
    assert np.allclose(traj.q[[0, -1]], q[[0, -1]], atol=1e-9)
    assert traj.duration >= min_duration(path, limits) - 1e-9


def test_a_retimed_plan_samples_its_desired_force_exactly(plans, robot):
    """The press's 0.25 s spike is a few knots wide: the trajectory samples the profile
    itself at every 8 ms, not the knots' interpolation."""
    plan = plans["press"]
    traj = retime(plan, robot.limits, method="ruckig")
    tau = traj.t / traj.meta["timing"]["time_scale"]  # plan time of each sample
    np.testing.assert_allclose(traj.f_d, plan.f_d_at(np.minimum(tau, plan.t[-1])), atol=1e-9)
    fine = plan.f_d_at(np.linspace(0.0, plan.t[-1], 100001))
    assert traj.f_d.max() == pytest.approx(fine.max(), abs=0.05)
    # between the knots: more than their interpolation shows
    assert fine.max() > np.interp(np.linspace(0.0, plan.t[-1], 100001), plan.t, plan.f_d).max()


# -- the controller's room -----------------------------------------------------------------
def test_the_correction_room_is_what_the_plan_leaves_ahead():
    """``correction_room``: at each contact sample the plan's use of a joint over the next
    lookahead plus the room is the limit (the room at least its floor), a plan at rest far
    from any motion leaves the whole limit, and ``whole()`` is the least room."""
    n, k = 2, 400
    t = np.arange(k) * PERIOD
    moving = (t >= 2.0) & (t < 2.4)
    ddq = np.where(moving[:, None], 3.0 * np.sin(2 * np.pi * (t[:, None] - 2.0) / 0.4), 0.0)
    ddq = ddq * np.ones(n)
    dq = np.cumsum(ddq, axis=0) * PERIOD
    q = np.cumsum(dq, axis=0) * PERIOD
    traj = Trajectory(t=t, q=q, dq=dq, ddq=ddq, f_d=np.full(k, 20.0),
                      phase=np.array(["technique"] * k), period=PERIOD,
                      joint_names=("a", "b"))  # fmt: skip
    limits = make_limits(n=n, a=4.0)
    room = correction_room(limits, traj, floor=0.1, lookahead=0.3)
    assert room.acceleration.shape == (k, n)
    ahead = int(round(0.3 / PERIOD))
    for i in range(k):
        used = np.abs(ddq[i:i + ahead + 1]).max(axis=0)
        expected = np.maximum(limits.acceleration - used, 0.1 * limits.acceleration)
        np.testing.assert_allclose(room.acceleration[i], expected, atol=1e-12)
    rest = t < 2.0 - 0.31  # more than the lookahead before the motion
    np.testing.assert_allclose(room.acceleration[rest], limits.acceleration[0])
    assert np.all(room.acceleration[t < 2.0][-10:] < limits.acceleration[0])  # it looks ahead
    whole = room.whole()
    np.testing.assert_allclose(whole.acceleration, room.acceleration.min(axis=0))
    assert whole.acceleration[0] == pytest.approx(1.0, abs=0.05)  # 4 - max|ddq| of 3



def test_the_correction_room_counts_the_retract_when_asked():
    """Out of contact the plan's use does not count (the approach at the limits would
    leave the landing's correction nothing), but the retract's does with ``retract``: the
    correction decays through it, and given the whole limit there it asked the shipped
    push's joint 2 for 1.44 of its jerk limit."""
    n, k = 1, 300
    t = np.arange(k) * PERIOD
    retract = t >= 1.2
    ddq = np.where(retract, 3.0, 0.0)[:, None] * np.ones(n)
    dq = np.cumsum(ddq, axis=0) * PERIOD
    q = np.cumsum(dq, axis=0) * PERIOD
    traj = Trajectory(t=t, q=q, dq=dq, ddq=ddq, f_d=np.where(retract, 0.0, 20.0),
                      phase=np.where(retract, "retract", "technique"), period=PERIOD,
                      joint_names=("a",))  # fmt: skip
    limits = make_limits(n=n, a=4.0)
    free = correction_room(limits, traj, floor=0.1, lookahead=0.3)
    counted = correction_room(limits, traj, floor=0.1, lookahead=0.3, retract=True)
    np.testing.assert_allclose(free.acceleration[retract], 4.0)
    np.testing.assert_allclose(counted.acceleration[retract], 1.0, atol=1e-12)  # 4 - 3
    # before the retract, the room looks ahead into it only when it counts
    just_before = (t < 1.2) & (t > 1.2 - 0.2)
    assert np.all(counted.acceleration[just_before] < 1.5)
    np.testing.assert_allclose(free.acceleration[just_before], 4.0)
    # the least room over the session (a strike's) is the contact's either way
    np.testing.assert_allclose(free.whole().acceleration, 4.0)
