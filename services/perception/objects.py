"""Objects in the search area from one RGB-D frame: per-object points, image masks and boxes.

The frame is back-projected to world points; the support plane (the floor, or a table top —
whatever plane most pixels see) is fitted by RANSAC; what stands above it is an object.
Instances come from an :class:`InstanceSegmenter`: the default, :class:`GeometricSegmenter`,
clusters the points above the plane with scikit-learn's DBSCAN (touching objects of different
colours split by their pixels' chroma) and works offline. A learned
segmenter (SAM / NanoSAM, YOLACT) plugs in by returning one image mask per instance; its masks
are still cut to the pixels above the support plane, so a mask that spills onto the floor
does not widen the object.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import cv2
import numpy as np
from sklearn.cluster import DBSCAN

from services.perception.config import DetectionConfig
from services.perception.pointcloud import WORLD_UP, Plane, RGBDLike, fit_plane, world_points


class InstanceSegmenter(Protocol):
    def segment(self, frame: RGBDLike) -> list[np.ndarray]:
        """One bool [H, W] image mask per object instance in the frame."""
        ...


@dataclass(kw_only=True)
class DetectedObject:
    image_mask: np.ndarray  # bool [H, W]: the object's pixels above the support plane
    box_px: tuple[int, int, int, int]  # column_min, row_min, column_max, row_max (inclusive)
    points_world: np.ndarray  # [N, 3]
    height_m: float  # highest point above the support plane

    @property
    def centroid_m(self) -> np.ndarray:
        return self.points_world.mean(axis=0)


@dataclass(kw_only=True)
class Detections:
    objects: list[DetectedObject]
    support: Plane


def support_plane(points: np.ndarray, valid: np.ndarray, config: DetectionConfig) -> Plane:
    return fit_plane(points[valid], config.plane, up=WORLD_UP)


def cluster_masks(
    points: np.ndarray,
    valid: np.ndarray,
    plane: Plane,
    config: DetectionConfig,
    rgb: np.ndarray | None = None,
) -> list[np.ndarray]:
    """Image masks of the DBSCAN clusters of the points above ``plane``, left to right; with
    ``rgb``, a cluster of two clearly different colours is split (:func:`colour_split`)."""
    above = valid & (plane.height_m(points) > config.min_height_m)
    rows, cols = np.nonzero(above)
    if len(rows) < config.min_object_points:
        return []
    above_points = points[rows, cols]
    labels = voxel_dbscan(above_points, config)
    chroma = None if rgb is None else _chroma(rgb)[rows, cols]
    masks = []
    for label in np.unique(labels[labels >= 0]):
        sel = np.flatnonzero(labels == label)
        parts = [sel] if chroma is None else colour_split(sel, chroma, above_points, config)
        for part in parts:
            if len(part) < config.min_object_points:
                continue
            mask = np.zeros(valid.shape, bool)
            mask[rows[part], cols[part]] = True
            masks.append((float(cols[part].mean()), mask))
    return [m for _, m in sorted(masks, key=lambda cm: cm[0])]


def _chroma(rgb: np.ndarray) -> np.ndarray:
    """CIELAB (a*, b*) per pixel, float32 [H, W, 2] (OpenCV's 8-bit Lab, offsets removed)."""
    lab = cv2.cvtColor(np.ascontiguousarray(rgb[..., :3], dtype=np.uint8), cv2.COLOR_RGB2LAB)
    return lab[..., 1:].astype(np.float32) - 128.0


def colour_split(
    sel: np.ndarray, chroma: np.ndarray, points: np.ndarray, config: DetectionConfig
) -> list[np.ndarray]:
    """``sel`` (indices of one cluster's points) as one part, or split in two by colour.

    Two-means on the points' chroma; the split is kept when the two centres lie at least
    ``colour_split_ab`` apart and each part holds ``colour_split_min_fraction`` of the
    points; each part is then the largest spatial cluster of its points (a few pixels of the
    other colour along an edge go nowhere), and is split again the same way."""
    if config.colour_split_ab <= 0 or len(sel) < 2 * config.min_object_points:
        return [sel]
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.5)
    _, assign, centres = cv2.kmeans(
        np.ascontiguousarray(chroma[sel]), 2, None, criteria, 3, cv2.KMEANS_PP_CENTERS
    )
    assign = assign.ravel()
    smaller = min(int((assign == 0).sum()), int((assign == 1).sum()))
    if float(np.linalg.norm(centres[0] - centres[1])) < config.colour_split_ab or smaller < max(
        config.min_object_points, config.colour_split_min_fraction * len(sel)
    ):
        return [sel]
    parts = []
    for k in (0, 1):
        part = sel[assign == k]
        labels = voxel_dbscan(points[part], config)
        if not (labels >= 0).any():
            continue
        largest = np.bincount(labels[labels >= 0]).argmax()
        parts += colour_split(part[labels == largest], chroma, points, config)
    return parts


def voxel_dbscan(points: np.ndarray, config: DetectionConfig) -> np.ndarray:
    """DBSCAN labels per point, clustered on occupied voxels (``config.voxel_m``).

    DBSCAN keeps every point's eps-neighbourhood in memory: a close-up surface (the robot's
    own arm in front of the camera, a table top) gives ~10^5 points with ~10^3 neighbours
    each, gigabytes. Voxels bound the neighbourhoods by geometry instead of pixel density;
    each voxel counts with its number of points (DBSCAN's sample weights), so density and
    ``cluster_min_samples`` keep their meaning in points."""
    keys = np.floor(points / config.voxel_m).astype(np.int64)
    _, first, inverse, counts = np.unique(
        keys, axis=0, return_index=True, return_inverse=True, return_counts=True
    )
    centres = (keys[first] + 0.5) * config.voxel_m
    voxel_labels = (
        DBSCAN(eps=config.cluster_eps_m, min_samples=config.cluster_min_samples)
        .fit(centres, sample_weight=counts)
        .labels_
    )
    return voxel_labels[inverse.ravel()]


@dataclass(kw_only=True)
class GeometricSegmenter:
    """Instances = DBSCAN clusters of the points above the frame's dominant plane."""

    config: DetectionConfig = field(default_factory=DetectionConfig)

    def segment(self, frame: RGBDLike) -> list[np.ndarray]:
        points, valid = world_points(frame)
        plane = support_plane(points, valid, self.config)
        return cluster_masks(points, valid, plane, self.config, rgb=frame.rgb)


def _box(mask: np.ndarray) -> tuple[int, int, int, int]:
    rows, cols = np.nonzero(mask)
    return int(cols.min()), int(rows.min()), int(cols.max()), int(rows.max())


class NothingInView(RuntimeError):
    """The region of interest holds no depth point of the frame (it is out of view)."""


def detect_objects(
    frame: RGBDLike,
    *,
    segmenter: InstanceSegmenter | None = None,
    config: DetectionConfig | None = None,
    roi: tuple[float, float, float] | None = None,
) -> Detections:
    """Objects standing on the frame's support plane, each with its points, mask and box.

    ``roi`` (x, y, radius in m, world) keeps only the points within that horizontal circle:
    "look here" — the support is then the plane there (a table top rather than the floor
    around it)."""
    config = config or DetectionConfig()
    points, valid = world_points(frame)
    if roi is not None:
        x, y, r = roi
        valid = valid & (np.hypot(points[..., 0] - x, points[..., 1] - y) <= r)
        if valid.sum() < 3:
            raise NothingInView(
                f"no depth point within {r * 100:.0f} cm of ({x:.2f}, {y:.2f}): "
                "that region is out of the camera's view"
            )
    plane = support_plane(points, valid, config)
    if segmenter is None:
        instance_masks = cluster_masks(points, valid, plane, config, rgb=frame.rgb)
    else:
        instance_masks = [m & valid for m in segmenter.segment(frame)]
    above = valid & (plane.height_m(points) > config.min_height_m)
    objects = []
    for instance in instance_masks:
        mask = instance & above
        if mask.sum() < config.min_object_points:
            continue
        pts = points[mask]
        objects.append(
            DetectedObject(
                image_mask=mask,
                box_px=_box(mask),
                points_world=pts,
                height_m=float(plane.height_m(pts).max()),
            )
        )
    return Detections(objects=objects, support=plane)
