"""Spheres that contain one arm's collision geometry: the optimizer's stand-in for it.

Two covers are never farther apart than the arms they cover, and a cover reaches at least
as low as its arm, so a distance bound on the spheres (a smooth CasADi expression of the
joints) keeps the true geometry at least as far apart; the exact distances are
:class:`massage_opt.model.collision.StationGeometry`'s, the independent check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import coal
import numpy as np
import pinocchio as pin

from massage_opt._validate import finite_array, positive
from massage_opt.errors import InvalidInput
from massage_opt.model.collision import arm_geometry, hand_links
from massage_opt.model.kinematics import frame_placements
from massage_opt.model.robot import Robot
from massage_opt.model.twin import CasadiKinematics

#: Slack [m] of the optimizer's covers: coarser than :class:`SphereCover`'s default, 37
#: spheres an arm instead of 87, each at most 3 cm wider than the link it covers.
COVER_SLACK = 0.03


@dataclass(frozen=True)
class Sphere:
    """One sphere of a :class:`SphereCover`: its ``arm``, the ``link`` whose geometry it
    covers, the ``frame`` of ``robot.model`` (the link's) its ``center`` (3,) [m] is
    expressed in, its ``radius`` [m], and whether it is on the ``hand`` (tool side)."""

    arm: str
    link: str
    frame: str
    center: np.ndarray
    radius: float
    hand: bool


def _cover(shape, slack: float) -> list[tuple[np.ndarray, float]]:
    """Spheres (centre in the shape's frame [m], radius [m]) whose union contains ``shape``,
    none more than ``slack`` [m] wider than the shape's half thickness."""
    if isinstance(shape, coal.Sphere):
        return [(np.zeros(3), float(shape.radius))]
    if isinstance(shape, coal.Cylinder):  # slabs along the axis, each in one sphere
        r, h = float(shape.radius), float(shape.halfLength)
        n = max(1, math.ceil(h / math.sqrt((r + slack) ** 2 - r**2)))
        return [(np.array([0.0, 0.0, z]), math.hypot(r, h / n))
                for z in -h + (2 * np.arange(n) + 1) * h / n]  # fmt: skip
    if isinstance(shape, coal.Box):
        centre, half = np.zeros(3), np.array(shape.halfSide, dtype=float)
    else:  # any other shape: its local bounding box
        shape.computeLocalAABB()
        lo, hi = np.array(shape.aabb_local.min_), np.array(shape.aabb_local.max_)
        centre, half = (lo + hi) / 2, (hi - lo) / 2
    # cells through the whole thickness 2c, with spheres at most c + slack in radius:
    # (a / nu)^2 + (b / nv)^2 <= (c + slack)^2 - c^2, the fewest cells nu * nv
    thin = int(np.argmin(half))
    u, v = [i for i in range(3) if i != thin]
    room = (half[thin] + slack) ** 2 - half[thin] ** 2
    options = []
    for nu in range(1, 2 * math.ceil(half[u] / math.sqrt(room)) + 2):
        if room > (half[u] / nu) ** 2:
            nv = max(1, math.ceil(half[v] / math.sqrt(room - (half[u] / nu) ** 2)))
            options.append((nu * nv, nu, nv))
    counts = [1, 1, 1]
    _, counts[u], counts[v] = min(options)
    cell = half / counts
    grids = [-half[i] + (2 * np.arange(counts[i]) + 1) * cell[i] for i in range(3)]
    points = np.stack(np.meshgrid(*grids, indexing="ij"), axis=-1).reshape(-1, 3)
    return [(centre + p, float(np.linalg.norm(cell))) for p in points]


class SphereCover:
    """Spheres that contain every collision geometry of one arm, for an optimizer.

    Conservative: the least ``|c_i - c_j| - r_i - r_j`` between two covers is at most the
    distance between the arms' geometries, and a cover reaches at least as low. A
    cylinder: spheres along its axis; a box: a grid over its two larger sides; a sphere:
    itself; another shape: its local bounding box.

    Args:
        robot: The robot.
        base: World pose of its base (``pin.SE3``).
        name: Arm name.
        slack: Largest excess [m] of a sphere's radius over the half thickness of what it
            covers (a cylinder's radius, half a box's smallest side); smaller: more spheres.
    """

    def __init__(self, robot: Robot, base: pin.SE3, name: str = "arm", slack: float = 0.01):
        if not isinstance(base, pin.SE3):
            raise InvalidInput("base", type(base).__name__, "a pinocchio.SE3")
        slack = positive("slack", slack)
        self.robot, self.base, self.name = robot, base, name
        tool, spheres = hand_links(robot), []
        for obj in arm_geometry(robot).geometryObjects:
            frame = robot.model.frames[obj.parentFrame]
            to_frame = frame.placement.inverse() * obj.placement  # both relative to the joint
            for c, r in _cover(obj.geometry, slack):
                centre = to_frame.act(c)
                centre.flags.writeable = False
                spheres.append(Sphere(name, frame.name, frame.name, centre, r, frame.name in tool))
        self.spheres: tuple[Sphere, ...] = tuple(spheres)
        self._rows = {  # frame id -> its spheres
            robot.model.getFrameId(f): [k for k, s in enumerate(spheres) if s.frame == f]
            for f in sorted({s.frame for s in spheres})
        }
        self._local = np.array([s.center for s in spheres])
        self._function: ca.Function | None = None

    @property
    def radii(self) -> np.ndarray:
        """Radii (M,) [m]."""
        return np.array([s.radius for s in self.spheres])

    def centers(self, q: np.ndarray) -> np.ndarray:
        """World centres (M, 3) [m] at ``q`` [rad] (Pinocchio forward kinematics)."""
        return self.centers_along(finite_array("q", q, (self.robot.nq,))[None, :])[0]

    def centers_along(self, qs: np.ndarray) -> np.ndarray:
        """World centres (K, M, 3) [m] at each row of ``qs`` (K, nq) [rad]: the frames'
        placements gathered per sample, the spheres moved in one product (a finely
        sampled check calls this on thousands of samples)."""
        frames = list(self._rows)
        names = tuple(self.robot.model.frames[f].name for f in frames)
        placements = frame_placements(self.robot, qs, names)
        world = self.base.homogeneous @ placements  # (K, F, 4, 4)
        out = np.empty((len(qs), len(self._local), 3))
        for j, f in enumerate(frames):
            rows = self._rows[f]
            # local (m, 3) @ R^T (K, 3, 3) -> (K, m, 3): a stacked product (einsum's path
            # took a third of a replan's check)
            out[:, rows] = (self._local[rows] @ world[:, j, :3, :3].transpose(0, 2, 1)
                            + world[:, j, None, :3, 3])  # fmt: skip
        return out

    def casadi_centers(self) -> ca.Function:
        """``casadi.Function`` q (nq,) -> world centres (3, M) [m], differentiable (SX)."""
        if self._function is None:
            kin = CasadiKinematics(self.robot)
            q = ca.SX.sym("q", self.robot.nq)
            cols: list = [None] * len(self.spheres)
            rot, trans = ca.DM(self.base.rotation), ca.DM(self.base.translation)
            for f, rows in self._rows.items():
                p, r = kin.frame_pose(q, self.robot.model.frames[f].name)
                for k in rows:
                    cols[k] = trans + ca.mtimes(rot, p + ca.mtimes(r, ca.DM(self._local[k])))
            self._function = ca.Function(f"sphere_centers_{self.name}", [q],
                                         [ca.horzcat(*cols)], ["q"], ["centers"])  # fmt: skip
        return self._function


__all__ = ["COVER_SLACK", "Sphere", "SphereCover"]
