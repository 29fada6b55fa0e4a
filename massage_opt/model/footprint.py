"""Where a tool meets a curved body: the contact footprint of each tool and the sag, how
far the skin rises above the tool's face within it.

A flat palm laid on the back touches it first where the skin rises highest under the pad,
not at the palm frame: on the concave lumbar curve (the lordosis) a 90 x 100 mm pad meets
the skin about 5 mm before its centre does. The tissue is indented by its deepest point
(:mod:`massage_opt.sim.tissue`: the law is that of the deepest patch), so a plan that puts
the palm frame at the indentation for f_d presses about 5 mm too deep: 37 N at the start
of a press whose f_d is 7.4 N, and a constant -6.5 mm correction the admittance loop has to
find. The template subtracts the sag from the frame's indentation instead
(:class:`massage_opt.ocp.template.Template`), a feed-forward of the known surface.

The footprint is a disc in the tool's face (the pad's mean half side): the optimizer picks
the tool's turn about its axis, so the sag must not depend on it; on this body the
rectangle's sag differs from the disc's by under 0.3 mm. Tools with a rounded face (the
fist's bar, the thumb, the vibration head's sphere) meet the skin at a point: no sag.
"""

from __future__ import annotations

import functools
from types import MappingProxyType

import numpy as np

#: Radius of each tool's flat contact disc [m] (the palm pad is 90 x 100 mm:
#: massage_hand.urdf's palm_module); tools not listed touch at a point.
FOOTPRINT_RADIUS = MappingProxyType({"palm": 0.0475})
#: Rings and points per ring of the disc's samples (the sag is smooth: a coarse grid does).
_RINGS, _POINTS = 4, 24


def sag(scene, tool: str, x, y) -> np.ndarray:
    """How far the skin rises above the tangent plane at ``(x, y)`` within ``tool``'s
    footprint [m], >= 0 (0 for a point tool), for arrays of skin points ``x``, ``y`` [m].

    The face lies in the tangent plane through the skin point; the rise of a skin point
    above it is measured along the normal."""
    x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
    radius = FOOTPRINT_RADIUS.get(tool, 0.0)
    if radius <= 0.0:
        return np.zeros(x.shape)
    flat_x, flat_y = x.ravel(), y.ravel()
    z0 = scene.surface_height(flat_x, flat_y)
    n = np.asarray(scene.surface_normal(flat_x, flat_y)).reshape(-1, 3)
    # an orthonormal basis of each tangent plane
    e1 = np.cross(n, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(n, e1)
    r = radius * np.arange(1, _RINGS + 1) / _RINGS
    a = 2.0 * np.pi * np.arange(_POINTS) / _POINTS
    du = (r[:, None] * np.cos(a)).ravel()
    dv = (r[:, None] * np.sin(a)).ravel()
    # disc points (K, M, 3) in the tangent planes
    pts = (np.stack([flat_x, flat_y, z0], axis=1)[:, None, :]
           + du[None, :, None] * e1[:, None, :] + dv[None, :, None] * e2[:, None, :])  # fmt: skip
    skin = scene.surface_height(pts[..., 0], pts[..., 1])
    # the skin's rise above the plane, along the normal (skin point minus plane point)
    rise = (skin - pts[..., 2]) * n[:, None, 2]
    return np.maximum(rise.max(axis=1), 0.0).reshape(x.shape)


def region_shares(scene, tool: str, x, y, default: str) -> dict[str, np.ndarray]:
    """Each region's share [-] of ``tool``'s footprint, by area, at skin points ``x``,
    ``y`` [m] (arrays of one shape): {region name: shares}, summing to 1 at every point;
    a point tool's whole share is the region under it. Footprint points over no region
    count as ``default``'s.

    A flat palm across a region boundary meets both regions' tissue, each over its part of
    the pad (the simulated skin shares the force so, :mod:`massage_opt.sim.skin`). The
    disc is taken in the horizontal plane: on this body's slopes its projection differs
    from the tangent disc by a few per cent of its area."""
    x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
    du, dv, weight = _disc(FOOTPRINT_RADIUS.get(tool, 0.0))
    names = scene.region_names(x[..., None] + du, y[..., None] + dv, default)
    return {str(n): np.sum(weight * (names == n), axis=-1) for n in set(names.ravel())}


@functools.cache
def _disc(radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample offsets (du, dv) [m] of a disc of ``radius`` [m] and their area weights [-]
    (the controller asks every period along a stroke): ring midpoints, each point weighted
    by its ring's radius; one point for a point tool (radius 0)."""
    if radius <= 0.0:
        return np.zeros(1), np.zeros(1), np.ones(1)
    r = radius * (np.arange(_RINGS) + 0.5) / _RINGS
    a = 2.0 * np.pi * np.arange(_POINTS) / _POINTS
    du, dv = (r[:, None] * np.cos(a)).ravel(), (r[:, None] * np.sin(a)).ravel()
    return du, dv, np.repeat(r, _POINTS) / (r.sum() * _POINTS)


def footprint_depth(scene, tool: str, x, y, force, default: str) -> np.ndarray:
    """Static indentations [m] at which the regions under ``tool``'s footprint at skin
    points ``x``, ``y`` [m], each over its share of it (:func:`region_shares`), give
    ``force`` [N] together (arrays of one shape): :func:`shared_depth`."""
    return shared_depth(scene, region_shares(scene, tool, x, y, default), force)


def shared_depth(scene, shares: dict[str, np.ndarray], force) -> np.ndarray:
    """Static indentations [m] at which regions sharing a footprint (``shares``, as
    :func:`region_shares` gives them) give ``force`` [N] together: the shares' sum of their
    laws, capped at the thickness of the thinnest with a share there. Laws of one exponent
    n add up to one power law (stiffness the shares' mean); laws of several are solved by
    bisection."""
    tissues = [(scene.region(name).tissue, w) for name, w in shares.items()]
    force = np.asarray(force, float)
    shape = np.broadcast(force, *(w for _, w in tissues)).shape
    force = np.broadcast_to(force, shape)
    if len(tissues) == 1:
        return np.asarray(tissues[0][0].capped_depth(force), float)
    # the thinnest of the tissues each point has a share in
    thinnest = np.min([np.where(w > 0.0, t.thickness, np.inf) * np.ones(shape)
                       for t, w in tissues], axis=0)  # fmt: skip
    exponents = {t.exponent for t, _ in tissues}
    if len(exponents) == 1:
        (n,) = exponents
        stiffness = sum(w * t.stiffness for t, w in tissues)
        return np.minimum((force / stiffness) ** (1.0 / n), thinnest)

    def total(depth: np.ndarray) -> np.ndarray:
        return sum(w * t.force(depth) for t, w in tissues)

    hi = thinnest.copy()
    force = np.minimum(force, total(hi))
    lo = np.zeros(shape)
    for _ in range(48):  # to 1e-16 of the thickness
        mid = 0.5 * (lo + hi)
        below = total(mid) < force
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return 0.5 * (lo + hi)


__all__ = ["FOOTPRINT_RADIUS", "footprint_depth", "region_shares", "sag", "shared_depth"]
