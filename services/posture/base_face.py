"""Base-face estimation (tidy-up paper, III.D): which side of the object goes on the floor.

The paper slices the object's 3D shape from the top and from the bottom along z; for each slice
it takes the z range as the flatness and the XY spread as the area coverage; the flatter and
wider side is the base face, and the hand turns it to face the floor. :func:`base_face_along_z`
is that rule. Two readings are made explicit here:

- *Flatness.* A slice of fixed thickness always spans its full thickness in z wherever the
  object has walls, so its max - min z cannot tell a flat bottom from a cap. We take the mean
  depth of the slice's points below the end plane: ~0 when the slice is mostly one flat face,
  about half the thickness when the points spread through it (walls, a dome, a cap's sides).
- *Flatter and wider.* One score ranks the faces, ``spread * (1 - flatness / thickness)``: the
  spread (convex-hull area of the slice seen along the axis), halved for a slice whose points
  spread evenly through it (no flat face at all).

Generalisation to a lying or held object, whose base is not at the top or bottom along z
(:func:`estimate_base_face`): the candidates are the six faces of the cloud's oriented box —
both ends of each axis of the box its surface fits best (:func:`principal_frame`; PCA alone
leans to the diagonals of a partial view) — each sliced and scored as above. The rule:

1. When the object type's default height is known (the catalog's default posture), the base
   lies at an end of the principal axis whose extent is closest to that height (in log ratio);
   the better-scoring of its two ends is the base. A cracker box's base is its small end, not
   its largest face: the paper's default posture is "standing upright", not the most stable.
2. Without a known height, the best-scoring of all six faces is the base (the widest flat face).

The paper's rule is rule 1 with the principal axis fixed to z. Either way the output includes
the rotation that turns the chosen face's outward normal to -z (the floor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.spatial import ConvexHull, QhullError

from services.posture.shape import hull_area_m2

DOWN = np.array([0.0, 0.0, -1.0])


@dataclass(kw_only=True, frozen=True)
class BaseFaceConfig:
    slice_fraction: float = 0.1  # slice thickness as a share of the extent along the axis
    min_slice_points: int = 5  # a slice with fewer points scores 0
    frame_sample_points: int = 600  # points the oriented box is searched on
    frame_candidates: int = 8  # hull faces (and hull edges per face) tried as box axes

    def __post_init__(self) -> None:
        if not (0 < self.slice_fraction < 0.5):
            raise ValueError("slice_fraction must be in (0, 0.5)")
        if self.min_slice_points < 3:
            raise ValueError("min_slice_points must be >= 3")
        if self.frame_sample_points < 10 or self.frame_candidates < 1:
            raise ValueError("need frame_sample_points >= 10 and frame_candidates >= 1")


@dataclass(kw_only=True, frozen=True)
class FaceScore:
    normal: np.ndarray  # outward unit normal of the face, in the cloud's frame
    flatness_m: float  # mean depth of the slice's points below the end plane (0 = flat)
    spread_m2: float  # convex-hull area of the slice seen along the normal
    thickness_m: float  # of the slice
    n_points: int

    @property
    def score(self) -> float:
        if self.thickness_m <= 0:
            return 0.0
        return self.spread_m2 * (1.0 - min(self.flatness_m / self.thickness_m, 1.0))


@dataclass(kw_only=True, frozen=True)
class BaseFace:
    face: FaceScore
    candidates: tuple[FaceScore, ...] = field(repr=False)
    rotation: np.ndarray  # 3x3: applied to the cloud, turns face.normal to -z


def _plane_axes(axis: np.ndarray) -> np.ndarray:
    """Two unit vectors [3, 2] spanning the plane perpendicular to ``axis``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(axis, u)], axis=1)


def slice_face(points: np.ndarray, normal: np.ndarray, config: BaseFaceConfig) -> FaceScore:
    """Slice the cloud at its end along ``normal`` and score that end as a base."""
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    along = points @ normal
    top = float(along.max())
    thickness = config.slice_fraction * float(top - along.min())
    in_slice = along >= top - thickness
    n = int(in_slice.sum())
    if n < config.min_slice_points or thickness <= 0:
        return FaceScore(
            normal=normal, flatness_m=thickness, spread_m2=0.0, thickness_m=thickness, n_points=n
        )
    depth = top - along[in_slice]
    spread = hull_area_m2(points[in_slice] @ _plane_axes(normal))
    return FaceScore(
        normal=normal,
        flatness_m=float(depth.mean()),
        spread_m2=spread,
        thickness_m=thickness,
        n_points=n,
    )


def rotation_to_floor(normal: np.ndarray) -> np.ndarray:
    """The smallest rotation that turns ``normal`` to -z (a half turn about x when it is +z)."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    v = np.cross(n, DOWN)
    s, c = float(np.linalg.norm(v)), float(n @ DOWN)
    if s < 1e-9:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k * ((1 - c) / (s * s))


def _best(candidates: list[FaceScore]) -> BaseFace:
    face = max(candidates, key=lambda f: f.score)
    return BaseFace(
        face=face, candidates=tuple(candidates), rotation=rotation_to_floor(face.normal)
    )


def base_face_along_z(points: np.ndarray, config: BaseFaceConfig | None = None) -> BaseFace:
    """The paper's rule: the top or the bottom slice along z, whichever is flatter and wider."""
    config = config or BaseFaceConfig()
    z = np.array([0.0, 0.0, 1.0])
    return _best([slice_face(points, z, config), slice_face(points, -z, config)])


def principal_frame(points: np.ndarray, config: BaseFaceConfig | None = None) -> np.ndarray:
    """Columns = the axes of the oriented box that the cloud's surface fits best.

    Candidate axes: the PCA axes and the normals of the largest faces of the convex hull; for
    each, the in-plane directions of the edges of the hull seen along it. The box kept is the
    one whose faces the points lie closest to (mean distance to the nearest face). Fitting the
    surface rather than minimising volume matters for partial views: two visible faces of a
    box form an L whose smallest enclosing rectangle may as well be aligned with its diagonal.
    """
    config = config or BaseFaceConfig()
    sample = points[:: max(1, len(points) // config.frame_sample_points)]
    centred = sample - sample.mean(axis=0)
    best_fit, best_axes = math.inf, np.eye(3)
    for n in _candidate_normals(centred, config.frame_candidates):
        plane = _plane_axes(n)
        flat = centred @ plane
        for angle in _edge_angles(flat, config.frame_candidates):
            c, s = math.cos(angle), math.sin(angle)
            u, v = plane @ [c, s], plane @ [-s, c]
            axes = np.stack([u, v, np.cross(u, v)], axis=1)
            fit = _face_distance_m(centred @ axes)
            if fit < best_fit:
                best_fit, best_axes = fit, axes
    return best_axes


def _candidate_normals(centred: np.ndarray, count: int) -> list[np.ndarray]:
    _, vecs = np.linalg.eigh(np.cov(centred.T))
    normals = [vecs[:, k] for k in range(3)]
    try:
        hull = ConvexHull(centred)
    except QhullError:  # a flat or degenerate cloud: PCA only
        return normals
    facets = hull.equations[:, :3]
    tri = centred[hull.simplices]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    # Merge facets within ~3 degrees (n and -n give the same box); largest total area first.
    canonical = facets * np.where(facets @ [0.577, 0.578, 0.579] < 0, -1.0, 1.0)[:, None]
    _, first, label = np.unique(
        np.round(canonical / 0.05), axis=0, return_index=True, return_inverse=True
    )
    total = np.bincount(label.ravel(), weights=area)
    return normals + [canonical[first[k]] for k in np.argsort(-total)[:count]]


def _edge_angles(flat: np.ndarray, count: int) -> list[float]:
    """Directions (rad) of the longest edges of the 2D hull, and of the smallest rectangle."""
    pts = np.ascontiguousarray(flat, dtype=np.float32)
    (_, _), (_, _), deg = cv2.minAreaRect(pts)
    hull = cv2.convexHull(pts)[:, 0, :].astype(float)
    edges = np.roll(hull, -1, axis=0) - hull
    longest = np.argsort(-np.hypot(edges[:, 0], edges[:, 1]))[:count]
    return [math.radians(deg)] + [math.atan2(e[1], e[0]) for e in edges[longest]]


def _face_distance_m(local: np.ndarray) -> float:
    """Mean distance of points (box frame) to the nearest face of their bounding box."""
    lo, hi = local.min(axis=0), local.max(axis=0)
    return float(np.minimum(local - lo, hi - local).min(axis=1).mean())


def extents_m(points: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Extent of the cloud along each column of ``axes``."""
    proj = points @ axes
    return proj.max(axis=0) - proj.min(axis=0)


def estimate_base_face(
    points: np.ndarray,
    config: BaseFaceConfig | None = None,
    default_height_m: float | None = None,
) -> BaseFace:
    """The base face among the six faces of the cloud's oriented box (see the module rule)."""
    config = config or BaseFaceConfig()
    if len(points) < 3 * config.min_slice_points:
        raise ValueError(f"{len(points)} points are too few to find a base face")
    axes = principal_frame(points, config)
    if default_height_m is not None:
        if not default_height_m > 0:
            raise ValueError(f"default_height_m must be positive, got {default_height_m}")
        ext = extents_m(points, axes)
        k = int(np.argmin(np.abs(np.log(np.maximum(ext, 1e-6) / default_height_m))))
        chosen = [axes[:, k]]
    else:
        chosen = [axes[:, k] for k in range(3)]
    return _best([slice_face(points, s * a, config) for a in chosen for s in (1.0, -1.0)])
