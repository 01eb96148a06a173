"""RGB-D frames to world points, and the plane they mostly lie on.

A frame is anything with ``rgb`` (uint8 [H, W, 3]), ``depth_m`` (float32 [H, W], 0 = no return),
``intrinsics`` (3x3 pinhole K) and ``camera_to_world`` (4x4, OpenCV camera frame: x right,
y down, z forward) — the camera driver's ``RGBD`` and the bus's decoded frame both are. Only
these arrays are read: nothing here knows about the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from services.perception.config import PlaneFitConfig

WORLD_UP = np.array([0.0, 0.0, 1.0])  # the world frame's z axis points up


class RGBDLike(Protocol):
    rgb: np.ndarray
    depth_m: np.ndarray
    intrinsics: np.ndarray
    camera_to_world: np.ndarray


@dataclass(kw_only=True, frozen=True)
class Plane:
    """The plane ``normal . p + offset_m = 0``; ``normal`` is a unit vector pointing up."""

    normal: np.ndarray
    offset_m: float

    def height_m(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of each point above the plane (along ``normal``)."""
        return points @ self.normal + self.offset_m

    def shifted(self, by_m: float) -> Plane:
        """The parallel plane ``by_m`` higher."""
        return Plane(normal=self.normal, offset_m=self.offset_m - by_m)

    def basis(self) -> np.ndarray:
        """3x3 rotation whose columns are two in-plane axes and the normal (right-handed)."""
        helper = (
            np.array([1.0, 0.0, 0.0]) if abs(self.normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        )
        u = helper - helper.dot(self.normal) * self.normal
        u /= np.linalg.norm(u)
        return np.stack([u, np.cross(self.normal, u), self.normal], axis=1)


def backproject(depth_m: np.ndarray, intrinsics: np.ndarray) -> np.ndarray:
    """Camera-frame points [H, W, 3] (OpenCV axes) of every pixel; zero depth gives the origin."""
    h, w = depth_m.shape
    cols, rows = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    z = depth_m.astype(np.float64)
    x = (cols - intrinsics[0, 2]) * z / intrinsics[0, 0]
    y = (rows - intrinsics[1, 2]) * z / intrinsics[1, 1]
    return np.stack([x, y, z], axis=-1)


def world_points(frame: RGBDLike) -> tuple[np.ndarray, np.ndarray]:
    """World points [H, W, 3] of a frame and the mask [H, W] of pixels with a depth return."""
    cam = backproject(frame.depth_m, frame.intrinsics)
    t = frame.camera_to_world
    return cam @ t[:3, :3].T + t[:3, 3], frame.depth_m > 0


def project(points_world: np.ndarray, frame: RGBDLike) -> np.ndarray:
    """Pixel coordinates (u = column, v = row) [N, 2] of world points seen by the frame's camera."""
    world_to_cam = np.linalg.inv(frame.camera_to_world)
    cam = points_world @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
    uvw = cam @ frame.intrinsics.T
    return uvw[:, :2] / uvw[:, 2:3]


def camera_forward(frame: RGBDLike) -> np.ndarray:
    """The optical axis (camera +z) in the world."""
    return frame.camera_to_world[:3, 2].copy()


def _plane_through(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals [K, 3] and offsets [K] of planes through point triples p [K, 3, 3].
    A degenerate triple (repeated or collinear points) gets an infinite offset: no inliers."""
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-12
    n[ok] /= norm[ok, None]
    offsets = -np.einsum("kj,kj->k", n, p[:, 0])
    offsets[~ok] = np.inf
    return n, offsets


def fit_plane(points: np.ndarray, config: PlaneFitConfig, up: np.ndarray) -> Plane:
    """The plane most points lie on: RANSAC over point triples, then a least-squares refit.

    ``up`` orients the normal (the result's normal has a positive dot product with it).
    """
    if len(points) < 3:
        raise ValueError(f"a plane needs at least 3 points, got {len(points)}")
    rng = np.random.default_rng(config.seed)
    pool = points[
        rng.choice(len(points), size=min(len(points), config.score_points), replace=False)
    ]
    triples = pool[rng.integers(len(pool), size=(config.iterations, 3))]
    normals, offsets = _plane_through(triples)
    residual = np.abs(pool @ normals.T + offsets)
    counts = (residual < config.inlier_tolerance_m).sum(axis=0)
    best = int(np.argmax(counts))
    inliers = points[np.abs(points @ normals[best] + offsets[best]) < config.inlier_tolerance_m]
    plane = _least_squares_plane(inliers, up)
    # The tolerance band also catches the bottom of whatever stands on the plane (walls,
    # objects); refit on the points within 3 robust sigmas of the first fit.
    residual = np.abs(plane.height_m(inliers))
    sigma = 1.4826 * float(np.median(residual))
    core = inliers[residual <= 3.0 * sigma] if sigma > 0 else inliers
    return _least_squares_plane(core, up) if len(core) >= 3 else plane


def _least_squares_plane(points: np.ndarray, up: np.ndarray) -> Plane:
    centroid = points.mean(axis=0)
    normal = np.linalg.svd(points - centroid, full_matrices=False)[2][-1]
    if normal @ up < 0:
        normal = -normal
    return Plane(normal=normal, offset_m=float(-normal @ centroid))
