"""Footprint kernels for the packing search: the object (and the gripper) rotated and dilated.

Frames and units
    Tray mask: bool (H, W), True = free. Rows run along the tray depth (tray y), columns along
    its width (tray x); everything outside the array is wall. Pixel coordinates put pixel centres
    on integers (OpenCV's convention), so tray-frame millimetres are ``x_mm = (x_px + 0.5) *
    mm_per_px`` and ``y_mm = (y_px + 0.5) * mm_per_px``: the origin is the tray's top-left inner
    corner, x along the width, y along the depth.
    Object mask: bool (h, w), True = object, at the same ``mm_per_px``. The grasp point is given in
    its pixel coordinates (x = column, y = row) and the grasp axis (the direction the fingers close
    along) in radians in the same axes. The *reference point* is the grasp point, or the mask's
    centroid when no grasp point is given. A placement puts the reference point at tray pixel
    (x_px, y_px) and turns the mask about it by ``yaw_rad``, from its +x axis towards its +y axis
    (clockwise on screen, since y points down).

Rotation and symmetry
    A rotated footprint is the nearest-neighbour rotation, about the canvas centre, of the
    footprint grown by one pixel (3 x 3), which contains its bilinear "> 0" rotation: a rotated
    mask never shrinks; multiples of 90 deg are exact. The footprint (object plus gripper band)
    is compared with copies of itself rotated about its centroid: IoU >= ``symmetry_iou``
    (0.95) at 20, 45, 70, 90 and 135 deg means circular (one rotation is searched), at 180 deg
    a half turn (rotations over 180 deg). Symmetry only prunes the search; every candidate is
    tested with its true rotated footprint.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntFlag

import cv2
import numpy as np

from services.packing.config import GripperSpec, PackingConfig, Symmetry

_CIRCULAR_TEST_DEG = (20.0, 45.0, 70.0, 90.0, 135.0)
_PIXEL_CORNERS = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])


class KernelPart(IntFlag):
    """Bit flags of a rotated footprint canvas."""

    BODY = 1  # object dilated by the margin: inside the tray and on free cells
    UNION = 2  # body | gripper band dilated by the margin: on free cells (may overhang walls)
    RING = 4  # contact ring just outside the margin (most-contact scoring)
    HAND = 8  # the palm dilated by its own margin: not on ``high`` cells (may overhang walls)
    WALL = 16  # object dilated by the wall margin: inside the tray


@dataclass(kw_only=True, frozen=True)
class FootprintKernels:
    """An object's footprint rotated for the search, on a square canvas of side 2 * radius + 1.

    Rotations turn the canvas about its centre pixel (radius, radius); the reference point sits
    at ``reference_px`` (x, y) on the unrotated canvas. ``flags`` is (rotations, side, side)
    uint8 of ``KernelPart`` bits.
    """

    yaws_rad: np.ndarray
    symmetry: Symmetry
    radius_px: int
    reference_px: tuple[float, float]
    flags: np.ndarray
    object0: np.ndarray  # uint8 (side, side), 255 = object, unrotated
    band0: np.ndarray  # uint8 (side, side), 255 = gripper band, unrotated (zeros without one)
    # (rotations, 4): row_min, row_max, col_min, col_max relative to radius, of the WALL part
    # (the box that must lie inside the tray)
    body_box: np.ndarray
    overhang_px: tuple[int, int]  # how far (rows, cols) band or ring reach beyond that box
    size_mm: tuple[float, float]  # the object mask's bounding box (width, height)

    def planes(self, part: KernelPart, ids: Sequence[int] | slice = slice(None)) -> np.ndarray:
        """Bool (len(ids), side, side) stack of one part."""
        return (self.flags[ids] & part) != 0


# --- inputs -------------------------------------------------------------------------------------


def as_mask(mask: np.ndarray, name: str) -> np.ndarray:
    array = np.asarray(mask)
    if array.ndim != 2 or array.size == 0:
        raise ValueError(f"{name} must be a non-empty 2D array, got shape {array.shape}")
    if array.dtype != bool:
        if not np.issubdtype(array.dtype, np.integer) or array.min() < 0 or array.max() > 1:
            raise ValueError(f"{name} must be bool (or 0/1 integers), got {array.dtype}")
        array = array.astype(bool)
    return array


def reference_point_px(
    object_mask: np.ndarray, grasp_px: tuple[float, float] | None
) -> tuple[float, float]:
    """The grasp point (x, y) if given (checked to lie on the mask's grid), else the centroid."""
    mask = as_mask(object_mask, "object_mask")
    if grasp_px is None:
        rows, cols = np.nonzero(mask)
        if rows.size == 0:
            raise ValueError("object_mask is empty (no True pixel)")
        return float(cols.mean()), float(rows.mean())
    gx, gy = (float(v) for v in grasp_px)
    h, w = mask.shape
    if not (
        math.isfinite(gx) and math.isfinite(gy) and -0.5 <= gx <= w - 0.5 and -0.5 <= gy <= h - 0.5
    ):
        raise ValueError(f"grasp point ({gx}, {gy}) px lies outside the {w}x{h} px object mask")
    return gx, gy


def _disc(radius_px: int) -> np.ndarray:
    """All offsets within ``radius_px`` (centre to centre) of the middle, as a uint8 kernel."""
    r = np.arange(-radius_px, radius_px + 1)
    return ((r[:, None] ** 2 + r[None, :] ** 2) <= radius_px**2).astype(np.uint8)


def dilate_disc(mask: np.ndarray, radius_px: int) -> np.ndarray:
    """``mask`` grown by a disc of ``radius_px`` (all cells within it, centre to centre)."""
    if radius_px <= 0:
        return mask.copy()
    return cv2.dilate(mask, _disc(radius_px))


def _band_corners_px(
    centre_xy: tuple[float, float], axis_rad: float, gripper: GripperSpec, mm_per_px: float
) -> np.ndarray:
    """The fingers' band: (opening + 2 thickness) along the axis, finger width across."""
    length = gripper.opening_mm + 2 * gripper.finger_thickness_mm
    return _rectangle_px(centre_xy, axis_rad, length, gripper.finger_width_mm, mm_per_px)


def _palm_corners_px(
    centre_xy: tuple[float, float], axis_rad: float, gripper: GripperSpec, mm_per_px: float
) -> np.ndarray:
    assert gripper.palm_length_mm is not None and gripper.palm_width_mm is not None
    return _rectangle_px(
        centre_xy, axis_rad, gripper.palm_length_mm, gripper.palm_width_mm, mm_per_px
    )


def _rectangle_px(
    centre_xy: tuple[float, float],
    axis_rad: float,
    length_mm: float,
    width_mm: float,
    mm_per_px: float,
) -> np.ndarray:
    half_len = length_mm / 2 / mm_per_px
    half_wid = width_mm / 2 / mm_per_px
    along = np.array([math.cos(axis_rad), math.sin(axis_rad)])
    across = np.array([-along[1], along[0]])
    c = np.asarray(centre_xy)
    return np.array(
        [
            c + sa * half_len * along + sb * half_wid * across
            for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))
        ]
    )


_PIXEL_SQUARE = np.array([(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)])


def _fill_polygon(shape: tuple[int, int], corners_xy: np.ndarray) -> np.ndarray:
    """Every cell the convex polygon touches (conservative rasterisation): the cells whose
    centres lie in the polygon grown by a pixel square (the Minkowski sum), so each point of
    the gripper's band or palm lies in a marked cell, never half a pixel outside all of them."""
    grown = (corners_xy[:, None, :] + _PIXEL_SQUARE[None, :, :]).reshape(-1, 2)
    shift = 8
    out = np.zeros(shape, np.uint8)
    pts = np.round(grown * (1 << shift)).astype(np.int32)
    cv2.fillPoly(out, [cv2.convexHull(pts)], 1, lineType=cv2.LINE_8, shift=shift)
    return out


# --- symmetry and rotations ---------------------------------------------------------------------


def rotate(
    canvas: np.ndarray,
    centre_xy: tuple[float, float],
    yaw_rad: float,
    interpolation: int,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """``canvas`` turned by ``yaw_rad`` about ``centre_xy`` (+x towards +y), same size."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    cx, cy = centre_xy
    m = np.array([[c, -s, cx - c * cx + s * cy], [s, c, cy - s * cx - c * cy]])
    size = canvas.shape[1], canvas.shape[0]
    return cv2.warpAffine(canvas, m, size, dst=out, flags=interpolation, borderValue=0)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.count_nonzero(a | b)
    return np.count_nonzero(a & b) / union if union else 1.0


def detect_symmetry(mask: np.ndarray, *, iou_threshold: float = 0.95) -> Symmetry:
    """Rotational symmetry of ``mask`` about its centroid, by IoU of rotated copies.

    The centre does not matter for the search (every translation is tried), only whether
    rotated copies coincide; for a symmetric shape the centroid is the centre of symmetry.
    """
    m = as_mask(mask, "mask")
    rows, cols = np.nonzero(m)
    if rows.size == 0:
        raise ValueError("mask is empty (no True pixel)")
    cx, cy = float(cols.mean()), float(rows.mean())
    reach = int(math.ceil(np.hypot(np.abs(cols - cx) + 1, np.abs(rows - cy) + 1).max())) + 2
    x0, y0 = int(math.floor(cx)) - reach, int(math.floor(cy)) - reach
    side = 2 * reach + 2
    canvas = np.zeros((side, side), np.uint8)
    canvas[rows - y0, cols - x0] = 1
    centre = (cx - x0, cy - y0)

    def iou_at(deg: float) -> float:
        rotated = rotate(canvas, centre, math.radians(deg), cv2.INTER_NEAREST)
        return _iou(canvas.astype(bool), rotated.astype(bool))

    if all(iou_at(d) >= iou_threshold for d in _CIRCULAR_TEST_DEG):
        return Symmetry.CIRCULAR
    if iou_at(180.0) >= iou_threshold:
        return Symmetry.HALF_TURN
    return Symmetry.NONE


def half_turn_symmetric(
    mask: np.ndarray, about_xy: tuple[float, float], *, iou_threshold: float = 0.95
) -> bool:
    """Whether half a turn about ``about_xy`` (pixel x, y; a grasp point) maps ``mask`` onto
    itself (IoU). Then the held object may turn by the planned yaw or half a turn less: the
    footprint is the same, and so are the gripper's band and palm (centred on that point)."""
    m = as_mask(mask, "mask").astype(np.uint8)
    ax, ay = about_xy
    h, w = m.shape
    # A canvas centred on the point, large enough for the mask turned about it.
    reach = int(math.ceil(max(ax + 1, w - ax, ay + 1, h - ay))) + 1
    x0, y0 = int(math.floor(ax)) - reach, int(math.floor(ay)) - reach
    canvas = np.zeros((2 * reach + 2, 2 * reach + 2), np.uint8)
    canvas[-y0 : -y0 + h, -x0 : -x0 + w] = m
    turned = rotate(canvas, (ax - x0, ay - y0), math.pi, cv2.INTER_NEAREST)
    return _iou(canvas.astype(bool), turned.astype(bool)) >= iou_threshold


def rotation_yaws_rad(step_deg: float, symmetry: Symmetry) -> np.ndarray:
    """The yaws searched: a full turn, half a turn (when the step divides 180 deg), or one."""
    if symmetry is Symmetry.CIRCULAR:
        return np.zeros(1)
    turns = 180.0 / step_deg
    halves = symmetry is Symmetry.HALF_TURN and abs(turns - round(turns)) < 1e-6
    count = round((180.0 if halves else 360.0) / step_deg)
    return np.radians(np.arange(count) * step_deg)


# --- kernels ------------------------------------------------------------------------------------


def build_kernels(
    object_mask: np.ndarray,
    *,
    grasp_px: tuple[float, float] | None = None,
    grasp_axis_rad: float = 0.0,
    gripper: GripperSpec | None = None,
    config: PackingConfig = PackingConfig(),
) -> FootprintKernels:
    """Rotate the object (and gripper band) for every searched yaw; dilate by the margin.

    Rotation is nearest-neighbour of the canvas grown by one pixel (3x3), which contains the
    bilinear ">0" rotation, so a rotated footprint never shrinks; multiples of 90 deg are exact.
    """
    mask = as_mask(object_mask, "object_mask")
    if not mask.any():
        raise ValueError("object_mask is empty (no True pixel)")
    gx, gy = reference_point_px(mask, grasp_px)
    if not math.isfinite(grasp_axis_rad):
        raise ValueError(f"grasp_axis_rad must be finite, got {grasp_axis_rad}")
    rows, cols = np.nonzero(mask)
    margin = config.margin_px
    reach = margin + max(1, math.ceil(config.contact_ring_mm / config.mm_per_px - 1e-9))
    contours, _ = cv2.findContours(
        mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
    )
    boundary = np.vstack([c.reshape(-1, 2) for c in contours]).astype(float)
    points = (boundary[:, None, :] + _PIXEL_CORNERS).reshape(-1, 2)
    # The canvas centre lies in the object's hull, so it is inside the tray when the body is.
    (cx, cy), _ = cv2.minEnclosingCircle(points.astype(np.float32))
    ox, oy = round(cx), round(cy)  # the object-mask pixel at the canvas centre
    palm = gripper is not None and gripper.has_palm
    if gripper is not None:
        band_xy = _band_corners_px((gx, gy), grasp_axis_rad, gripper, config.mm_per_px)
        points = np.vstack([points, band_xy])
    if palm:
        palm_xy = _palm_corners_px((gx, gy), grasp_axis_rad, gripper, config.mm_per_px)
        points = np.vstack([points, palm_xy])
    radius = (
        math.ceil(np.hypot(points[:, 0] - ox, points[:, 1] - oy).max())
        + max(reach, config.wall_margin_px)
        + 2
    )
    side = 2 * radius + 1
    reference = (radius + gx - ox, radius + gy - oy)

    obj0 = np.zeros((side, side), np.uint8)
    obj0[rows - oy + radius, cols - ox + radius] = 1
    band0 = np.zeros_like(obj0)
    if gripper is not None:
        corners = _band_corners_px(reference, grasp_axis_rad, gripper, config.mm_per_px)
        band0 = _fill_polygon((side, side), corners)
    palm0 = np.zeros_like(obj0)
    if palm:
        palm0 = _fill_polygon(
            (side, side), _palm_corners_px(reference, grasp_axis_rad, gripper, config.mm_per_px)
        )
    body0 = dilate_disc(obj0, margin)
    union0 = body0 | dilate_disc(band0, margin)
    ring0 = dilate_disc(obj0, reach) & (1 - union0)
    parts = (
        (body0, KernelPart.BODY),
        (union0, KernelPart.UNION),
        (ring0, KernelPart.RING),
        (dilate_disc(palm0, config.palm_margin_px), KernelPart.HAND),
        (dilate_disc(obj0, config.wall_margin_px), KernelPart.WALL),
    )
    exact = np.bitwise_or.reduce([plane * np.uint8(part) for plane, part in parts])
    square = np.ones((3, 3), np.uint8)
    grown = np.bitwise_or.reduce(
        [cv2.dilate(plane * np.uint8(part), square) for plane, part in parts]
    )

    symmetry = detect_symmetry((obj0 | band0 | palm0) > 0, iou_threshold=config.symmetry_iou)
    yaws = rotation_yaws_rad(config.rotation_step_deg, symmetry)
    flags = np.empty((yaws.size, side, side), np.uint8)
    centre = (float(radius), float(radius))
    for i, yaw in enumerate(yaws):
        quarter = abs(math.remainder(float(yaw), math.pi / 2)) < 1e-9
        rotate(exact if quarter else grown, centre, float(yaw), cv2.INTER_NEAREST, out=flags[i])
    body_box = _boxes(flags, KernelPart.WALL) - radius
    reach_box = _boxes(flags, KernelPart.UNION | KernelPart.RING | KernelPart.HAND) - radius
    return FootprintKernels(
        yaws_rad=yaws,
        symmetry=symmetry,
        radius_px=radius,
        reference_px=reference,
        flags=flags,
        object0=obj0 * 255,
        band0=band0 * 255,
        body_box=body_box,
        overhang_px=_overhang_px(body_box, reach_box),
        size_mm=(
            (cols.max() - cols.min() + 1) * config.mm_per_px,
            (rows.max() - rows.min() + 1) * config.mm_per_px,
        ),
    )


def _overhang_px(body_box: np.ndarray, reach_box: np.ndarray) -> tuple[int, int]:
    """How far (rows, cols) ``reach_box`` sticks out of ``body_box`` at most, over rotations."""
    rows = np.maximum(body_box[:, 0] - reach_box[:, 0], reach_box[:, 1] - body_box[:, 1])
    cols = np.maximum(body_box[:, 2] - reach_box[:, 2], reach_box[:, 3] - body_box[:, 3])
    return max(0, int(rows.max())), max(0, int(cols.max()))  # (less: the wall margin's box)


def _boxes(flags: np.ndarray, parts: int) -> np.ndarray:
    """(n, 4) row_min, row_max, col_min, col_max of the cells carrying any of ``parts``."""
    any_row = (np.bitwise_or.reduce(flags, axis=2) & parts) != 0
    any_col = (np.bitwise_or.reduce(flags, axis=1) & parts) != 0
    k = flags.shape[1]
    return np.stack(
        [
            any_row.argmax(axis=1),
            k - 1 - any_row[:, ::-1].argmax(axis=1),
            any_col.argmax(axis=1),
            k - 1 - any_col[:, ::-1].argmax(axis=1),
        ],
        axis=1,
    )


def paste(
    kernel: np.ndarray, radius: int, row: int, col: int, shape: tuple[int, int]
) -> np.ndarray:
    """The kernel with its centre at (row, col) in a bool array of ``shape`` (clipped)."""
    out = np.zeros(shape, bool)
    k = kernel.shape[0]
    top, left = row - radius, col - radius
    rs = slice(max(top, 0), max(min(top + k, shape[0]), 0))
    cs = slice(max(left, 0), max(min(left + k, shape[1]), 0))
    out[rs, cs] = kernel[rs.start - top : rs.stop - top, cs.start - left : cs.stop - left]
    return out
