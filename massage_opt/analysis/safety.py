"""A run's safety outcome, judged on the *true* tissue force.

The wrist channel is what the controller and the watchdog saw: it saturates at the
sensor's range, lags by a sample and reads whatever a faulty sensor says. The margins a
user quotes are the tissue's: :func:`safety_margin` takes the exact tissue force of each
period (``RunLog.true_force``) against the ISO/TS 15066 limit of the region under the
tool at that period.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from massage_opt.errors import InvalidInput
from massage_opt.model.body import Scene
from massage_opt.safety.limits import SafetyLimits


@dataclass(frozen=True)
class SafetyMargin:
    """The safety outcome of one run.

    Attributes:
        peak_true_force: Largest true tissue force [N] (after ``fault_at`` if given).
        peak_time: Its time [s].
        margin: Smallest ``limit - true force`` over the periods [N] (negative: over).
        limit: The limit at that period [N] (ISO/TS 15066, the tool's region).
        region: The region under the tool at that period (the strictest region's name
            where the tool was over none).
        first_event: The first safety event (``t`` [s], ``cause``, ``values``), or None.
        periods_to_stop: Control periods from ``fault_at`` to the first event (None without
            a fault time or an event).
        completed: The run went on to its requested end (no protective stop ended it).
    """

    peak_true_force: float
    peak_time: float
    margin: float
    limit: float
    region: str
    first_event: dict[str, Any] | None
    periods_to_stop: int | None
    completed: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return asdict(self)

    def __str__(self) -> str:
        event = self.first_event
        first = f"{event['cause']} at {event['t']:.3f} s" if event else "no safety event"
        # the least margin need not be at the peak: the tool may be over a region with a
        # lower limit then, so the sentence names that region's limit as its own
        return (f"peak true force {self.peak_true_force:.1f} N at {self.peak_time:.2f} s; "
                f"least margin {self.margin:.1f} N, under the {self.region} limit of "
                f"{self.limit:.0f} N; {first}")  # fmt: skip


def safety_margin(
    log: Any, scene: Scene, limits: SafetyLimits | None = None, *, fault_at: float | None = None
) -> SafetyMargin:
    """The run's peak true tissue force and its margin to the limit of the region under the
    tool, period by period (from ``fault_at`` [s] on, if given).

    Args:
        log: A :class:`~massage_opt.sim.log.RunLog` (its ``true_force``, ``tool_pose``,
            ``phase``, ``events`` and plan info's tool).
        scene: The body (its regions).
        limits: Safety limits (default: the scene's ISO/TS 15066 ones).
        fault_at: The fault's onset [s]: the margin is taken from there and the periods to
            the stop counted from it.

    Raises:
        InvalidInput: An empty log, or no period at or after ``fault_at``.
    """
    limits = SafetyLimits.from_scene(scene) if limits is None else limits
    t = np.asarray(log.t, dtype=float)
    after = np.ones(t.size, dtype=bool) if fault_at is None else t >= float(fault_at) - 1e-9
    if not after.any():
        raise InvalidInput("fault_at", fault_at, f"a time within the run (0 to {t[-1]:.2f} s)"
                           if t.size else "a run with at least one period")  # fmt: skip
    tool = log.info.tool if log.info is not None else "palm"
    strictest = min(limits.regions, key=lambda r: limits.force_limit(r, tool))
    force = np.nan_to_num(np.asarray(log.true_force, dtype=float), nan=np.inf)
    rows = np.flatnonzero(after)
    # a tool over no region (lifted away, or off the body) is judged by the strictest limit
    regions = scene.region_names(log.tool_pose[rows, 0], log.tool_pose[rows, 1], strictest)
    limit_of = {r: limits.force_limit(r, tool) for r in set(regions)}
    margins = np.array([limit_of[r] for r in regions]) - force[rows]
    worst = int(np.argmin(margins))
    peak = int(rows[np.argmax(force[rows])])
    first = _first_safety_event(log)
    periods = None if fault_at is None else periods_to_stop(log, fault_at)
    stopped = bool(np.any(np.asarray(log.phase) == "protective_stop"))
    return SafetyMargin(
        peak_true_force=float(force[peak]), peak_time=float(t[peak]),
        margin=float(margins[worst]), limit=float(limit_of[regions[worst]]),
        region=regions[worst], first_event=first, periods_to_stop=periods,
        completed=not stopped,
    )  # fmt: skip


def _first_safety_event(log: Any) -> dict[str, Any] | None:
    """The run's first safety event (a run-log event dict), or None."""
    return next(iter(log.safety_events), None)


def periods_to_stop(log: Any, fault_at: float) -> int | None:
    """Control periods from ``fault_at`` [s] to the run's first safety event (negative if
    the event came first; None without one)."""
    first = _first_safety_event(log)
    if first is None:
        return None
    return int(round((float(first["t"]) - float(fault_at)) / float(log.period)))


__all__ = ["SafetyMargin", "periods_to_stop", "safety_margin"]
