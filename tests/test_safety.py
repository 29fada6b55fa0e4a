"""Safety layer: limits, plan check, watchdog (synthetic signals) and the protective stop.

Watchdog signals are synthetic: a 100 Hz sensor sampled by an 8 ms control loop, the
rates of the FT 300-S and the Zu7 (docs/facts.md#ft-300-s-sensor, docs/facts.md#zu7-arm).
Each trip cause is asserted to be detected within a stated number of control periods of
the fault's onset.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from massage_opt.control.stop import ProtectiveStop
from massage_opt.errors import (
    ForceLimitExceeded,
    InvalidInput,
    MassageOptError,
    SpeedLimitExceeded,
    UnknownFrame,
    UnknownName,
)
from massage_opt.model.body import default_scene
from massage_opt.model.limits import JointLimits
from massage_opt.planner.plan import PlanInfo
from massage_opt.safety import (
    CAUSES,
    ISO_TS_15066_QUASI_STATIC,
    SafetyInput,
    SafetyLimits,
    Watchdog,
    check_plan,
    iso_row,
)

PERIOD = 0.008  # Zu7 servo_j period [s]
SENSOR_PERIOD = 0.01  # FT 300-S at 100 Hz [s]
N = 6


@pytest.fixture(scope="module")
def limits() -> SafetyLimits:
    return SafetyLimits.from_scene(default_scene())


@pytest.fixture(scope="module")
def joints() -> JointLimits:
    return JointLimits(
        lower=np.full(N, -6.0), upper=np.full(N, 6.0), velocity=3.14, acceleration=8.0, jerk=60.0
    )


def make_watchdog(limits, joints, **kwargs) -> Watchdog:
    return Watchdog(limits, joints, PERIOD, region="lumbar", tool="palm", **kwargs)


def run(
    watchdog,
    force_of_t,
    duration,
    *,
    contact=True,
    f_d=30.0,
    command=None,
    onset=0.0,
    stamp_of_t=None,
):
    """Drive ``watchdog`` for ``duration`` [s]; return (period index of the first event
    after ``onset``, counted from the first period at or after onset, or None; events)."""
    q_prev = np.zeros(N)
    first = None
    k_onset = math.ceil(onset / PERIOD - 1e-9)
    for k in range(int(round(duration / PERIOD))):
        t = k * PERIOD
        stamp = math.floor(t / SENSOR_PERIOD + 1e-9) * SENSOR_PERIOD
        if stamp_of_t is not None:
            stamp = stamp_of_t(t, stamp)
        q = np.full(N, 1e-3 * math.sin(t)) if command is None else command(t, q_prev)
        events = watchdog.check(
            SafetyInput(
                t, force_of_t(stamp), stamp, q, q_prev, contact, f_d(t) if callable(f_d) else f_d
            )
        )
        if events and first is None:
            first = (k - k_onset, events)
        if watchdog.tripped:
            break
        q_prev = q
    return first


def clean_press(stamp: float) -> float:
    """A press-like force: 30 N +/- 12 N at 0.14 Hz, plus 0.1 N sensor noise (synthetic)."""
    rng = np.random.default_rng(int(stamp * 1000))
    return 30.0 + 12.0 * math.sin(2 * math.pi * 0.14 * stamp) + 0.1 * rng.standard_normal()


# ---------------------------------------------------------------------- limits


def test_limits_come_from_iso_ts_15066_annex_a(limits):
    assert limits.region("lumbar").max_force == 210.0
    assert limits.region("hip").max_force == 180.0
    assert iso_row("hip") == "pelvis" and iso_row("upper_back") == "back"
    assert ISO_TS_15066_QUASI_STATIC["abdomen"].max_force == 110.0
    # palm: the force limit binds; a very small tool area makes the pressure limit bind
    assert limits.force_limit("lumbar", "palm") == 210.0
    tiny = SafetyLimits(limits.regions, tool_area={"palm": 0.5})
    assert tiny.force_limit("upper_back", "palm") == pytest.approx(160.0 * 0.5)
    assert limits.trip_force("hip", "palm") == pytest.approx(0.8 * 180.0)
    assert limits.plan_force("hip", "palm") == pytest.approx(0.6 * 180.0)


def test_patient_limit_only_tightens(limits):
    tight = limits.tightened(60.0, region="lumbar")
    assert tight.force_limit("lumbar", "palm") == 60.0
    assert tight.force_limit("hip", "palm") == 180.0  # other regions untouched
    tighter = tight.tightened(40.0)
    assert tighter.force_limit("lumbar", "palm") == 40.0
    assert tighter.force_limit("hip", "palm") == 40.0
    with pytest.raises(InvalidInput, match="only tighten"):
        tight.tightened(80.0, region="lumbar")  # looser than the patient's 60 N
    with pytest.raises(InvalidInput, match="only tighten"):
        limits.tightened(250.0)  # looser than ISO's 210 N
    for bad in (0.0, -5.0, math.nan, math.inf):
        with pytest.raises(InvalidInput):
            limits.tightened(bad)
    with pytest.raises(UnknownName):
        limits.tightened(50.0, region="knee")
    assert limits.force_limit("lumbar", "palm") == 210.0  # the original is unchanged


@given(st.floats(min_value=1.0, max_value=400.0), st.floats(min_value=1.0, max_value=400.0))
@settings(max_examples=60, deadline=None)
def test_patient_limit_never_loosens(first, second):
    base = SafetyLimits.from_scene(default_scene())
    try:
        a = base.tightened(first)
    except InvalidInput:
        assert first > 180.0  # the lowest ISO limit of the scene (hip)
        return
    try:
        b = a.tightened(second)
    except InvalidInput:
        assert second > first
        return
    assert b.force_limit("lumbar", "palm") == min(first, second) <= first


def test_limits_reject_bad_fields(limits):
    for kwargs in (
        {"force_margin": 0.5},
        {"force_margin": -0.1},
        {"max_tool_speed": 0.0},
        {"near_distance": -1.0},
        {"tool_area": {"palm": 0.0}},
    ):
        with pytest.raises(InvalidInput):
            SafetyLimits(limits.regions, **kwargs)
    with pytest.raises(UnknownName, match="tool"):
        limits.force_limit("lumbar", "elbow")


def test_transient_speed_is_iso_a3_formula(limits):
    r = limits.region("lumbar")
    mu = 1.0 / (1.0 / r.body_mass + 1.0 / limits.robot_mass)
    assert limits.contact_speed("lumbar") == pytest.approx(2 * 210.0 / math.sqrt(mu * 35e3))
    assert limits.contact_speed("lumbar") > limits.max_tool_speed == 0.25


# ---------------------------------------------------------------------- watchdog


def test_clean_signals_do_not_trip(limits, joints):
    wd = make_watchdog(limits, joints)
    assert run(wd, clean_press, 5.0) is None
    assert not wd.tripped and wd.events == []


def test_noise_times_ten_does_not_trip(limits, joints):
    def noisy(stamp):
        rng = np.random.default_rng(int(stamp * 1000) + 7)
        return clean_press(stamp) + 1.0 * rng.standard_normal()

    assert run(make_watchdog(limits, joints), noisy, 5.0) is None


def test_force_over_trip_detected_in_one_period(limits, joints):
    wd = make_watchdog(limits, joints)
    onset = 1.0
    first = run(wd, lambda s: 170.0 if s >= onset else clean_press(s), 2.0, onset=onset)
    assert first is not None
    k, events = first
    assert k <= 2  # the 100 Hz sample lands at most one 8 ms period late
    assert events[0].cause == "force_limit"
    assert events[0].values["force"] == 170.0
    assert events[0].values["trip"] == pytest.approx(0.8 * 210.0)


def test_fast_force_rise_detected_before_the_limit(limits, joints):
    wd = make_watchdog(limits, joints)
    onset = 1.0

    def ramp(s):  # 30 N, then rising at 4000 N/s (a stiffening patient)
        return clean_press(s) + max(0.0, s - onset) * 4000.0

    k, events = run(wd, ramp, 2.0, onset=onset)
    assert events[0].cause in ("force_rate", "force_limit")
    # tripped while the force was still below the hard limit
    assert events[0].values["force"] < limits.force_limit("lumbar", "palm")
    assert k <= 6


def test_single_outlier_sample_is_not_a_ramp(limits, joints):
    # one sample 70 N high (below the 168 N trip), e.g. a vibration module stopping
    def outlier(s):
        return clean_press(s) + (70.0 if abs(s - 1.0) < 1e-9 else 0.0)

    assert run(make_watchdog(limits, joints), outlier, 2.0) is None


def test_sensor_timeout_detected(limits, joints):
    wd = make_watchdog(limits, joints)
    onset = 1.0

    def stale(t, stamp):
        return min(stamp, onset)

    k, events = run(wd, clean_press, 2.0, onset=onset, stamp_of_t=stale)
    assert events[0].cause == "sensor_timeout"
    assert k <= math.ceil(0.1 / PERIOD) + 1  # 13 periods


def test_sensor_nan_and_saturation_detected_in_one_period(limits, joints):
    onset = 0.5
    k, events = run(
        make_watchdog(limits, joints),
        lambda s: math.nan if s >= onset else clean_press(s),
        1.0,
        onset=onset,
    )
    assert events[0].cause == "sensor_nan" and k <= 2
    wd = Watchdog(limits, joints, PERIOD, "lumbar", "palm")
    events = wd.check(0.0, [0.0, 0.0, 299.0], 0.0, np.zeros(N), np.zeros(N), False)
    assert "sensor_saturated" in [e.cause for e in events]


def test_frozen_sensor_detected(limits, joints):
    onset = 1.0
    k, events = run(
        make_watchdog(limits, joints),
        lambda s: 31.25 if s >= onset else clean_press(s),
        2.0,
        onset=onset,
    )
    assert events[0].cause == "sensor_frozen"
    assert k <= math.ceil(0.2 / PERIOD) + 2  # 27 periods


def test_frozen_raw_value_detected_through_a_moving_projection(limits, joints):
    # the scalar force drifts (projected on a moving normal) but the raw vector is stuck
    wd = make_watchdog(limits, joints)
    vec = np.array([0.3, -0.2, 31.25])
    first = None
    for k in range(100):
        t = k * PERIOD
        stamp = math.floor(t / SENSOR_PERIOD + 1e-9) * SENSOR_PERIOD
        events = wd.check(
            SafetyInput(
                t, 31.25 + 1e-5 * k, stamp, np.zeros(N), np.zeros(N), True, 30.0, sensor_value=vec
            )
        )
        if events:
            first = (k, events[0])
            break
    assert first is not None and first[1].cause == "sensor_frozen"
    assert first[0] <= math.ceil(0.2 / PERIOD) + 1
    # without sensor_value: a drift below frozen_tolerance per period is still frozen...
    wd = make_watchdog(limits, joints)
    events = [
        wd.check(k * PERIOD, 31.25 + 1e-4 * k, k * PERIOD, np.zeros(N), np.zeros(N), True, 30.0)
        for k in range(40)
    ]
    assert any(e and e[0].cause == "sensor_frozen" for e in events)
    # ...but a live signal moving by the sensor's 0.01 N resolution is not
    wd = make_watchdog(limits, joints)
    for k in range(100):
        t = k * PERIOD
        f = 31.25 + 0.01 * (k % 2)
        assert wd.check(t, f, t, np.zeros(N), np.zeros(N), True, 30.0) == []


def test_exact_zero_in_free_air_is_not_frozen(limits, joints):
    assert run(make_watchdog(limits, joints), lambda s: 0.0, 2.0, contact=False, f_d=0.0) is None


@pytest.mark.parametrize(
    "after",
    [
        lambda s: 0.0,  # the body drops away
        # ... while the moving hand's inertia still reads +-3 N (synthetic)
        lambda s: 3.0 * math.sin(40.0 * s),
    ],
    ids=["zero", "inertial_wiggle"],
)
def test_contact_lost_detected(limits, joints, after):
    onset = 1.0
    k, events = run(
        make_watchdog(limits, joints),
        lambda s: after(s) if s >= onset else clean_press(s),
        2.0,
        onset=onset,
    )
    assert events[0].cause == "contact_lost"
    assert k <= math.ceil(0.1 / PERIOD) + 2


def _vector_run(watchdog, force_of_t, duration, normal, contact=True):
    """Drive ``watchdog`` with a force *vector* and the surface normal; return the first
    events and the time [s] of the check that raised them (or None, [])."""
    q = np.zeros(N)
    for k in range(int(round(duration / PERIOD))):
        t = k * PERIOD
        stamp = math.floor(t / SENSOR_PERIOD + 1e-9) * SENSOR_PERIOD
        force = np.asarray(force_of_t(stamp), dtype=float)
        events = watchdog.check(SafetyInput(t, force, stamp, q, q, contact, 30.0,
                                            sensor_value=force, normal=normal))  # fmt: skip
        if events:
            return t, events
    return None, []


def test_a_reading_far_under_the_fitted_tissue_trips_within_three_sensor_samples(limits, joints):
    """With the controller's expected force (the fitted tissue at the measured depth), a
    reading more than the margin (5 N) under it, while still above the contact-lost level,
    trips ``force_implausible`` after three new samples; within the margin, without an
    expected force, or under the contact-lost level (the contact check's case) it does
    not."""
    normal = np.array([0.0, 0.6, 0.8])
    onset = 1.0

    def go(offset, expected=True, duration=2.0):
        watchdog, q = make_watchdog(limits, joints), np.zeros(N)
        for k in range(int(round(duration / PERIOD))):
            t = k * PERIOD
            stamp = math.floor(t / SENSOR_PERIOD + 1e-9) * SENSOR_PERIOD
            true = clean_press(stamp)
            force = (true - (offset if stamp >= onset else 0.0)) * normal
            events = watchdog.check(SafetyInput(
                t, force, stamp, q, q, True, 30.0, sensor_value=force, normal=normal,
                expected_force=true if expected else None))  # fmt: skip
            if events:
                return t, events
        return None, []

    t, events = go(10.0)
    assert events[0].cause == "force_implausible", events
    assert events[0].values["expected"] - events[0].values["force"] > 5.0
    assert onset <= t <= onset + 3 * SENSOR_PERIOD + PERIOD
    assert go(4.0) == (None, [])  # within the margin
    assert go(10.0, expected=False) == (None, [])  # no fit: nothing to judge by
    t, events = go(39.0)  # reads next to nothing: lost contact, not a lie
    assert [e.cause for e in events] == ["contact_lost"], events
    with pytest.raises(InvalidInput):
        make_watchdog(limits, joints, plausible_margin=-1.0)


def test_a_fit_its_readings_miss_trips_at_once(limits, joints):
    """The controller's fit of the dwell's tissue comes with its RMS misfit: over the
    tolerance (2 N) the first period it is given trips ``force_implausible`` with the
    misfit; at or under it, or with no fit, nothing trips."""
    force, q = 30.0 * np.array([0.0, 0.0, 1.0]), np.zeros(N)

    def first(residual, **kwargs):
        watchdog = make_watchdog(limits, joints, **kwargs)
        return watchdog.check(SafetyInput(1.0, force, 1.0, q, q, True, 30.0,
                                          fit_residual=residual))  # fmt: skip

    events = first(2.5)
    assert [e.cause for e in events] == ["force_implausible"], events
    assert events[0].values == {"fit_residual": 2.5, "max": 2.0}
    assert first(2.0) == [] and first(None) == [] and first(2.5, fit_tolerance=3.0) == []
    assert first(float("nan"))[0].cause == "force_implausible"  # a NaN misfit is no fit
    with pytest.raises(InvalidInput):
        make_watchdog(limits, joints, fit_tolerance=0.0)


def test_a_force_against_the_normal_trips_within_three_sensor_samples(limits, joints):
    """While in contact the body can only push the tool out along the normal (within the
    friction cone): a reading that points into the body (a flipped sign) trips after three
    new 100 Hz samples; a push's friction inside 60 degrees, a pull below 10 N (the
    payload's inertia) or a reading off contact do not."""
    normal = np.array([0.0, 0.6, 0.8])  # the skin tilts, so the check is not on z alone
    onset = 1.0

    def press(stamp):
        return clean_press(stamp) * normal

    def flipped(stamp):
        return -press(stamp) if stamp >= onset else press(stamp)

    t, events = _vector_run(make_watchdog(limits, joints), flipped, 2.0, normal)
    assert events[0].cause == "force_direction" and events[0].values["cosine"] < -0.99
    assert onset <= t <= onset + 3 * SENSOR_PERIOD + PERIOD
    tangent = np.array([1.0, 0.0, 0.0])
    friction = lambda s: press(s) + 0.5 * clean_press(s) * tangent  # noqa: E731  mu = 0.5
    assert _vector_run(make_watchdog(limits, joints), friction, 2.0, normal) == (None, [])
    weak_pull = lambda s: -(8.0 + 0.1 * math.sin(40.0 * s)) * normal  # noqa: E731
    assert _vector_run(make_watchdog(limits, joints), weak_pull, 1.0, normal) == (None, [])
    off_contact = _vector_run(make_watchdog(limits, joints), flipped, 2.0, normal, False)
    assert off_contact == (None, [])
    for bad in ({"direction_cosine": 1.0}, {"direction_samples": 0},
                {"direction_force": -1.0}, {"tare_tolerance": 0.0}):  # fmt: skip
        with pytest.raises(InvalidInput):
            make_watchdog(limits, joints, **bad)


def test_a_re_tare_that_moved_the_zero_trips(limits, joints):
    """The controller re-tares the sensor at the standoff and reports how far its zero
    moved: beyond ``tare_tolerance`` (5 N) the watchdog trips before the tool touches."""
    from massage_opt.safety import TARE_TOLERANCE

    q = np.zeros(N)
    for shift, trips in ((0.3, False), (TARE_TOLERANCE, False), (19.7, True),
                         (math.nan, True)):  # fmt: skip
        dog = make_watchdog(limits, joints)
        events = dog.check(SafetyInput(0.5, np.zeros(3), 0.5, q, q, tare_shift=shift))
        assert bool(events) is trips and dog.tripped is trips, shift
        if trips:
            assert events[0].cause == "tare_shift" and events[0].values["max"] == TARE_TOLERANCE


def test_desired_force_spike_detected_in_one_period(limits, joints):
    onset = 1.0
    k, events = run(
        make_watchdog(limits, joints),
        clean_press,
        2.0,
        onset=onset,
        f_d=lambda t: 250.0 if t >= onset else 30.0,
    )
    assert events[0].cause == "desired_force" and k == 0
    assert events[0].values == {"f_d": 250.0, "limit": pytest.approx(126.0), "region": "lumbar"}


def test_command_nan_and_jump_detected_in_one_period(limits, joints):
    onset = 1.0

    def nan_cmd(t, q_prev):
        q = q_prev.copy()
        if t >= onset:
            q[2] = math.nan
        return q

    k, events = run(make_watchdog(limits, joints), clean_press, 2.0, onset=onset, command=nan_cmd)
    assert events[0].cause == "command_nan" and k == 0 and events[0].values["joint"] == 2

    def jump(t, q_prev):
        q = q_prev.copy()
        if t >= onset:
            q[4] += 1.2 * 3.14 * PERIOD  # 20 % faster than the velocity limit
        return q

    k, events = run(make_watchdog(limits, joints), clean_press, 2.0, onset=onset, command=jump)
    assert events[0].cause == "command_jump" and k == 0 and events[0].values["joint"] == 4

    # exactly at the velocity limit is fine
    def at_limit(t, q_prev):
        return q_prev + 3.14 * PERIOD * (1 if int(t / 0.5) % 2 else -1)

    assert run(make_watchdog(limits, joints), clean_press, 1.0, command=at_limit) is None


@given(
    st.lists(st.sampled_from([0.0, math.nan, math.inf, -math.inf, 0.3]), min_size=N, max_size=N)
)
@settings(max_examples=80, deadline=None)
def test_no_nan_command_passes(values):
    wd = Watchdog(
        SafetyLimits.from_scene(default_scene()),
        JointLimits(np.full(N, -6.0), np.full(N, 6.0), 3.14, 8.0, 60.0),
        PERIOD,
        "lumbar",
        "palm",
    )
    q = np.array(values) * 1e-3
    events = wd.check(0.0, 20.0, 0.0, q, np.zeros(N), True, 20.0)
    if not np.all(np.isfinite(q)):
        assert wd.tripped and events[0].cause == "command_nan"
    # once tripped, a NaN command is still flagged
    wd.tripped = True
    assert wd.check(0.01, 20.0, 0.01, np.full(N, math.nan), np.zeros(N), True)[0].cause == (
        "command_nan"
    )


def test_trip_latches_until_explicit_restart(limits, joints):
    wd = make_watchdog(limits, joints)
    wd.check(0.0, 200.0, 0.0, np.zeros(N), np.zeros(N), True, 30.0)
    assert wd.tripped and wd.first_trip.cause == "force_limit"
    for k in range(1, 50):  # fine signals afterwards do not re-arm it
        t = k * PERIOD
        assert wd.check(t, 30.0, t, np.zeros(N), np.zeros(N), True, 30.0) == []
        assert wd.tripped
    wd.restart()
    assert not wd.tripped and len(wd.events) == 1  # restart keeps the log
    assert wd.check(1.0, 30.0, 1.0, np.zeros(N), np.zeros(N), True, 30.0) == []
    wd.reset()
    assert wd.events == [] and not wd.tripped


def test_event_causes_are_documented(limits, joints):
    wd = make_watchdog(limits, joints)
    events = wd.check(0.0, math.nan, None, np.full(N, math.nan), np.zeros(N), True, 500.0)
    assert {e.cause for e in events} <= set(CAUSES)
    assert {"command_nan", "sensor_nan", "desired_force"} <= {e.cause for e in events}


def test_watchdog_rejects_bad_construction(limits, joints):
    with pytest.raises(InvalidInput):
        Watchdog(limits, joints, 0.0, "lumbar", "palm")
    with pytest.raises(UnknownName):
        Watchdog(limits, joints, PERIOD, "knee", "palm")
    with pytest.raises(UnknownName):
        Watchdog(limits, joints, PERIOD, "lumbar", "elbow")
    with pytest.raises(InvalidInput):
        Watchdog(limits, joints, PERIOD, "lumbar", "palm", sensor_timeout=-1.0)
    wd = make_watchdog(limits, joints)
    with pytest.raises(MassageOptError):
        wd.check(0.0, 1.0, 0.0, np.zeros(3), np.zeros(N), False)
    with pytest.raises(InvalidInput):
        wd.check(math.nan, 1.0, 0.0, np.zeros(N), np.zeros(N), False)


# ------------------------------------------------------ plan check and protective stop


def q_at(robot, scene, x, y, lift=0.0, q0=None):
    """Joint configuration with the palm on the skin at (x, y) [m], ``lift`` [m] above it,
    pressing along the inward normal."""
    import pinocchio as pin

    from massage_opt.model.kinematics import solve_ik

    n = scene.surface_normal(x, y)
    z = -n
    ax = np.cross([0.0, 1.0, 0.0], z)
    ax /= np.linalg.norm(ax)
    world = pin.SE3(
        np.column_stack([ax, np.cross(z, ax), z]), scene.surface_point(x, y) + lift * n
    )
    return solve_ik(
        robot,
        scene.robot_base.inverse() * world,
        "palm",
        q0=q0 if q0 is not None else robot.q_home,
    ).q


def trajectory(robot, qs, period, f_d, phase, info=None):

    from massage_opt.timing.trajectory import Trajectory

    qs = np.asarray(qs)
    t = np.arange(len(qs)) * period
    dq = np.gradient(qs, t, axis=0)
    return Trajectory(
        t,
        qs,
        dq,
        np.gradient(dq, t, axis=0),
        np.broadcast_to(f_d, len(t)),
        np.broadcast_to(phase, len(t)),
        period,
        robot.joint_names,
        {},
        PlanInfo("press", "palm", "lumbar") if info is None else info,
    )


def test_check_plan_passes_and_rejects_force_naming_region_limit_value(robot, scene, limits):
    q = q_at(robot, scene, 0.40, 0.05)
    ok = check_plan(trajectory(robot, [q] * 100, PERIOD, 100.0, "technique"), limits, scene, robot)
    assert ok.ok and ok.peak_force == {"lumbar": 100.0}
    assert ok.force_margin == pytest.approx(126.0 - 100.0)
    with pytest.raises(ForceLimitExceeded) as err:
        # a ramp to 150 N: the error reports the peak request, not the first sample over
        ramp = np.linspace(0.0, 150.0, 100)
        check_plan(trajectory(robot, [q] * 100, PERIOD, ramp, "technique"), limits, scene, robot)
    assert (err.value.region, err.value.requested) == ("lumbar", 150.0)
    assert "sample 99" in str(err.value)
    assert err.value.limit == pytest.approx(126.0)
    assert "lumbar" in str(err.value) and "150" in str(err.value) and "126" in str(err.value)
    # a patient limit tightens the plan limit
    with pytest.raises(ForceLimitExceeded) as err:
        check_plan(
            trajectory(robot, [q] * 10, PERIOD, 50.0, "technique"),
            limits.tightened(60.0, "lumbar"),
            scene,
            robot,
        )
    assert err.value.limit == pytest.approx(0.6 * 60.0)
    # the region is the one under the tool: the hip allows less
    q_hip = q_at(robot, scene, 0.66, 0.10)
    with pytest.raises(ForceLimitExceeded) as err:
        check_plan(
            trajectory(robot, [q_hip] * 10, PERIOD, 110.0, "technique"), limits, scene, robot
        )
    assert err.value.region == "hip" and err.value.limit == pytest.approx(108.0)


def test_check_plan_rejects_fast_motion_near_the_body(robot, scene, limits):
    # 10 cm along the spine, 2 cm above the skin, in 0.2 s: about 0.5 m/s > 0.25 m/s
    q0 = q_at(robot, scene, 0.36, 0.05, lift=0.02)
    q1 = q_at(robot, scene, 0.46, 0.05, lift=0.02, q0=q0)
    s = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, 26))
    qs = q0 + s[:, None] * (q1 - q0)
    with pytest.raises(SpeedLimitExceeded) as err:
        check_plan(trajectory(robot, qs, PERIOD, 0.0, "approach"), limits, scene, robot)
    assert err.value.region == "lumbar" and err.value.limit == 0.25
    assert 0.25 < err.value.requested < 1.0
    # the same motion 1 m higher is not near the body
    far = check_plan(
        trajectory(robot, [q_at(robot, scene, 0.40, 0.05, lift=0.3)] * 5, PERIOD, 0.0, "approach"),
        limits,
        scene,
        robot,
    )
    assert far.peak_speed_near_body == 0.0
    # slow enough (2 s) passes
    s = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, 251))
    slow = check_plan(
        trajectory(robot, q0 + s[:, None] * (q1 - q0), PERIOD, 0.0, "approach"),
        limits,
        scene,
        robot,
    )
    assert 0.05 < slow.peak_speed_near_body < 0.25


def test_check_plan_rejects_malformed_plans(robot, scene, limits):
    q = q_at(robot, scene, 0.40, 0.05)
    no_tool = PlanInfo("press", "", "lumbar")
    traj = trajectory(robot, [q] * 10, PERIOD, 10.0, "technique", info=no_tool)
    with pytest.raises(InvalidInput, match="tool"):
        check_plan(traj, limits, scene, robot)
    with pytest.raises(UnknownName, match="tool"):
        check_plan(traj, limits, scene, robot, tool="elbow")
    with pytest.raises(InvalidInput):
        check_plan("not a plan", limits, scene, robot)
    traj.f_d[3] = math.nan
    with pytest.raises(InvalidInput):
        check_plan(traj, limits, scene, robot, tool="palm")


def test_protective_stop_retracts_along_the_normal_then_holds(robot, scene):
    from massage_opt.model.kinematics import frame_pose

    normal = scene.surface_normal(0.40, 0.05)
    q = q_at(robot, scene, 0.40, 0.05)
    stop = ProtectiveStop(
        robot, "palm", normal, q, period=PERIOD, clearance=0.05, robot_base=scene.robot_base
    )
    p0 = (scene.robot_base * frame_pose(robot, q, "palm")).translation
    q_prev, lift = q, []
    for _ in range(150):
        q_cmd = stop.step()
        assert np.all(np.isfinite(q_cmd))
        # jerk-limited: never more than one period at the velocity limit
        assert np.all(np.abs(q_cmd - q_prev) <= robot.limits.velocity * PERIOD + 1e-12)
        d = (scene.robot_base * frame_pose(robot, q_cmd, "palm")).translation - p0
        lift.append(float(d @ normal))
        assert np.linalg.norm(d - (d @ normal) * normal) < 3e-3  # along the normal (< 3 mm)
        q_prev = q_cmd
    assert stop.done and stop.steps < 100  # 5 cm in well under 0.8 s
    assert lift[-1] == pytest.approx(0.05, abs=1e-4)
    assert np.all(np.diff(lift) > -1e-6)  # moving away from the body only
    assert lift[4] > 0.0  # unloading starts at once
    held = stop.step()
    assert np.array_equal(held, stop.step())  # holds


def test_protective_stop_from_a_moving_state_is_limited(robot, scene):
    normal = scene.surface_normal(0.40, 0.05)
    q = q_at(robot, scene, 0.40, 0.05)
    dq = np.full(robot.nq, 5.0)  # beyond the velocity limit: clipped, not an error
    stop = ProtectiveStop(
        robot, "palm", normal, q, dq=dq, period=PERIOD, robot_base=scene.robot_base
    )
    qs = np.array([stop.step() for _ in range(200)])
    assert np.all(np.isfinite(qs)) and stop.done
    with pytest.raises(InvalidInput):
        ProtectiveStop(robot, "palm", [0.0, 0.0, 0.0], q)
    with pytest.raises(InvalidInput):
        ProtectiveStop(robot, "palm", normal, np.full(robot.nq, math.nan))
    with pytest.raises(UnknownFrame):
        ProtectiveStop(robot, "elbow", normal, q)


def test_protective_stop_at_another_period(robot, scene):
    # Any multiple of the 8 ms servo_j period (16 ms here) runs through the timing stage's
    # Ruckig filter with the same limits; 5 ms, which servo_j cannot stream, is refused.
    from massage_opt.model.kinematics import frame_pose

    normal = scene.surface_normal(0.40, 0.05)
    q = q_at(robot, scene, 0.40, 0.05)
    stop = ProtectiveStop(robot, "palm", normal, q, period=0.016, robot_base=scene.robot_base)
    qs = np.array([stop.step() for _ in range(200)])
    assert stop.done and np.all(
        np.abs(np.diff(qs, axis=0)) <= robot.limits.velocity * 0.016 + 1e-12
    )
    p0 = (scene.robot_base * frame_pose(robot, q, "palm")).translation
    p1 = (scene.robot_base * frame_pose(robot, qs[-1], "palm")).translation
    assert (p1 - p0) @ normal == pytest.approx(0.05, abs=1e-4)
    with pytest.raises(InvalidInput, match="period"):
        ProtectiveStop(robot, "palm", normal, q, period=0.005, robot_base=scene.robot_base)


def test_default_watchdog_from_a_trajectory(robot, scene, limits):
    from massage_opt.safety import default_watchdog

    q = q_at(robot, scene, 0.40, 0.05)
    traj = trajectory(robot, [q] * 5, 0.016, 10.0, "technique")
    wd = default_watchdog(robot, scene, traj)
    assert (wd.period, wd.region, wd.tool) == (0.016, "lumbar", "palm")
    assert wd.limits.force_limit("lumbar", "palm") == 210.0
    tight = default_watchdog(robot, scene, traj, limits.tightened(50.0))
    assert tight.limits.trip_force("lumbar", "palm") == pytest.approx(40.0)
    traj.info = None  # a bare trajectory names no tool
    with pytest.raises(InvalidInput, match="tool"):
        default_watchdog(robot, scene, traj)


def test_unknown_region_in_the_loop_uses_the_strictest(limits, joints):
    wd = make_watchdog(limits, joints)
    # 150 N: below the lumbar trip (168 N), above the hip's (144 N)
    events = wd.check(
        SafetyInput(0.0, 150.0, 0.0, np.zeros(N), np.zeros(N), True, 30.0, region="knee")
    )
    assert events and events[0].cause == "force_limit"
    assert events[0].values["trip"] == pytest.approx(144.0)


def test_event_is_json_serializable_and_readable(limits, joints):
    import json

    wd = make_watchdog(limits, joints)
    (event,) = wd.check(0.0, 200.0, 0.0, np.zeros(N), np.zeros(N), True, 30.0)
    doc = json.loads(json.dumps(event.to_dict()))
    assert doc["cause"] == "force_limit" and doc["kind"] == "safety"
    assert str(event).startswith("safety event at t = 0.000 s: force_limit (force=200")


def test_a_stop_mid_strike_brakes_from_the_commanded_state(prepared):
    """The beat's fist tripped in the tissue on its way down: the stop starts from the command's
    position, velocity *and* acceleration (the plan is already braking for the strike's
    bottom), so the fist goes no deeper than the planned bottom; a stop from the velocity
    alone (acceleration taken as 0) brakes late and goes millimetres deeper."""
    from massage_opt.control.controller import MassageController, Observation
    from massage_opt.model.geometry import ToolOnBody

    run = prepared["beat"]
    session, robot, scene = run.session, run.robot, run.scene
    on_body = ToolOnBody(robot, session.info.tool, scene)

    def depth(q):  # below the skin at rest, along the normal [m]
        here = on_body.contact(q)
        return -here.height * float(here.normal[2])

    planned = np.array([depth(q) for q in session.q])
    strikes = np.flatnonzero(np.diff((session.f_d > 0.5).astype(int)) == 1) + 1
    tech = strikes[session.phase[strikes] == "technique"]
    k0 = int(tech[1])  # the second strike of the technique phase
    bottom = k0 + int(np.argmax(planned[k0 : k0 + 60]))
    k_trip = bottom - 6  # 48 ms before the bottom: in the tissue, braking hard
    speed = (planned[k_trip + 1] - planned[k_trip]) / session.period
    assert speed > 0.05 and planned[k_trip] > 0  # still moving in at > 5 cm/s

    deepest = {}
    for name, keep_acceleration in (("full state", True), ("velocity only", False)):
        ctrl = MassageController(session, robot, scene, payload_mass=1.9)
        for k in range(k_trip + 1):
            cmd = ctrl.step(Observation(k * session.period, np.zeros(3), k * session.period))
        if not keep_acceleration:
            ctrl._ddq_prev = np.zeros(robot.nq)
        ctrl.request_stop()
        reached = []
        for k in range(k_trip + 1, k_trip + 150):
            cmd = ctrl.step(Observation(k * session.period, np.zeros(3), k * session.period))
            assert cmd.phase == "protective_stop"
            reached.append(depth(cmd.q))
        deepest[name] = max(reached)
    assert deepest["full state"] <= planned[bottom] + 1e-3, deepest
    assert deepest["velocity only"] > deepest["full state"] + 2e-3, deepest


# ------------------------------------------------------------- what the commands asked


def _cubic_path(limits, period=0.008, seconds=2.0, share=0.5):
    """Joint commands along a smooth sine at ``share`` of every limit."""
    t = np.arange(0.0, seconds, period)
    w = 2.0 * np.pi
    # amplitude so that velocity, acceleration and jerk all stay at `share` of the limits
    amp = share * np.min(np.stack([limits.velocity / w, limits.acceleration / w**2,
                                   limits.jerk / w**3]), axis=0)  # fmt: skip
    mid = 0.5 * (limits.lower + limits.upper)
    return t, mid + amp * np.sin(w * t)[:, None]


def test_command_use_measures_a_smooth_path_within_the_limits(robot):
    from massage_opt.safety import command_use

    t, q = _cubic_path(robot.limits)
    use = command_use(q, 0.008, robot.limits, t)
    assert use.ok and use.over == 0 and use.samples == len(t)
    shares = [use.velocity, use.acceleration, use.jerk]
    assert max(shares) > 0.45 and all(s <= 0.5 + 1e-9 for s in shares)  # differences average
    assert use.to_dict()["ok"] is True
    assert "commands used up to" in str(use)


def test_command_use_finds_a_step_and_names_its_joint_and_time(robot):
    from massage_opt.safety import CommandUse, command_use

    t, q = _cubic_path(robot.limits)
    q[100:, 2] += 0.01  # a 10 mrad step in joint 3 at t = 0.8 s
    use = command_use(q, 0.008, robot.limits, t)
    assert not use.ok and use.over >= 3  # the step and the differences after it
    assert use.jerk > 100.0 and use.joints["jerk"] == robot.limits.names[2]
    assert abs(use.times["velocity"] - t[99]) < 1e-12
    assert "over 1.10 of a limit" in str(use) and CommandUse.from_dict(use.to_dict()) == use


def test_command_use_rejects_what_it_cannot_judge(robot):
    from massage_opt.safety import command_use

    n = robot.limits.n
    with pytest.raises(InvalidInput, match="at least 4"):
        command_use(np.zeros((3, n)), 0.008, robot.limits)
    bad = np.zeros((10, n))
    bad[4, 1] = np.nan
    with pytest.raises(InvalidInput):
        command_use(bad, 0.008, robot.limits)
    with pytest.raises(InvalidInput):
        command_use(np.zeros((10, n + 1)), 0.008, robot.limits)
