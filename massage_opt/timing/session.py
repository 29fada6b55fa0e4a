"""A whole massage session as one trajectory: approach, N technique cycles, retract.

With the robot given, the session is safe near the body by construction: the approach
runs at the full limits to a standoff pose above the cycle's first pose (along the
surface normal), then descends slowly enough that the tool stays below the near-body
speed limit (0.25 m/s within 5 cm of the skin, ISO 10218-1 §5.6, the limit
:func:`massage_opt.safety.check_plan` applies); the retract mirrors it.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Any

import numpy as np

from massage_opt._validate import finite_array, positive
from massage_opt.errors import InvalidInput
from massage_opt.model.geometry import ToolOnBody
from massage_opt.model.limits import JointLimits
from massage_opt.timing.near_body import (
    NEAR_BODY_DISTANCE,
    NEAR_BODY_SPEED,
    speed_limited_move,
    standoff_configuration,
)
from massage_opt.timing.retime import CHECK_TOL
from massage_opt.timing.ruckig_retime import JointState, point_to_point
from massage_opt.timing.trajectory import Trajectory, concatenate, hold, validate_period

log = logging.getLogger(__name__)

# States closer than this (q [rad], dq [rad/s], ddq [rad/s^2]) chain without a transition.
_CHAIN_TOL = 1e-9
# Joint speeds within this of the cycle's slowest [rad/s] count as at rest for the dwell.
_STILL = 1e-3
# Clearance of the standoff pose above the skin [m]: 1 cm outside the near-body zone.
STANDOFF = 0.06
#: Rest on the body before a force-controlled technique [s]: the admittance loop settles
#: the first contact (about 3 time constants b/k of the loop on the lumbar tissue).
CONTACT_DWELL = 1.5
#: Clearance above the skin [m] from which a guarded approach descends at its contact
#: speed (the controller counts a force as touch from 1 cm: NEAR_SKIN).
GUARD_CLEARANCE = 0.01


def session(
    approach_from,
    cycle: Trajectory,
    n_cycles: int,
    limits: JointLimits,
    period: float | None = None,
    *,
    retract_to=None,
    move_limits: JointLimits | None = None,
    check: bool = True,
    robot: Any = None,
    scene: Any = None,
    tool: str | None = None,
    standoff: float = STANDOFF,
    near_speed: float = NEAR_BODY_SPEED,
    near_distance: float = NEAR_BODY_DISTANCE,
    speed_margin: float = 0.1,
    dwell: float = 0.0,
    contact_speed: float | None = None,
) -> Trajectory:
    """Join an approach, ``n_cycles`` repetitions of a technique cycle and a retract into
    one trajectory (Ruckig, jerk-limited moves).

    The approach starts at rest at ``approach_from`` and ends in the cycle's first state
    (position, velocity and acceleration), so the technique starts in motion if the cycle
    does. A periodic cycle (last state equal to its first) chains directly; otherwise a
    short Ruckig transition joins one cycle's end to the next one's start. The retract goes
    from the cycle's last state to rest at ``retract_to`` (default: ``approach_from``).

    Near the body (with ``robot``): the approach is a move at ``move_limits`` to rest at a
    standoff pose, ``standoff`` [m] above the skin along the surface normal over the
    cycle's first tool pose (orientation kept; IK from the cycle's first configuration),
    then a descent to the cycle's first state with the limits time-scaled until the tool
    speed (Pinocchio frame Jacobian, every sample) is at most ``(1 - speed_margin)
    near_speed``. The retract mirrors it (slow ascent to the standoff over the cycle's last
    pose, then the move home); transitions between cycles are slowed the same way, and the
    fast moves too wherever they come within ``near_distance`` of the skin. A periodic
    cycle whose first state forces a fast tool near the skin (the
    beat starts at the strike's bottom with nearly full joint acceleration: ~0.3 m/s just
    before it however slow the rest is) is started at its sample farthest from the skin
    instead (``meta["session"]["near_body"]["cycle_start_sample"]``). Without
    ``robot`` (the old behaviour) the approach and retract are single time-optimal moves
    at ``move_limits``, which near the patient can be far faster than the near-body limit
    (0.68 m/s for the default press).

    Args:
        approach_from: Home positions (n,) [rad] (e.g. ``robot.q_home``), at rest.
        cycle: One technique cycle at the control period (e.g. from :func:`retime`).
        n_cycles: Number of cycles (>= 1).
        limits: Joint limits (velocity [rad/s], acceleration [rad/s^2], jerk [rad/s^3]).
        period: Control period [s]; default and only accepted value: ``cycle.period``.
        retract_to: End positions (n,) [rad] at rest, default ``approach_from``.
        move_limits: Limits of the approach, transition and retract moves (e.g.
            ``limits.scaled(0.3, 0.3, 0.3)`` for gentle moves near the patient); default
            ``limits``. Must not exceed ``limits``, and the cycle's first and last states
            must lie within them.
        check: Check the result against ``limits`` and raise on a violation.
        robot: The robot (Pinocchio model, for the tool's speed and the standoff IK);
            None: no near-body speed limit (see above).
        scene: The scene (skin surface, robot base) for the clearances and the surface
            normal; None: the tool's -z axis is the normal and clearances are heights
            above the cycle's first / last tool pose.
        tool: Tool frame; default ``cycle.meta["tool"]``.
        standoff: Clearance of the standoff pose [m] (> ``near_distance`` keeps the fast
            moves out of the near-body zone).
        near_speed: Tool speed limit near the body [m/s] (safety's ``max_tool_speed``).
        near_distance: Clearance below which the tool is near the body [m].
        speed_margin: Fraction of ``near_speed`` kept as margin by the slow moves [-].
        dwell: Time [s] the tool rests on the body before the technique (phase
            ``"contact"``, at the force the cycle starts with), so that the force loop
            settles the contact first. Only for a periodic cycle with contact: it is
            started at its contact sample of least joint speed, the approach ends there
            at rest, and a short move joins the rest to the cycle's state. 0: no dwell.
        contact_speed: Guarded contact [m/s]: an approach that ends at rest on the body
            (with ``dwell``) stops at :data:`GUARD_CLEARANCE` above the skin and descends
            the rest of the way no faster than this (e.g.
            :func:`massage_opt.control.envelope.guarded_contact_speed`, the speed at which
            the arm can still brake on the stiffest patient). None: no guarded leg.

    Returns:
        A :class:`Trajectory` with phases ``approach``, the cycle's labels (repeated),
        ``transition`` (only for a non-periodic cycle) and ``retract``; ``f_d`` is 0 outside
        the cycles. ``meta`` is the cycle's plus ``meta["session"]`` (durations [s],
        ``n_cycles``, ``periodic``; with ``robot``, ``near_body``: the standoff, each
        leg's duration [s], time scale [-], peak tool speed [m/s] and ``ok``, the
        cycle's start sample, and ``ok`` for all moves; a move that cannot keep the
        limit is logged and left to :func:`~massage_opt.safety.check_plan`).

    Raises:
        InvalidInput: Bad arguments (period different from the cycle's, n_cycles < 1...),
            or a standoff the arm reaches only on another branch.
        UnreachablePose: No IK solution for the standoff pose.
        LimitViolation: With ``check``, the joined trajectory breaks a limit; or no
            slowing keeps the tool below the near-body speed.
    """
    if not isinstance(cycle, Trajectory):
        raise InvalidInput("cycle", type(cycle).__name__, "a Trajectory (e.g. from retime())")
    if not isinstance(limits, JointLimits) or limits.n != cycle.n_joints:
        raise InvalidInput("limits", limits, f"a JointLimits of {cycle.n_joints} joints")
    period = cycle.period if period is None else validate_period(period)
    if abs(period - cycle.period) > 1e-12:
        raise InvalidInput("period", period, f"the cycle's period {cycle.period} s")
    if isinstance(n_cycles, bool) or not isinstance(n_cycles, (int, np.integer)) or n_cycles < 1:
        raise InvalidInput("n_cycles", n_cycles, "an integer >= 1")
    moves = limits if move_limits is None else move_limits
    if not isinstance(moves, JointLimits) or moves.n != limits.n:
        raise InvalidInput("move_limits", moves, f"a JointLimits of {limits.n} joints or None")
    for name in ("velocity", "acceleration", "jerk"):
        if np.any(getattr(moves, name) > getattr(limits, name)):
            raise InvalidInput(
                f"move_limits.{name}",
                getattr(moves, name).tolist(),
                f"values within limits.{name}",
            )
    home = finite_array("approach_from", approach_from, (limits.n,))
    end = home if retract_to is None else finite_array("retract_to", retract_to, (limits.n,))
    frame = None
    if robot is not None:
        frame = _tool_frame(robot, scene, tool, cycle)
        positive("standoff", standoff)
        positive("near_speed", near_speed)
        positive("near_distance", near_distance)
        margin = positive("speed_margin", speed_margin, allow_zero=True)
        if margin >= 1.0:
            raise InvalidInput("speed_margin", speed_margin, "a fraction in [0, 1)")
    first = JointState(cycle.q[0], cycle.dq[0], cycle.ddq[0])
    last = JointState(cycle.q[-1], cycle.dq[-1], cycle.ddq[-1])
    periodic = all(
        float(np.max(np.abs(a - b))) <= _CHAIN_TOL for a, b in zip(first, last, strict=True)
    )
    cycle_meta = dict(cycle.meta)
    rest = JointState(home, np.zeros(limits.n), np.zeros(limits.n))
    rest_end = JointState(end, np.zeros(limits.n), np.zeros(limits.n))

    lead_in: list[Trajectory] = []
    if dwell > 0 and periodic and np.any(cycle.f_d > 0):
        cycle, first, last, lead_in = _contact_dwell(cycle, moves, period, dwell)
    # the approach ends where the lead-in starts: at rest in contact, or in the cycle
    arrive = JointState(first.q, np.zeros(limits.n), np.zeros(limits.n)) if lead_in else first
    near_info: dict[str, Any] | None = None
    transition = None
    if frame is None:
        approach = point_to_point(rest, arrive, moves, period, phase="approach")
        retract = point_to_point(last, rest_end, moves, period, phase="retract")
        if not periodic and n_cycles > 1:
            transition = point_to_point(
                last, first, moves, period, phase="transition", min_duration=period
            )
    else:
        slow = near_speed * (1.0 - speed_margin)
        guard = None
        if contact_speed is not None:
            guard = min(positive("contact_speed", contact_speed) * (1.0 - speed_margin), slow)
        legs = _NearBody(frame, moves, period, standoff, slow, near_distance,
                         guard if lead_in else None)  # fmt: skip
        approach, retract, transition, moves_info = legs.session_moves(
            arrive, last, rest, rest_end, periodic, n_cycles
        )
        start = 0
        if periodic and not moves_info["ok"] and not lead_in:
            # The cycle's first state forces a fast tool near the skin (a beat starts at
            # the strike's bottom with nearly full joint acceleration: reaching it takes
            # ~0.3 m/s however slow the rest is). A periodic cycle may start anywhere:
            # start it where the tool is farthest from the body (the beat's top).
            start = legs.farthest_sample(cycle)
            if start not in (0, cycle.n_samples - 1):
                cycle = _rotate(cycle, start)
                first = JointState(cycle.q[0], cycle.dq[0], cycle.ddq[0])
                last = JointState(cycle.q[-1], cycle.dq[-1], cycle.ddq[-1])
                approach, retract, transition, moves_info = legs.session_moves(
                    first, last, rest, rest_end, True, n_cycles
                )
            else:
                start = 0
        near_info = {
            "tool": frame.frame,
            "max_speed": float(near_speed),
            "target_speed": float(slow),
            "contact_speed": None if guard is None or not lead_in else float(guard),
            "guard_clearance": GUARD_CLEARANCE if guard is not None and lead_in else None,
            "near_distance": float(near_distance),
            "standoff": float(standoff),
            "scene": scene is not None,
            "cycle_start_sample": int(start),
            "cycle_start_time": float(start * period),
            **moves_info,
        }
        if not moves_info["ok"]:
            log.warning(
                "the session's moves exceed the near-body tool speed %.3f m/s: the cycle's "
                "start or end state forces it (meta['session']['near_body'] has the peaks)",
                slow,
            )
    parts = [approach, *lead_in]
    for i in range(int(n_cycles)):
        if i and transition is not None:
            parts.append(transition)
        parts.append(cycle)
    parts.append(retract)
    meta = {
        **cycle_meta,
        "session": {
            "n_cycles": int(n_cycles),
            "periodic": periodic,
            "approach_duration": approach.duration,
            "cycle_duration": cycle.duration,
            "transition_duration": transition.duration if transition is not None else 0.0,
            "retract_duration": retract.duration,
            "dwell_duration": sum(p.duration for p in lead_in) + period * bool(lead_in),
            "home": home.tolist(),
        },
    }
    if near_info is not None:
        meta["session"]["near_body"] = near_info
    out = concatenate(parts, meta=meta)
    if check:
        jerk = bool(cycle.meta.get("timing", {}).get("jerk_limited", True))
        result = out.check(limits, tol=CHECK_TOL, jerk=jerk)
        out.meta["session"]["check"] = result.summary()
        result.raise_if_failed()
    return out


def _contact_dwell(
    cycle: Trajectory, moves: JointLimits, period: float, dwell: float
) -> tuple[Trajectory, JointState, JointState, list[Trajectory]]:
    """The cycle started at a slowest contact sample, its first and last states, and the
    lead-in: a rest of ``dwell`` [s] in contact at the first sample's force, then (if the
    cycle starts moving) a Ruckig move from that rest into the cycle's first state."""
    contact = np.flatnonzero(cycle.f_d[:-1] > 0)
    speed = np.linalg.norm(cycle.dq[contact], axis=1)
    # of the slowest samples, the one whose force is nearest the cycle's mean: the loop
    # that settles it then starts the technique where its average will be (a held
    # vibration's hold loop)
    still = contact[speed <= float(np.min(speed)) + _STILL]
    mean = float(np.mean(cycle.f_d[contact]))
    start = int(still[np.argmin(np.abs(cycle.f_d[still] - mean))])
    if start:
        cycle = _rotate(cycle, start)
    first = JointState(cycle.q[0], cycle.dq[0], cycle.ddq[0])
    last = JointState(cycle.q[-1], cycle.dq[-1], cycle.ddq[-1])
    force = float(cycle.f_d[0])
    rest = hold(cycle.q[0], cycle, max(int(round(dwell / period)), 1) + 1, "contact", force)
    parts = [rest]
    if max(float(np.max(np.abs(first.dq))), float(np.max(np.abs(first.ddq)))) > _CHAIN_TOL:
        still = JointState(cycle.q[0], np.zeros(cycle.n_joints), np.zeros(cycle.n_joints))
        move = point_to_point(still, first, moves, period, phase="contact")
        parts.append(replace(move, f_d=np.full(move.n_samples, force)))
    return cycle, first, last, [concatenate(parts)] if len(parts) > 1 else parts


def _tool_frame(robot: Any, scene: Any, tool: str | None, cycle: Trajectory) -> ToolOnBody:
    name = tool or (cycle.info.tool if cycle.info is not None else None)
    if not name:
        raise InvalidInput("tool", None, "the tool frame (or a planned cycle: its info names it)")
    nq = getattr(getattr(robot, "model", None), "nq", None)
    if nq != cycle.n_joints:
        raise InvalidInput(
            "robot", getattr(robot, "name", robot), f"a robot of {cycle.n_joints} joints"
        )
    return ToolOnBody(robot, str(name), scene)


def _rotate(cycle: Trajectory, start: int) -> Trajectory:
    """The periodic ``cycle`` started at sample ``start`` (its last sample is its first)."""
    idx = np.r_[np.arange(start, cycle.n_samples), np.arange(1, start + 1)]
    return Trajectory(
        t=np.arange(len(idx)) * cycle.period,
        q=cycle.q[idx],
        dq=cycle.dq[idx],
        ddq=cycle.ddq[idx],
        f_d=cycle.f_d[idx],
        phase=cycle.phase[idx],
        period=cycle.period,
        joint_names=cycle.joint_names,
        meta=dict(cycle.meta),
        info=cycle.info,
    )


class _NearBody:
    """The approach and retract legs of a session, near-body speed limited."""

    def __init__(
        self, frame: ToolOnBody, moves: JointLimits, period: float, standoff: float,
        speed: float, near_distance: float, contact_speed: float | None = None,
    ) -> None:  # fmt: skip
        self.frame, self.moves, self.period = frame, moves, period
        self.standoff, self.speed, self.near_distance = standoff, speed, near_distance
        self.contact_speed = contact_speed

    def _near(self, reference: np.ndarray):
        def mask(move: Trajectory) -> np.ndarray:
            points = self.frame.positions(move)
            return self.frame.clearances(points, reference) < self.near_distance

        return mask

    def _standoff(self, state: JointState) -> tuple[JointState | None, float]:
        q, lift = standoff_configuration(self.frame, state.q, self.standoff)
        if lift == 0.0:
            return None, 0.0
        n = len(q)
        return JointState(q, np.zeros(n), np.zeros(n)), lift

    def session_moves(
        self, first: JointState, last: JointState, rest: JointState, rest_end: JointState,
        periodic: bool, n_cycles: int,
    ) -> tuple[Trajectory, Trajectory, Trajectory | None, dict[str, Any]]:  # fmt: skip
        """Approach, retract and (non-periodic cycle) transition, with their diagnostics."""
        approach, info_a = self.approach(rest, first)
        retract, info_r = self.retract(last, rest_end)
        info: dict[str, Any] = {"approach": info_a, "retract": info_r}
        transition = None
        if not periodic and n_cycles > 1:
            transition, info["transition"] = speed_limited_move(
                last, first, self.moves, self.period, self.frame, self.speed,
                phase="transition", min_duration=self.period, strict=False,
            )  # fmt: skip
        legs = [info_a.get("move"), info_a.get("slow"), info_a.get("guarded"),
                info_r.get("move"), info_r.get("slow")]  # fmt: skip
        legs.append(info.get("transition"))
        info["ok"] = all(leg["ok"] for leg in legs if leg is not None)
        return approach, retract, transition, info

    def farthest_sample(self, cycle: Trajectory) -> int:
        """Index of the cycle sample whose tool point is farthest from the skin."""
        points = self.frame.positions(cycle)
        return int(np.argmax(self.frame.clearances(points, cycle.q[0])))

    def approach(self, rest: JointState, first: JointState) -> tuple[Trajectory, dict]:
        """Home -> standoff (full limits) -> the cycle's first state (slow)."""
        above, lift = self._standoff(first)
        goal = first if above is None else above
        fast, info_fast = speed_limited_move(
            rest, goal, self.moves, self.period, self.frame, self.speed,
            near=self._near(first.q), phase="approach", strict=False,
        )  # fmt: skip
        info = {"lift": lift, "move": info_fast}
        if above is None:
            return fast, info
        end = first
        guarded: Trajectory | None = None
        if self.contact_speed is not None:
            q_guard, _ = standoff_configuration(self.frame, first.q, GUARD_CLEARANCE)
            end = JointState(q_guard, np.zeros(len(q_guard)), np.zeros(len(q_guard)))
            # the last centimetre at the contact speed: the arm can still brake there
            guarded, info["guarded"] = speed_limited_move(
                end, first, self.moves, self.period, self.frame, self.contact_speed,
                phase="approach", strict=False,
            )  # fmt: skip
        slow, info["slow"] = speed_limited_move(
            above,
            end,
            self.moves,
            self.period,
            self.frame,
            self.speed,
            phase="approach",
            strict=False,
        )
        return concatenate([fast, slow] + ([guarded] if guarded is not None else [])), info

    def retract(self, last: JointState, rest: JointState) -> tuple[Trajectory, dict]:
        """The cycle's last state -> standoff (slow) -> home (full limits)."""
        above, lift = self._standoff(last)
        info: dict[str, Any] = {"lift": lift}
        parts = []
        start = last
        if above is not None:
            slow, info["slow"] = speed_limited_move(
                last,
                above,
                self.moves,
                self.period,
                self.frame,
                self.speed,
                phase="retract",
                strict=False,
            )
            parts.append(slow)
            start = above
        fast, info["move"] = speed_limited_move(
            start, rest, self.moves, self.period, self.frame, self.speed,
            near=self._near(last.q), phase="retract", strict=False,
        )  # fmt: skip
        parts.append(fast)
        return concatenate(parts) if len(parts) > 1 else fast, info


__all__ = ["CONTACT_DWELL", "STANDOFF", "session"]
