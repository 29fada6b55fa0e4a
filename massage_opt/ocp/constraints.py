"""Constraints of the technique OCP, one class per idea.

Each constraint adds itself to one stage of the OCP (``add(opti, stage)``: the OCP is
declared stage by stage so that fatrop can detect its structure) and measures its own
violation on a finely sampled solution (``violation(samples)``) computed with Pinocchio
(:func:`massage_opt.model.kinematics.frame_pose`), never with the OCP's own expressions.
Violations are >= 0, in the constraint's unit (named in each class).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from massage_opt.model.body import Scene


@dataclass
class Stage:
    """Symbols of one OCP stage (knot ``k``) that constraints and costs use.

    Attributes:
        k: Knot index.
        q, dq, ddq: Joint position [rad], velocity [rad/s], acceleration [rad/s^2] (n x 1).
        u: Joint jerk [rad/s^3] of the interval after the knot (None at the last knot).
        sigma: Template slack [-] (template deviation / tolerance).
        p, R: Tool position [m] and rotation, world.
        p_flange: Flange position [m], world.
        p_ref, z_ref: Template position [m] and tool z axis (parameters).
        clearance: Least tool clearance above the skin at this knot [m] (parameter;
            negative in the contact phase: the allowed indentation).
        h: Knot interval [s] (parameter).
        speed_bound: Largest tool speed at this knot [m/s] (parameter), None without a
            tool-speed constraint.
    """

    k: int
    q: Any
    dq: Any
    ddq: Any
    u: Any
    sigma: Any
    p: Any
    R: Any
    p_flange: Any
    p_ref: Any
    z_ref: Any
    clearance: Any
    h: Any
    speed_bound: Any = None


@dataclass
class Samples:
    """A solution sampled finely, with Pinocchio kinematics (for independent checks).

    Attributes:
        t: Times [s] (K,).
        q, dq, ddq, jerk: Joint trajectories (K, n) [rad, rad/s, rad/s^2, rad/s^3].
        p: Tool position, world (K, 3) [m].
        R: Tool rotation, world (K, 3, 3).
        p_flange: Flange position, world (K, 3) [m].
        template: The template sampled at ``t`` (:class:`TemplateSample`).
        speed: Linear tool speed (K,) [m/s] (Pinocchio frame Jacobian).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    jerk: np.ndarray
    p: np.ndarray
    R: np.ndarray
    p_flange: np.ndarray
    template: Any
    speed: np.ndarray


class Constraint:
    """Base of the OCP constraints."""

    name = "constraint"
    unit = ""

    def add(self, opti: ca.Opti, stage: Stage) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def violation(self, samples: Samples) -> float:  # pragma: no cover - interface
        raise NotImplementedError


@dataclass
class JointPositionLimits(Constraint):
    """lower + margin <= q <= upper - margin [rad]; violation in rad."""

    lower: np.ndarray
    upper: np.ndarray
    margin: float = 1e-3
    name = "joint_position"
    unit = "rad"

    def add(self, opti: ca.Opti, stage: Stage) -> None:
        opti.subject_to(opti.bounded(self.lower + self.margin, stage.q, self.upper - self.margin))

    def violation(self, samples: Samples) -> float:
        over = np.maximum(samples.q - self.upper, self.lower - samples.q)
        return float(max(np.max(over), 0.0))


@dataclass
class JointVelocityLimits(Constraint):
    """|dq| <= v [rad/s] at the knots and mid-interval (dq is quadratic between knots)."""

    limit: np.ndarray
    name = "joint_velocity"
    unit = "rad/s"

    def add(self, opti: ca.Opti, stage: Stage) -> None:
        opti.subject_to(opti.bounded(-self.limit, stage.dq, self.limit))
        if stage.u is not None:
            h = stage.h
            mid = stage.dq + 0.5 * h * stage.ddq + 0.125 * h**2 * stage.u
            opti.subject_to(opti.bounded(-self.limit, mid, self.limit))

    def violation(self, samples: Samples) -> float:
        return float(max(np.max(np.abs(samples.dq) - self.limit), 0.0))


@dataclass
class JointAccelerationLimits(Constraint):
    """|ddq| <= a [rad/s^2] (ddq is linear between knots, so the knots suffice)."""

    limit: np.ndarray
    name = "joint_acceleration"
    unit = "rad/s^2"

    def add(self, opti: ca.Opti, stage: Stage) -> None:
        opti.subject_to(opti.bounded(-self.limit, stage.ddq, self.limit))

    def violation(self, samples: Samples) -> float:
        return float(max(np.max(np.abs(samples.ddq) - self.limit), 0.0))


@dataclass
class JointJerkLimits(Constraint):
    """|jerk| <= j [rad/s^3] (the piecewise-constant control)."""

    limit: np.ndarray
    name = "joint_jerk"
    unit = "rad/s^3"

    def add(self, opti: ca.Opti, stage: Stage) -> None:
        if stage.u is not None:
            opti.subject_to(opti.bounded(-self.limit, stage.u, self.limit))

    def violation(self, samples: Samples) -> float:
        return float(max(np.max(np.abs(samples.jerk) - self.limit * (1 + 1e-9)), 0.0))


def _normal_sx(scene: Scene, x: Any, y: Any) -> Any:
    gx, gy = scene.surface_gradient(x, y)
    n = ca.vertcat(-gx, -gy, 1.0)
    return n / ca.norm_2(n)


@dataclass
class ToolCone(Constraint):
    """Angle between the tool z axis and the inward skin normal under the tool <= cone.

    Violation: excess angle [rad].
    """

    scene: Scene
    cone: float  # [rad]
    margin: float = math.radians(0.5)
    name = "tool_cone"
    unit = "rad"

    def add(self, opti: ca.Opti, stage: Stage) -> None:
        n = _normal_sx(self.scene, stage.p[0], stage.p[1])
        cosine = -ca.dot(stage.R[:, 2], n)
        opti.subject_to(cosine >= math.cos(max(self.cone - self.margin, 0.0)))

    def violation(self, samples: Samples) -> float:
        n = self.scene.surface_normal(samples.p[:, 0], samples.p[:, 1])
        cosine = -np.einsum("ki,ki->k", samples.R[:, :, 2], n)
        angle = np.arccos(np.clip(cosine, -1.0, 1.0))
        return float(max(np.max(angle - self.cone), 0.0))


@dataclass
class SurfaceClearance(Constraint):
    """Tool height above the skin at rest >= the stage's bound: >= 0 out of the contact
    phase, >= -depth_limit in it (the indentation at the region's ISO/TS 15066 force).

    Violation: penetration beyond the bound [m].
    """

    scene: Scene
    margin: float = 1e-3
    name = "clearance"
    unit = "m"

    def add(self, opti: ca.Opti, stage: Stage) -> None:
        height = stage.p[2] - self.scene.surface_height(stage.p[0], stage.p[1])
        opti.subject_to(height >= stage.clearance + self.margin)

    @staticmethod
    def bounds(template: Any) -> np.ndarray:
        """Per-sample lower bound [m] of the tool frame's height above the skin (raised by
        the skin's rise under a flat tool's face, which indents the body first)."""
        bound = np.where(template.contact, -template.depth_limit, 0.0)
        return bound if template.sag is None else bound + template.sag

    def violation(self, samples: Samples) -> float:
        height = samples.p[:, 2] - self.scene.surface_height(samples.p[:, 0], samples.p[:, 1])
        return float(max(np.max(self.bounds(samples.template) - height), 0.0))


@dataclass
class FlangeClearance(Constraint):
    """Flange height above the skin >= clearance [m] (keeps the wrist off the patient).

    Violation in m.
    """

    scene: Scene
    clearance: float
    name = "flange_clearance"
    unit = "m"

    def add(self, opti: ca.Opti, stage: Stage) -> None:
        pf = stage.p_flange
        opti.subject_to(pf[2] - self.scene.surface_height(pf[0], pf[1]) >= self.clearance)

    def violation(self, samples: Samples) -> float:
        pf = samples.p_flange
        height = pf[:, 2] - self.scene.surface_height(pf[:, 0], pf[:, 1])
        return float(max(np.max(self.clearance - height), 0.0))


@dataclass
class TemplatePosition(Constraint):
    """|p - p_ref| <= sigma * tolerance per world axis (sigma is the OCP's template slack,
    <= 1 means the template is met); violation: excess deviation [m] over ``tolerance``
    (Euclidean, so the check is stricter than the per-axis box of the OCP)."""

    tolerance: float  # [m]
    margin: float = 0.85  # the OCP aims inside the tolerance: the check samples between knots
    name = "template_position"
    unit = "m"

    def add(self, opti: ca.Opti, stage: Stage) -> None:
        e = (stage.p - stage.p_ref) / (self.margin * self.tolerance / math.sqrt(3.0))
        opti.subject_to(opti.bounded(-stage.sigma, e, stage.sigma))

    def deviation(self, samples: Samples) -> np.ndarray:
        return np.linalg.norm(samples.p - samples.template.position, axis=1)

    def violation(self, samples: Samples) -> float:
        return float(max(np.max(self.deviation(samples)) - self.tolerance, 0.0))


@dataclass
class TemplateOrientation(Constraint):
    """Angle between the tool z axis and the template's <= sigma-scaled tolerance;
    violation: excess angle [rad]."""

    tolerance: float  # [rad]
    margin: float = 0.85
    name = "template_orientation"
    unit = "rad"

    def add(self, opti: ca.Opti, stage: Stage) -> None:
        gap = 1.0 - ca.dot(stage.R[:, 2], stage.z_ref)
        opti.subject_to(gap / (1.0 - math.cos(self.margin * self.tolerance)) <= stage.sigma)

    def deviation(self, samples: Samples) -> np.ndarray:
        c = np.einsum("ki,ki->k", samples.R[:, :, 2], samples.template.z_axis)
        return np.arccos(np.clip(c, -1.0, 1.0))

    def violation(self, samples: Samples) -> float:
        return float(max(np.max(self.deviation(samples)) - self.tolerance, 0.0))


@dataclass
class ToolSpeedNearBody(Constraint):
    """|v_tool| <= ``limit`` [m/s] while the tool is within ``near_distance`` [m] of the skin
    (the speed at which it may touch the body: the caller passes the region's ISO/TS 15066
    transient-contact speed). In the OCP the bound holds at the knots where the template is
    near the skin, on ``margin`` of the limit (the samples between knots must keep it too);
    the speed is ``J(q) dq`` of the CasADi twin. Violation: excess speed [m/s] of the finely
    sampled tool, judged on its actual height (as the plan check does)."""

    scene: Scene
    velocity: ca.Function  # (q [rad], dq [rad/s]) -> tool velocity, world [m/s]
    limit: float
    near_distance: float
    margin: float = 0.95
    name = "tool_speed_near_body"
    unit = "m/s"

    def add(self, opti: ca.Opti, stage: Stage) -> None:
        if stage.speed_bound is not None:
            v = self.velocity(stage.q, stage.dq)
            opti.subject_to(ca.sumsqr(v) <= stage.speed_bound**2)

    def bounds(self, template: Any, tolerance: float) -> np.ndarray:
        """Per-knot speed bound [m/s]: the margined limit where the template (less the
        position tolerance [m]) is near the skin, a bound that never binds elsewhere."""
        pos = template.position
        height = pos[:, 2] - self.scene.surface_height(pos[:, 0], pos[:, 1])
        return np.where(height - tolerance < self.near_distance, self.margin * self.limit, 1e3)

    def violation(self, samples: Samples) -> float:
        p = samples.p
        near = p[:, 2] - self.scene.surface_height(p[:, 0], p[:, 1]) < self.near_distance
        excess = np.where(near, samples.speed - self.limit, 0.0)
        return float(max(np.max(excess), 0.0))


@dataclass
class LinkClearance(Constraint):
    """The spheres that cover the arm (:class:`~massage_opt.model.spheres.SphereCover`)
    stay ``minimum`` [m] above the table top (``table``: their indices) and, for the arm's
    own links (``body``; not the hand, the tool that touches the skin), above the skin.

    Above the skin is a vertical gap of ``(r + minimum) / COS_SLOPE``: on the back's slopes
    (under 18 deg) that keeps the true gap at least ``minimum``. Only the spheres near the
    table or the body on the OCP's starting path are listed (the distances that matter);
    the final trajectory's exact distances are checked at every sample afterwards
    (:class:`~massage_opt.model.collision.StationGeometry`). Violation: shortfall [m] of the
    finely sampled spheres (Pinocchio kinematics).
    """

    scene: Scene
    cover: Any  # SphereCover of the arm
    table: np.ndarray  # sphere indices checked against the table top
    body: np.ndarray  # sphere indices checked against the skin
    minimum: float
    name = "link_clearance"
    unit = "m"
    COS_SLOPE = 0.95
    KNOT_MARGIN = 0.005  # [m] more at the knots, so that the samples between keep minimum

    def __post_init__(self) -> None:
        self._centers = self.cover.casadi_centers()
        self._r = self.cover.radii

    def add(self, opti: ca.Opti, stage: Stage) -> None:
        if not (len(self.table) or len(self.body)):
            return
        c = self._centers(stage.q)
        least = self.minimum + self.KNOT_MARGIN
        if len(self.table):
            rows = self.table.tolist()
            opti.subject_to(c[2, rows].T >= self.scene.table_height + least
                            + self._r[self.table])  # fmt: skip
        if len(self.body):
            rows = self.body.tolist()
            gap = c[2, rows] - self.scene.surface_height(c[0, rows], c[1, rows])
            opti.subject_to(gap.T >= (self._r[self.body] + least) / self.COS_SLOPE)

    def margins(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(table margins, body margins) [m] of the listed spheres at ``q`` (>= 0: kept);
        for samples ``q`` (K, n), arrays (K, ...)."""
        q = np.asarray(q, dtype=float)
        c = self.cover.centers_along(np.atleast_2d(q))
        r, t, b = self._r, self.table, self.body
        table = c[:, t, 2] - r[t] - self.scene.table_height - self.minimum
        gap = c[:, b, 2] - self.scene.surface_height(c[:, b, 0], c[:, b, 1])
        body = gap - (r[b] + self.minimum) / self.COS_SLOPE
        return (table, body) if q.ndim == 2 else (table[0], body[0])

    def violation(self, samples: Samples) -> float:
        worst = 0.0
        for m in self.margins(samples.q):
            if m.size:
                worst = max(worst, float(-m.min()))
        return worst


__all__ = [
    "Constraint",
    "LinkClearance",
    "ToolSpeedNearBody",
    "FlangeClearance",
    "JointAccelerationLimits",
    "JointJerkLimits",
    "JointPositionLimits",
    "JointVelocityLimits",
    "Samples",
    "Stage",
    "SurfaceClearance",
    "TemplateOrientation",
    "TemplatePosition",
    "ToolCone",
]
