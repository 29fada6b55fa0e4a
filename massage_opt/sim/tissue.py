"""The mannequin's soft tissue in PyBullet: a grid of rigid skin patches on prismatic joints.

PyBullet's rigid contact (or its linear ``contactStiffness``) cannot give a nonlinear,
damped tissue (docs/measurements.md#pybullet). What works
(docs/measurements.md#tissue-law-in-pybullet): a rigid skin patch on a prismatic joint
with its default motor disabled (``VELOCITY_CONTROL``, force 0), driven each physics step
by ``TORQUE_CONTROL`` with a Hunt–Crossley force plus its own weight. The tool then meets
the patch through ordinary rigid contact and the contact force equals the tissue law,
without chatter.

One patch moves as a whole, so the layer is a grid of small patches (one PyBullet multibody,
all joints read with ``getJointStates`` and driven with ``setJointMotorControlArray`` in one
call each). Each patch sinks along the skin normal at its centre. Its collision shape is a
large sphere (radius ``cap_radius``) whose top touches the skin surface of
:class:`massage_opt.model.body.Scene` there: neighbouring caps overlap, so the skin is smooth to
within ``patch^2 / (8 R)`` (under 1 mm), and a tool sliding along the body meets the next
patch on a slope that pushes it down instead of on a vertical edge that would stop it.

The force law is that of the indentation, shared by the patches it covers. With ``x_max``
the deepest patch (the tool's indentation) and ``S`` the patches pressed in, one connected
group of them (8-neighbours on the grid) for each tool on the body, so that two hands each
meet the law on their own::

    F_i = k_i x_max^n (1 + lam_i xdot_max) * x_i^n / sum_{j in S} x_j^n

so the total is the region law ``F = k x^n (1 + lam xdot)`` of
:class:`massage_opt.model.body.Tissue` for any tool (sphere, bar, flat palm) wherever it sits on
the grid, and a patch that joins the contact with a tiny depth takes a tiny share: the force
does not jump when a stroke spreads the contact over a new patch. (A bed of independent
springs would make a flat palm ``N`` times stiffer than a point and jump by ``1/N`` at every
patch edge.)

The force plate (the expert's ZTC-II, docs/facts.md#expert-force-instrument) reads the
sum of the patches' tissue forces: what the tissue transmits to the table, without the
patches' weight (tared).
"""

from __future__ import annotations

import abc
import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from massage_opt._validate import finite_array, positive
from massage_opt.errors import InvalidInput, UnknownName
from massage_opt.model.body import Scene

log = logging.getLogger(__name__)

PATCH_MASS = 0.05  # [kg] light, so the patch follows the tool without ringing
#: The most patches one layer holds: PyBullet's multibody keeps at most 127 links and
#: drops the rest without a word (its joint calls then fail on the missing ones).
MAX_PATCHES = 127
_REST_STIFFNESS = 3000.0  # [N/m] holds a patch at rest when nothing presses it
_REST_DAMPING = 25.0  # [N*s/m] about critical for the patch on its rest spring
_STOP_STIFFNESS = 2.0e5  # [N/m] past the tissue's thickness: the bone / table


def _frame_from_normal(normal: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) whose z axis is ``normal`` and whose x axis stays in the x–z plane."""
    z = normal / np.linalg.norm(normal)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def _quat_xyzw(rot: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return list(Rotation.from_matrix(rot).as_quat())


@dataclass
class PatchState:
    """State of every patch after a physics step (arrays of shape (N,)).

    Attributes:
        depth: Indentation along the patch normal [m] (> 0 pressed in).
        rate: Indentation rate [m/s].
        force: Tissue force of each patch [N] (what the force plate sums).
    """

    depth: np.ndarray
    rate: np.ndarray
    force: np.ndarray


class TissueModel(abc.ABC):
    """What :class:`~massage_opt.sim.world.World` needs of a tissue model: a step before
    each physics step, the force on each hand, the plate, and the patient faults.

    Attributes:
        kind: The model's name (:data:`massage_opt.sim.world.TISSUE_MODELS`).
        scene: The patient scene.
        n: Elements of the model (patches, probes), for the run log.
        state: The latest step's state; its ``force`` (N,) [N] is what the plate sums.
    """

    kind: str
    scene: Scene
    n: int
    state: Any

    @abc.abstractmethod
    def step(self) -> Any:
        """Read the hands and set the tissue's forces for the next physics step."""

    @abc.abstractmethod
    def contact_force(self, body: int) -> tuple[float, float, float]:
        """Force [N] (world axes) the tissue exerts on PyBullet body ``body`` (a hand)."""

    @abc.abstractmethod
    def region_stiffness_factor(self, region: str) -> float:
        """The factor last set for ``region`` (1.0 by default)."""

    @abc.abstractmethod
    def shift(self, offset) -> None:
        """Move the whole patient by ``offset`` (3,) [m] in world (not cumulative)."""

    @abc.abstractmethod
    def _scale(self, region: str, factor: float) -> None:
        """Scale a known region's stiffness by a checked ``factor`` from now on."""

    @property
    def plate_force(self) -> float:
        """Total force the tissue transmits to the table [N] (the force plate, tared)."""
        return float(self.state.force.sum())

    def set_region_stiffness(self, region: str, factor: float) -> None:
        """Scale region ``region``'s stiffness k by ``factor`` (> 0) from now on: a patient
        who tenses (factor > 1) or relaxes. Factors do not compound: 1.0 restores it."""
        if region not in self.scene.regions:
            raise UnknownName("region", region, self.scene.regions)
        self._scale(region, positive("factor", factor))


class TissueLayer(TissueModel):
    """A grid of skin patches covering ``x_range`` x ``y_range`` of the scene's surface.

    Args:
        client: PyBullet physics client id.
        scene: The patient scene (surface, regions and their tissue).
        x_range: (min, max) world x [m] the grid covers.
        y_range: (min, max) world y [m].
        patch_size: Spacing of the patch grid [m].
        cap_radius: Radius of each patch's spherical cap [m].
        gravity: Gravity [m/s^2] (the patches' weight is compensated).
    """

    #: Name of the model, as :data:`massage_opt.sim.world.TISSUE_MODELS` lists it.
    kind = "patches"

    def __init__(
        self,
        client: int,
        scene: Scene,
        x_range: tuple[float, float],
        y_range: tuple[float, float],
        *,
        patch_size: float = 0.025,
        cap_radius: float = 0.10,
        gravity: float = 9.81,
    ) -> None:
        import pybullet as p

        self._p = p
        self.client = client
        self.scene = scene
        self.patch_size = positive("patch_size", patch_size)
        self.cap_radius = positive("cap_radius", cap_radius)
        self.gravity = gravity
        xr = finite_array("x_range", x_range, (2,))
        yr = finite_array("y_range", y_range, (2,))
        nx = max(1, int(np.ceil((xr[1] - xr[0]) / self.patch_size)))
        ny = max(1, int(np.ceil((yr[1] - yr[0]) / self.patch_size)))
        xs = 0.5 * (xr[0] + xr[1]) + (np.arange(nx) - (nx - 1) / 2) * self.patch_size
        ys = 0.5 * (yr[0] + yr[1]) + (np.arange(ny) - (ny - 1) / 2) * self.patch_size
        centres, normals, regions, cells = [], [], [], []
        for ix, x in enumerate(xs):
            for iy, y in enumerate(ys):
                try:
                    region = scene.region_at(x, y)
                except Exception:  # off the body: no tissue there
                    continue
                cells.append((ix, iy))
                centres.append(scene.surface_point(x, y))
                normals.append(scene.surface_normal(x, y))
                regions.append(region.name)
        self.centres = np.array(centres)
        self.normals = np.array(normals)
        self.regions = tuple(regions)
        self.n = len(regions)
        if self.n > MAX_PATCHES:
            wider = self.patch_size * math.sqrt(self.n / MAX_PATCHES)
            raise InvalidInput(
                "patch_size", patch_size,
                f"a spacing that gives at most {MAX_PATCHES} patches (PyBullet's most links "
                f"of a body): {self.n} over x {xr.tolist()}, y {yr.tolist()} m; about "
                f"{wider:.3f} m or more, or the analytic skin (tissue='surface')",
            )  # fmt: skip
        self._cell_xy = np.array(cells, dtype=int).reshape(-1, 2)  # grid cell of each patch
        self._k = np.array([scene.regions[r].tissue.stiffness for r in regions])
        self._n_exp = np.array([scene.regions[r].tissue.exponent for r in regions])
        self._lam = np.array([scene.regions[r].tissue.damping for r in regions])
        self._thickness = np.array([scene.regions[r].tissue.thickness for r in regions])
        self._factor = np.ones(self.n)
        self.offset = np.zeros(3)
        r = self.cap_radius
        col = p.createCollisionShape(
            p.GEOM_SPHERE, radius=r, collisionFramePosition=[0, 0, -r], physicsClientId=client
        )
        half = [self.patch_size / 2, self.patch_size / 2, 0.002]
        vis = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=half,
            visualFramePosition=[0, 0, -0.002],
            rgbaColor=[0.9, 0.75, 0.6, 1],
            physicsClientId=client,
        )
        self.body = p.createMultiBody(
            baseMass=0,
            basePosition=[0, 0, 0],
            linkMasses=[PATCH_MASS] * self.n,
            linkCollisionShapeIndices=[col] * self.n,
            linkVisualShapeIndices=[vis] * self.n,
            linkPositions=[list(c) for c in self.centres],
            linkOrientations=[_quat_xyzw(_frame_from_normal(nm)) for nm in self.normals],
            linkInertialFramePositions=[[0, 0, 0]] * self.n,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * self.n,
            linkParentIndices=[0] * self.n,
            linkJointTypes=[p.JOINT_PRISMATIC] * self.n,
            linkJointAxis=[[0, 0, 1]] * self.n,
            physicsClientId=client,
        )
        self.joints = list(range(self.n))
        # Disable the default velocity motors, or they would hold every patch rigidly.
        p.setJointMotorControlArray(
            self.body,
            self.joints,
            p.VELOCITY_CONTROL,
            forces=[0.0] * self.n,
            physicsClientId=client,
        )
        for j in self.joints:
            p.changeDynamics(
                self.body,
                j,
                linearDamping=0.0,
                angularDamping=0.0,
                jointDamping=0.0,
                physicsClientId=client,
            )
            # The caps overlap their neighbours: keep those pairs out of the broadphase
            # (group 2 collides only with group 1, everything else), or the step cost
            # grows with the square of the number of patches.
            p.setCollisionFilterGroupMask(self.body, j, 2, 1, physicsClientId=client)
            # Oiled skin: frictionless contact (it also makes each contact 3x cheaper).
            p.changeDynamics(self.body, j, lateralFriction=0.0, physicsClientId=client)
        # Gravity along each patch's axis, compensated so the patch rests on the skin.
        self._weight_along_axis = PATCH_MASS * gravity * self.normals[:, 2]
        self.state = PatchState(np.zeros(self.n), np.zeros(self.n), np.zeros(self.n))
        log.info("tissue layer: %d patches of %.3f m", self.n, self.patch_size)

    # -- driving ---------------------------------------------------------------------------
    def step(self) -> PatchState:
        """Read every patch and apply its tissue force for the next physics step."""
        p = self._p
        states = p.getJointStates(self.body, self.joints, physicsClientId=self.client)
        q = np.fromiter((s[0] for s in states), float, self.n)
        dq = np.fromiter((s[1] for s in states), float, self.n)
        depth, rate = -q, -dq
        x = np.maximum(depth, 0.0)
        force = np.zeros(self.n)
        pressed = x > 0.0
        if pressed.any():
            xn = x**self._n_exp
            k = self._k * self._factor
            for group in self._groups(pressed):
                deepest = group[int(np.argmax(x[group]))]
                x_max, rate_max = x[deepest], rate[deepest]
                damping = 1.0 + self._lam[group] * rate_max
                law = k[group] * x_max ** self._n_exp[deepest] * damping
                force[group] = np.maximum(law, 0.0) * (xn[group] / xn[group].sum())
            # past the tissue's thickness: bone / table, a stiff linear stop per patch
            force += _STOP_STIFFNESS * np.maximum(depth - self._thickness, 0.0)
        lifted = depth < 0.0
        applied = force + self._weight_along_axis
        applied[lifted] -= _REST_STIFFNESS * q[lifted] + _REST_DAMPING * dq[lifted]
        p.setJointMotorControlArray(
            self.body,
            self.joints,
            p.TORQUE_CONTROL,
            forces=list(applied),
            physicsClientId=self.client,
        )
        self.state = PatchState(depth, rate, force)
        return self.state

    def _groups(self, pressed: np.ndarray) -> list[np.ndarray]:
        """The pressed patches in connected groups (8-neighbours on the grid), one per tool.
        A few patches are pressed at a time: a search over them costs less than labelling
        the grid every physics step."""
        index = np.flatnonzero(pressed)
        if index.size == 1:
            return [index]
        cells = self._cell_xy[index]
        near = np.abs(cells[:, None, :] - cells[None, :, :]).max(axis=2) <= 1
        if near.all():
            return [index]
        groups, left = [], set(range(index.size))
        while left:
            todo = [left.pop()]
            group = list(todo)
            while todo:
                for j in np.flatnonzero(near[todo.pop()]).tolist():
                    if j in left:
                        left.remove(j)
                        todo.append(j)
                        group.append(j)
            groups.append(index[np.sort(group)])
        return groups

    def contact_force(self, body: int) -> tuple[float, float, float]:
        """Force [N] (world axes) the patches exert on PyBullet body ``body`` (a hand):
        the normal and friction forces of every contact point between them."""
        # Plain floats, not a NumPy sum: a palm on the tissue has tens of contact points,
        # and this runs every period and every wrist sample (same IEEE sums either way).
        fx = fy = fz = 0.0
        for c in self._p.getContactPoints(body, self.body, physicsClientId=self.client):
            # contact normal points from B (tissue) to A (robot)
            fn, n, f1, d1, f2, d2 = c[9], c[7], c[10], c[11], c[12], c[13]
            fx += fn * n[0] + f1 * d1[0] + f2 * d2[0]
            fy += fn * n[1] + f1 * d1[1] + f2 * d2[1]
            fz += fn * n[2] + f1 * d1[2] + f2 * d2[2]
        return fx, fy, fz

    # -- faults ----------------------------------------------------------------------------
    def _scale(self, region: str, factor: float) -> None:
        self._factor[np.array([r == region for r in self.regions], dtype=bool)] = factor

    def region_stiffness_factor(self, region: str) -> float:
        """The factor last set for ``region`` (1.0 by default)."""
        mask = np.array([r == region for r in self.regions], dtype=bool)
        return float(self._factor[mask][0]) if mask.any() else 1.0

    def shift(self, offset) -> None:
        """Move the whole layer (the patient moves) by ``offset`` (3,) [m] in world."""
        off = finite_array("offset", offset, (3,))
        self.offset = off.copy()
        self._p.resetBasePositionAndOrientation(
            self.body, list(off), [0, 0, 0, 1], physicsClientId=self.client
        )


__all__ = ["PatchState", "TissueLayer", "TissueModel"]
