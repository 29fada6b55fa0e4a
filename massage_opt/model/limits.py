"""Joint limits of an arm: position, velocity, acceleration and jerk, per joint."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from massage_opt._validate import finite_array
from massage_opt.errors import InvalidInput

_ARRAYS = ("lower", "upper", "velocity", "acceleration", "jerk")


@dataclass(frozen=True)
class JointLimits:
    """Symmetric derivative limits and position bounds of ``n`` joints.

    Attributes:
        lower: Lower position bound per joint [rad] (or [m] for prismatic joints).
        upper: Upper position bound per joint [rad].
        velocity: Maximum |velocity| per joint [rad/s].
        acceleration: Maximum |acceleration| per joint [rad/s^2].
        jerk: Maximum |jerk| per joint [rad/s^3].
        names: Joint names, in the order of the arrays.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        n = len(np.atleast_1d(self.lower))
        # one stacked check (a controller builds its correction's limits every period);
        # a scalar for every joint, or a bad field, goes field by field
        try:
            rows = np.array([getattr(self, name) for name in _ARRAYS], dtype=float)
        except (TypeError, ValueError):
            rows = None
        if rows is None or rows.shape != (len(_ARRAYS), n) or not np.isfinite(rows).all():
            rows = np.array([finite_array(name, np.broadcast_to(
                np.asarray(getattr(self, name), dtype=float), (n,)), (n,)) for name in _ARRAYS])
        rows.flags.writeable = False
        for name, row in zip(_ARRAYS, rows, strict=True):
            object.__setattr__(self, name, row)
        if (rows[2:] <= 0).any():
            name = _ARRAYS[2 + int(np.flatnonzero((rows[2:] <= 0).any(axis=1))[0])]
            raise InvalidInput(name, getattr(self, name).tolist(),
                               "positive limits (they are magnitudes)")  # fmt: skip
        if (rows[0] >= rows[1]).any():
            raise InvalidInput("lower", self.lower.tolist(), "lower < upper for every joint")
        names = tuple(self.names) or tuple(f"joint_{i + 1}" for i in range(n))
        if len(names) != n:
            raise InvalidInput("names", names, f"{n} joint names")
        object.__setattr__(self, "names", names)

    @classmethod
    def derived(cls, lower: np.ndarray, upper: np.ndarray, velocity: np.ndarray,
                acceleration: np.ndarray, jerk: np.ndarray,
                names: tuple[str, ...]) -> JointLimits:  # fmt: skip
        """Limits computed from checked ones, not checked again: float arrays (n,) already
        finite, positive and ordered, and ``names`` of n joints. A controller derives its
        correction's limits every control period, where the check cost half as much as
        the rest of the filter's step."""
        limits = object.__new__(cls)
        for name, row in zip(_ARRAYS, (lower, upper, velocity, acceleration, jerk), strict=True):
            object.__setattr__(limits, name, row)
        object.__setattr__(limits, "names", names)
        return limits

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.lower)

    def scaled(
        self, velocity: float = 1.0, acceleration: float = 1.0, jerk: float = 1.0
    ) -> JointLimits:
        """Return a copy with the derivative limits multiplied by the given factors (each > 0)."""
        for name, k in (("velocity", velocity), ("acceleration", acceleration), ("jerk", jerk)):
            if not k > 0:
                raise InvalidInput(f"{name} scale", k, "a factor > 0")
        return replace(
            self,
            velocity=self.velocity * velocity,
            acceleration=self.acceleration * acceleration,
            jerk=self.jerk * jerk,
        )
