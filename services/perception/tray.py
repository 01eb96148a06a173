"""Placeable-area estimation (the tidy-up paper's Sec. III.E): find the tray in one RGB-D frame,
its four inner corners, a top view scaled by its known size, and the dynamic tray mask.

Segmentation sits behind :class:`TraySegmenter`, shaped like a text-prompted segmenter
(NanoSAM in the paper: image + prompt -> mask). The default, :class:`ColourTraySegmenter`,
works offline: pixels whose hue is near the tray's colour (from ``layouts/trays.yaml``) and
saturated, with a depth return, largest connected region.

Corners (:func:`locate_tray`). The segmented pixels are back-projected to world points. A
RANSAC plane through them is the tray floor or the rim top (parallel, ``rim_height_mm``
apart); the side with points one rim height away decides which, so the floor is found even
when objects hide most of it. The pixels between floor and rim-top height form the tray
region. Its outer contour is the tray's outline where the pixel beyond lies lower than the
floor (the table, the room); where something on or before the tray borders it instead, the
outline is hidden and those contour pixels are dropped. The remaining edge points, on the
floor plane, are fitted with a rectangle (robust least squares from ``cv2.minAreaRect`` of
the region, sides no shorter than the inner size), so a corner hidden behind an object does
not move the fit. The walls are equally thick on all sides, so the inner rectangle shares
the outline's centre and axes, and the known inner size (``width_mm`` along the side that
matches it) gives the four inner corners on the floor plane — in 3D from depth; their pixels
are the 3D corners projected. The outline must exceed the inner size by at most two walls of
``max_wall_mm``, and the edge points must lie within ``edge_tolerance_m`` (median) of it.

Tray frame: origin at the centre of the inner floor, x along ``width_mm``, y along
``depth_mm`` pointing away from the camera, z up (the floor normal). Corners are named as the
camera sees them: TL = (-w/2, +d/2), TR = (+w/2, +d/2), BL = (-w/2, -d/2), BR = (+w/2, -d/2).

Top view: the homography that maps the four corner pixels to the corners of a
``width_mm x depth_mm`` image at ``mm_per_px`` warps the RGB image onto the tray floor.

Dynamic tray mask (:func:`tray_state`), from the current frame every time: every point of the
frame is put in the tray frame; inside the inner rectangle, a point is an object's if it is
more than ``occupied_min_height_m`` above the floor (leaving out the tray's own walls: points
within ``wall_clearance_mm`` of the rim and no higher than it), or if it lies at floor level
but outside the tray segmentation (a flat item of another colour). These points are turned
into a filled mask exactly as object masks are (Fig. 4: dots, closing, filled contours) on
the tray grid, so an object's whole footprint is marked, its top included. ``free`` is the
rest (True = free). Floor hidden behind a tall object counts as free: it is almost always
floor, and the next frame, from the placing pose, sees it.

Height map (:func:`height_map`): how high above the tray floor each occupied cell reaches, so a
placement can keep the gripper's palm off objects taller than the one it holds. Each cell takes
the highest object point that falls in it, spread to its neighbours within
``height_spread_mm`` (a box's front face and top land in different cells); an occupied cell no
point reached (filled in by the contour) takes the highest point of its connected region.
Free cells are 0.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass, field
from typing import Protocol

import cv2
import numpy as np
from scipy.optimize import least_squares

from services.perception.config import TrayConfig, TraySegmentationConfig
from services.perception.masks import TopDownMask, fill_points, point_spacing_mm
from services.perception.pointcloud import (
    WORLD_UP,
    Plane,
    RGBDLike,
    camera_forward,
    fit_plane,
    project,
    world_points,
)
from services.world.trays import TraySize

CORNER_NAMES = ("TL", "TR", "BL", "BR")


class TrayNotFound(RuntimeError):
    """The frame shows no tray of the expected size."""


class TraySegmenter(Protocol):
    def segment(self, rgb: np.ndarray, depth_m: np.ndarray, prompt: str) -> np.ndarray:
        """Bool [H, W] mask of the object the prompt names."""
        ...


def hue_saturation(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hue in degrees [0, 360) and saturation [0, 1] of uint8 RGB pixels."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV_FULL)
    return hsv[..., 0].astype(float) * (360.0 / 256.0), hsv[..., 1].astype(float) / 255.0


@dataclass(kw_only=True)
class ColourTraySegmenter:
    """Classical segmentation by the tray's hue; ``prompt`` is not read (the colour is the
    tray's known colour instead), it is there for text-prompted segmenters."""

    reference_rgb: tuple[float, float, float]  # the tray's colour in [0, 1] (trays.yaml)
    config: TraySegmentationConfig = field(default_factory=TraySegmentationConfig)

    def segment(self, rgb: np.ndarray, depth_m: np.ndarray, prompt: str) -> np.ndarray:
        hue_ref = colorsys.rgb_to_hsv(*self.reference_rgb)[0] * 360.0
        hue, sat = hue_saturation(rgb)
        hue_off = np.abs((hue - hue_ref + 180.0) % 360.0 - 180.0)
        candidate = (
            (hue_off <= self.config.hue_tolerance_deg)
            & (sat >= self.config.min_saturation)
            & (depth_m > 0)
        )
        return largest_component(candidate)


@dataclass(kw_only=True, frozen=True)
class TrayObservation:
    size: TraySize
    tray_to_world: np.ndarray  # 4x4 (see the module docstring for the frame)
    corners_world_m: np.ndarray  # [4, 3] inner corners on the floor, in CORNER_NAMES order
    corners_px: np.ndarray  # [4, 2] (u = column, v = row) of the same corners in the image
    outer_size_mm: tuple[float, float]  # measured outline along the tray's x and y
    segmentation: np.ndarray  # bool [H, W] from the segmenter

    def world_to_tray(self, points_world: np.ndarray) -> np.ndarray:
        t = self.tray_to_world
        return (np.asarray(points_world, float) - t[:3, 3]) @ t[:3, :3]


def tray_grid(size: TraySize, mm_per_px: float) -> TopDownMask:
    """The empty top-view grid of a tray's inner area in the tray frame, centred on its origin."""
    cols, rows = round(size.width_mm / mm_per_px), round(size.depth_mm / mm_per_px)
    s = mm_per_px / 1000.0
    origin = (-(cols - 1) / 2 * s, (rows - 1) / 2 * s)
    return TopDownMask(mask=np.zeros((rows, cols), bool), mm_per_px=mm_per_px, origin_xy_m=origin)


def tray_floor(points: np.ndarray, size: TraySize, config: TrayConfig) -> Plane:
    """The tray's floor plane from its points: the RANSAC plane, or one rim height below it
    when that is where the other level of points is (the plane found was the rim top)."""
    plane = fit_plane(points, config.plane, up=WORLD_UP)
    rim_m, tol = size.rim_height_mm / 1000.0, config.plane.inlier_tolerance_m
    h = plane.height_m(points)
    if np.count_nonzero(np.abs(h + rim_m) < tol) > np.count_nonzero(np.abs(h - rim_m) < tol):
        return plane.shifted(-rim_m)
    return plane


def _axes(
    side_a: np.ndarray, side_b: np.ndarray, size: TraySize, frame: RGBDLike, normal: np.ndarray
) -> np.ndarray:
    """Tray x axis (world) from the outline's two side vectors: x runs along the side that
    matches ``width_mm`` (for a square tray, the side nearest the camera's right)."""
    len_a, len_b = np.linalg.norm(side_a), np.linalg.norm(side_b)
    if size.width_mm != size.depth_mm:
        x = side_a if (len_a > len_b) == (size.width_mm > size.depth_mm) else side_b
    else:
        right = frame.camera_to_world[:3, 0]
        x = side_a if abs(side_a @ right) / len_a >= abs(side_b @ right) / len_b else side_b
    x = x / np.linalg.norm(x)
    if np.cross(normal, x) @ camera_forward(frame) < 0:  # y away from the camera
        x = -x
    return x


def largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected region of a bool mask (all False when there is none)."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n < 2:
        return np.zeros(mask.shape, bool)
    return labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def outer_edge(region: np.ndarray, occluder: np.ndarray) -> np.ndarray:
    """Pixels of the region's outer contour that are the tray's own edge: not next to an
    occluder pixel and not on the image border."""
    contours, _ = cv2.findContours(
        region.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
    )
    edge = np.zeros(region.shape, bool)
    for c in contours:
        edge[c[:, 0, 1], c[:, 0, 0]] = True
    edge &= ~cv2.dilate(occluder.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    edge[[0, -1], :] = False
    edge[:, [0, -1]] = False
    return edge


@dataclass(kw_only=True, frozen=True)
class Rectangle:
    """A rectangle in a plane's 2D coordinates: centre, angle of its first side, half sides."""

    centre_m: np.ndarray  # [2]
    angle_rad: float
    half_m: np.ndarray  # [2]: along (cos, sin) of the angle, then along the perpendicular

    def params(self) -> np.ndarray:
        """``(cx, cy, angle, a, b)`` as :func:`rectangle_distance_m` takes them."""
        return np.array([*self.centre_m, self.angle_rad, *self.half_m])

    def axes(self) -> np.ndarray:
        c, s = np.cos(self.angle_rad), np.sin(self.angle_rad)
        return np.array([[c, -s], [s, c]])  # columns: first side, second side


def rectangle_distance_m(params: np.ndarray, uv_m: np.ndarray) -> np.ndarray:
    """Signed distance of points to the boundary of the rectangle ``(cx, cy, angle, a, b)``:
    positive outside, negative inside."""
    cx, cy, angle, a, b = params
    c, s = np.cos(angle), np.sin(angle)
    rel = uv_m - (cx, cy)
    du = np.abs(rel @ (c, s)) - a
    dv = np.abs(rel @ (-s, c)) - b
    outside = np.hypot(np.maximum(du, 0.0), np.maximum(dv, 0.0))
    return np.where((du > 0) | (dv > 0), outside, np.maximum(du, dv))


def fit_rectangle(
    edge_uv_m: np.ndarray,
    start: Rectangle,
    min_half_m: np.ndarray,
    max_half_m: np.ndarray,
    scale_m: float,
) -> Rectangle:
    """Least squares (robust, soft-L1 at ``scale_m``) of the edge points' distance to a
    rectangle, from ``start``, with half sides between ``min_half_m`` and ``max_half_m`` (the
    tray's inner and outer size). Without the upper bound a tray whose two short sides are
    hidden (the arm before one, a tall object on the other) had a free length: fits of 5.1 and
    5.5 m were seen in runs (and up to 1.4 m in synthetic fits), and the tray was not found."""
    lo = np.array([-np.inf, -np.inf, start.angle_rad - np.pi / 4, *min_half_m])
    hi = np.array([np.inf, np.inf, start.angle_rad + np.pi / 4, *max_half_m])
    x0 = np.clip(start.params(), lo + 1e-9, hi - 1e-9)
    fit = least_squares(
        rectangle_distance_m,
        x0,
        args=(edge_uv_m,),
        bounds=(lo, hi),
        loss="soft_l1",
        f_scale=scale_m,
    )
    return Rectangle(centre_m=fit.x[:2], angle_rad=float(fit.x[2]), half_m=fit.x[3:])


def fit_tray_outline(
    edge_uv_m: np.ndarray, start: Rectangle, inner_half_m: np.ndarray, wall_m: float, scale_m: float
) -> Rectangle:
    """The rectangle of the tray's outline: its half sides between the tray's inner size and
    that plus a wall, the tray's length along either side of ``start`` (the seen region's
    longer side is not always the tray's: with its ends hidden, a tray is seen wider than
    long), whichever fits the edge points better (median distance)."""
    fits = [
        fit_rectangle(edge_uv_m, start, half, half + wall_m, scale_m)
        for half in (inner_half_m, inner_half_m[::-1])
    ]
    return min(
        fits, key=lambda r: float(np.median(np.abs(rectangle_distance_m(r.params(), edge_uv_m))))
    )


def min_area_rectangle(uv_m: np.ndarray) -> Rectangle:
    (cx, cy), (w, h), angle_deg = cv2.minAreaRect((uv_m * 1000.0).astype(np.float32))
    return Rectangle(
        centre_m=np.array([cx, cy]) / 1000.0,
        angle_rad=float(np.deg2rad(angle_deg)),
        half_m=np.array([w, h]) / 2000.0,
    )


def locate_tray(
    frame: RGBDLike,
    size: TraySize,
    *,
    segmenter: TraySegmenter | None = None,
    config: TrayConfig | None = None,
) -> TrayObservation:
    """Segment the tray, fit its outline on the floor plane, return its frame and corners."""
    config = config or TrayConfig()
    segmenter = segmenter or ColourTraySegmenter(
        reference_rgb=size.color, config=config.segmentation
    )
    seg = segmenter.segment(frame.rgb, frame.depth_m, config.prompt).astype(bool)
    if seg.sum() < config.segmentation.min_pixels:
        raise TrayNotFound(
            f"no tray in view: {int(seg.sum())} tray pixels (need {config.segmentation.min_pixels})"
        )
    points, valid = world_points(frame)
    floor = tray_floor(points[seg & valid], size, config)
    height = np.where(valid, floor.height_m(points), np.nan)
    rim_top_m = size.rim_height_mm / 1000.0 + config.height_tolerance_m
    with np.errstate(invalid="ignore"):
        band = largest_component(seg & (height > -config.height_tolerance_m) & (height < rim_top_m))
        # The tray's own outline borders what lies below its floor (the table, the room) or
        # nothing; whatever else borders the region stands on or before the tray.
        edge = outer_edge(band, valid & ~band & (height > -config.edge_tolerance_m))
    basis = floor.basis()
    origin = -floor.offset_m * floor.normal  # a point on the floor plane
    start = min_area_rectangle((points[band] - origin) @ basis[:, :2])
    inner_half = np.array([size.width_mm, size.depth_mm]) / 2000.0
    edge_uv = (points[edge] - origin) @ basis[:, :2]
    if len(edge_uv) < 5:  # the rectangle has 5 parameters
        raise TrayNotFound(f"no tray outline in view: {len(edge_uv)} edge pixels")
    rect = fit_tray_outline(
        edge_uv, start, inner_half, config.max_wall_mm / 1000.0, config.edge_tolerance_m
    )
    off_mm = 1000.0 * float(np.median(np.abs(rectangle_distance_m(rect.params(), edge_uv))))
    if off_mm > 1000.0 * config.edge_tolerance_m:
        raise TrayNotFound(
            f"no {size.width_mm:g} x {size.depth_mm:g} mm tray in view: the outline found is a "
            f"median {off_mm:.0f} mm off the best rectangle that holds the tray"
        )
    sides = basis[:, :2] @ rect.axes() * (2 * rect.half_m)  # columns: the two sides in 3D
    x = _axes(sides[:, 0], sides[:, 1], size, frame, floor.normal)
    y = np.cross(floor.normal, x)
    outer_mm = (
        float(np.abs(x @ sides).max() * 1000.0),
        float(np.abs(y @ sides).max() * 1000.0),
    )
    for measured, inner, name in (
        (outer_mm[0], size.width_mm, "width"),
        (outer_mm[1], size.depth_mm, "depth"),
    ):
        if measured > inner + 2 * config.max_wall_mm:
            raise TrayNotFound(
                f"tray outline {outer_mm[0]:.0f} x {outer_mm[1]:.0f} mm does not fit an inner "
                f"{size.width_mm:g} x {size.depth_mm:g} mm tray ({name} off)"
            )
    tray_to_world = np.eye(4)
    tray_to_world[:3, :3] = np.stack([x, y, floor.normal], axis=1)
    tray_to_world[:3, 3] = origin + basis[:, :2] @ rect.centre_m
    hw, hd = size.width_mm / 2000.0, size.depth_mm / 2000.0
    local = np.array([[-hw, hd, 0.0], [hw, hd, 0.0], [-hw, -hd, 0.0], [hw, -hd, 0.0]])
    corners = local @ tray_to_world[:3, :3].T + tray_to_world[:3, 3]
    return TrayObservation(
        size=size,
        tray_to_world=tray_to_world,
        corners_world_m=corners,
        corners_px=project(corners, frame),
        outer_size_mm=outer_mm,
        segmentation=seg,
    )


def top_view(rgb: np.ndarray, tray: TrayObservation, mm_per_px: float) -> np.ndarray:
    """The image warped onto the tray floor: [depth/mm_per_px, width/mm_per_px, 3] RGB."""
    grid = tray_grid(tray.size, mm_per_px)
    local_xy = tray.world_to_tray(tray.corners_world_m)[:, :2]
    homography = cv2.getPerspectiveTransform(
        tray.corners_px.astype(np.float32), grid.to_px(local_xy).astype(np.float32)
    )
    rows, cols = grid.mask.shape
    return cv2.warpPerspective(rgb, homography, (cols, rows), flags=cv2.INTER_LINEAR)


@dataclass(kw_only=True)
class TrayState:
    tray: TrayObservation
    free: TopDownMask  # tray frame; True = free, False = taken by an object already there
    top_view: np.ndarray  # uint8 [H, W, 3]: the frame warped onto the tray floor
    height_mm: np.ndarray  # float32 [H, W]: top of what occupies each cell above the floor

    @property
    def free_fraction(self) -> float:
        return float(self.free.mask.mean())

    def world_to_tray_xy(self, xy_world_m: np.ndarray) -> np.ndarray:
        """Tray-frame x, y [N, 2] of world x, y [N, 2] taken at the tray floor's height."""
        xy = np.asarray(xy_world_m, float).reshape(-1, 2)
        z = np.full((len(xy), 1), self.tray.tray_to_world[2, 3])
        return self.tray.world_to_tray(np.hstack([xy, z]))[:, :2]


def occupied_points(frame: RGBDLike, tray: TrayObservation, config: TrayConfig) -> np.ndarray:
    """Tray-frame points [N, 3] of the frame that belong to objects on the tray."""
    points, valid = world_points(frame)
    local = tray.world_to_tray(points[valid])
    x, y, z = local[:, 0], local[:, 1], local[:, 2]
    hw, hd = tray.size.width_mm / 2000.0, tray.size.depth_mm / 2000.0
    clear = config.wall_clearance_mm / 1000.0
    inside = (np.abs(x) <= hw) & (np.abs(y) <= hd)
    near_wall = (np.abs(x) > hw - clear) | (np.abs(y) > hd - clear)
    rim_m = tray.size.rim_height_mm / 1000.0
    above = z > config.occupied_min_height_m
    wall = near_wall & (z <= rim_m + config.height_tolerance_m)
    flat_foreign = ~above & ~near_wall & ~tray.segmentation[valid]
    return local[inside & ((above & ~wall) | flat_foreign)]


def tray_state(
    frame: RGBDLike, tray: TrayObservation, config: TrayConfig | None = None
) -> TrayState:
    """The dynamic tray mask from this frame (see the module docstring)."""
    config = config or TrayConfig()
    grid = tray_grid(tray.size, config.mask.mm_per_px)
    pts = occupied_points(frame, tray, config)
    if len(pts) >= 2:
        occupied = fill_points(pts[:, :2], grid, point_spacing_mm(pts), config.mask).mask
    else:
        occupied = np.zeros_like(grid.mask)
    free = TopDownMask(mask=~occupied, mm_per_px=grid.mm_per_px, origin_xy_m=grid.origin_xy_m)
    return TrayState(
        tray=tray,
        free=free,
        top_view=top_view(frame.rgb, tray, config.mask.mm_per_px),
        height_mm=height_map(pts, free, config.height_spread_mm),
    )


def height_map(points: np.ndarray, free: TopDownMask, spread_mm: float) -> np.ndarray:
    """Float32 [H, W] mm: how high the object points [N, 3] (tray frame) reach over each
    occupied cell of ``free`` (see the module docstring); 0 on free cells."""
    occupied = ~free.mask
    heights = np.zeros(occupied.shape, np.float32)
    if len(points) == 0 or not occupied.any():
        return heights
    cr = np.round(free.to_px(points[:, :2])).astype(int)
    h, w = occupied.shape
    keep = (cr[:, 0] >= 0) & (cr[:, 0] < w) & (cr[:, 1] >= 0) & (cr[:, 1] < h)
    np.maximum.at(heights, (cr[keep, 1], cr[keep, 0]), (points[keep, 2] * 1000).astype(np.float32))
    radius = max(0, round(spread_mm / free.mm_per_px))
    if radius:
        heights = cv2.dilate(heights, np.ones((2 * radius + 1, 2 * radius + 1), np.uint8))
    heights[~occupied] = 0.0
    n, labels = cv2.connectedComponents(occupied.astype(np.uint8), connectivity=8)
    top = np.zeros(n, np.float32)
    np.maximum.at(top, labels.ravel(), heights.ravel())
    unseen = occupied & (heights <= 0)
    heights[unseen] = top[labels[unseen]]
    return heights


def perceive_tray(
    frame: RGBDLike,
    size: TraySize,
    *,
    segmenter: TraySegmenter | None = None,
    config: TrayConfig | None = None,
) -> TrayState:
    """:func:`locate_tray` then :func:`tray_state` on the same frame."""
    config = config or TrayConfig()
    return tray_state(frame, locate_tray(frame, size, segmenter=segmenter, config=config), config)
