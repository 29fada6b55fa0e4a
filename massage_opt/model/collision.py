"""Collision distances of a station (one or two arms, the table, the body) and sphere covers.

:class:`StationGeometry`: every arm's collision primitives (``buildGeomFromUrdf`` works on
the reduced ``robot.model``, which keeps the hand's frames) go into ONE Pinocchio model
whose root joints carry the arms' base poses, with the table (a ``coal.Box`` from the
floor up) and the body on the universe. Arm-arm and arm-table pairs each have a
``GeometryData`` with only their pairs active: ``pin.computeDistances`` returns the
closest one from C++. The body is a closed mesh (``coal.BVHModelOBBRSS``) of the skin over
the regions' extent, walled down to the table top. coal 3.0 has no distance from a
heightfield to a shape and measures a mesh as its triangles (0.1-0.6 ms a pair): a shape
through the skin gets a small negative value, not its depth, one wholly inside a positive
one, so an origin inside the body counts as minus its depth under the skin. The hand
(links at or below the flange) is the tool and touches the skin: only the other links
are checked against the body.

The optimizer's conservative stand-in for the same geometry is
:class:`massage_opt.model.spheres.SphereCover`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from massage_opt._validate import finite_array, positive
from massage_opt.errors import CollisionError, InvalidInput
from massage_opt.model.assembly import FLANGE_LINK, HAND_URDF
from massage_opt.model.body import Scene, grid_quads
from massage_opt.model.robot import Robot
from massage_opt.units import SERVO_PERIOD

MIN_DISTANCE = 0.03  # [m] least distance between arms, and of an arm to the table or body
KINDS = ("arm_arm", "arm_table", "arm_body")

# Link-name prefixes of the tool side (the flange, the FT sensor, every hand link), read
# from the hand's URDF; ``name.startswith(HAND_LINK_PREFIXES)`` also matches geometry names
# such as "palm_module_0".
HAND_LINK_PREFIXES: tuple[str, ...] = (
    FLANGE_LINK,
    *sorted(str(link.get("name")) for link in ET.parse(HAND_URDF).getroot().iter("link")),
)


def hand_links(robot: Robot) -> frozenset[str]:
    """Links at or below ``robot.flange_frame`` in the robot's URDF (the tool side). Read from
    the URDF: in the reduced model a locked hand joint's frame is its own parent frame."""
    children: dict[str, list[str]] = {}
    for joint in ET.parse(robot.urdf_path).getroot().iter("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is not None and child is not None:
            children.setdefault(str(parent.get("link")), []).append(str(child.get("link")))
    found, todo = set(), [robot.flange_frame]
    while todo:
        link = todo.pop()
        found.add(link)
        todo.extend(children.get(link, []))
    return frozenset(found)


def arm_geometry(robot: Robot) -> pin.GeometryModel:
    """The collision primitives of ``robot``'s URDF on its (reduced) arm model."""
    return pin.buildGeomFromUrdf(robot.model, str(robot.urdf_path), pin.GeometryType.COLLISION,
                                 package_dirs=[str(robot.urdf_path.parent)])  # fmt: skip


@dataclass(frozen=True)
class Distances:
    """Least distances [m] at one instant by kind (negative: penetration), with the closest
    pair of each kind by arm and link, e.g. ``("left/Link_5", "right/palm_module")`` or
    ``("left/Link_4", "table")``. A kind without pairs (``arm_arm`` with one arm) is +inf
    and has no entry in ``pairs``."""

    arm_arm: float
    arm_table: float
    arm_body: float
    pairs: dict[str, tuple[str, str]]

    @property
    def minimum(self) -> float:
        """The least of the three distances [m]."""
        return min(self.arm_arm, self.arm_table, self.arm_body)


@dataclass(frozen=True)
class DistanceCheck:
    """Distances [m] at every sample (times ``t`` [s]) of one or two joint trajectories.
    ``worst`` maps each kind that has pairs to (least distance [m], its time [s], its pair);
    ``minimum`` is the least allowed distance [m] it was checked against."""

    t: np.ndarray
    arm_arm: np.ndarray
    arm_table: np.ndarray
    arm_body: np.ndarray
    minimum: float
    worst: dict[str, tuple[float, float, tuple[str, str]]]

    @property
    def ok(self) -> bool:
        """Whether every distance is at least ``minimum``."""
        return all(d >= self.minimum for d, _, _ in self.worst.values())

    def raise_if_below(self) -> None:
        """Raise :class:`CollisionError` for the closest kind if it is below ``minimum``."""
        if not self.ok:
            d, t, pair = min(self.worst.values(), key=lambda w: w[0])
            raise CollisionError(pair, d, self.minimum, where=f"at t={t:.3f} s")

    def as_dict(self) -> dict:
        """JSON-able summary: per kind its least distance [m], time [s] and pair (None for a
        kind without pairs), the minimum [m] and ok."""
        out: dict = {"minimum": self.minimum, "ok": self.ok}
        for kind in KINDS:
            w = self.worst.get(kind)
            out[kind] = None if w is None else {"distance": w[0], "time": w[1], "pair": list(w[2])}
        return out


class StationGeometry:
    """Pinocchio/coal collision geometry of the arms, the table and the body.

    Args:
        arms: (name, robot, base) per arm, ``base`` the arm's world pose (``pin.SE3``), e.g.
            ``[("left", robot, scene_l.robot_base), ("right", robot, scene_r.robot_base)]``;
            one or more arms with unique names.
        scene: The scene (table and body).
        body_resolution: Grid spacing [m] of the body's triangle mesh.

    Raises:
        InvalidInput: No arm, a malformed or repeated arm entry, a bad resolution.
    """

    def __init__(self, arms: Sequence[tuple[str, Robot, pin.SE3]], scene: Scene,
                 body_resolution: float = 0.02) -> None:  # fmt: skip
        arms = list(arms)
        if not arms or not all(isinstance(a, tuple) and len(a) == 3 for a in arms):
            raise InvalidInput("arms", arms, "one or more (name, robot, base pose) tuples")
        self.names = tuple(a[0] for a in arms)
        if len(set(self.names)) != len(arms) or not all(isinstance(n, str) for n in self.names):
            raise InvalidInput("arms", self.names, "unique arm names")
        self.scene = scene
        self._nq = [robot.nq for _, robot, _ in arms]
        self._model, self._geom = pin.Model(), pin.GeometryModel()
        self._labels: list[str] = []  # pairs are reported by arm and link, not by primitive
        owner, hand = [], []
        for a, (name, robot, base) in enumerate(arms):
            flags = self._add_arm(name, robot, base, f"arms[{a}]")
            owner += [a] * len(flags)
            hand += flags
        n = len(owner)
        (cx, cy), (hx, hy), h = scene.table_center, scene.table_half_extents, scene.table_height
        box = coal.Box(2 * hx, 2 * hy, h)
        table = self._add("table", "table", 0, pin.SE3(np.eye(3), np.array([cx, cy, h / 2])), box)
        grid = scene.skin_grid(positive("body_resolution", body_resolution))
        mesh = _body_mesh(grid, scene.table_height)
        body = self._add("body", "body", 0, pin.SE3.Identity(), mesh)
        kinds = {
            "arm_arm": [(i, j) for i in range(n) for j in range(i + 1, n) if owner[i] != owner[j]],
            "arm_table": [(i, table) for i in range(n)],
            "arm_body": [(i, body) for i in range(n) if not hand[i]],
        }
        self._ranges: dict[str, range] = {}
        for kind, pairs in kinds.items():
            start = len(self._geom.collisionPairs)
            for i, j in pairs:
                self._geom.addCollisionPair(pin.CollisionPair(i, j))
            if pairs:
                self._ranges[kind] = range(start, start + len(pairs))
        self._pairs = [(p.first, p.second) for p in self._geom.collisionPairs]
        self._data = self._model.createData()
        self._gdata: dict[str, pin.GeometryData] = {}
        for kind in ("arm_arm", "arm_table"):  # the body's pairs are measured one by one
            if kind in self._ranges:
                self._gdata[kind] = gd = self._geom.createData()
                gd.deactivateAllCollisionPairs()
                for k in self._ranges[kind]:
                    gd.activateCollisionPair(k)
        self._tiles = _tiles(grid, scene.table_height)
        # the body's box: the tiles' together
        self._lo, self._hi = self._tiles[0].min(axis=0), self._tiles[1].max(axis=0)
        self._arm_side = [i for i, _ in kinds["arm_body"]]
        self._reach = np.array([_reach(self._geom.geometryObjects[i].geometry)
                                for i in self._arm_side])  # fmt: skip

    def _add_arm(self, name: str, robot: Robot, base: pin.SE3, where: str) -> list[bool]:
        """Add an arm's joints (its base in the root joint) and primitives; per primitive
        whether it is on the hand."""
        if not isinstance(base, pin.SE3):
            raise InvalidInput(f"{where} base", type(base).__name__, "a pinocchio.SE3")
        joints = {0: 0}
        for j in range(1, robot.model.njoints):
            parent, placement = robot.model.parents[j], robot.model.jointPlacements[j]
            joints[j] = self._model.addJoint(
                joints[parent], robot.model.joints[j],
                base * placement if parent == 0 else placement, f"{name}/{robot.model.names[j]}",
            )  # fmt: skip
        tool, flags = hand_links(robot), []
        for obj in arm_geometry(robot).geometryObjects:
            link = robot.model.frames[obj.parentFrame].name
            placement = base * obj.placement if obj.parentJoint == 0 else obj.placement
            self._add(f"{name}/{obj.name}", f"{name}/{link}", joints[obj.parentJoint],
                      placement, obj.geometry)  # fmt: skip
            flags.append(link in tool)
        return flags

    def _add(self, name: str, label: str, joint: int, placement: pin.SE3, shape) -> int:
        self._labels.append(label)
        return self._geom.addGeometryObject(pin.GeometryObject(name, joint, placement, shape))

    def _evaluate(self, q: np.ndarray, previous: _Placed | None = None
                  ) -> dict[str, tuple[float, tuple[str, str]]]:  # fmt: skip
        """Every kind's least distance [m] and pair with the arms at ``q``; ``previous``:
        the arm side as the last configuration left it (its bounds carry over)."""
        pin.forwardKinematics(self._model, self._data, q)
        found = {}
        for kind, gd in self._gdata.items():
            pin.updateGeometryPlacements(self._model, self._data, self._geom, gd)
            k = pin.computeDistances(self._geom, gd)
            found[kind] = (gd.distanceResults[k].min_distance, k)
        if "arm_body" in self._ranges:
            found["arm_body"] = self._body_distance(self._gdata["arm_table"], previous)
        out = {}
        for kind, (d, k) in found.items():
            i, j = self._pairs[k]
            out[kind] = (float(d), (self._labels[i], self._labels[j]))
        return out

    def _body_distance(self, gd: pin.GeometryData, previous: _Placed | None = None
                       ) -> tuple[float, int]:  # fmt: skip
        """(distance [m], pair index) of the arm side to the body, ``gd`` placed.

        Primitives are measured nearest first by a lower bound until the bound exceeds the
        best found. The bound: their origin's distance to the nearest of the body's tile
        boxes (:func:`_tiles`) less their reach (over the low lumbar skin the whole body's
        box lets through half the primitives), and with ``previous`` (the configuration
        before, :class:`_Placed`) also its bound less how far any point of the primitive
        has moved since (distance is 1-Lipschitz in a shape's motion): a session's next
        sample then needs its nearest primitive measured, and little else. ``previous``
        becomes this configuration's.
        """
        placed = [gd.oMg[g] for g in self._arm_side]
        p = np.array([m.translation for m in placed])
        turn = np.array([m.rotation for m in placed])
        lo, hi = self._tiles
        gap = p[:, None, :] - np.clip(p[:, None, :], lo, hi)
        bound = np.sqrt(np.min(np.einsum("gtk,gtk->gt", gap, gap), axis=1)) - self._reach
        if previous is not None and previous.bound is not None:
            # a point l of the shape (|l| <= reach) moves by at most |dp| + |dR|_F |l|;
            # less a micrometre: coal's distances are exact to its tolerance
            moved = (np.linalg.norm(p - previous.p, axis=1)
                     + np.linalg.norm(turn - previous.turn, axis=(1, 2)) * self._reach)
            bound = np.maximum(bound, previous.bound - moved - _CARRY_MARGIN)
        pairs = self._ranges["arm_body"]
        best, k_best = math.inf, 0
        for k in np.argsort(bound):
            if bound[k] >= best:
                break
            d = pin.computeDistance(self._geom, gd, pairs[k]).min_distance
            bound[k] = d
            if d < best:
                best, k_best = d, int(k)
        if previous is not None:
            previous.p, previous.turn, previous.bound = p, turn, bound
        inside = np.all((p >= self._lo) & (p <= self._hi), axis=1)
        if inside.any():  # the mesh is a shell: an origin inside counts as minus its depth
            depth = np.where(inside, self.scene.surface_height(p[:, 0], p[:, 1]) - p[:, 2], 0.0)
            k = int(np.argmax(depth))
            if depth[k] > 0 and -depth[k] < best:
                best, k_best = -float(depth[k]), k
        return best, pairs[k_best]

    def _per_arm(self, name: str, value, rows: bool) -> list[np.ndarray]:
        """One finite (nq,) array (``rows``: (K, nq)) per arm from a list, tuple or array."""
        what = "one (K, nq) array" if rows else "one configuration"
        expected = f"{what} per arm ({', '.join(self.names)})"
        if not (isinstance(value, (list, tuple)) or np.ndim(value) == (3 if rows else 2)):
            raise InvalidInput(name, f"a {type(value).__name__} of shape {np.shape(value)}",
                               expected)  # fmt: skip
        if len(value) != len(self._nq):
            raise InvalidInput(name, f"{len(value)} entries", expected)
        return [finite_array(f"{name}[{a}]", v, (None, n) if rows else (n,))
                for a, (v, n) in enumerate(zip(value, self._nq, strict=True))]  # fmt: skip

    def distances(self, qs: Sequence[np.ndarray]) -> Distances:
        """Least distances [m] with the arms at ``qs`` (one configuration [rad] per arm).

        Raises:
            InvalidInput: Wrong number of configurations, wrong shape, NaN/inf.
        """
        found = self._evaluate(np.concatenate(self._per_arm("qs", qs, rows=False)))
        value = {kind: found.get(kind, (math.inf, None))[0] for kind in KINDS}
        return Distances(**value, pairs={kind: pair for kind, (_, pair) in found.items()})

    def check(self, trajectories: Sequence[np.ndarray], t: np.ndarray | None = None,
              minimum: float = MIN_DISTANCE) -> DistanceCheck:  # fmt: skip
        """Distances at every sample of ``trajectories``, one (K, nq) array [rad] per arm.

        Args:
            t: Sample times (K,) [s] (default: every :data:`~massage_opt.units.SERVO_PERIOD`).
            minimum: The least allowed distance [m].

        Raises:
            InvalidInput: Wrong number of trajectories, shapes, lengths, NaN/inf.
        """
        qs = self._per_arm("trajectories", trajectories, rows=True)
        k = qs[0].shape[0]
        if k == 0 or any(q.shape[0] != k for q in qs):
            raise InvalidInput("trajectories", [q.shape for q in qs], "K >= 1 samples each")
        t = SERVO_PERIOD * np.arange(k) if t is None else finite_array("t", t, (k,))
        minimum = positive("minimum", minimum, allow_zero=True)
        # a session repeats its cycle sample for sample: each distinct configuration once,
        # in the order they first come (each one's bounds carry over to the next)
        distinct, first, index = np.unique(np.concatenate(qs, axis=1), axis=0,
                                           return_index=True, return_inverse=True)  # fmt: skip
        found: list[dict[str, tuple[float, tuple[str, str]]]] = [{}] * len(distinct)
        placed = _Placed()
        for i in np.argsort(first):
            found[i] = self._evaluate(distinct[i], placed)
        rows = [found[i] for i in np.ravel(index)]
        values = {kind: np.array([r.get(kind, (math.inf,))[0] for r in rows]) for kind in KINDS}
        worst = {}
        for kind in self._ranges:
            s = int(np.argmin(values[kind]))
            worst[kind] = (float(values[kind][s]), float(t[s]), rows[s][kind][1])
        return DistanceCheck(t=t, **values, minimum=minimum, worst=worst)


#: What a carried-over bound gives away [m]: coal's distances are exact to its tolerance.
_CARRY_MARGIN = 1e-6


@dataclass
class _Placed:
    """The arm side's primitives as the last configuration placed them: origins (G, 3)
    [m], rotations (G, 3, 3) and each one's lower bound to the body (G,) [m] (exact
    where measured), None before the first."""

    p: np.ndarray | None = None
    turn: np.ndarray | None = None
    bound: np.ndarray | None = None


def _reach(shape) -> float:
    """Radius [m] of a ball about the shape's origin that contains it."""
    shape.computeLocalAABB()
    return float(np.linalg.norm(shape.aabb_center) + shape.aabb_radius)


def _tiles(grid: np.ndarray, floor: float, cells: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Boxes (lows (T, 3), highs (T, 3)) [m] that together hold the mesh of
    :func:`_body_mesh` on the skin ``grid`` (nx, ny, 3): ``cells`` by ``cells`` grid cells
    each, from the table top ``floor`` to the tile's highest vertex. A tile shares its
    border vertices with its neighbours, so that every triangle (and wall) lies in one."""
    nx, ny = grid.shape[:2]
    lows, highs = [], []
    for i in range(0, max(nx - 1, 1), cells):
        for j in range(0, max(ny - 1, 1), cells):
            tile = grid[i : i + cells + 1, j : j + cells + 1].reshape(-1, 3)
            lows.append([tile[:, 0].min(), tile[:, 1].min(), floor])
            highs.append(tile.max(axis=0))
    return np.array(lows), np.array(highs)


def _body_mesh(grid: np.ndarray, floor: float) -> coal.BVHModelOBBRSS:
    """Closed mesh: the skin ``grid`` (nx, ny, 3) on top, the same grid on the table top at
    height ``floor`` [m], walls between."""
    top = grid.reshape(-1, 3)
    bottom = np.column_stack([top[:, :2], np.full(len(top), floor)])
    index = np.arange(len(top)).reshape(grid.shape[:2])
    ring = np.concatenate([index[:, 0], index[-1, 1:], index[-2::-1, -1], index[0, -2::-1]])
    low = len(top)  # bottom vertex = top vertex + low
    walls = np.stack([ring[:-1], ring[1:], ring[1:] + low, ring[:-1] + low], axis=-1)
    quads = grid_quads(*grid.shape[:2])
    quads = np.concatenate([quads, quads[:, ::-1] + low, walls])
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]).astype(np.int64)
    mesh = coal.BVHModelOBBRSS()
    mesh.beginModel(len(tris), 2 * len(top))
    mesh.addVertices(np.concatenate([top, bottom]))
    mesh.addTriangles(tris)
    mesh.endModel()
    return mesh


__all__ = [
    "HAND_LINK_PREFIXES",
    "KINDS",
    "MIN_DISTANCE",
    "DistanceCheck",
    "Distances",
    "StationGeometry",
    "arm_geometry",
    "hand_links",
]
