"""Items in a container from its fixed RGB-D camera: one image mask per item (store paper II.B.2).

The paper segments the container's rice balls with YOLACT. Segmentation here sits behind the
:class:`~services.perception.objects.InstanceSegmenter` interface (a frame in, one bool mask
per instance out), so a learned segmenter plugs in; the default, :class:`DepthSegmenter`, is
classical and works from the depth image:

1. the container's inside: pixels whose world point lies within its inner floor (the store's
   map gives the container's pose and size), and the depth holes they enclose;
2. the floor: the lowest band of those points, a RANSAC plane (:func:`fit_plane`);
3. a height image above it, holes filled from their lowest neighbour (a hole at a depth edge
   belongs to its far side), median-filtered against the depth noise;
4. seeds: what stands clearly above the floor, cut apart where the height jumps between
   neighbouring pixels (an item's edge over the gap to the next; in the filtered heights, and
   in the measured ones, where a slot narrower than the filter drops to the floor); each
   connected piece is one item's seed;
5. the items: the seeds grown by watershed over everything above the floor (OpenCV's flooding
   crosses small height steps first, so an item's own side faces join it and the jump at its
   neighbour's edge is the last to be crossed).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from services.perception.config import PlaneFitConfig
from services.perception.container_layout import ContainerGeometry
from services.perception.pointcloud import WORLD_UP, Plane, RGBDLike, fit_plane, world_points

HEIGHT_LEVEL_M = 0.0005  # the watershed's 8-bit height image: 0.5 mm a level, up to 127 mm


@dataclass(kw_only=True)
class SegmenterConfig:
    """The depth segmenter. Measured on ``store_stock``'s ``container_top`` (640 x 480, the
    floor 1.04 m away: 1.8 mm a pixel, depth noise 3.5 mm sigma; rice balls 36 mm thick, 14 mm
    apart along a column, up to 97 mm high)."""

    roi_margin_m: float = 0.006  # pixels this close to the inner walls are the walls'
    # The floor: points within this of the lowest 2 % of the inside (noise: 3.5 mm sigma).
    floor_band_m: float = 0.02
    plane: PlaneFitConfig = field(
        default_factory=lambda: PlaneFitConfig(inlier_tolerance_m=0.008, iterations=200)
    )
    median_px: int = 5  # median filter of the height image (3 or 5: OpenCV's float median)
    above_m: float = 0.006  # an item's pixel: this high above the floor after the filter
    seed_above_m: float = 0.015  # a seed's pixel: this high
    # Neighbouring pixels' heights differ by less on an item's top (a 60 deg slope: 3 mm a
    # pixel) and by more at its edge over a gap (tens of mm).
    jump_m: float = 0.008
    # The median erases a slot narrower than its window (two items a few mm apart, the floor
    # seen between them): the measured heights still drop there, by far more than the depth
    # noise between neighbouring pixels (5 mm sigma).
    raw_jump_m: float = 0.03
    # Measuring: a point this far from its filtered height is a neighbour's edge smeared into
    # the region (measured 10-36 mm off), not the item's own (6 sigma of the depth noise).
    stray_m: float = 0.02
    min_seed_px: int = 40
    min_item_px: int = 150  # a rice ball from above: ~1000 px

    def __post_init__(self) -> None:
        if self.median_px not in (1, 3, 5):
            raise ValueError(f"median_px must be 1, 3 or 5, got {self.median_px}")
        for name in (
            "roi_margin_m",
            "floor_band_m",
            "above_m",
            "seed_above_m",
            "jump_m",
            "stray_m",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.seed_above_m < self.above_m:
            raise ValueError("seed_above_m must be at least above_m")
        if self.min_seed_px < 1 or self.min_item_px < 1:
            raise ValueError("min_seed_px and min_item_px must be >= 1")


class NoContainerInView(RuntimeError):
    """Too few of the frame's depth points fall inside the container to find its floor."""


@dataclass(kw_only=True)
class ContainerView:
    """A frame's container: its inside pixels, floor and height image."""

    points: np.ndarray  # [H, W, 3] world points (the origin where there is no depth)
    valid: np.ndarray  # bool [H, W]: a depth return
    inside: np.ndarray  # bool [H, W]: the container's inside (with the holes it encloses)
    floor: Plane
    height_m: np.ndarray  # float32 [H, W]: filtered height above the floor, 0 outside
    raw_height_m: np.ndarray  # float32 [H, W]: measured height, NaN without depth or outside


def _inside(
    points: np.ndarray, valid: np.ndarray, geometry: ContainerGeometry, margin_m: float
) -> np.ndarray:
    local = geometry.to_local(points[..., :2])
    half = np.asarray(geometry.inner_size_m) / 2 - margin_m
    inside = valid & (np.abs(local) <= half).all(axis=-1)
    kernel = np.ones((5, 5), np.uint8)
    closed = cv2.morphologyEx(inside.astype(np.uint8), cv2.MORPH_CLOSE, kernel).astype(bool)
    return inside | (closed & ~valid)


def _floor(points: np.ndarray, config: SegmenterConfig) -> Plane:
    z = points @ WORLD_UP
    low = float(np.percentile(z, 2.0))
    band = points[(z >= low - config.floor_band_m / 2) & (z <= low + config.floor_band_m)]
    if len(band) < 3:
        raise NoContainerInView("no floor points inside the container")
    return fit_plane(band, config.plane, up=WORLD_UP)


def _fill_holes(height: np.ndarray, holes: np.ndarray, passes: int = 4) -> np.ndarray:
    """Each hole pixel takes its lowest measured neighbour's height (passes widen the reach);
    what is still empty after that takes 0 (the floor)."""
    out = height.copy()
    todo = holes.copy()
    kernel = np.ones((3, 3), np.uint8)
    for _ in range(passes):
        if not todo.any():
            break
        probe = np.where(todo, np.float32(np.inf), out).astype(np.float32)
        lowest = cv2.erode(probe, kernel)
        got = todo & np.isfinite(lowest)
        out[got] = lowest[got]
        todo &= ~got
    out[todo] = 0.0
    return out


def container_view(
    frame: RGBDLike, geometry: ContainerGeometry, config: SegmenterConfig | None = None
) -> ContainerView:
    """The container's inside pixels, its floor plane and the filtered height image."""
    config = config or SegmenterConfig()
    points, valid = world_points(frame)
    inside = _inside(points, valid, geometry, config.roi_margin_m)
    measured = inside & valid
    if measured.sum() < 100:
        raise NoContainerInView(
            f"only {int(measured.sum())} depth points inside the container at "
            f"({geometry.centre_xy_m[0]:.2f}, {geometry.centre_xy_m[1]:.2f}): "
            "is it in the camera's view?"
        )
    floor = _floor(points[measured], config)
    raw = np.full(valid.shape, np.nan, np.float32)
    raw[measured] = floor.height_m(points[measured])
    height = _fill_holes(np.nan_to_num(raw, nan=0.0), inside & ~valid)
    height[~inside] = 0.0
    if config.median_px > 1:
        height = cv2.medianBlur(height, config.median_px)
    height[~inside] = 0.0
    return ContainerView(
        points=points, valid=valid, inside=inside, floor=floor, height_m=height, raw_height_m=raw
    )


def _jumps(height: np.ndarray, jump_m: float) -> np.ndarray:
    """Pixels whose height differs from a 4-neighbour's by more than ``jump_m``."""
    out = np.zeros(height.shape, bool)
    dx = np.abs(np.diff(height, axis=1)) > jump_m
    dy = np.abs(np.diff(height, axis=0)) > jump_m
    out[:, 1:] |= dx
    out[:, :-1] |= dx
    out[1:] |= dy
    out[:-1] |= dy
    return out


def item_masks(view: ContainerView, config: SegmenterConfig | None = None) -> list[np.ndarray]:
    """One bool mask per item standing on the container's floor (module docstring, 4-5)."""
    config = config or SegmenterConfig()
    height = view.height_m
    above = view.inside & (height > config.above_m)
    seeds = (
        above
        & view.valid
        & (height > config.seed_above_m)
        & ~_jumps(height, config.jump_m)
        & ~_jumps(view.raw_height_m, config.raw_jump_m)
    )
    seeds = cv2.erode(seeds.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(seeds.astype(np.uint8), 4)
    kept = [k for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= config.min_seed_px]
    if not kept:
        return []
    renumber = np.zeros(count, np.int32)
    renumber[kept] = np.arange(1, len(kept) + 1)
    markers = renumber[labels]
    background = len(kept) + 1
    markers[~above] = background
    grey = np.clip(height / HEIGHT_LEVEL_M, 0, 255).astype(np.uint8)
    cv2.watershed(cv2.merge([grey, grey, grey]), markers)
    # The flood's boundary pixels (-1) go to the item beside them, if they stand above the floor.
    edge = (markers == -1) & above
    items = np.where((markers > 0) & (markers < background), markers, 0).astype(np.float32)
    grown = cv2.dilate(items, np.ones((3, 3), np.uint8))
    markers[edge] = grown[edge].astype(np.int32)
    masks = []
    for i in range(1, background):
        mask = (markers == i) & above
        if mask.sum() >= config.min_item_px:
            masks.append(mask)
    return masks


@dataclass(kw_only=True)
class DepthSegmenter:
    """The default container segmenter: items from the depth image (module docstring)."""

    geometry: ContainerGeometry
    config: SegmenterConfig = field(default_factory=SegmenterConfig)

    def segment(self, frame: RGBDLike) -> list[np.ndarray]:
        return item_masks(container_view(frame, self.geometry, self.config), self.config)
