"""The envelope a position-controlled arm cannot leave: how fast a body may move into the
tool before the protective stop can no longer keep the force under the limit.

A patient who pushes up into the hand, or a table that rises, loads the tissue at the
body's speed. The arm learns of it only through the force: the watchdog must see the rise
(the 100 Hz sensor, its rate check over three samples, one 8 ms control period), and the
stop must then accelerate the tool away within the arm's jerk and acceleration limits.
Until the tool moves out faster than the body moves in, the indentation grows.

:func:`body_speed_envelope` computes the largest such speed for one moment of a session,
offline and with plain numbers:

* the tissue is the region's Hunt–Crossley law ``F = k x^n (1 + lam xdot)``, at the
  indentation that gives the session's desired force at that moment;
* the body moves in along the surface normal at a constant speed ``v``;
* each control period the real :class:`~massage_opt.safety.Watchdog` is given the force a
  100 Hz sensor would have sampled; from the period after its trip, the tool follows the
  real :class:`~massage_opt.control.stop.ProtectiveStop`'s retract (at the arm's full
  limits), one period behind the command (the servo's interpolation);
* the peak force is the largest over the whole move of ``travel`` [m].

The envelope is the speed below which every speed keeps the peak at or under the region's
ISO/TS 15066 limit: a scan of speeds, then a bisection between the last safe one and the
first that is not. The peak does not grow monotonically with the speed: a fast rise trips
the watchdog's rate check early, while a slower one is caught only at the trip force,
from where the stop may not gain on the body before the limit; the scan
(:attr:`StopEnvelope.speeds`, :attr:`StopEnvelope.peaks`) shows it. The model ignores
what the admittance does before the trip (it gives way to the force: the real loop does a
little better) and the arm's tracking error beyond one period (worse); the simulated runs
either side of the envelope (``tests/test_faults.py``) bound both.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from massage_opt._validate import positive
from massage_opt.control.controller import CONTACT_FORCE
from massage_opt.control.stop import ProtectiveStop
from massage_opt.errors import InvalidInput
from massage_opt.model.body import Scene
from massage_opt.model.geometry import ToolOnBody
from massage_opt.model.kinematics import frame_pose
from massage_opt.safety.limits import SafetyLimits
from massage_opt.safety.watchdog import SafetyInput, Watchdog
from massage_opt.timing.trajectory import Trajectory
from massage_opt.units import FT300_RATE, SERVO_PERIOD

#: FT 300-S sample period [s].
SENSOR_PERIOD = 1.0 / FT300_RATE
#: The scanned body speeds [m/s] (log-spaced) and their number.
SCAN = (0.005, 2.0)
SCAN_POINTS = 40
#: The stiffest patient the library supports, times a region's nominal tissue [-].
STIFFEST_TISSUE = 3.0
#: How far past the skin a guarded approach would go unchecked [m] (beyond its brake).
GUARD_TRAVEL = 0.04


@dataclass(frozen=True)
class StopEnvelope:
    """The body speed the protective stop can handle at one moment of a session.

    Attributes:
        speed: The body speed into the tool [m/s] below which the peak force stays at or
            under ``limit`` (at every slower speed).
        limit: The region's force limit [N] (ISO/TS 15066).
        region: The region under the tool.
        force: The force at the moment [N] (the session's desired force there).
        t: The moment [s, session time].
        latency: From the body's first motion to the stop's first command at ``speed`` [s]
            (detection: sensor samples, the rate check, the control period).
        overshoot: Extra indentation at ``speed`` from the start of the motion to the
            moment the tool outruns the body [m].
        trip: The watchdog's first cause at ``speed``.
        speeds: The scanned body speeds [m/s].
        peaks: The peak force at each [N].
    """

    speed: float
    limit: float
    region: str
    force: float
    t: float
    latency: float
    overshoot: float
    trip: str
    speeds: np.ndarray
    peaks: np.ndarray

    def __str__(self) -> str:
        return (f"a body moving into the tool at up to {self.speed:.3f} m/s keeps the force "
                f"under {self.limit:.0f} N ({self.region}, from {self.force:.1f} N at "
                f"t = {self.t:.2f} s): the stop starts {1e3 * self.latency:.0f} ms after the "
                f"motion and the tissue gives {1e3 * self.overshoot:.1f} mm more")  # fmt: skip


@dataclass(frozen=True)
class _Outcome:
    peak: float
    latency: float
    overshoot: float
    trip: str


class _Retract:
    """The stop's tool displacement along the outward normal [m], period by period."""

    def __init__(self, robot: Any, tool: str, scene: Scene, q: np.ndarray, normal: np.ndarray,
                 period: float, horizon: int) -> None:  # fmt: skip
        stop = ProtectiveStop(robot, tool, normal, q, period=period, robot_base=scene.robot_base)
        base = scene.robot_base
        p0 = (base * frame_pose(robot, q, tool)).translation
        out = [0.0]
        for _ in range(horizon):
            p = (base * frame_pose(robot, stop.step(), tool)).translation
            out.append(float((p - p0) @ normal))
            if stop.done:
                break
        self.lift = np.asarray(out)

    def at(self, periods: int) -> float:
        return float(self.lift[min(max(periods, 0), self.lift.size - 1)])


class _Touch:
    """The controller's touch detection: the sampled force above
    :data:`~massage_opt.control.controller.CONTACT_FORCE` on three consecutive periods."""

    def __init__(self) -> None:
        self.count = 0

    def reset(self) -> None:
        self.count = 0

    def __call__(self, t: float, stamp: float, force: float) -> str | None:
        self.count = self.count + 1 if force > CONTACT_FORCE else 0
        return "touch" if self.count >= 3 else None


class _Trip:
    """The watchdog's trip, in contact, at the desired force ``f_d`` [N]."""

    def __init__(self, watchdog: Watchdog, q: np.ndarray, f_d: float) -> None:
        self.watchdog, self.q, self.f_d = watchdog, q, f_d

    def reset(self) -> None:
        self.watchdog.reset()

    def __call__(self, t: float, stamp: float, force: float) -> str | None:
        events = self.watchdog.check(SafetyInput(t, force, stamp, self.q, self.q, True, self.f_d))
        return events[0].cause if events else None


def _peak_force(v: float, *, tissue: Any, depth0: float, retract: _Retract,
                detect: Callable[[float, float, float], str | None], period: float,
                travel: float, delay: int) -> _Outcome:  # fmt: skip
    """The tool meets tissue moving in at ``v`` [m/s] (the body rising, or the tool
    descending: the same relative motion); from the period after ``detect`` says so, the
    tool follows the retract. The peak force, the latency, the extra indentation."""
    detect.reset()  # type: ignore[attr-defined]
    k_trip: int | None = None
    peak, trip, overshoot = 0.0, "none", 0.0
    horizon = int(math.ceil((travel / v + 2.0) / period))
    for k in range(horizon + 1):
        t = k * period
        body = min(v * t, travel)
        tool = retract.at(k - k_trip - delay) if k_trip is not None else 0.0
        depth = depth0 + body - tool
        rate = (v if v * t < travel else 0.0) - (
            (retract.at(k - k_trip - delay) - retract.at(k - k_trip - delay - 1)) / period
            if k_trip is not None else 0.0
        )  # fmt: skip
        force = float(tissue.force(depth, rate))
        peak = max(peak, force)
        overshoot = max(overshoot, depth - depth0)
        if k_trip is not None and rate <= 0.0 and body >= travel:
            break  # the body has stopped and the tool is moving away
        if k_trip is None:
            stamp = math.floor(t / SENSOR_PERIOD + 1e-9) * SENSOR_PERIOD
            body_then = min(v * stamp, travel)
            sampled = float(tissue.force(depth0 + body_then, v if v * stamp < travel else 0.0))
            cause = detect(t, stamp, sampled)
            if cause is not None:
                k_trip, trip = k, cause
    latency = ((k_trip + 1 + delay) * period) if k_trip is not None else math.inf
    return _Outcome(peak, latency, overshoot, trip)


def body_speed_envelope(
    session: Trajectory,
    robot: Any,
    scene: Scene,
    t: float,
    *,
    limits: SafetyLimits | None = None,
    travel: float = 0.04,
    delay_periods: int = 1,
    tolerance: float = 1e-3,
) -> StopEnvelope:
    """The largest body speed into the tool [m/s] at session time ``t`` [s] for which the
    protective stop keeps the tissue force under the region's limit (module docstring).

    Args:
        session: The planned session (its tool, region, desired force and joints).
        robot: The arm (kinematics and limits; the stop runs at its full limits).
        scene: The body (the region's tissue, the surface normal).
        t: The moment [s]; the tool must be in contact there (``f_d > 0``).
        limits: Safety limits (default: the scene's ISO/TS 15066 ones) for the watchdog
            and the limit.
        travel: How far the body moves [m] (4 cm).
        delay_periods: Control periods between a command and the arm being there.
        tolerance: Bisection tolerance on the speed [m/s].

    Raises:
        InvalidInput: ``t`` outside the session or where the plan is not in contact.
    """
    if session.info is None:
        raise InvalidInput("session", "a trajectory without plan info", "a planned session")
    period = float(session.period)
    if not 0.0 <= t <= session.duration:
        raise InvalidInput("t", t, f"a time in the session (0 to {session.duration:.2f} s)")
    k = int(round(t / period))
    f_d = float(session.f_d[k])
    if not f_d > 0.0:
        raise InvalidInput("t", t, "a moment in contact (the session's f_d > 0 there)")
    positive("travel", travel)
    tool = session.info.tool
    limits = SafetyLimits.from_scene(scene) if limits is None else limits
    here = ToolOnBody(robot, tool, scene).contact(session.q[k])
    region = here.region or session.info.region
    tissue = scene.region(region).tissue
    limit = limits.force_limit(region, tool)
    q = np.asarray(session.q[k], dtype=float)
    retract = _Retract(robot, tool, scene, q, here.normal, period, horizon=400)
    # quiet: each trial speed trips it, which is the model's answer, not a run's event
    watchdog = Watchdog(limits, robot.limits, period, region, tool, quiet=True)
    kwargs = dict(tissue=tissue, depth0=float(tissue.depth_for_force(f_d)), retract=retract,
                  detect=_Trip(watchdog, q, f_d), period=period, travel=travel,
                  delay=int(delay_periods))  # fmt: skip
    return _largest_safe_speed(kwargs, limit, region, f_d, float(session.t[k]), tolerance)


def guarded_contact_speed(
    robot: Any,
    scene: Scene,
    tool: str,
    q: Any,
    *,
    scale: float = STIFFEST_TISSUE,
    limits: SafetyLimits | None = None,
    period: float = SERVO_PERIOD,
    delay_periods: int = 1,
    tolerance: float = 1e-3,
) -> StopEnvelope:
    """The largest speed [m/s] at which the tool may meet the skin at the contact pose
    ``q`` [rad]: on the region's tissue times ``scale`` (the stiffest patient the library
    supports), the controller sees the touch (its 3 N on three periods) and the arm brakes
    and backs off at its full limits (the protective stop's retract), and the force stays
    under the region's trip level (the limit less the watchdog's margin). The session's
    approach meets the skin no faster (:func:`massage_opt.timing.session.session`'s
    ``contact_speed``).

    Returns:
        A :class:`StopEnvelope` whose ``limit`` is the trip level and ``trip`` is
        ``"touch"``.
    """
    positive("scale", scale)
    limits = SafetyLimits.from_scene(scene) if limits is None else limits
    q = np.asarray(q, dtype=float)
    here = ToolOnBody(robot, tool, scene).contact(q)
    if here.region is None:
        raise InvalidInput("q", "a pose over no body region", "the technique's contact pose")
    tissue = scene.region(here.region).tissue.scaled(scale)
    trip = limits.trip_force(here.region, tool)
    retract = _Retract(robot, tool, scene, q, here.normal, period, horizon=400)
    kwargs = dict(tissue=tissue, depth0=0.0, retract=retract, detect=_Touch(),
                  period=period, travel=GUARD_TRAVEL, delay=int(delay_periods))  # fmt: skip
    return _largest_safe_speed(kwargs, trip, here.region, 0.0, 0.0, tolerance)


def _largest_safe_speed(kwargs: dict[str, Any], limit: float, region: str, force: float,
                        t: float, tolerance: float) -> StopEnvelope:  # fmt: skip
    """Scan the speeds, then bisect between the last safe one and the first that is not."""
    speeds = np.geomspace(SCAN[0], SCAN[1], SCAN_POINTS)
    peaks = np.array([_peak_force(float(v), **kwargs).peak for v in speeds])
    unsafe = np.flatnonzero(peaks > limit)
    if unsafe.size == 0:
        low = high = float(speeds[-1])  # safe over the whole scan
    elif unsafe[0] == 0:
        raise InvalidInput("speed", SCAN[0], f"a force that can rise at {SCAN[0]} m/s "
                           f"without passing {limit:.0f} N")  # fmt: skip
    else:
        low, high = float(speeds[unsafe[0] - 1]), float(speeds[unsafe[0]])
    while high - low > tolerance:
        mid = 0.5 * (low + high)
        if _peak_force(mid, **kwargs).peak <= limit:
            low = mid
        else:
            high = mid
    at = _peak_force(low, **kwargs)
    return StopEnvelope(float(low), float(limit), region, force, t, float(at.latency),
                        float(at.overshoot), at.trip, speeds, peaks)  # fmt: skip


__all__ = [
    "GUARD_TRAVEL",
    "SCAN",
    "SENSOR_PERIOD",
    "STIFFEST_TISSUE",
    "StopEnvelope",
    "body_speed_envelope",
    "guarded_contact_speed",
]
