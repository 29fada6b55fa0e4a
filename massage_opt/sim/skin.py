"""The mannequin's soft tissue as the scene's analytic skin: the region law applied to each
hand from the depth of its contact geometry under the surface. PyBullet integrates only the
arms.

The skin is the smooth surface of :class:`massage_opt.model.body.Scene` (the one the OCP's
clearance constraint uses). Each hand's collision primitives, read from its URDF, become
*probes*: points (with a radius: 0 for a point on a box face, ``r`` for a sphere) fixed in
the PyBullet links that carry them. Every physics step, for each arm:

* a probe's depth is ``r - c``, with ``c`` the clearance of its centre along the skin
  normal (``(z - h(x, y)) n_z``); the hand's indentation ``x`` is the deepest probe's;
* the force is the region law ``F = k x^n (1 + lam xdot)`` (with each region's stiffness
  factor), plus a stiff stop past the tissue's thickness, with ``xdot`` the indentation's
  change over the last physics step (``x`` is the maximum of continuous functions, so it
  is continuous even when the deepest probe changes);
* it is shared among the probes that are in, each ``x_i^n / sum x_j^n`` (as
  :class:`~massage_opt.sim.tissue.TissueLayer` shares it among its patches), and each
  probe's share meets the law of the region under that probe: a hand across a region
  boundary feels the share-weighted mix of the two laws, as on the patch layer, instead of
  a step from one law to the other when its deepest probe crosses (the push stroke crosses
  from the lumbar region to the hip, whose tissue is 25 % softer); the force pushes along
  their share-weighted skin normal (a flat palm in the lumbar hollow rests on its rim:
  the normals of the rim's two sides cancel sideways) and is applied to each probe's link
  at the probes' share-weighted point with ``applyExternalForce``. Oiled skin: no
  friction, as on the patch layer.
* every probe near the skin is evaluated every 8 physics steps; in between, the deepest
  one is tracked (one point: a lower bound of the indentation, equal to second order in
  the hand's turn over 8 ms), with the shares, direction and region of the last full
  evaluation.

Each arm meets the law on its own, as on the patch layer (one connected group of patches
per tool). The force plate reads the sum of the arms' forces.

Why: a patch layer makes PyBullet set up a contact against a 30-60 link multibody for
every hand-patch pair, every step; that is most of a simulated second's cost
(benchmarks/bench_sim.py measures both). Here the cost is a few NumPy operations on the
probes of the shapes near the skin. What it leaves out: the patches' 50 g of mass (the
tissue has none), so an impact's first millisecond is the law's, not a rigid collision's.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from massage_opt._validate import finite_array, positive
from massage_opt.errors import InvalidInput
from massage_opt.model.body import Region, Scene, Tissue
from massage_opt.model.collision import arm_geometry, hand_links
from massage_opt.sim.tissue import TissueModel

#: Spacing [m] of the probes on a box face: a flat pad on the curved back meets it at its
#: edge or inside, and a 1 cm grid finds the deepest point to within (1 cm)^2 / (8 R),
#: under 0.1 mm on this body's curvature radii (>= 0.15 m).
FACE_SPACING = 0.01
_STOP_STIFFNESS = 2.0e5  # [N/m] past the tissue's thickness: the bone / table


@dataclass(frozen=True)
class HandProbes:
    """One arm's probes in parts (a box face, a sphere, a cylinder's axis), fixed in the
    PyBullet links that carry them. Vectors are in the link's centre-of-mass frame [m].

    Attributes:
        body: PyBullet body id of the arm.
        links: PyBullet link index of each part (G,).
        points: Per part, probe centres (P_g, 3) [m].
        radii: Per part, probe radii (P_g,) [m].
        centres: Centre of each part (G, 3) [m].
        axes: Two half-axis vectors of each part (G, 2, 3) [m] (a face's half sides, a
            cylinder's half length, zeros for a sphere): with ``radius``, the part's
            extent along a direction ``n`` is ``radius + sum |axis . n|``.
        radius: Rounding radius of each part (G,) [m] (0 for a face).
        facing: Outward unit normal of each face (G, 3) (zeros for a rounded part).
    """

    body: int
    links: tuple[int, ...]
    points: tuple[np.ndarray, ...]
    radii: tuple[np.ndarray, ...]
    centres: np.ndarray
    axes: np.ndarray
    radius: np.ndarray
    facing: np.ndarray


#: A part is evaluated when its lowest point along the skin normal at its centre is within
#: this of the skin [m]: more than the skin's rise under the widest face (the palm's sag,
#: about 5 mm; :mod:`massage_opt.model.footprint`).
_NEAR = 0.015
#: A face is evaluated only when it faces the skin (outward normal . skin normal below
#: this): of the faces that share a box's lowest edge or corner one always does, by at
#: least 1/sqrt(3), and the faces share their edges' probes.
_FACING = -0.2
#: Physics steps between two evaluations of every probe near the skin (in between, the
#: deepest probe is tracked): the hand moves under 10 mm in 8 ms at 1.2 m/s (a strike),
#: inside :data:`_NEAR`'s margin over the sag.
_FULL = 8
#: The fastest a hand's part moves [m/s], above the beat's strikes (about 1.2 m/s): a hand
#: clear of the skin is looked at again before it could reach it.
_FASTEST = 2.0


@dataclass(frozen=True)
class _Contact:
    """What a full evaluation found: the deepest probe (its link's row, its centre in that
    link's frame [m], its radius [m]), per link in contact (PyBullet link, row, share of
    the force, share-weighted point in the link's frame [m]), the force's direction
    (world, unit), the region under the deepest probe with its tissue, and the laws the
    force meets: (share of the force, region, its tissue) of each region under a loaded
    probe (all kept until the next full evaluation, 8 ms at most)."""

    row: int
    point: tuple[float, float, float]
    radius: float
    points: list[tuple[int, int, float, tuple[float, float, float]]]
    normal: tuple[float, float, float]
    region: str
    tissue: Tissue
    laws: list[tuple[float, str, Tissue]]
    rows: list[int]  # the link rows to read: the deepest probe's first, then the loaded links'
    read: list[int]  # their PyBullet link indices (read every physics step until the next)


def _grid(half: float) -> np.ndarray:
    n = max(2, math.ceil(2 * half / FACE_SPACING) + 1)
    return np.linspace(-half, half, n)


def _shape_parts(shape) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]]:
    """The parts of a collision shape in its own frame: (probe centres (P, 3) [m], probe
    radii (P,) [m], half axes (2, 3) [m], rounding radius [m], outward face normal (3,))."""
    none = np.zeros(3)
    if isinstance(shape, coal.Sphere):
        r = float(shape.radius)
        return [(np.zeros((1, 3)), np.array([r]), np.zeros((2, 3)), r, none)]
    if isinstance(shape, coal.Cylinder):
        # spheres along the axis: exact on the side (how a bar or a finger meets the skin),
        # rounded at the ends
        r, h = float(shape.radius), float(shape.halfLength)
        z = np.linspace(-h, h, max(2, math.ceil(2 * h / (0.5 * r)) + 1))
        pts = np.column_stack([np.zeros_like(z), np.zeros_like(z), z])
        return [(pts, np.full(z.size, r), np.array([[0.0, 0.0, h], none]), r, none)]
    if isinstance(shape, coal.Box):
        half = np.array(shape.halfSide, dtype=float)
    else:  # any other shape: its local bounding box
        shape.computeLocalAABB()
        half = (np.array(shape.aabb_local.max_) - np.array(shape.aabb_local.min_)) / 2
    parts = []
    for axis in range(3):  # the two faces normal to each axis, a grid on each
        a, b = [i for i in range(3) if i != axis]
        ga, gb = np.meshgrid(_grid(half[a]), _grid(half[b]), indexing="ij")
        axes = np.zeros((2, 3))
        axes[0, a], axes[1, b] = half[a], half[b]
        for sign in (-1.0, 1.0):
            face = np.zeros((ga.size, 3))
            face[:, a], face[:, b], face[:, axis] = ga.ravel(), gb.ravel(), sign * half[axis]
            normal = np.zeros(3)
            normal[axis] = sign
            parts.append((face, np.zeros(ga.size), axes, 0.0, normal))
    return parts


def _owners(urdf_path, movable: dict[str, int], default: int) -> dict[str, int]:
    """URDF link name -> the PyBullet link that carries it: the child link of the nearest
    movable joint above it (PyBullet merged the fixed ones), else ``default``."""
    parent_of: dict[str, tuple[str, str]] = {}  # child link -> (parent link, joint name)
    for joint in ET.parse(str(urdf_path)).getroot().iter("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is not None and child is not None:
            parent_of[str(child.get("link"))] = (str(parent.get("link")), str(joint.get("name")))
    owners = {}
    for link in parent_of:
        here, owner = link, default
        while here in parent_of:
            up, joint = parent_of[here]
            if joint in movable:
                owner = movable[joint]
                break
            here = up
        owners[link] = owner
    return owners


def hand_probes(arm) -> HandProbes:
    """The probes of an arm's hand (a :class:`~massage_opt.sim.world.ArmHandle`, at its
    initial configuration with the hand joints at 0), from its robot's URDF collision
    primitives on the tool side."""
    p, cid = arm._p, arm._client
    robot = arm.robot
    geometry = arm_geometry(robot)
    tool_side = hand_links(robot)
    data = robot.model.createData()
    q, _ = arm.joint_state()
    pin.forwardKinematics(robot.model, data, q)
    owners = _owners(robot.urdf_path, arm.hand_joints, max(arm.arm_joints))
    coms: dict[int, pin.SE3] = {}
    links, points, radii, centres, axes, radius, facing = [], [], [], [], [], [], []
    for obj in geometry.geometryObjects:
        link = robot.model.frames[obj.parentFrame].name
        if link not in tool_side:
            continue
        owner = owners.get(link, max(arm.arm_joints))
        if owner not in coms:
            state = p.getLinkState(arm.body, owner, physicsClientId=cid)
            rotation = pin.Quaternion(state[1][3], *state[1][:3]).matrix()
            coms[owner] = pin.SE3(rotation, np.array(state[0]))
        # the shape in the link's frame (a placement is in its joint's frame)
        joint = arm.base * data.oMi[obj.parentJoint]
        shape_in_link = coms[owner].inverse() * joint * obj.placement
        rot, pos = shape_in_link.rotation, shape_in_link.translation
        for pts, r, ax, rounding, normal in _shape_parts(obj.geometry):
            local = pts @ rot.T + pos
            links.append(owner)
            points.append(local)
            radii.append(r)
            centres.append(0.5 * (local.min(axis=0) + local.max(axis=0)))
            axes.append(ax @ rot.T)
            radius.append(rounding)
            facing.append(rot @ normal)
    return HandProbes(arm.body, tuple(links), tuple(points), tuple(radii), np.array(centres),
                      np.array(axes), np.array(radius), np.array(facing))  # fmt: skip


def _transform(frame, point) -> list[float]:
    """World point of ``point`` (3 floats, in a link's frame) for the link's PyBullet state
    ``frame`` (position, row-major rotation matrix of 9 floats)."""
    (px, py, pz), r = frame
    x, y, z = point
    return [px + r[0] * x + r[1] * y + r[2] * z, py + r[3] * x + r[4] * y + r[5] * z,
            pz + r[6] * x + r[7] * y + r[8] * z]  # fmt: skip


@dataclass(frozen=True)
class _Parts:
    """One hand's parts for the near-skin screen, in their links' frames: the centres,
    both half axes and the face normals stacked (4 G, 3), the link row of each (4 G,),
    and which parts are rounded (G,)."""

    vectors: np.ndarray
    rows: np.ndarray
    rounded: np.ndarray

    @classmethod
    def of(cls, hand: HandProbes, row: np.ndarray) -> _Parts:
        vectors = np.concatenate([hand.centres, hand.axes[:, 0], hand.axes[:, 1], hand.facing])
        return cls(vectors, np.tile(row, 4), hand.radius > 0)


def _frames(p, states, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Link origins (L, 3) [m] relative to the skin's ``offset`` and the links' rotations
    side by side, transposed (3, 3 L), from PyBullet link ``states``."""
    pos = np.array([s[0] for s in states]) - offset
    rot = np.array([p.getMatrixFromQuaternion(s[1]) for s in states]).reshape(-1, 3, 3)
    return pos, rot.transpose(2, 0, 1).reshape(3, -1)


def _in_links(vectors: np.ndarray, turn: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``vectors`` (V, 3), each given in the frame of its link (``rows`` (V,)), in world
    axes: one product with every link's rotation (``turn``, :func:`_frames`), then each
    vector's own link's part of it (a stacked 3x3 product per vector costs more)."""
    return (vectors @ turn).reshape(len(rows), -1, 3)[np.arange(len(rows)), rows]


@dataclass
class SkinState:
    """Every arm's contact after a physics step (arrays of shape (A,), one per arm).

    Attributes:
        depth: Indentation of each hand [m] (0 off the skin).
        rate: Its rate of change [m/s].
        force: Tissue force on each hand [N] (what the force plate sums).
    """

    depth: np.ndarray
    rate: np.ndarray
    force: np.ndarray


class SkinSurface(TissueModel):
    """The scene's skin, pressed by the probes of every arm's hand.

    Args:
        client: PyBullet physics client id.
        scene: The patient scene (surface, regions and their tissue).
        hands: The probes of each arm (:func:`hand_probes`), in the world's arm order.
        physics_dt: The physics step [s] (the indentation rate's difference).
    """

    #: Name of the model, as :data:`massage_opt.sim.world.TISSUE_MODELS` lists it.
    kind = "surface"
    body = None  # no PyBullet body: nothing for a hand to collide with

    def __init__(
        self, client: int, scene: Scene, hands: tuple[HandProbes, ...], physics_dt: float
    ) -> None:
        import pybullet as p

        self._p = p
        self.client = client
        self.scene = scene
        self.hands = tuple(hands)
        self.dt = positive("physics_dt", physics_dt)
        self.n = sum(len(r) for h in self.hands for r in h.radii)  # probes, for the log
        self._factor = {name: 1.0 for name in scene.regions}
        self._regions = list(scene.regions.values())
        self.offset = np.zeros(3)
        a = len(self.hands)
        self._previous = np.zeros(a)
        self._forces = [(0.0, 0.0, 0.0)] * a
        self._by_body = {h.body: i for i, h in enumerate(self.hands)}
        # each hand's links read once a step, and each group's row among them
        self._links = []
        self._probes = []  # per hand, every part's probes in one array: (points, radii, part)
        self._parts = []  # per hand, the parts' vectors stacked for one product (_Parts)
        for h in self.hands:
            unique = sorted(set(h.links))
            row = np.array([unique.index(k) for k in h.links])
            self._links.append((unique, row))
            part = np.concatenate([np.full(len(r), g) for g, r in enumerate(h.radii)])
            self._probes.append((np.concatenate(h.points), np.concatenate(h.radii), part))
            self._parts.append(_Parts.of(h, row))
        self._contact: list[_Contact | None] = [None] * a
        self._wait = [0] * a  # physics steps a hand clear of the skin is not looked at
        self._count = 0
        self._plate = 0.0
        self.state = SkinState(np.zeros(a), np.zeros(a), np.zeros(a))

    # -- driving ---------------------------------------------------------------------------
    def step(self) -> SkinState:
        """Read every hand's pose and apply its tissue force for the next physics step."""
        full = self._count % _FULL == 0
        self._count += 1
        depths, forces = [0.0] * len(self.hands), [0.0] * len(self.hands)
        for i, hand in enumerate(self.hands):
            if full or (self._contact[i] is None and self._wait[i] <= 0):
                self._full(i, hand)
            else:
                self._wait[i] -= 1
            contact = self._contact[i]
            if contact is None:
                self._forces[i] = (0.0, 0.0, 0.0)
                continue
            depths[i], forces[i] = self._apply(i, hand, contact)
        depth = np.array(depths)
        rate = (depth - self._previous) / self.dt
        self._previous = depth
        self._plate = sum(forces)
        self.state = SkinState(depth, rate, np.array(forces))
        return self.state

    @property
    def plate_force(self) -> float:
        """Total force the skin transmits to the table [N]: every hand's, this step."""
        return self._plate

    def _full(self, i: int, hand: HandProbes) -> _Contact | None:
        """Evaluate every probe near the skin: the deepest, and each link's share-weighted
        point and share (kept, in the link's frame, until the next full evaluation)."""
        p, scene = self._p, self.scene
        links, row = self._links[i]
        states = p.getLinkStates(hand.body, links, physicsClientId=self.client)
        pos, turn = _frames(p, states, self.offset)
        # only the parts whose lowest point is near the skin, and faces that face it
        parts = self._parts[i]
        moved = _in_links(parts.vectors, turn, parts.rows)
        g = len(row)
        centres = moved[:g] + pos[row]
        z, gx, gy = scene.surface_height_gradient(centres[:, 0], centres[:, 1])
        nz = 1.0 / np.sqrt(1.0 + gx * gx + gy * gy)
        nx, ny = -gx * nz, -gy * nz
        a, b, out = moved[g : 2 * g], moved[2 * g : 3 * g], moved[3 * g :]
        extent = (hand.radius + np.abs(a[:, 0] * nx + a[:, 1] * ny + a[:, 2] * nz)
                  + np.abs(b[:, 0] * nx + b[:, 1] * ny + b[:, 2] * nz))  # fmt: skip
        lowest = (centres[:, 2] - z) * nz - extent
        facing = out[:, 0] * nx + out[:, 1] * ny + out[:, 2] * nz
        near = np.flatnonzero((lowest < _NEAR) & ((facing < _FACING) | parts.rounded))
        self._contact[i] = None
        if near.size == 0:
            # clear of the skin: no part can reach it for this many steps at the fastest
            self._wait[i] = int((float(lowest.min()) - 0.002) / (_FASTEST * self.dt))
            return None
        points, radii, part = self._probes[i]
        chosen = np.zeros(len(row), dtype=bool)
        chosen[near] = True
        chosen = chosen[part]
        local, radii, owner = points[chosen], radii[chosen], row[part[chosen]]
        pts = _in_links(local, turn, owner) + pos[owner]
        z, gx, gy = scene.surface_height_gradient(pts[:, 0], pts[:, 1])
        depths = radii - (pts[:, 2] - z) / np.sqrt(1.0 + gx * gx + gy * gy)
        deepest = int(np.argmax(depths))
        if depths[deepest] <= -_NEAR:  # nothing within reach of the skin before the next
            return None
        try:
            region = scene.region_at(pts[deepest, 0], pts[deepest, 1])
        except InvalidInput:  # off the body: no tissue there
            return None
        share = np.maximum(depths, 0.0) ** region.tissue.exponent
        if share.sum() <= 0.0:  # not in yet: the whole force at the deepest probe
            share = np.zeros_like(depths)
            share[deepest] = 1.0
        share /= share.sum()
        loaded = share > 0.0
        laws = self._laws(pts[loaded, 0], pts[loaded, 1], share[loaded], region)
        # the force's direction: the loaded probes' skin normals, share-weighted (a flat
        # palm in a hollow rests on its rim; the rims' sideways pushes cancel)
        normal = np.array([-(share @ gx), -(share @ gy), share.sum()])
        normal /= math.sqrt(normal @ normal)
        points = []
        for r in range(len(links)):
            mine = owner == r
            if not loaded[mine].any():
                continue
            w = share[mine]
            at = (w @ local[mine]) / w.sum()
            points.append((int(links[r]), r, float(w.sum()), tuple(at.tolist())))
        first = int(owner[deepest])
        rows = [first] + [r for _, r, _, _ in points if r != first]
        contact = _Contact(first, tuple(local[deepest].tolist()), float(radii[deepest]), points,
                           tuple(normal.tolist()), region.name, region.tissue, laws, rows,
                           [int(links[r]) for r in rows])  # fmt: skip
        self._contact[i] = contact
        return contact

    def _laws(self, x: np.ndarray, y: np.ndarray, w: np.ndarray,
              deepest: Region) -> list[tuple[float, str, Tissue]]:  # fmt: skip
        """(share, region name, tissue) of each region under the loaded probes at world
        (x, y) [m], whose shares are ``w`` (a region's share: its probes'; a probe off
        every region meets the deepest probe's region, ``deepest``)."""
        index = self.scene.region_index(x, y)
        index = np.where(index < 0, self._regions.index(deepest), index)
        if (index == index[0]).all():  # one region under the hand: nearly every evaluation
            region = self._regions[int(index[0])]
            return [(float(w.sum()), region.name, region.tissue)]
        return [(float(w[index == r].sum()), region.name, region.tissue)
                for r, region in enumerate(self._regions) if (index == r).any()]  # fmt: skip

    def _apply(self, i: int, hand: HandProbes, contact: _Contact) -> tuple[float, float]:
        """The law at the contact's deepest probe, where the hand is now, applied to each
        link at its share-weighted point. Between two full evaluations the deepest probe
        is tracked: its depth is a lower bound of the hand's, equal to it to second order
        in the hand's turn over the few steps."""
        # plain floats: one point and a few links, where NumPy's per-call cost would
        # dominate (this runs every physics step)
        p, cid, scene = self._p, self.client, self.scene
        states = p.getLinkStates(hand.body, contact.read, physicsClientId=cid)
        frames = {r: (st[0], p.getMatrixFromQuaternion(st[1]))
                  for r, st in zip(contact.rows, states, strict=True)}  # fmt: skip
        ox, oy, oz = self.offset.tolist()
        x0, y0, z0 = _transform(frames[contact.row], contact.point)
        x0, y0, z0 = x0 - ox, y0 - oy, z0 - oz
        height, gx, gy = scene.surface_height_gradient(x0, y0)
        nz = 1.0 / math.sqrt(1.0 + gx * gx + gy * gy)
        x = contact.radius - (z0 - height) * nz
        self._forces[i] = (0.0, 0.0, 0.0)
        if x <= 0.0:
            return 0.0, 0.0
        rate = (x - self._previous[i]) / self.dt
        f = 0.0
        for share, region, tissue in contact.laws:
            law = share * self._factor[region] * tissue.stiffness * x**tissue.exponent
            f += max(law * (1.0 + tissue.damping * rate), 0.0)
        f += _STOP_STIFFNESS * max(x - contact.tissue.thickness, 0.0)
        normal = contact.normal
        self._forces[i] = (f * normal[0], f * normal[1], f * normal[2])
        for link, r, share, at in contact.points:
            p.applyExternalForce(hand.body, link, [f * share * c for c in normal],
                                 _transform(frames[r], at), p.WORLD_FRAME,
                                 physicsClientId=cid)  # fmt: skip
        return x, f

    def contact_force(self, body: int) -> tuple[float, float, float]:
        """Force [N] (world axes) the skin exerts on the hand of the arm ``body`` (a
        PyBullet body id) for the latest step."""
        return self._forces[self._by_body[body]]

    # -- faults ----------------------------------------------------------------------------
    def _scale(self, region: str, factor: float) -> None:
        self._factor[region] = factor

    def region_stiffness_factor(self, region: str) -> float:
        """The factor last set for ``region`` (1.0 by default)."""
        return self._factor.get(region, 1.0)

    def shift(self, offset) -> None:
        """Move the whole skin (the patient moves) by ``offset`` (3,) [m] in world."""
        self.offset = finite_array("offset", offset, (3,)).copy()
        self._wait = [0] * len(self.hands)  # the skin moved: look at every hand again


__all__ = ["HandProbes", "SkinState", "SkinSurface", "hand_probes"]
