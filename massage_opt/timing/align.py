"""Sessions of several arms on one clock.

Each arm's session (:func:`~massage_opt.timing.session.session`) starts its cycles when
its own approach ends, and may start its periodic cycle at another sample (the beat starts
at its top, away from the skin). Arms planned against one clock (the alternating beat:
the second arm's cycle half a period behind) keep their relative timing only if each
session's cycles start at the same cycle phase of that clock, and an arm must not start
its strokes while the other is still on its way in: :func:`align_sessions` waits at home,
at rest, before the approach of the arms that would be early, so that no technique starts
before the longest approach has ended and every cycle runs on one clock, and holds the
retracted arms at rest until the last one is home, so that every session has one length.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from massage_opt.errors import InvalidInput
from massage_opt.timing.trajectory import Trajectory, concatenate, hold


def _cycle_clock(s: Trajectory) -> float:
    """Clock time [s] of the cycle's t = 0 in the session: approach end minus the cycle's
    start sample."""
    info = s.meta.get("session", {})
    start = float(info.get("near_body", {}).get("cycle_start_time", 0.0))
    return float(info["approach_duration"]) - start


def align_sessions(sessions: Sequence[Trajectory], cycle_period: float) -> list[Trajectory]:
    """The sessions, delayed at home and held at the end so that their cycles share one
    clock (cycle phase equal at equal times) and they all last as long.

    Args:
        sessions: One session per arm (same control period); a trajectory without
            ``meta["session"]`` (an idle arm holding its pose) only gets the end hold.
        cycle_period: The common cycle period [s] (a whole number of control periods).

    Raises:
        InvalidInput: Different control periods, or a cycle period that is not a whole
            number of them.
    """
    if not sessions:
        raise InvalidInput("sessions", [], "one session per arm")
    dt = sessions[0].period
    if any(abs(s.period - dt) > 1e-12 for s in sessions):
        raise InvalidInput("sessions", [s.period for s in sessions], "one control period")
    cycle = round(cycle_period / dt)
    if cycle < 1 or abs(cycle * dt - cycle_period) > 1e-9:
        raise InvalidInput("cycle_period", cycle_period, f"a multiple of {dt} s")
    timed = [i for i, s in enumerate(sessions) if "session" in s.meta]
    ends = {i: round(float(sessions[i].meta["session"]["approach_duration"]) / dt)
            for i in timed}  # fmt: skip
    clocks = {i: round(_cycle_clock(sessions[i]) / dt) for i in timed}
    # no arm starts its technique before every approach has ended (an arm still
    # approaching would cross the other's strokes), and all keep one cycle clock
    last = max(timed, key=lambda i: ends[i], default=None)
    out = []
    for i, s in enumerate(sessions):
        delay = 0
        if i in timed and last is not None:
            wait = ends[last] - ends[i]
            delay = wait + (clocks[last] - (clocks[i] + wait)) % cycle
        if delay:
            s = concatenate([hold(s.q[0], s, delay + 1, "approach"), s], meta=dict(s.meta))
            s.meta["session"] = {**s.meta["session"], "start_delay": delay * dt}
        out.append(s)
    length = max(s.n_samples for s in out)
    for i, s in enumerate(out):
        extra = length - s.n_samples
        if extra:
            out[i] = concatenate([s, hold(s.q[-1], s, extra + 1, "retract")],
                                 meta=dict(s.meta))  # fmt: skip
    if not math.isclose(out[0].duration, out[-1].duration):
        raise AssertionError("aligned sessions differ in length")  # pragma: no cover
    return out


__all__ = ["align_sessions", "hold"]
