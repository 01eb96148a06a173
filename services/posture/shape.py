"""Object shapes as point sets: a catalog model's surface samples, and 2D area helpers.

The catalog (``scenes/catalog.yaml``) gives each object type's parts in the object frame, z up
in the default posture: boxes and cylinders are sampled here, prisms, frustums and convex
parts from their meshes (services/world/geometry.py). That is product knowledge, not sim
state: the geometric verifier compares what the camera sees with these shapes, and tests and
benchmarks make synthetic clouds from them.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from services.common.geometry import rpy_to_matrix
from services.world.geometry import hull_halfspaces, surface_samples
from services.world.spec import ObjectModel, Part, Shape

# An upside-down can or box rests, and looks, like its default posture (as the sim's layout
# treats it): for these categories it counts as default.


def _grid(n_u: int, n_v: int) -> tuple[np.ndarray, np.ndarray]:
    """Cell centres of an n_u x n_v grid on [-0.5, 0.5]^2, flattened."""
    u = (np.arange(n_u) + 0.5) / n_u - 0.5
    v = (np.arange(n_v) + 0.5) / n_v - 0.5
    uu, vv = np.meshgrid(u, v, indexing="ij")
    return uu.ravel(), vv.ravel()


def _box_surface(size_m: np.ndarray, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    points, normals = [], []
    for axis in range(3):
        a, b = [k for k in range(3) if k != axis]
        uu, vv = _grid(
            max(1, math.ceil(size_m[a] / spacing_m)), max(1, math.ceil(size_m[b] / spacing_m))
        )
        for sign in (-1.0, 1.0):
            p = np.zeros((len(uu), 3))
            p[:, a], p[:, b], p[:, axis] = uu * size_m[a], vv * size_m[b], sign * size_m[axis] / 2
            n = np.zeros_like(p)
            n[:, axis] = sign
            points.append(p)
            normals.append(n)
    return np.concatenate(points), np.concatenate(normals)


def _cylinder_surface(
    radius_m: float, height_m: float, spacing_m: float
) -> tuple[np.ndarray, np.ndarray]:
    n_a = max(8, math.ceil(2 * math.pi * radius_m / spacing_m))
    n_h = max(1, math.ceil(height_m / spacing_m))
    a = (np.arange(n_a) + 0.5) * 2 * math.pi / n_a
    z = ((np.arange(n_h) + 0.5) / n_h - 0.5) * height_m
    aa, zz = np.meshgrid(a, z, indexing="ij")
    ring = np.stack([np.cos(aa.ravel()), np.sin(aa.ravel())], 1)
    side = np.c_[ring * radius_m, zz.ravel()]
    side_n = np.c_[ring, np.zeros(len(ring))]
    # Caps: concentric rings, about ``spacing_m`` apart both ways.
    caps, caps_n = [], []
    n_r = max(1, math.ceil(radius_m / spacing_m))
    for i in range(n_r):
        r = (i + 0.5) * radius_m / n_r
        k = max(4, math.ceil(2 * math.pi * r / spacing_m))
        t = (np.arange(k) + 0.5) * 2 * math.pi / k
        for sign in (-1.0, 1.0):
            caps.append(np.c_[r * np.cos(t), r * np.sin(t), np.full(k, sign * height_m / 2)])
            caps_n.append(np.tile([0.0, 0.0, sign], (k, 1)))
    return np.concatenate([side, *caps]), np.concatenate([side_n, *caps_n])


def part_surface(part: Part, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Surface samples and outward normals of one part, in the object frame."""
    if part.shape is Shape.BOX:
        pts, nrm = _box_surface(np.asarray(part.size_m, float), spacing_m)
    elif part.shape is Shape.CYLINDER:
        pts, nrm = _cylinder_surface(part.radius_m, part.height_m, spacing_m)
    else:  # a prism, frustum or convex part: samples of its mesh, already in the object frame
        return surface_samples(part, spacing_m)
    r = rpy_to_matrix(np.deg2rad(part.rpy_deg))
    return pts @ r.T + np.asarray(part.xyz_m, float), nrm @ r.T


def model_surface(model: ObjectModel, spacing_m: float = 0.003) -> tuple[np.ndarray, np.ndarray]:
    """Surface samples [N, 3] and outward normals [N, 3] of a catalog object, object frame.

    Samples inside another part (where parts overlap) are dropped.
    """
    points, normals = zip(*(part_surface(p, spacing_m) for p in model.parts), strict=True)
    pts, nrm = np.concatenate(points), np.concatenate(normals)
    owner = np.concatenate([np.full(len(p), i) for i, p in enumerate(points)])
    outside = np.ones(len(pts), bool)
    for i, part in enumerate(model.parts):
        outside &= (owner == i) | ~_inside(part, pts, margin_m=spacing_m / 4)
    return pts[outside], nrm[outside]


def facing(normals: np.ndarray, toward: np.ndarray, min_cos: float = 0.05) -> np.ndarray:
    """Mask of the samples whose outward normal faces ``toward`` (a direction to the viewer):
    what one view sees of a convex shape."""
    toward = np.asarray(toward, float) / np.linalg.norm(toward)
    return normals @ toward > min_cos


def default_height_m(model: ObjectModel) -> float:
    """Height of the object standing in its default posture (its extent along local z)."""
    z = model_surface(model)[0][:, 2]
    return float(z.max() - z.min())


def _inside(part: Part, points: np.ndarray, margin_m: float) -> np.ndarray:
    if part.shape not in (Shape.BOX, Shape.CYLINDER):
        normals, offsets = hull_halfspaces(part)
        return np.all(points @ normals.T < offsets - margin_m, axis=1)
    r = rpy_to_matrix(np.deg2rad(part.rpy_deg))
    local = (points - np.asarray(part.xyz_m, float)) @ r
    if part.shape is Shape.BOX:
        return np.all(np.abs(local) < np.asarray(part.size_m) / 2 - margin_m, axis=1)
    radial = np.hypot(local[:, 0], local[:, 1])
    return (radial < part.radius_m - margin_m) & (
        np.abs(local[:, 2]) < part.height_m / 2 - margin_m
    )


def hull_area_m2(points_2d: np.ndarray) -> float:
    """Area of the convex hull of 2D points (0 for fewer than 3)."""
    if len(points_2d) < 3:
        return 0.0
    hull = cv2.convexHull(np.ascontiguousarray(points_2d, dtype=np.float32))
    return float(cv2.contourArea(hull))


def min_area_rect_m(points_2d: np.ndarray) -> tuple[float, float]:
    """Sides (long, short) of the smallest rectangle around 2D points."""
    if len(points_2d) < 2:
        return 0.0, 0.0
    (_, _), (w, h), _ = cv2.minAreaRect(np.ascontiguousarray(points_2d, dtype=np.float32))
    return float(max(w, h)), float(min(w, h))
