"""Control-loop watchdog: checks each control period, before a command is sent.

:class:`Watchdog` checks the measured force against the limit minus a margin (and where
the force rate is taking it), the force rate, the sensor's health (stale samples,
saturation, NaN, a value frozen bit-for-bit), whether the reading can be trusted (a re-tare
at the standoff that moved, a force that is not compressive along the surface normal), the
command (NaN, a jump larger than one period at the velocity limit, out of the joint range),
the desired force, and contact lost where contact is expected. Any trip latches: the
watchdog stays tripped until :meth:`Watchdog.restart` (or :meth:`Watchdog.reset`) is called
explicitly (ISO 13482: manual restart). On a trip the loop hands over to the protective
stop (:class:`massage_opt.control.stop.ProtectiveStop`).

The watchdog takes plain numbers and arrays (no PyBullet), so the same code runs against a
real arm's sensor stream.

The calls a control loop makes are in :mod:`massage_opt.safety`.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from massage_opt._validate import positive
from massage_opt.errors import InvalidInput
from massage_opt.model.limits import JointLimits
from massage_opt.planner.plan import PlanInfo
from massage_opt.safety.limits import SafetyLimits
from massage_opt.units import SERVO_PERIOD

log = logging.getLogger(__name__)

# Robotiq FT 300-S range (datasheet; docs/facts.md#ft-300-s-sensor) [N].
SENSOR_RANGE = 300.0
#: Largest shift of the wrist sensor's zero at a re-tare [N]: fifty times the FT 300-S's
#: 0.1 N noise, a quarter of a light press's force.
TARE_TOLERANCE = 5.0
#: How far [N] an in-contact reading may fall under the force the fitted tissue gives at
#: the measured depth. Over whole runs of the press on patients x0.3 to x3, on both tissue
#: models, the reading stayed within 2.6 N of it; a wrist that under-reads by 10 N
#: mid-press falls 9.7 N under it.
PLAUSIBLE_MARGIN = 5.0
#: Largest RMS misfit [N] of the contact dwell's readings to the tissue fitted to them (a
#: press). Over the shipped and the suite's press on patients x0.3 to x3, on both tissue
#: models, it was at most 0.57 N (1.03 N under ten times the sensor's noise); a wrist that
#: starts to under-read in the dwell leaves 2.1-2.7 N for 10 N (by its onset), 3.3 N for
#: 15 N and 1.7 N for 8 N (not caught); a x0.2 softening leaves 4.6-5.1 N.
FIT_TOLERANCE = 2.0


@dataclass(frozen=True)
class SafetyEvent:
    """One watchdog trip.

    Attributes:
        t: Time of the check [s].
        cause: One of :data:`CAUSES`.
        values: The numbers behind it (measured value, limit, ...), JSON-serializable.
    """

    t: float
    cause: str
    values: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """``{"t", "kind": "safety", "cause", "values"}``, as run logs store it."""
        return {"t": self.t, "kind": "safety", "cause": self.cause, "values": dict(self.values)}

    def __str__(self) -> str:
        values = ", ".join(
            f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in self.values.items()
        )
        return f"safety event at t = {self.t:.3f} s: {self.cause} ({values})"


CAUSES = (
    "command_jump",
    "command_limit",
    "command_nan",
    "contact_lost",
    "desired_force",
    "force_direction",
    "force_implausible",
    "force_limit",
    "force_rate",
    "sensor_frozen",
    "sensor_nan",
    "sensor_saturated",
    "sensor_timeout",
    "tare_shift",
)


@dataclass
class SafetyInput:
    """What the watchdog reads each control period (plain numbers: sim or real arm).

    Attributes:
        t: Time of this control period [s].
        force: Measured contact force along the pressing direction [N] (a scalar), or a
            force/wrench vector (its first three entries are the force [N]).
        sensor_stamp: Time at which that sample was taken [s] (None: never).
        q_command: Joint command about to be sent (n,) [rad].
        q_previous: Joint command sent in the previous period (n,) [rad].
        contact_expected: Whether the plan expects contact now.
        desired_force: Desired contact force now [N].
        region: Region under the tool (None: the watchdog's default region).
        sensor_value: The sensor's raw reading (e.g. its force vector [N]) if ``force`` is
            derived from it (projected on a normal that moves): the frozen, NaN and
            saturation checks then look at this value, bit for bit.
        normal: Outward unit surface normal under the tool (3,) (world), with ``force`` a
            vector: while contact is expected the force must push along it (the direction
            check).
        tare_shift: How far [N] the sensor's zero moved since the last tare, on the period
            the controller re-tares it at the standoff (None: no tare this period).
        expected_force: The compressive force [N] the patient's tissue gives at the tool's
            measured depth, from the controller's fit of it (None: no fit): a reading far
            under it is not believed (an under-reading sensor makes the arm press harder).
        fit_residual: The RMS misfit [N] of the readings the controller fitted that tissue
            to (None: no fit): a fit they miss by more than the watchdog's
            ``fit_tolerance`` was read off a sensor or a patient that changed under it.
    """

    t: float
    force: Any
    sensor_stamp: float | None
    q_command: Any
    q_previous: Any
    contact_expected: bool = False
    desired_force: float = 0.0
    region: str | None = None
    sensor_value: Any = None
    normal: Any = None
    tare_shift: float | None = None
    expected_force: float | None = None
    fit_residual: float | None = None


class Watchdog:
    """Checks every control period, before the command goes out; latches on a trip.

    Args:
        limits: Safety limits.
        joint_limits: Joint limits of the arm (velocity for the jump check, range).
        period: Control period [s].
        region: Default region under the tool.
        tool: Tool frame in contact.
        sensor_timeout: Largest age of the newest sensor sample [s] (MoveIt Servo's 0.1 s).
        sensor_range: Sensor range [N] (FT 300-S: 300 N); saturated at 98 % of it.
        frozen_time: Longest time a nonzero or in-contact reading may stay bit-identical [s].
        frozen_tolerance: Change [N] of the scalar ``force`` between periods below which it
            counts as unchanged, when no raw ``sensor_value`` is given (1e-3 N: a tenth of
            the FT 300-S resolution).
        contact_threshold: Force below which there is no contact [N].
        contact_loss_time: How long contact may be missing after it was made [s].
        contact_fraction: Contact counts as lost below ``max(contact_threshold,
            contact_fraction * f_d)`` [-].
        max_force_rate: Largest rise rate of the measured force [N/s] (default: the trip
            force per 25 ms).
        lookahead: Horizon [s] over which the current force rise may not cross the hard
            force limit (about three 8 ms periods: the stop's reaction time).
        jump_tolerance: Relative slack on the one-period velocity jump.
        tare_tolerance: Largest shift of the sensor's zero at a re-tare [N]
            (:data:`TARE_TOLERANCE`).
        direction_force: Force [N] above which its direction is judged (below it the
            payload's inertia and friction dominate).
        direction_cosine: Smallest cosine between the force and the outward normal while
            in contact (0.5: 60 degrees, twice the friction angle of skin, mu about 0.5).
        direction_samples: Consecutive new sensor samples in a wrong direction that trip
            (and under the expected force, for the plausibility check).
        plausible_margin: How far [N] the compressive reading may fall under the
            ``expected_force`` while it is above the contact-lost level.
        fit_tolerance: Largest ``fit_residual`` [N] (:data:`FIT_TOLERANCE`).
        quiet: Do not log the events (an offline model's trial runs, which trip it by
            design); they are recorded all the same.
    """

    def __init__(
        self,
        limits: SafetyLimits,
        joint_limits: JointLimits,
        period: float,
        region: str,
        tool: str,
        *,
        sensor_timeout: float = 0.1,
        sensor_range: float = SENSOR_RANGE,
        frozen_time: float = 0.2,
        frozen_tolerance: float = 1e-3,
        contact_threshold: float = 1.0,
        contact_loss_time: float = 0.1,
        contact_fraction: float = 0.2,
        max_force_rate: float | None = None,
        lookahead: float = 0.025,
        jump_tolerance: float = 0.05,
        tare_tolerance: float = TARE_TOLERANCE,
        direction_force: float = 10.0,
        direction_cosine: float = 0.5,
        direction_samples: int = 3,
        plausible_margin: float = PLAUSIBLE_MARGIN,
        fit_tolerance: float = FIT_TOLERANCE,
        quiet: bool = False,
    ) -> None:
        if not isinstance(limits, SafetyLimits):
            raise InvalidInput("limits", type(limits).__name__, "a SafetyLimits")
        if not isinstance(joint_limits, JointLimits):
            raise InvalidInput("joint_limits", type(joint_limits).__name__, "a JointLimits")
        self.limits = limits
        self.joint_limits = joint_limits
        self.period = positive("period", period)
        limits.force_limit(region, tool)  # validates both names
        self.region = region
        self.tool = tool
        self.sensor_timeout = positive("sensor_timeout", sensor_timeout)
        self.sensor_range = positive("sensor_range", sensor_range)
        self.frozen_time = positive("frozen_time", frozen_time)
        self.frozen_tolerance = positive("frozen_tolerance", frozen_tolerance, allow_zero=True)
        self.contact_threshold = positive("contact_threshold", contact_threshold)
        self.contact_loss_time = positive("contact_loss_time", contact_loss_time)
        self.contact_fraction = positive("contact_fraction", contact_fraction, allow_zero=True)
        if self.contact_fraction >= 1.0:
            raise InvalidInput("contact_fraction", contact_fraction, "a fraction in [0, 1)")
        self.max_force_rate = (
            None if max_force_rate is None else positive("max_force_rate", max_force_rate)
        )
        self.lookahead = positive("lookahead", lookahead, allow_zero=True)
        self.jump_tolerance = positive("jump_tolerance", jump_tolerance, allow_zero=True)
        self.tare_tolerance = positive("tare_tolerance", tare_tolerance)
        self.direction_force = positive("direction_force", direction_force)
        if not -1.0 < direction_cosine < 1.0:
            raise InvalidInput("direction_cosine", direction_cosine, "a cosine in (-1, 1)")
        self.direction_cosine = float(direction_cosine)
        if int(direction_samples) != direction_samples or direction_samples < 1:
            raise InvalidInput("direction_samples", direction_samples, "an integer >= 1")
        self.direction_samples = int(direction_samples)
        self.plausible_margin = positive("plausible_margin", plausible_margin)
        self.fit_tolerance = positive("fit_tolerance", fit_tolerance)
        self.quiet = bool(quiet)
        self.events: list[SafetyEvent] = []
        self.reset()

    # -- state ------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything (event log included) and re-arm; for a new session."""
        self.events = []
        self._rearm()

    def restart(self) -> None:
        """Re-arm after a protective stop, keeping the event log (explicit restart)."""
        if self.tripped:
            log.info("watchdog restarted after %d event(s)", len(self.events))
        self._rearm()

    def _rearm(self) -> None:
        self.tripped = False
        self._last_value: Any = None
        self._value_since: float | None = None
        self._samples: deque[tuple[float, float]] = deque(maxlen=3)  # (stamp, force)
        self._rate = 0.0
        self._contact_made = False
        self._no_contact_since: float | None = None
        self._t0: float | None = None
        self._wrong_direction = 0
        self._implausible = 0

    @property
    def first_trip(self) -> SafetyEvent | None:
        """The first event since the last restart/reset (None if none)."""
        return self.events[0] if self.events else None

    # -- the check --------------------------------------------------------------------
    def check(self, inp: SafetyInput | float, *args: Any, **kwargs: Any) -> list[SafetyEvent]:
        """Check one control period; returns the new events (empty: safe to send).

        Accepts a :class:`SafetyInput` or its fields
        ``(t, force, sensor_stamp, q_command, q_previous, contact_expected, ...)``.
        Once tripped, later checks return only command NaN events (the stop's commands
        are still screened) until :meth:`restart`.
        """
        if not isinstance(inp, SafetyInput):
            inp = SafetyInput(inp, *args, **kwargs)
        t = float(inp.t)
        if not math.isfinite(t):
            raise InvalidInput("t", inp.t, "a finite time [s]")
        events: list[tuple[str, dict[str, Any]]] = []
        events += self._check_command(inp)
        if not self.tripped:
            events += self._check_sensor_and_force(t, inp)
        out = [SafetyEvent(t, cause, values) for cause, values in events]
        if out:
            for e in out if not self.quiet else ():
                log.warning("safety event at t=%.3f s: %s %s", e.t, e.cause, e.values)
            self.events.extend(out)
            self.tripped = True
        return out

    def _check_command(self, inp: SafetyInput) -> list[tuple[str, dict[str, Any]]]:
        n = self.joint_limits.n
        q = np.asarray(inp.q_command, dtype=float).reshape(-1)
        q0 = np.asarray(inp.q_previous, dtype=float).reshape(-1)
        if q.shape != (n,) or q0.shape != (n,):
            raise InvalidInput("q_command", f"shapes {q.shape}, {q0.shape}", f"shape ({n},)")
        if not np.all(np.isfinite(q)):
            return [("command_nan", {"joint": int(np.flatnonzero(~np.isfinite(q))[0])})]
        if self.tripped:
            return []
        out: list[tuple[str, dict[str, Any]]] = []
        if np.all(np.isfinite(q0)):
            step = np.abs(q - q0)
            allowed = self.joint_limits.velocity * self.period * (1.0 + self.jump_tolerance)
            if np.any(step > allowed + 1e-12):
                j = int(np.argmax(step / allowed))
                out.append(
                    (
                        "command_jump",
                        {"joint": j, "step": float(step[j]), "max": float(allowed[j])},
                    )
                )
        lo, hi = self.joint_limits.lower, self.joint_limits.upper
        if np.any(q < lo) or np.any(q > hi):
            j = int(np.flatnonzero((q < lo) | (q > hi))[0])
            values = {"joint": j, "q": float(q[j]), "range": [float(lo[j]), float(hi[j])]}
            out.append(("command_limit", values))
        return out

    def _check_sensor_and_force(
        self, t: float, inp: SafetyInput
    ) -> list[tuple[str, dict[str, Any]]]:
        region = inp.region or self.region
        if region not in self.limits.regions:
            # Never crash the loop over a name: judge by the strictest region instead.
            log.warning("unknown region %r in the safety input; using the strictest", region)
            region = min(self.limits.regions, key=lambda r: self.limits.force_limit(r, self.tool))
        limit = self.limits.force_limit(region, self.tool)
        trip = self.limits.trip_force(region, self.tool)
        out: list[tuple[str, dict[str, Any]]] = []

        f_d = float(inp.desired_force)
        if not math.isfinite(f_d) or f_d > self.limits.plan_force(region, self.tool):
            plan = self.limits.plan_force(region, self.tool)
            out.append(("desired_force", {"f_d": f_d, "limit": plan, "region": region}))

        raw = np.asarray(inp.force, dtype=float).reshape(-1)
        if raw.size == 0:
            raise InvalidInput("force", inp.force, "a force [N] or a force/wrench vector")
        stamp = None if inp.sensor_stamp is None else float(inp.sensor_stamp)
        if self._t0 is None:
            self._t0 = t
        # No sample yet: the age counts from the first check (start-up grace).
        valid = stamp is not None and math.isfinite(stamp)
        age = t - cast(float, stamp) if valid else t - self._t0  # valid: stamp is a float
        if age > self.sensor_timeout or (stamp is not None and not valid):
            out.append(("sensor_timeout", {"age": age, "max": self.sensor_timeout}))
        value = raw if inp.sensor_value is None else np.asarray(inp.sensor_value, float).ravel()
        if not np.all(np.isfinite(raw)) or not np.all(np.isfinite(value)):
            out.append(("sensor_nan", {"value": [float(x) for x in value]}))
            return out  # nothing below can be judged on a NaN reading
        components = value[:3] if value.size >= 3 else value
        if components.size and np.max(np.abs(components)) >= 0.98 * self.sensor_range:
            peak = float(np.max(np.abs(components)))
            out.append(("sensor_saturated", {"value": peak, "range": self.sensor_range}))
        force = float(raw[0]) if raw.size == 1 else float(np.linalg.norm(raw[:3]))

        # Frozen: the raw reading (``sensor_value``, or ``force`` given as a vector)
        # bit-identical for too long. Without the raw reading, the
        # scalar force projected on a moving normal drifts by ~1e-4 N per period even when
        # the sensor is stuck, so it counts as unchanged within ``frozen_tolerance`` from
        # one period to the next (a live FT 300-S, 0.1 N noise at 0.01 N resolution, moves
        # more than that in almost every sample). An ideal simulated sensor may read an
        # exact 0 in free air, so only a nonzero or in-contact value counts.
        if inp.sensor_value is not None or value.size > 1:  # a raw vector reading
            key: Any = value.tobytes()
            same = key == self._last_value
        else:
            key = force
            same = self._last_value is not None and abs(force - self._last_value) <= (
                self.frozen_tolerance
            )
        if not same:
            self._value_since = t
        self._last_value = key
        if (
            same
            and (inp.contact_expected or abs(force) > self.contact_threshold)
            and t - cast(float, self._value_since) > self.frozen_time  # set when not same
        ):
            out.append(("sensor_frozen", {"value": force, "since": self._value_since}))

        # Rate: least-squares slope over the last three *new* samples (20 ms at 100 Hz; the
        # sensor is slower than the loop), so one outlier sample does not read as a ramp.
        fresh = valid and (not self._samples or cast(float, stamp) > self._samples[-1][0])
        if fresh:
            self._samples.append((cast(float, stamp), force))
            if len(self._samples) >= 2:
                ts = np.array([s for s, _ in self._samples])
                fs = np.array([f for _, f in self._samples])
                dt = ts - ts.mean()
                self._rate = float(dt @ (fs - fs.mean()) / (dt @ dt))
        max_rate = self.max_force_rate or trip / 0.025
        if force > trip:
            out.append(("force_limit", {"force": force, "trip": trip, "limit": limit}))
        elif self._rate > max_rate or force + max(self._rate, 0.0) * self.lookahead > limit:
            out.append(
                (
                    "force_rate",
                    {"force": force, "rate": self._rate, "max_rate": max_rate, "limit": limit},
                )
            )

        # Contact lost: only after contact was made while expected; "lost" is below a
        # fraction of f_d (the hand's inertia alone reads a few N on a moving wrist).
        if inp.contact_expected:
            lost_below = self._lost_below(f_d)
            if force >= self.contact_threshold:
                self._contact_made = True
            if force >= lost_below:
                self._no_contact_since = None
            elif self._contact_made:
                if self._no_contact_since is None:
                    self._no_contact_since = t
                elif t - self._no_contact_since > self.contact_loss_time:
                    values = {"force": force, "below": lost_below, "since": self._no_contact_since}
                    out.append(("contact_lost", values))
        else:
            self._contact_made, self._no_contact_since = False, None
        out += self._check_trust(t, inp, raw, fresh)
        return out

    def _lost_below(self, f_d: float) -> float:
        """The compressive force [N] under which contact counts as lost at desired ``f_d``."""
        return max(self.contact_threshold, self.contact_fraction * f_d)

    def _check_trust(
        self, t: float, inp: SafetyInput, raw: np.ndarray, fresh: bool
    ) -> list[tuple[str, dict[str, Any]]]:
        """Whether the reading can be believed: the re-tare, the force's direction, and its
        size against what the fitted tissue gives at the measured depth."""
        out: list[tuple[str, dict[str, Any]]] = []
        if inp.tare_shift is not None and not float(inp.tare_shift) <= self.tare_tolerance:
            out.append(("tare_shift", {"shift": float(inp.tare_shift),
                                       "max": self.tare_tolerance}))  # fmt: skip
        n = (None if inp.normal is None or raw.size < 3
             else np.asarray(inp.normal, dtype=float).reshape(-1)[:3])
        if n is not None:
            size = float(np.linalg.norm(raw[:3]))
            if fresh:  # judged once per sensor sample (the sensor is slower than the loop)
                wrong = (inp.contact_expected and size > self.direction_force
                         and float(raw[:3] @ n) < self.direction_cosine * size)  # fmt: skip
                self._wrong_direction = self._wrong_direction + 1 if wrong else 0
            if self._wrong_direction >= self.direction_samples:
                cosine = float(raw[:3] @ n) / size if size > 0 else 0.0
                out.append(("force_direction", {"force": size, "cosine": cosine,
                                                "min_cosine": self.direction_cosine}))  # fmt: skip
        if inp.fit_residual is not None and not float(inp.fit_residual) <= self.fit_tolerance:
            out.append(("force_implausible", {"fit_residual": float(inp.fit_residual),
                                              "max": self.fit_tolerance}))  # fmt: skip
        expected = inp.expected_force
        if expected is None:
            self._implausible = 0  # no fit to judge by: no run of samples under it
        elif fresh:
            # along the normal for a vector (its compressive part), else the scalar
            pressing = float(raw[:3] @ n) if n is not None else float(raw[0])
            # under the contact-lost level the contact check judges it (a body that drops
            # away reads the same as a sensor that lies)
            lost_below = self._lost_below(inp.desired_force)
            under = (inp.contact_expected and pressing >= lost_below
                     and pressing < float(expected) - self.plausible_margin)  # fmt: skip
            self._implausible = self._implausible + 1 if under else 0
            if self._implausible >= self.direction_samples:
                out.append(("force_implausible", {"force": pressing, "expected": float(expected),
                                                  "margin": self.plausible_margin}))  # fmt: skip
        return out


def default_watchdog(
    robot: Any, scene: Any, trajectory: Any, limits: SafetyLimits | None = None, **kwargs: Any
) -> Watchdog:
    """A :class:`Watchdog` for running ``trajectory`` (a Trajectory or Plan: its period and
    its ``info``'s tool and region) with ``limits`` (default: the scene's ISO limits);
    ``kwargs`` go to the Watchdog."""
    info = getattr(trajectory, "info", None)
    limits = SafetyLimits.from_scene(scene) if limits is None else limits
    if not isinstance(info, PlanInfo):
        raise InvalidInput("trajectory", type(trajectory).__name__,
                           "a plan or a planned trajectory (its info names the tool)")  # fmt: skip
    tool = info.tool
    region = info.region or next(iter(limits.regions))
    # A Trajectory's period is the control period; a Plan's is its cycle's, and the loop
    # then runs at the 8 ms servo period (docs/facts.md#zu7-arm).
    period = float(trajectory.period) if hasattr(trajectory, "phase") else SERVO_PERIOD
    return Watchdog(limits, robot.limits, period, region, tool, **kwargs)


__all__ = [
    "CAUSES",
    "SENSOR_RANGE",
    "TARE_TOLERANCE",
    "SafetyEvent",
    "SafetyInput",
    "Watchdog",
    "default_watchdog",
]
