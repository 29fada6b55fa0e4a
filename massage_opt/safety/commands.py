"""How much of the arm's limits a run's joint commands used.

The watchdog judges each command's step against the velocity limit as it goes out
(:mod:`massage_opt.safety.watchdog`). The acceleration and jerk a sequence of commands asks
of the arm can only be judged over several periods. :func:`command_use` measures them after
a run, by finite differences of the commands at the control period:

    v_k = (q_{k+1} - q_k) / T,   a_k = (v_{k+1} - v_k) / T,   j_k = (a_{k+1} - a_k) / T

Each difference is an average of the quantity over the periods it spans, so a path that
respects a limit everywhere also respects it in its differences.

The correction the controller adds to the plan keeps at least 10 % of each limit
(``control.controller.correction_room``'s floor) even where the plan uses all of it. The
plan and the correction together may therefore ask up to 110 % of a limit by design, and
that is the default ``tolerance``. Every run log carries the figures in
``meta["command_use"]`` (:func:`massage_opt.sim.run.simulate`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from massage_opt._validate import finite_array, positive
from massage_opt.errors import InvalidInput
from massage_opt.model.limits import JointLimits

#: Share of a limit [-] above which a command counts as over it: the correction's room floor.
COMMAND_TOLERANCE = 0.10
_QUANTITIES = ("velocity", "acceleration", "jerk")
_ROUNDING = 1e-6  # the solvers' numerical noise, as massage-opt check's default tolerance


@dataclass(frozen=True)
class CommandUse:
    """The largest share of each of the arm's limits a run's commands used.

    Attributes:
        velocity: Largest |velocity| over its limit [-] (1: at the limit).
        acceleration: Largest |acceleration| over its limit [-].
        jerk: Largest |jerk| over its limit [-].
        joints: Quantity -> the joint (name) where its largest share was.
        times: Quantity -> when it was [s] (the first command of the difference).
        over: Commands at which some quantity exceeded ``1 + tolerance`` of its limit.
        samples: Commands judged.
        tolerance: The share over a limit that counts [-].
    """

    velocity: float
    acceleration: float
    jerk: float
    joints: dict[str, str]
    times: dict[str, float]
    over: int
    samples: int
    tolerance: float

    @property
    def ok(self) -> bool:
        """Whether every command stayed within ``1 + tolerance`` of every limit."""
        return self.over == 0

    def to_dict(self) -> dict:
        """Plain values, with ``ok`` (for a run log's meta and report.json)."""
        return {**asdict(self), "ok": self.ok}

    @classmethod
    def from_dict(cls, values: dict) -> CommandUse:
        """The inverse of :meth:`to_dict` (a run log's ``meta["command_use"]``)."""
        return cls(**{k: v for k, v in values.items() if k != "ok"})

    def __str__(self) -> str:
        worst = max(_QUANTITIES, key=lambda name: getattr(self, name))
        share = getattr(self, worst)
        text = (f"commands used up to {self.velocity:.2f} / {self.acceleration:.2f} / "
                f"{self.jerk:.2f} of the velocity / acceleration / jerk limits")  # fmt: skip
        if self.ok:
            return text
        return (f"{text}: {self.over} of {self.samples} commands over "
                f"{1 + self.tolerance:.2f} of a limit (the most: {worst}, {share:.2f}, "
                f"{self.joints[worst]} at {self.times[worst]:.3f} s)")  # fmt: skip


def command_use(
    q: np.ndarray,
    period: float,
    limits: JointLimits,
    t: np.ndarray | None = None,
    tolerance: float = COMMAND_TOLERANCE,
) -> CommandUse:
    """The share of ``limits`` the joint commands ``q`` (K, n) [rad], one every ``period``
    [s], used: velocity, acceleration and jerk by finite differences.

    Args:
        t: Time of each command [s] (default ``period * k``).
        tolerance: Share over a limit that counts as over it [-].

    Raises:
        InvalidInput: Fewer than 4 commands, a shape or joint count other than the limits',
            NaN, or a bad period or tolerance.
    """
    q = finite_array("q", q, (None, limits.n))
    period = positive("period", period)
    tolerance = positive("tolerance", tolerance, allow_zero=True)
    if q.shape[0] < 4:
        raise InvalidInput("q", f"{q.shape[0]} commands", "at least 4 (a jerk needs them)")
    t = period * np.arange(q.shape[0]) if t is None else finite_array("t", t, (q.shape[0],))
    shares, joints, times = {}, {}, {}
    over = np.zeros(q.shape[0], dtype=bool)
    d = q
    for name in _QUANTITIES:
        d = np.diff(d, axis=0) / period
        share = np.abs(d) / getattr(limits, name)
        k, j = np.unravel_index(int(np.argmax(share)), share.shape)
        shares[name], joints[name], times[name] = float(share[k, j]), limits.names[j], float(t[k])
        over[: share.shape[0]] |= (share > 1.0 + tolerance + _ROUNDING).any(axis=1)
    return CommandUse(shares["velocity"], shares["acceleration"], shares["jerk"], joints, times,
                      int(over.sum()), int(q.shape[0]), float(tolerance))  # fmt: skip


__all__ = ["COMMAND_TOLERANCE", "CommandUse", "command_use"]
