"""Convex outlines of catalog parts (numpy only): a polygon profile checked convex and rounded
at its corners, a frustum's rings, a point set checked to span a volume.

The catalog's schema (:mod:`services.world.spec`) checks its parts with these, and
:mod:`services.world.geometry` builds their hull points and meshes from them. Errors are
``ValueError`` with a sentence that says what is wrong and with which number.
"""

from __future__ import annotations

import functools
import math

import numpy as np

_EPS = 1e-9
ARC_STEP_RAD = math.radians(15.0)  # a rounded corner's arc: a point every 15 deg of turn, or
# fewer: PhysX's convex cooking drops a hull point that lies within about 0.7 mm of the plane of
# its neighbours (a 12 mm arc in 15 deg steps lost half its points, and its flat bottom a
# corner: the pack rested 0.3-0.6 deg off flat), so every point stands this far off it.
HULL_DETAIL_M = 0.001


def arc_steps(radius_m: float, sweep_rad: float, step_rad: float = ARC_STEP_RAD) -> int:
    """How many chords an arc of ``sweep_rad`` gets: steps of at least ``step_rad``, each arc
    point at least :data:`HULL_DETAIL_M` off the chord between its neighbours."""
    if radius_m > HULL_DETAIL_M:
        step_rad = max(step_rad, math.acos(1 - HULL_DETAIL_M / radius_m))
    else:
        step_rad = math.pi
    return max(1, math.floor(sweep_rad / step_rad + 1e-9))


def circle_segments(radius_m: float, most: int = 32) -> int:
    """The sides of a polygon standing for a circle of ``radius_m`` in a convex hull (8 to
    ``most``), each corner at least :data:`HULL_DETAIL_M` off the chord of its neighbours."""
    return min(most, max(8, arc_steps(radius_m, 2 * math.pi, 2 * math.pi / most)))


def convex_polygon(points) -> np.ndarray:
    """The points of a convex polygon, counter-clockwise ([N, 2]); ValueError unless they are
    three or more corners of one (no repeated, collinear or inward-turning corner)."""
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
        raise ValueError("a profile needs three or more [u, v] points")
    if not np.all(np.isfinite(p)):
        raise ValueError("profile points must be finite numbers")
    edges = np.roll(p, -1, axis=0) - p
    if np.any(np.hypot(edges[:, 0], edges[:, 1]) < 1e-6):
        raise ValueError("the profile repeats a point (an edge shorter than 1 um)")
    turn = edges[:, 0] * np.roll(edges[:, 1], -1) - edges[:, 1] * np.roll(edges[:, 0], -1)
    scale = np.hypot(edges[:, 0], edges[:, 1]) * np.roll(np.hypot(edges[:, 0], edges[:, 1]), -1)
    sin_turn = turn / scale
    if np.all(sin_turn < 0):
        return convex_polygon(p[::-1].copy())  # clockwise: the same polygon the other way
    corner = int(np.argmin(sin_turn)) + 1
    if not np.all(sin_turn > 1e-6):
        raise ValueError(
            f"the profile is not convex at point {corner % len(p)} {p[corner % len(p)].tolist()} "
            "(each corner must turn the same way; a concave shape is two parts)"
        )
    headings = np.arctan2(edges[:, 1], edges[:, 0])
    total = float(np.sum(np.mod(np.roll(headings, -1) - headings, 2 * math.pi)))
    if total > 2 * math.pi + 1e-6:
        raise ValueError("the profile winds round more than once (its edges cross)")
    return p


def polygon_area(p: np.ndarray) -> float:
    """The area of a simple polygon ([N, 2], either way round)."""
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def rounded_polygon(points, radius_m: float, step_rad: float = ARC_STEP_RAD) -> np.ndarray:
    """A convex polygon with every corner replaced by an arc of ``radius_m`` tangent to both of
    its edges (counter-clockwise, [M, 2]); the polygon itself for a radius of 0. ValueError
    when the arcs of an edge's two corners need more than the edge's length."""
    key = tuple(map(tuple, np.asarray(points, float).tolist()))
    return _rounded(key, float(radius_m), float(step_rad)).copy()


@functools.lru_cache(maxsize=256)
def _rounded(points: tuple, radius_m: float, step_rad: float) -> np.ndarray:
    p = convex_polygon(points)
    if not (radius_m >= 0 and math.isfinite(radius_m)):
        raise ValueError(f"corner_radius_m must be >= 0, got {radius_m}")
    if radius_m == 0:
        return p
    n = len(p)
    prev, nxt = np.roll(p, 1, axis=0) - p, np.roll(p, -1, axis=0) - p
    e1 = prev / np.linalg.norm(prev, axis=1, keepdims=True)
    e2 = nxt / np.linalg.norm(nxt, axis=1, keepdims=True)
    half = 0.5 * np.arccos(np.clip(np.sum(e1 * e2, axis=1), -1.0, 1.0))  # half the inner angle
    tangent = radius_m / np.tan(half)  # from the corner to where its arc meets each edge
    lengths = np.linalg.norm(nxt, axis=1)
    need = tangent + np.roll(tangent, -1)
    worst = int(np.argmax(need - lengths))
    if need[worst] > lengths[worst] + _EPS:
        raise ValueError(
            f"corner_radius_m {radius_m} is too large for the profile: the edge from point "
            f"{worst} to {(worst + 1) % n} is {lengths[worst]:.4f} m long and its two rounded "
            f"corners take {need[worst]:.4f} m of it"
        )
    out = []
    for i in range(n):
        bisector = e1[i] + e2[i]
        center = p[i] + bisector / np.linalg.norm(bisector) * radius_m / np.sin(half[i])
        t1 = p[i] + e1[i] * tangent[i]
        sweep = math.pi - 2 * half[i]  # the corner's turn
        a1 = math.atan2(t1[1] - center[1], t1[0] - center[0])
        k = arc_steps(radius_m, sweep, step_rad)
        a = a1 + sweep * np.arange(k + 1) / k
        out.append(center + radius_m * np.c_[np.cos(a), np.sin(a)])
    pts = np.concatenate(out)
    # Two arcs meeting on an edge (their tangents at one point) leave a repeated point.
    keep = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1) > 1e-7
    return pts[keep]


def ring(radius_m: float, z_m: float, segments: int) -> np.ndarray:
    """``segments`` points on a horizontal circle ([segments, 3]), the first on +x."""
    a = 2 * math.pi * np.arange(segments) / segments
    return np.c_[radius_m * np.cos(a), radius_m * np.sin(a), np.full(segments, z_m)]


def solid_points(points) -> np.ndarray:
    """Points ([N, 3]) whose convex hull has a volume; ValueError if they lie in a plane, on a
    line, or are fewer than four."""
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 4:
        raise ValueError("a convex part needs four or more [x, y, z] vertices")
    if not np.all(np.isfinite(p)):
        raise ValueError("vertices must be finite numbers")
    centred = p - p.mean(axis=0)
    spread = np.linalg.svd(centred, compute_uv=False)
    if spread[2] < 1e-4 * max(spread[0], _EPS):
        raise ValueError("the vertices lie in one plane (or on a line): they enclose no volume")
    return p
