"""The tray frame (mm from the top-left inner corner) to the world (m), through the tray's
corners."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(kw_only=True, frozen=True)
class WorldPose:
    """A planar pose in the world: the reference point and the heading of the mask's +x axis."""

    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float


@dataclass(kw_only=True, frozen=True)
class TrayTransform:
    """Tray frame (mm) to world (m): ``world_xy = matrix @ tray_xy + offset_m``.

    ``matrix`` is a uniform scale times a rotation or a reflection (a top view seen from above
    is often mirrored against a z-up world), fitted by least squares to the four corners.
    """

    matrix: np.ndarray
    offset_m: np.ndarray
    z_m: float
    rms_residual_m: float


def fit_tray_transform(
    corners_world_m: np.ndarray, *, width_mm: float, depth_mm: float
) -> TrayTransform:
    """Least-squares similarity from the tray's corners (TL, TR, BL, BR; world xy or xyz, m).

    TL is the tray frame's origin, TL->TR its x axis (width), TL->BL its y axis (depth).
    """
    corners = np.asarray(corners_world_m, float)
    if corners.shape not in ((4, 2), (4, 3)) or not np.isfinite(corners).all():
        raise ValueError(
            f"corners_world_m must be 4 finite points (TL, TR, BL, BR), got shape {corners.shape}"
        )
    if not (width_mm > 0 and depth_mm > 0):
        raise ValueError(f"tray size must be > 0 mm, got {width_mm} x {depth_mm}")
    tray = np.array([[0.0, 0.0], [width_mm, 0.0], [0.0, depth_mm], [width_mm, depth_mm]])
    world = corners[:, :2]
    t_mean, w_mean = tray.mean(axis=0), world.mean(axis=0)
    t_c, w_c = tray - t_mean, world - w_mean
    u, s, vt = np.linalg.svd(t_c.T @ w_c)
    orthogonal = vt.T @ u.T  # best rotation or reflection, whichever the corners say
    scale = s.sum() / (t_c**2).sum()
    if scale <= 1e-12:
        raise ValueError("tray corners are degenerate (all at one point)")
    matrix = scale * orthogonal
    offset = w_mean - matrix @ t_mean
    residual = world - (tray @ matrix.T + offset)
    return TrayTransform(
        matrix=matrix,
        offset_m=offset,
        z_m=float(corners[:, 2].mean()) if corners.shape[1] == 3 else 0.0,
        rms_residual_m=float(np.sqrt((residual**2).sum(axis=1).mean())),
    )


def tray_to_world(transform: TrayTransform, x_mm: float, y_mm: float, yaw_rad: float) -> WorldPose:
    """A tray-frame placement as a world pose (yaw = world heading of the mask's +x axis)."""
    x_m, y_m = transform.matrix @ (x_mm, y_mm) + transform.offset_m
    heading = transform.matrix @ (math.cos(yaw_rad), math.sin(yaw_rad))
    return WorldPose(
        x_m=float(x_m),
        y_m=float(y_m),
        z_m=transform.z_m,
        yaw_rad=math.atan2(heading[1], heading[0]),
    )


def world_to_tray(transform: TrayTransform, pose: WorldPose) -> tuple[float, float, float]:
    """The inverse of ``tray_to_world``: (x_mm, y_mm, yaw_rad) in the tray frame."""
    inverse = np.linalg.inv(transform.matrix)
    x_mm, y_mm = inverse @ (np.array([pose.x_m, pose.y_m]) - transform.offset_m)
    heading = inverse @ (math.cos(pose.yaw_rad), math.sin(pose.yaw_rad))
    return float(x_mm), float(y_mm), math.atan2(heading[1], heading[0])
