"""A geometric joint path: waypoints, an optional path parameter, timing and desired force."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, cast

import numpy as np

from massage_opt._validate import finite_array
from massage_opt.errors import InvalidInput
from massage_opt.planner.plan import Plan, PlanInfo
from massage_opt.techniques import TECHNIQUE_REGISTRY

# Consecutive waypoints closer than this [rad] count as the same point for chord length.
_SAME_POINT = 1e-12


@dataclass(frozen=True)
class JointPath:
    """Waypoints of a joint path, validated.

    Attributes:
        q: Waypoints (N, n) [rad], N >= 2.
        s: Path parameter of each waypoint (N,), strictly increasing [-]; default: the
            knot times ``t`` when given, otherwise the waypoint index 0..N-1. (Chord length
            is not the default: on a back-and-forth stroke it puts a cusp at each reversal,
            where the spline's curvature, and so the sampled acceleration, blows up.)
        f_d: Desired contact force at each waypoint (N,) [N], or None (0 everywhere).
        t: Knot times (N,) [s] of a timed plan (strictly increasing), or None for a purely
            geometric path. With ``t``, Ruckig retiming follows this timing.
        dq: Joint velocities at the knots (N, n) [rad/s] of a timed plan, or None.
        ddq: Joint accelerations at the knots (N, n) [rad/s^2] of a timed plan, or None.
        jerk: Joint jerk over each interval (N-1, n) [rad/s^3] of a timed plan with ``dq``
            and ``ddq`` (the OCP's piecewise-cubic motion, exact between the knots), or
            None.
        joint_names: Joint names (may be empty: then the limits' names are used).
        meta: JSON-serializable diagnostics carried into the trajectory.
        info: What the path is for (the plan's :class:`PlanInfo`), carried into the
            trajectory; None for a bare path.
        force_of: Desired force [N] at plan times [s] of a timed plan, exact between the
            knots (a plan's :meth:`~massage_opt.planner.plan.Plan.f_d_at`: a 0.25 s force
            spike is 3 knots wide, their linear interpolation would clip it); None: ``f_d``
            interpolated.
    """

    q: np.ndarray
    s: np.ndarray | None = None
    f_d: np.ndarray | None = None
    t: np.ndarray | None = None
    dq: np.ndarray | None = None
    ddq: np.ndarray | None = None
    jerk: np.ndarray | None = None
    joint_names: tuple[str, ...] = ()
    meta: dict = field(default_factory=dict)
    info: PlanInfo | None = None
    force_of: Callable[[np.ndarray], np.ndarray] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        q = finite_array("q", self.q, (None, None))
        if q.shape[0] < 2 or q.shape[1] < 1:
            raise InvalidInput("q", f"array of shape {q.shape}", "shape (N, n) with N >= 2")
        N, n = q.shape
        t = None if self.t is None else finite_array("t", self.t, (N,))
        if t is not None and np.any(np.diff(t) <= 0):
            raise InvalidInput("t", "non-increasing knot times", "strictly increasing times [s]")
        for name in ("dq", "ddq"):
            value = getattr(self, name)
            if value is not None:
                if t is None:
                    raise InvalidInput(name, "given without t", "knot times t with dq/ddq")
                object.__setattr__(self, name, finite_array(name, value, (N, n)))
        if self.jerk is not None:
            if self.dq is None or self.ddq is None:
                raise InvalidInput("jerk", "given without dq and ddq", "dq, ddq and t with it")
            object.__setattr__(self, "jerk", finite_array("jerk", self.jerk, (N - 1, n)))
        f_d = None if self.f_d is None else finite_array("f_d", self.f_d, (N,))
        if self.s is not None:
            s = finite_array("s", self.s, (N,))
            if np.any(np.diff(s) <= 0):
                raise InvalidInput("s", "non-increasing values", "a strictly increasing s")
        elif t is not None:
            s = t.copy()
        else:
            s = np.arange(N, dtype=float)
        if t is None and np.all(np.linalg.norm(np.diff(q, axis=0), axis=1) <= _SAME_POINT):
            raise InvalidInput(
                "q", "all waypoints equal", "at least two distinct waypoints (or knot times t)"
            )
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "s", s)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "f_d", f_d)
        names = tuple(str(j) for j in self.joint_names)
        if names and len(names) != n:
            raise InvalidInput("joint_names", names, f"{n} joint names or none")
        object.__setattr__(self, "joint_names", names)
        if not isinstance(self.meta, dict):
            raise InvalidInput("meta", self.meta, "a dict")

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.q.shape[1]

    @property
    def n_points(self) -> int:
        """Number of waypoints N."""
        return self.q.shape[0]

    @property
    def periodic(self) -> bool:
        """True when the path ends where it starts (within 1e-9 rad), e.g. one technique cycle."""
        return bool(np.max(np.abs(self.q[-1] - self.q[0])) <= 1e-9)

    @property
    def timed(self) -> bool:
        """True when the path carries knot times ``t``."""
        return self.t is not None

    def without_holds(self, tol: float = 1e-6) -> JointPath:
        """The same geometric path with each hold (a run of waypoints within ``tol`` [rad]
        of each other; an optimizer's hold wobbles by ~1e-8) collapsed to one waypoint,
        knot times dropped.

        TOPPRA parameterizes geometry: over a stretch of the parameter where the path does
        not move it has nothing to parameterize (FailUncontrollable), and a time-optimal
        retiming discards a hold's timing anyway. The endpoints stay exact.
        """
        keep = np.zeros(self.n_points, dtype=bool)
        last = self.q[0]
        keep[0] = True
        for i in range(1, self.n_points):  # against the last kept point: no creeping drift
            if np.linalg.norm(self.q[i] - last) > tol:
                keep[i], last = True, self.q[i]
        if not keep[-1]:  # the path ends in a hold: keep its exact last point instead
            keep[np.flatnonzero(keep)[-1]] = False
            keep[-1] = True
        return replace(
            self,
            q=self.q[keep],
            s=cast(np.ndarray, self.s)[keep],
            f_d=None if self.f_d is None else self.f_d[keep],
            t=None,
            dq=None,
            ddq=None,
            jerk=None,
        )

    def force(self, s: np.ndarray) -> np.ndarray:
        """Desired force [N] at path parameters ``s`` (linear interpolation; 0 if none)."""
        s = np.asarray(s, dtype=float)
        if self.f_d is None:
            return np.zeros_like(s)
        return np.interp(s, cast(np.ndarray, self.s), self.f_d)


    def force_at(self, t: np.ndarray) -> np.ndarray:
        """Desired force [N] at plan times ``t`` [s] of a timed path (exact with
        ``force_of``, else the knots' ``f_d`` interpolated)."""
        t = np.asarray(t, dtype=float)
        if self.force_of is not None:
            return np.asarray(self.force_of(t), dtype=float)
        if self.f_d is None or self.t is None:
            return np.zeros_like(t)
        return np.interp(t, self.t, self.f_d)


def _exact_force(plan: Plan) -> bool:
    """Whether a trajectory samples the plan's desired force itself between the knots:
    yes, but for a stroke, whose profile has 10 ms landing features no stroke plan follows
    (the knots' values keep them as the plan resolved them; sampled exactly, the loop
    chased them: push tracking 5.6 N RMS -> 17 N in a trial)."""
    if plan.force is None:
        return False
    kind = TECHNIQUE_REGISTRY.get(plan.technique)
    return kind is None or not kind.stroke


def as_path(path_or_plan: Any, n: int | None = None) -> JointPath:
    """Return ``path_or_plan`` as a :class:`JointPath`.

    Accepts a JointPath, an array of waypoints (N, n), or any object with ``.q`` and
    optionally ``.t``, ``.dq``, ``.ddq``, ``.f_d``, ``.s``, ``.joint_names`` and ``.meta``
    (e.g. the planner's ``Plan``).

    Args:
        path_or_plan: The path.
        n: Expected number of joints, or None.

    Raises:
        InvalidInput: Not a path, or the wrong number of joints.
    """
    if isinstance(path_or_plan, JointPath):
        path = path_or_plan
    elif isinstance(path_or_plan, (np.ndarray, list, tuple)):
        path = JointPath(q=np.asarray(path_or_plan, dtype=float))
    elif isinstance(path_or_plan, Plan):
        plan = path_or_plan
        path = JointPath(
            q=plan.q, f_d=plan.f_d, t=plan.t, dq=plan.dq, ddq=plan.ddq, jerk=plan.jerk,
            joint_names=plan.joint_names, meta=dict(plan.meta), info=plan.info,
            force_of=plan.f_d_at if _exact_force(plan) else None,
        )  # fmt: skip
    elif hasattr(path_or_plan, "q"):
        obj = path_or_plan
        meta = getattr(obj, "meta", None)
        path = JointPath(
            q=obj.q,
            s=getattr(obj, "s", None),
            f_d=getattr(obj, "f_d", None),
            t=getattr(obj, "t", None),
            dq=getattr(obj, "dq", None) if getattr(obj, "t", None) is not None else None,
            ddq=getattr(obj, "ddq", None) if getattr(obj, "t", None) is not None else None,
            joint_names=tuple(getattr(obj, "joint_names", ()) or ()),
            meta=dict(meta) if isinstance(meta, dict) else {},
        )
    else:
        raise InvalidInput(
            "path_or_plan", type(path_or_plan).__name__, "a JointPath, an (N, n) array or a Plan"
        )
    if n is not None and path.n != n:
        raise InvalidInput("path_or_plan", f"{path.n} joints", f"{n} joints (as the limits)")
    return path


__all__ = ["JointPath", "as_path"]
