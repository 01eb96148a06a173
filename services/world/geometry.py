"""Geometry of catalog parts (numpy only): the points that span a part's convex hull, and the
triangle mesh a renderer draws of it.

Every part is convex. A box's and a cylinder's hull points serve footprints, rest heights and
bounding boxes (the sim builds those two as PhysX's own shapes); a prism's, a frustum's and a
convex part's points are also the vertices of its PhysX convex mesh, and :func:`part_mesh` is
its visual surface, both in the object's frame.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import msgspec
import numpy as np

from services.common.geometry import rpy_to_matrix
from services.world.catalog import Axis, Part, Shape
from services.world.convex import circle_segments, ring, rounded_polygon

DRAWN_SEGMENTS = 48  # a frustum's rings as drawn (its hull's: convex.circle_segments)
# The axes a prism's profile (u, v) and its extrusion lie along, per extrusion axis.
_PRISM_AXES = {Axis.X: (1, 2, 0), Axis.Y: (0, 2, 1), Axis.Z: (0, 1, 2)}


def _to_object(part: Part, pts: np.ndarray) -> np.ndarray:
    r = rpy_to_matrix(np.deg2rad(part.rpy_deg))
    return pts @ r.T + np.asarray(part.xyz_m, float)


def _prism_local(part: Part) -> tuple[np.ndarray, np.ndarray]:
    """A prism's profile ([N, 2], counter-clockwise in (u, v)) and its two rims ([2N, 3]: the
    -axis end's, then the +axis end's) in the part's frame."""
    profile = rounded_polygon(part.profile_m, part.corner_radius_m)
    u, v, w = _PRISM_AXES[part.axis]
    rims = np.zeros((2 * len(profile), 3))
    for k, end in enumerate((-0.5, 0.5)):
        rim = rims[k * len(profile) : (k + 1) * len(profile)]
        rim[:, u], rim[:, v], rim[:, w] = profile[:, 0], profile[:, 1], end * part.length_m
    return profile, rims


def local_points(part: Part, rim_points: int = 24) -> np.ndarray:
    """Points spanning a part's hull in its own frame ([N, 3]): box corners, a cylinder's two
    rim circles of ``rim_points`` each, a frustum's two rings, a prism's two (rounded) rims, a
    convex part's vertices."""
    if part.shape is Shape.BOX:
        h = np.asarray(part.size_m) / 2
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    if part.shape is Shape.CYLINDER:
        z = part.height_m / 2
        return np.concatenate(
            [ring(part.radius_m, -z, rim_points), ring(part.radius_m, z, rim_points)]
        )
    if part.shape is Shape.FRUSTUM:
        z, n = part.height_m / 2, frustum_segments(part)
        return np.concatenate([ring(part.radius_bottom_m, -z, n), ring(part.radius_top_m, z, n)])
    if part.shape is Shape.PRISM:
        return _prism_local(part)[1]
    return np.asarray(part.vertices_m, float)


def frustum_segments(part: Part) -> int:
    """The sides of a frustum's hull: as many as PhysX keeps of its rings (see
    :func:`services.world.convex.circle_segments`)."""
    return circle_segments(min(part.radius_bottom_m, part.radius_top_m))


def part_points(part: Part, rim_points: int = 24) -> np.ndarray:
    """Points on a part's hull in the object frame ([N, 3]; :func:`local_points` posed)."""
    return _to_object(part, local_points(part, rim_points))


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh: vertices [N, 3], counter-clockwise (outward) triangles [M, 3] and unit
    vertex normals [N, 3]."""

    vertices: np.ndarray
    triangles: np.ndarray
    normals: np.ndarray

    def posed(self, part: Part) -> Mesh:
        r = rpy_to_matrix(np.deg2rad(part.rpy_deg))
        return Mesh(_to_object(part, self.vertices), self.triangles, self.normals @ r.T)


def _cap(rim: np.ndarray, normal) -> tuple[np.ndarray, ...]:
    """A flat convex face: a fan of triangles over its rim's points (in order)."""
    n = len(rim)
    tris = np.c_[np.zeros(n - 2, int), np.arange(1, n - 1), np.arange(2, n)]
    return rim, tris, np.tile(normal, (n, 1))


def _side(bottom: np.ndarray, top: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, ...]:
    """The band between two rims of the same count, each quad two triangles; ``normals``
    [2n, 3] for the bottom's then the top's points."""
    n = len(bottom)
    i = np.arange(n)
    j = (i + 1) % n
    tris = np.r_[np.c_[i, j, n + j], np.c_[i, n + j, n + i]]
    return np.r_[bottom, top], tris, normals


def _join(pieces) -> Mesh:
    """One mesh of a convex solid's pieces, every triangle turned to face out (away from the
    vertices' mean, which lies inside a convex solid)."""
    verts, tris, norms, count = [], [], [], 0
    for v, t, n in pieces:
        verts.append(v)
        tris.append(np.asarray(t) + count)
        norms.append(n)
        count += len(v)
    v, t = np.concatenate(verts), np.concatenate(tris)
    n = np.concatenate(norms)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    inward = np.sum(np.cross(b - a, c - a) * ((a + b + c) / 3 - v.mean(axis=0)), axis=1) < 0
    t[inward] = t[inward][:, ::-1]
    return Mesh(v.astype(np.float32), t.astype(np.uint32), n.astype(np.float32))


def _prism_mesh(part: Part) -> Mesh:
    profile, rims = _prism_local(part)
    n = len(profile)
    u, v, w = _PRISM_AXES[part.axis]
    edge = np.roll(profile, -1, axis=0) - profile
    edge_n = np.c_[edge[:, 1], -edge[:, 0]]
    edge_n /= np.linalg.norm(edge_n, axis=1, keepdims=True)
    prev_n = np.roll(edge_n, 1, axis=0)
    # A point on a rounded corner's arc (its edges turning by one arc step or less) gets the
    # mean normal of its two edges (drawn smooth); a sharp corner splits into a flat face each.
    smooth = np.sum(edge_n * prev_n, axis=1) > np.cos(np.radians(20.0))
    pieces = []
    axis_n = np.zeros(3)
    axis_n[w] = 1.0
    pieces.append(_cap(rims[:n], -axis_n))
    pieces.append(_cap(rims[n:], axis_n))
    for k in range(n):
        a, b = k, (k + 1) % n
        na = (edge_n[k] + prev_n[a]) if smooth[a] else edge_n[k]
        nb = (edge_n[k] + edge_n[b]) if smooth[b] else edge_n[k]
        normals = np.zeros((4, 3))
        for row, nn in zip(range(4), (na, nb, na, nb), strict=True):
            normals[row, u], normals[row, v] = nn
        quad = np.array([rims[a], rims[b]]), np.array([rims[n + a], rims[n + b]])
        verts = np.r_[quad[0], quad[1]]
        tris = np.array([[0, 1, 3], [0, 3, 2]])
        pieces.append((verts, tris, normals))
    return _join(pieces)


def _frustum_mesh(part: Part) -> Mesh:
    z = part.height_m / 2
    rb, rt, m = part.radius_bottom_m, part.radius_top_m, DRAWN_SEGMENTS
    bottom, top = ring(rb, -z, m), ring(rt, z, m)
    a = 2 * np.pi * np.arange(m) / m
    slope = (rb - rt) / part.height_m  # the side's normal leans up this much per unit out
    side_n = np.c_[np.cos(a), np.sin(a), np.full(m, slope)]
    return _join(
        [
            _cap(bottom, [0, 0, -1.0]),
            _cap(top, [0, 0, 1.0]),
            _side(bottom, top, np.r_[side_n, side_n]),
        ]
    )


def _hull_mesh(points: np.ndarray) -> Mesh:
    """A convex hull drawn flat: each hull triangle its own three vertices and normal."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(points)
    verts, tris, norms = [], [], []
    centre = points.mean(axis=0)
    for k, (simplex, eq) in enumerate(zip(hull.simplices, hull.equations, strict=True)):
        tri = points[simplex]
        normal = eq[:3]
        if np.dot(np.cross(tri[1] - tri[0], tri[2] - tri[0]), normal) < 0:
            tri = tri[[0, 2, 1]]
        assert np.dot(normal, tri[0] - centre) > 0
        verts.append(tri)
        tris.append(np.arange(3) + 3 * k)
        norms.append(np.tile(normal, (3, 1)))
    return Mesh(
        np.concatenate(verts).astype(np.float32),
        np.array(tris, np.uint32),
        np.concatenate(norms).astype(np.float32),
    )


def part_mesh(part: Part) -> Mesh:
    """A prism's, a frustum's or a convex part's surface as triangles, in the object frame
    (flat faces flat, a frustum's side and a prism's rounded corners smooth). A frustum is
    drawn rounder than its hull (:data:`DRAWN_SEGMENTS` sides): its hull's flat sides lie at
    most r (1 - cos(pi / n)) inside the drawn one (0.3 mm for a 29 mm cup)."""
    return _part_mesh(msgspec.msgpack.encode(part))


@functools.lru_cache(maxsize=256)
def _part_mesh(encoded: bytes) -> Mesh:
    part = msgspec.msgpack.decode(encoded, type=Part)
    if part.shape is Shape.PRISM:
        mesh = _prism_mesh(part)
    elif part.shape is Shape.FRUSTUM:
        mesh = _frustum_mesh(part)
    elif part.shape is Shape.CONVEX:
        mesh = _hull_mesh(np.asarray(part.vertices_m, float))
    else:
        raise ValueError(f"a {part.shape.value} part is drawn as a primitive, not a mesh")
    return mesh.posed(part)


def hull_halfspaces(part: Part) -> tuple[np.ndarray, np.ndarray]:
    """A part's hull as outward unit normals [K, 3] and offsets [K] in the object frame: a
    point x is inside where normals @ x <= offsets."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(part_points(part))
    return hull.equations[:, :3], -hull.equations[:, 3]


def surface_samples(part: Part, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Points about ``spacing_m`` apart on a prism's, frustum's or convex part's surface, and
    their outward normals (the drawn mesh's, interpolated), in the object frame."""
    mesh = part_mesh(part)
    v, t, n = mesh.vertices.astype(float), mesh.triangles, mesh.normals.astype(float)
    points, normals = [], []
    for a, b, c in t:
        pa, pb, pc = v[a], v[b], v[c]
        area = 0.5 * np.linalg.norm(np.cross(pb - pa, pc - pa))
        k = max(1, int(np.ceil(np.sqrt(2 * area) / spacing_m)))
        i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
        keep = i + j < k
        # Barycentric centres of the k^2 sub-triangles' lower half: one sample per cell.
        u, w = (i[keep] + 1 / 3) / k, (j[keep] + 1 / 3) / k
        s = 1 - u - w
        points.append(s[:, None] * pa + u[:, None] * pb + w[:, None] * pc)
        nn = s[:, None] * n[a] + u[:, None] * n[b] + w[:, None] * n[c]
        normals.append(nn / np.linalg.norm(nn, axis=1, keepdims=True))
    return np.concatenate(points), np.concatenate(normals)
