"""The faces of a catalog object's outer surface, and where a printed marker sits on one (numpy
and scipy only).

A face is flat (a box's side, a cup's lid, a rice-ball pack's triangle or slanted side: a
plane of a part's convex hull) or the curved side of a cylinder or frustum, where a marker
lies on the tangent plane facing the asked direction, at the side's mid-height. A marker goes
on the face whose outward normal is nearest the direction it is asked for (the outermost of
equals: a lunch box's lid top, not its rim's); it must fit there, quiet zone and all.

The marker's frame is OpenCV's ArUco frame: x to the right and y up as the marker reads from
outside, z the face's outward normal. "Up" is the object's +z laid onto the face (on a top or
bottom face, the object's +y or -y, so that a top-face marker reads with +x to its right).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import msgspec
import numpy as np

from services.common.geometry import rpy_to_matrix
from services.world.catalog import QUIET_ZONE, MarkerSpec, ObjectModel, Part, Shape
from services.world.geometry import part_points

MAX_OFF_DEG = 20.0  # the furthest a face's normal may be from the direction a marker asks for
# A flat marker laid on a curved side stands off it at its edges: at most this far.
CURVED_GAP_M = 0.001


@dataclass(frozen=True, kw_only=True)
class Face:
    """A face of an object, in its frame: its outward unit normal, the point a marker centres
    on, and its outline (flat faces: corners in order) or, for a curved side, its slant height
    and smallest radius."""

    normal: np.ndarray
    center: np.ndarray
    corners: np.ndarray | None = None
    slant_m: float = 0.0
    radius_m: float = 0.0


def _polygon_centroid(corners: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The area centroid of a flat convex polygon (corners in order)."""
    a, b, c = corners[0], corners[1:-1], corners[2:]
    areas = 0.5 * np.cross(b - a, c - a) @ normal
    return (areas[:, None] * (a + b + c) / 3).sum(axis=0) / areas.sum()


def _flat_faces(part: Part) -> tuple[Face, ...]:
    """The planes of a part's hull (a cylinder's or frustum's two caps only: its side is
    curved), each with its corners counter-clockwise about its normal."""
    return _flat_faces_of(msgspec.msgpack.encode(part))


@functools.lru_cache(maxsize=256)
def _flat_faces_of(encoded: bytes) -> tuple[Face, ...]:
    from scipy.spatial import ConvexHull

    part = msgspec.msgpack.decode(encoded, type=Part)
    pts = part_points(part)
    hull = ConvexHull(pts)
    planes, which = np.unique(np.round(hull.equations, 6), axis=0, return_inverse=True)
    axis = rpy_to_matrix(np.deg2rad(part.rpy_deg))[:, 2]
    faces = []
    for k in range(len(planes)):
        normal = hull.equations[which.ravel() == k, :3].mean(axis=0)
        normal /= np.linalg.norm(normal)
        if part.shape in (Shape.CYLINDER, Shape.FRUSTUM) and abs(np.dot(normal, axis)) < 0.999:
            continue
        corners = pts[np.unique(hull.simplices[which.ravel() == k])]
        mid = corners.mean(axis=0)
        u = corners[0] - mid
        u /= np.linalg.norm(u)
        v = np.cross(normal, u)
        corners = corners[np.argsort(np.arctan2((corners - mid) @ v, (corners - mid) @ u))]
        faces.append(
            Face(normal=normal, center=_polygon_centroid(corners, normal), corners=corners)
        )
    return faces


def _curved_side(part: Part, direction: np.ndarray) -> Face | None:
    """A cylinder's or frustum's side where its normal comes nearest ``direction``."""
    if part.shape not in (Shape.CYLINDER, Shape.FRUSTUM):
        return None
    rot = rpy_to_matrix(np.deg2rad(part.rpy_deg))
    d = rot.T @ direction
    if math.hypot(d[0], d[1]) < 1e-9:
        return None
    rb, rt = (
        (part.radius_m, part.radius_m)
        if part.shape is Shape.CYLINDER
        else (part.radius_bottom_m, part.radius_top_m)
    )
    phi = math.atan2(d[1], d[0])
    lean = math.atan2(rb - rt, part.height_m)  # the side's normal tilts up by this (a cup)
    normal = np.array(
        [math.cos(phi) * math.cos(lean), math.sin(phi) * math.cos(lean), math.sin(lean)]
    )
    r_mid = (rb + rt) / 2
    center = np.array([r_mid * math.cos(phi), r_mid * math.sin(phi), 0.0])
    return Face(
        normal=rot @ normal,
        center=rot @ center + np.asarray(part.xyz_m, float),
        slant_m=math.hypot(part.height_m, rb - rt),
        radius_m=min(rb, rt),
    )


def faces_toward(model: ObjectModel, direction) -> list[tuple[Face, float]]:
    """The faces of ``model`` with how far (deg) each one's outward normal is from
    ``direction``, nearest first (of faces as near, the outermost along it first)."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    faces = [f for part in model.parts for f in _flat_faces(part)]
    faces += [f for part in model.parts if (f := _curved_side(part, d)) is not None]
    ranked = sorted(
        faces, key=lambda f: (-round(float(np.dot(f.normal, d)), 6), -float(np.dot(f.center, d)))
    )
    return [(f, math.degrees(math.acos(min(1.0, float(np.dot(f.normal, d)))))) for f in ranked]


def _axes_on(face: Face) -> tuple[np.ndarray, np.ndarray]:
    """(right, up) of a marker on ``face``: up is the object's +z laid onto the face (on a
    top or bottom face, +y or -y), right = up x normal."""
    n = face.normal
    ref = (
        np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([0.0, math.copysign(1, n[2]), 0])
    )
    up = ref - np.dot(ref, n) * n
    up /= np.linalg.norm(up)
    return np.cross(up, n), up


def _fits(face: Face, center: np.ndarray, right, up, half: float) -> bool:
    """Whether a square of half-side ``half`` centred at ``center`` lies on ``face``."""
    if face.corners is None:
        gap = half * half / (2 * face.radius_m)  # a flat print's edge off a curved side
        return 2 * half <= face.slant_m and gap <= CURVED_GAP_M
    corners = face.corners
    edges = np.roll(corners, -1, axis=0) - corners
    for dr, du in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        p = center + half * (dr * right + du * up)
        inside = np.einsum(
            "ij,ij->i", np.cross(edges, p - corners), np.tile(face.normal, (len(edges), 1))
        )
        if np.any(inside < -1e-7):
            return False
    return True


def marker_frame(model: ObjectModel, marker: MarkerSpec, proud_m: float) -> np.ndarray:
    """The marker's frame in the object's frame (4 x 4), ``proud_m`` out of the face it is
    printed on: the nearest in direction (within :data:`MAX_OFF_DEG`) that it fits on, quiet
    zone included, centred there. ValueError when there is none."""
    encode = msgspec.msgpack.encode
    return _marker_frame(encode(model.parts), encode(marker), float(proud_m)).copy()


@functools.lru_cache(maxsize=512)
def _marker_frame(parts: bytes, encoded: bytes, proud_m: float) -> np.ndarray:
    model = ObjectModel(mass_kg=1.0, parts=msgspec.msgpack.decode(parts, type=list[Part]))
    marker = msgspec.msgpack.decode(encoded, type=MarkerSpec)
    half = marker.side_m * (1 + 2 * QUIET_ZONE) / 2
    ranked = faces_toward(model, marker.direction)
    for face, off_deg in ranked:
        if off_deg > MAX_OFF_DEG:
            break
        right, up = _axes_on(face)
        if _fits(face, face.center, right, up, half):
            pose = np.eye(4)
            pose[:3, 0], pose[:3, 1], pose[:3, 2] = right, up, face.normal
            pose[:3, 3] = face.center + proud_m * face.normal
            return pose
    nearest, off_deg = ranked[0]
    raise ValueError(
        f"marker on {marker.label}: no face within {MAX_OFF_DEG:.0f} deg of that direction "
        f"takes a {2 * half * 1000:.1f} mm print (quiet zone included); the nearest looks "
        f"{off_deg:.0f} deg off it (normal {np.round(nearest.normal, 2).tolist()})"
    )
