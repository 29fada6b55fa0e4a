"""The patient: a prone adult on a massage table, as one smooth analytic skin surface.

World frame: z up, the table top at ``z = table_height``, the spine along +x (head at
small x, feet at large x), y across the body (y = 0 on the spine). The skin at rest is
``z = table_height + h(x, y)`` with ``h`` a sum of smooth bumps (shoulder blades, lumbar
lordosis, buttocks) minus a gentle lateral fall-off, so the surface and its outward
normal are analytic and can be evaluated on NumPy arrays *and* on CasADi symbols (the
OCP uses the same formula for its clearance constraint as the simulation uses for the
mannequin).

Tissue (docs/facts.md#soft-tissue) follows Hunt–Crossley ``F = k x^n (1 + lam xdot)``
with n = 1.5. The quoted "about 2 N/mm at 5 mm and 8–15 N/mm at 20 mm" cannot both hold
for n = 1.5 (the tangent stiffness ``n k x^(n-1)`` only doubles from 5 to 20 mm), so each
region's k is computed from one of them, named where it is set: the upper back and hip
from a secant stiffness of 2 N/mm at 5 mm (10 N at 5 mm, 80 N at 20 mm, the law checked in
PyBullet, docs/measurements.md#tissue-law-in-pybullet), the lumbar region from a tangent
stiffness of 8 N/mm at 20 mm. These are assumptions for a simulated back, not
measurements (docs/facts.md#project-assumptions).

Safety limits are ISO/TS 15066:2016 Annex A quasi-static values
(docs/facts.md#safety-limits): back and shoulders 210 N and 160 N/cm² (shoulder joint) /
210 N/cm² (5th lumbar vertebra), pelvis 180 N and 210 N/cm².
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pinocchio as pin

from massage_opt._validate import finite_array, positive
from massage_opt.errors import InvalidInput, UnknownName

# Table height of a typical treatment table [m].
TABLE_HEIGHT = 0.70
# Table top: 1.0 m x 0.6 m, centred under the body (x from -0.1 to 0.9 m, y +-0.3 m).
TABLE_CENTER = (0.40, 0.0)  # [m] world (x, y) of the top's centre
TABLE_HALF_EXTENTS = (0.50, 0.30)  # [m] half length (x) and half width (y)

# Shape of the back above the table top [m] (heights) and along the spine [m] (x).
_BASE_HEIGHT = 0.19  # torso thickness of a prone adult over the spine
_BUMPS = (
    # (amplitude [m], centre x [m], width [m]): scapulae, lumbar lordosis (a dip), buttocks
    (0.015, 0.15, 0.12),
    (-0.015, 0.42, 0.08),
    (0.040, 0.66, 0.10),
)
_BUMP_ARRAYS = tuple(np.array(c) for c in zip(*_BUMPS, strict=True))  # a, centres, widths
_ONES = np.ones(len(_BUMPS))
_LATERAL_CURVATURE = 0.6  # h falls by c * y^2 across the body [1/m]
_HALF_WIDTH = 0.20  # half-width of the torso [m]
_BODY_X = (0.0, 0.80)  # extent of the modelled surface along the spine [m]


@dataclass(frozen=True)
class Tissue:
    """Hunt–Crossley soft tissue: ``F = k x^n (1 + lam xdot)`` for indentation ``x >= 0``.

    Attributes:
        stiffness: k [N/m^n].
        exponent: n [-] (about 1.5 for soft tissue).
        damping: lam [s/m] (0.2–0.5 s/m for a back).
        thickness: Largest indentation the model is valid for [m].
    """

    stiffness: float
    exponent: float = 1.5
    damping: float = 0.3
    thickness: float = 0.04

    def __post_init__(self) -> None:
        positive("stiffness", self.stiffness)
        positive("exponent", self.exponent)
        positive("damping", self.damping, allow_zero=True)
        positive("thickness", self.thickness)

    def force(self, depth: Any, rate: Any = 0.0) -> Any:
        """Contact force [N] at indentation ``depth`` [m] and indentation rate ``rate`` [m/s].

        Zero out of contact (depth <= 0) and never negative (tissue does not pull), so it
        is safe on whole arrays of samples. Vectorized over NumPy arrays.
        """
        x = np.maximum(np.asarray(depth, dtype=float), 0.0)
        f = self.stiffness * x**self.exponent * (1.0 + self.damping * np.asarray(rate, float))
        out = np.maximum(f, 0.0)
        return float(out) if out.ndim == 0 else out

    def static_stiffness(self, depth: float) -> float:
        """Tangent stiffness dF/dx [N/m] of the static law at ``depth`` [m]."""
        x = max(float(depth), 0.0)
        return self.exponent * self.stiffness * x ** (self.exponent - 1.0)

    def depth_for_force(self, force: Any) -> Any:
        """Static indentation [m] that gives ``force`` [N] (the inverse of ``force`` at rest).

        Vectorized; raises :class:`InvalidInput` for negative forces or forces that would
        need more than ``thickness`` of indentation.
        """
        f = np.asarray(force, dtype=float)
        if not np.all(np.isfinite(f)) or np.any(f < 0):
            raise InvalidInput("force", force, "finite forces >= 0 [N]")
        depth = (f / self.stiffness) ** (1.0 / self.exponent)
        if np.any(depth > self.thickness + 1e-12):
            fmax = self.force(self.thickness)
            raise InvalidInput(
                "force", float(np.max(f)), f"at most {fmax:.1f} N for this tissue (its thickness)"
            )
        return float(depth) if depth.ndim == 0 else depth

    def capped_depth(self, force: Any) -> Any:
        """:meth:`depth_for_force` with the force capped at what the thickness holds (a
        force beyond it gives the thickness): a plan's or a controller's nominal depth."""
        return self.depth_for_force(np.minimum(force, self.force(self.thickness)))

    def scaled(self, factor: float) -> Tissue:
        """A copy with the stiffness multiplied by ``factor`` (> 0): another patient."""
        k = self.stiffness * positive("factor", factor)
        return Tissue(k, self.exponent, self.damping, self.thickness)


def stiffness_from_secant(stiffness: float, depth: float, exponent: float = 1.5) -> float:
    """k [N/m^n] such that ``F(depth) / depth = stiffness`` [N/m] at ``depth`` [m]."""
    return stiffness * depth / depth**exponent


def stiffness_from_tangent(stiffness: float, depth: float, exponent: float = 1.5) -> float:
    """k [N/m^n] such that ``dF/dx = stiffness`` [N/m] at ``depth`` [m]."""
    return stiffness / (exponent * depth ** (exponent - 1.0))


@dataclass(frozen=True)
class Region:
    """A named treatment region of the back: its extent, tissue and safety limits.

    Attributes:
        name: Region name, e.g. ``"lumbar"``.
        x_range: (min, max) along the spine in world x [m].
        y_range: (min, max) across the body in world y [m].
        tissue: Its soft-tissue model.
        max_force: ISO/TS 15066 quasi-static force limit [N].
        max_pressure: ISO/TS 15066 quasi-static pressure limit [N/cm^2].
    """

    name: str
    x_range: tuple[float, float]
    y_range: tuple[float, float]
    tissue: Tissue
    max_force: float
    max_pressure: float

    def contains(self, x: Any, y: Any) -> Any:
        """Whether the world point (x, y) [m] lies in this region (bounds included); for
        arrays of points, elementwise."""
        (x0, x1), (y0, y1) = self.x_range, self.y_range
        return (x0 <= x) & (x <= x1) & (y0 <= y) & (y <= y1)


@dataclass(frozen=True)
class Target:
    """An acupoint-like target on the skin.

    Attributes:
        name: Target name, e.g. ``"shenshu"``.
        region: Name of the region it lies in.
        position: World position on the skin at rest (3,) [m].
        normal: Outward unit surface normal there (3,) [-].
    """

    name: str
    region: str
    position: np.ndarray
    normal: np.ndarray


def _backend(*values: Any) -> Any:
    """``casadi`` if any value is a CasADi symbol, ``math`` if all are Python floats (the
    simulation evaluates one point every physics step), else ``numpy`` (one formula, three
    uses)."""
    if all(isinstance(v, float) for v in values):
        return math
    for v in values:
        if type(v).__module__.startswith("casadi"):
            import casadi

            return casadi
    return np


@functools.cache
def _skin_functions() -> tuple[Any, Any]:
    """h and its gradient as CasADi Functions of scalar (x, y), built once on SX: an OCP
    calls one Function node per point instead of building ~20 MX operations (each about
    0.1 ms in Python, seconds over a 200-knot OCP's stages)."""
    import casadi

    x, y = casadi.SX.sym("x"), casadi.SX.sym("y")
    return (casadi.Function("skin_height", [x, y], [_height(x, y)]),
            casadi.Function("skin_gradient", [x, y], list(_gradient(x, y))))  # fmt: skip


def _mx_call(function: Any, x: Any, y: Any) -> Any:
    """``function`` of scalar (x, y) applied to MX ``x``, ``y`` of one shape (mapped over
    their elements), its outputs in that shape."""
    import casadi

    shape = x.shape
    n = shape[0] * shape[1]
    if n == 1:
        return function(x, y)
    out = function.map(n)(casadi.reshape(x, 1, n), casadi.reshape(y, 1, n))
    outs = out if isinstance(out, tuple) else (out,)
    shaped = tuple(casadi.reshape(o, shape[0], shape[1]) for o in outs)
    return shaped if isinstance(out, tuple) else shaped[0]


def _is_mx(*values: Any) -> bool:
    return any(type(v).__name__ == "MX" for v in values)


def _height(x: Any, y: Any) -> Any:
    """Skin height above the table top h(x, y) [m] (NumPy arrays or CasADi expressions)."""
    if _is_mx(x, y):
        return _mx_call(_skin_functions()[0], x, y)
    m = _backend(x, y)
    h = _BASE_HEIGHT - _LATERAL_CURVATURE * y**2
    for a, c, w in _BUMPS:
        h = h + a * m.exp(-(((x - c) / w) ** 2))
    return h


def _gradient(x: Any, y: Any) -> tuple[Any, Any]:
    """(dh/dx, dh/dy) [-] of :func:`_height`."""
    if _is_mx(x, y):
        return _mx_call(_skin_functions()[1], x, y)
    m = _backend(x, y)
    dx = 0.0 * x
    for a, c, w in _BUMPS:
        dx = dx + a * m.exp(-(((x - c) / w) ** 2)) * (-2.0 * (x - c) / w**2)
    dy = -2.0 * _LATERAL_CURVATURE * y
    return dx, dy


@dataclass
class Scene:
    """The treatment scene: table, patient surface, regions, targets and robot base.

    Attributes:
        table_height: Height of the table top in world z [m].
        regions: Treatment regions by name.
        targets: Acupoint-like targets by name.
        robot_base: World pose of the robot base (the model's "universe" frame). A
            station of two arms gives each arm a copy of the scene with its own base
            (:mod:`massage_opt.model.station`).
        body_axis: Unit vector along the spine, head to feet (3,).
        table_center: World (x, y) of the table top's centre [m].
        table_half_extents: Half length (x) and half width (y) of the table top [m].
    """

    table_height: float
    regions: dict[str, Region]
    targets: dict[str, Target]
    robot_base: pin.SE3
    body_axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    table_center: tuple[float, float] = TABLE_CENTER
    table_half_extents: tuple[float, float] = TABLE_HALF_EXTENTS

    def surface_height(self, x: Any, y: Any) -> Any:
        """World z [m] of the skin at rest above (x, y) [m]. Accepts floats, NumPy arrays
        and CasADi expressions (for the OCP's clearance constraint)."""
        z = self.table_height + _height(x, y)
        return float(z) if isinstance(z, np.ndarray) and z.ndim == 0 else z

    def surface_gradient(self, x: Any, y: Any) -> tuple[Any, Any]:
        """(dz/dx, dz/dy) [-] of the skin surface at (x, y) [m]."""
        return _gradient(x, y)

    def surface_height_gradient(self, x: Any, y: Any) -> tuple[Any, Any, Any]:
        """World z [m] and (dz/dx, dz/dy) [-] of the skin at (x, y) [m] in one pass, for
        NumPy arrays or Python floats: the simulation's skin evaluates both for every probe
        and every physics step, so the bumps' exponentials are computed once, broadcast
        over arrays in a few operations."""
        if isinstance(x, float) and isinstance(y, float):
            z, dx = self.table_height + _BASE_HEIGHT - _LATERAL_CURVATURE * y * y, 0.0
            for a, c, w in _BUMPS:
                u = (x - c) / w
                bump = a * math.exp(-u * u)
                z += bump
                dx += bump * u * (-2.0 / w)
            return z, dx, -2.0 * _LATERAL_CURVATURE * y
        a, c, w = _BUMP_ARRAYS
        u = np.subtract.outer(x, c) / w
        bumps = a * np.exp(-u * u)
        # sums over the few bumps as products: a reduction along a short last axis costs more
        z = self.table_height + _BASE_HEIGHT - _LATERAL_CURVATURE * y * y + bumps @ _ONES
        return z, (bumps * u) @ (-2.0 / w), -2.0 * _LATERAL_CURVATURE * y

    def surface_normal(self, x: Any, y: Any) -> np.ndarray:
        """Outward (upward) unit normal (3,) of the skin at (x, y) [m]; for arrays of
        points, shape (..., 3)."""
        if isinstance(x, float) and isinstance(y, float):  # the controller's, every period
            gx, gy = _gradient(x, y)
            norm = math.sqrt(gx * gx + gy * gy + 1.0)
            return np.array([-gx / norm, -gy / norm, 1.0 / norm])
        gx, gy = _gradient(np.asarray(x, float), np.asarray(y, float))
        n = np.stack(np.broadcast_arrays(-gx, -gy, np.ones_like(gx)), axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def surface_point(self, x: float, y: float) -> np.ndarray:
        """World point (3,) [m] on the skin at rest above (x, y) [m]."""
        return np.array([x, y, self.surface_height(float(x), float(y))], dtype=float)

    def region_at(self, x: float, y: float) -> Region:
        """The region that contains world (x, y) [m]; :class:`InvalidInput` if none."""
        for region in self.regions.values():
            if region.contains(float(x), float(y)):
                return region
        spans = ", ".join(f"{r.name}: x {r.x_range}, y {r.y_range}" for r in self.regions.values())
        raise InvalidInput("(x, y)", (float(x), float(y)), f"a point in a region ({spans})")

    def region_index(self, x: Any, y: Any) -> np.ndarray:
        """The index (in :attr:`regions`' order) of the region that contains each world
        point (x, y) [m] (arrays of one shape), -1 where none does; the first region that
        contains a point wins (bounds included), as in :meth:`region_at`."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        regions = self.regions.values()
        if x.size:
            # the points' box in the first region that meets it (the loaded probes under a
            # hand, nearly always, every physics period): every point is in that one
            x0, x1, y0, y1 = float(x.min()), float(x.max()), float(y.min()), float(y.max())
            for i, r in enumerate(regions):
                (rx0, rx1), (ry0, ry1) = r.x_range, r.y_range
                if rx0 <= x1 and x0 <= rx1 and ry0 <= y1 and y0 <= ry1:
                    if r.contains(x0, y0) and r.contains(x1, y1):
                        return np.full(x.shape, i)
                    break
        (x0, x1), (y0, y1) = (np.array([r.x_range for r in regions]).T,
                              np.array([r.y_range for r in regions]).T)  # fmt: skip
        x, y = x[..., None], y[..., None]
        inside = (x0 <= x) & (x <= x1) & (y0 <= y) & (y <= y1)
        return np.where(inside.any(axis=-1), inside.argmax(axis=-1), -1)

    def region_names(self, x: Any, y: Any, default: str = "") -> np.ndarray:
        """The name of the region that contains each world point (x, y) [m] (arrays of one
        shape), ``default`` where none does (:meth:`region_index`)."""
        names = np.array([*self.regions, default], dtype=object)
        index = self.region_index(x, y)
        return names[index.ravel()].reshape(index.shape)  # -1: the last, the default

    def region(self, name: str) -> Region:
        """Region by name; :class:`UnknownName` if absent."""
        try:
            return self.regions[name]
        except KeyError:
            raise UnknownName("region", name, self.regions) from None

    def with_tissue_scaled(self, factor: float) -> Scene:
        """The same body with every region's tissue ``factor`` (> 0) times as stiff:
        another patient's body model (e.g. one fitted in a contact dwell,
        :func:`massage_opt.pipeline.fit_patient`); ``factor`` 1 gives this scene."""
        if positive("factor", factor) == 1.0:
            return self
        regions = {name: replace(r, tissue=r.tissue.scaled(factor))
                   for name, r in self.regions.items()}  # fmt: skip
        return replace(self, regions=regions)

    def target(self, name: str) -> Target:
        """Target by name; :class:`UnknownName` if absent."""
        try:
            return self.targets[name]
        except KeyError:
            raise UnknownName("target", name, self.targets) from None

    @property
    def extent(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """(x range, y range) [m] the skin is modelled over: the regions' bounding box."""
        regions = self.regions.values()
        x = (min(r.x_range[0] for r in regions), max(r.x_range[1] for r in regions))
        y = (min(r.y_range[0] for r in regions), max(r.y_range[1] for r in regions))
        return x, y

    def skin_grid(self, resolution: float) -> np.ndarray:
        """The skin at rest over :attr:`extent` as a grid (nx, ny, 3) of world points [m]
        about ``resolution`` [m] apart (x along the first axis); :func:`grid_quads` makes
        it a mesh."""
        (x0, x1), (y0, y1) = self.extent
        xs = np.linspace(x0, x1, max(2, math.ceil((x1 - x0) / resolution) + 1))
        ys = np.linspace(y0, y1, max(2, math.ceil((y1 - y0) / resolution) + 1))
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        return np.stack([gx, gy, self.surface_height(gx, gy)], axis=-1)

    def transform_world_to_base(self) -> pin.SE3:
        """Pose of the world in the robot base frame (inverse of ``robot_base``)."""
        return self.robot_base.inverse()

    def clearance(self, point: Any) -> Any:
        """Height [m] of world point(s) (..., 3) above the skin at rest (< 0: inside)."""
        p = finite_array("point", point)
        return p[..., 2] - self.surface_height(p[..., 0], p[..., 1])


def grid_quads(nx: int, ny: int) -> np.ndarray:
    """Quads (Q, 4) of vertex indices of an (nx, ny) grid flattened row by row (x first),
    counter-clockwise seen from above when x and y are the world's."""
    index = np.arange(nx * ny).reshape(nx, ny)
    quads = np.stack([index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]], axis=-1)
    return quads.reshape(-1, 4)


def _default_regions() -> dict[str, Region]:
    y = (-_HALF_WIDTH, _HALF_WIDTH)
    # Upper back and hip: secant 2 N/mm at 5 mm (docs/facts.md#soft-tissue: "about 2 N/mm").
    soft = Tissue(stiffness_from_secant(2000.0, 0.005), 1.5, 0.3, 0.04)
    # Lumbar: tangent 8 N/mm at 20 mm (docs/facts.md#soft-tissue: low end of "8–15 N/mm").
    lumbar = Tissue(stiffness_from_tangent(8000.0, 0.020), 1.5, 0.3, 0.04)
    return {
        # ISO/TS 15066 Annex A: back/shoulders 210 N; 160 N/cm^2 at the shoulder joint.
        "upper_back": Region("upper_back", (0.0, 0.32), y, soft, 210.0, 160.0),
        # ISO/TS 15066 Annex A: back 210 N; 210 N/cm^2 at the 5th lumbar vertebra.
        "lumbar": Region("lumbar", (0.32, 0.54), y, lumbar, 210.0, 210.0),
        # ISO/TS 15066 Annex A: pelvis 180 N, 210 N/cm^2.
        "hip": Region("hip", (0.54, _BODY_X[1]), y, soft, 180.0, 210.0),
    }


# Acupoint-like targets (x along the spine, y lateral) [m] and their region. Positions are
# plausible for an adult of average size, not anatomical measurements. The points are
# bilateral: these lie on the patient's right (y > 0: prone, head at small x, the back up),
# and each has a mirror image on the left, named ``<name>_left`` (y < 0).
_TARGETS = (
    ("jianjing", "upper_back", 0.06, 0.13),  # GB21, top of the shoulder
    ("geshu", "upper_back", 0.22, 0.05),  # BL17, beside the 7th thoracic vertebra
    ("shenshu", "lumbar", 0.40, 0.05),  # BL23, beside L2
    ("zhishi", "lumbar", 0.40, 0.10),  # BL52, beside L2, twice as far out as BL23
    ("dachangshu", "lumbar", 0.48, 0.05),  # BL25, beside L4
    ("guanyuanshu", "lumbar", 0.53, 0.05),  # BL26, beside L5: centre of the push stroke
    ("huantiao", "hip", 0.66, 0.12),  # GB30, buttock
)

# Robot base: on a pedestal beside the table (y < 0), 0.35 m above the table top, at the
# middle of the targets along the spine, its x axis pointing across the table (+y world).
# Chosen (a scan over positions, IK of every target with every tool, at rest, indented and
# lifted 18 cm) so every target is reachable by the Zu7 with the hand pointing down, with
# margin; tests/test_body.py checks this with the robot's IK.
_BASE_XYZ = (0.38, -0.36, TABLE_HEIGHT + 0.35)
_BASE_YAW = math.pi / 2


def default_scene(robot: Any = None) -> Scene:
    """The default scene: prone adult on a 0.70 m table, three regions, six targets,
    the robot base beside the table.

    Args:
        robot: Optional :class:`massage_opt.model.robot.Robot`; accepted for symmetry with the
            rest of the API (the base pose does not depend on it for the Zu7).
    """
    regions = _default_regions()
    base = pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, _BASE_YAW), np.array(_BASE_XYZ))
    scene = Scene(TABLE_HEIGHT, regions, {}, base, np.array([1.0, 0.0, 0.0]))
    sides = [(n, r, x, y) for n, r, x, y in _TARGETS]
    sides += [(f"{n}_left", r, x, -y) for n, r, x, y in _TARGETS]
    for name, region, x, y in sides:
        p = scene.surface_point(x, y)
        n = scene.surface_normal(x, y)
        p.flags.writeable = False
        n.flags.writeable = False
        scene.targets[name] = Target(name, region, p, n)
    return scene


__all__ = [
    "TABLE_CENTER",
    "TABLE_HALF_EXTENTS",
    "TABLE_HEIGHT",
    "Region",
    "Scene",
    "Target",
    "Tissue",
    "default_scene",
    "stiffness_from_secant",
    "stiffness_from_tangent",
]
