"""Geometry of catalog parts (numpy only): the points that span a part's convex hull."""

from __future__ import annotations

import numpy as np

from services.common.geometry import rpy_to_matrix
from services.world.spec import Part, Shape


def part_points(part: Part, rim_points: int = 24) -> np.ndarray:
    """Points on a part's hull in the object frame (box corners, cylinder rim circles of
    ``rim_points`` each), [N, 3]."""
    if part.shape is Shape.BOX:
        h = np.asarray(part.size_m) / 2
        pts = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    else:
        a = np.linspace(0, 2 * np.pi, rim_points, endpoint=False)
        ring = np.stack([np.cos(a), np.sin(a)], 1) * part.radius_m
        z = np.full(rim_points, part.height_m / 2)
        pts = np.concatenate([np.c_[ring, -z], np.c_[ring, z]])
    r = rpy_to_matrix(np.deg2rad(part.rpy_deg))
    return pts @ r.T + np.asarray(part.xyz_m)
