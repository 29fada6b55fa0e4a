"""A whole massage session as one trajectory: approach, N technique cycles, retract."""

from __future__ import annotations

import numpy as np

from .._validate import finite_array
from ..errors import InvalidInput
from ..limits import JointLimits
from .retime import CHECK_TOL
from .ruckig_retime import JointState, point_to_point
from .trajectory import Trajectory, concatenate, validate_period

# States closer than this (q [rad], dq [rad/s], ddq [rad/s^2]) chain without a transition.
_CHAIN_TOL = 1e-9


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
) -> Trajectory:
    """Join a Ruckig approach, ``n_cycles`` repetitions of a technique cycle and a Ruckig
    retract into one trajectory.

    The approach starts at rest at ``approach_from`` and ends in the cycle's first state
    (position, velocity and acceleration), so the technique starts in motion if the cycle
    does. A periodic cycle (last state equal to its first) chains directly; otherwise a
    short Ruckig transition joins one cycle's end to the next one's start. The retract goes
    from the cycle's last state to rest at ``retract_to`` (default: ``approach_from``).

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

    Returns:
        A :class:`Trajectory` with phases ``approach``, the cycle's labels (repeated),
        ``transition`` (only for a non-periodic cycle) and ``retract``; ``f_d`` is 0 outside
        the cycles. ``meta`` is the cycle's plus ``meta["session"]`` (durations [s],
        ``n_cycles``, ``periodic``).

    Raises:
        InvalidInput: Bad arguments (period different from the cycle's, n_cycles < 1...).
        LimitViolation: With ``check``, the joined trajectory breaks a limit.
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
    first = JointState(cycle.q[0], cycle.dq[0], cycle.ddq[0])
    last = JointState(cycle.q[-1], cycle.dq[-1], cycle.ddq[-1])
    periodic = all(
        float(np.max(np.abs(a - b))) <= _CHAIN_TOL for a, b in zip(first, last, strict=True)
    )
    cycle_meta = dict(cycle.meta)

    approach = point_to_point(home, first, moves, period, phase="approach")
    parts = [approach]
    transition = None
    if not periodic and n_cycles > 1:
        transition = point_to_point(
            last, first, moves, period, phase="transition", min_duration=period
        )
    for i in range(int(n_cycles)):
        if i and transition is not None:
            parts.append(transition)
        parts.append(cycle)
    retract = point_to_point(last, end, moves, period, phase="retract")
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
            "home": home.tolist(),
        },
    }
    out = concatenate(parts, meta=meta)
    if check:
        jerk = bool(cycle.meta.get("timing", {}).get("jerk_limited", True))
        result = out.check(limits, tol=CHECK_TOL, jerk=jerk)
        out.meta["session"]["check"] = result.summary()
        result.raise_if_failed()
    return out


__all__ = ["session"]
