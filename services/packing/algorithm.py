"""2D irregular packing by non-overlapping convolution (tidy-up paper III.E, its ref. [12]).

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

Feasibility
    The object dilated by the margin (a disc of ``margin_mm``) must lie on free cells, and dilated
    by the wall margin (``wall_margin_mm``, no less) inside the array, so every placed cell keeps
    more than the margin from other objects and more than the wall margin from the walls. With a
    gripper, its clearance band (``GripperSpec``: the region the fingers sweep while opening,
    rotated with the object), dilated by the same margin, must not cover occupied cells. The band
    *may overhang the tray walls*: the fingers hold the object near its top, far above the 15 mm
    rim, while other objects are as tall as the fingers' reach. With a palm (``GripperSpec``
    palm sizes) and a ``high`` mask (cells whose objects rise above the palm's lower face when
    the object touches down), the palm rectangle, dilated by ``palm_margin_mm``, must miss the
    high cells: it is counted by a second correlation added to the first.
    For every translation the overlap count of the kernels with occupied cells comes from an FFT
    correlation (``scipy.fft`` real FFTs, batched over rotations, tray transforms computed once per
    request); a count below 0.5 is zero (counts are integers). The body-inside-the-tray test is a
    bounding-box test per rotation. The chosen placement is re-checked with plain boolean logic.

Scoring (higher is better; ``ScoringRule``)
    bottom-left (default): pack towards the anchor corner. cost = depth extent + width_weight *
    width extent, each the distance from the anchor corner's wall to the far edge of the
    margin-dilated object; score = 1 - cost / (depth + width_weight * width), in pixels. The
    object slides into the corner and prefers the rotation that is thinnest along the depth, so
    rows fill along the anchor wall.
    most-contact: the fraction of a ring (``contact_ring_mm`` wide, just outside the margin) lying
    on walls or objects, plus 0.1 x the bottom-left score as a tie-break.

Search (``SearchMode``)
    exact: every rotation at full resolution over the whole tray.
    coarse-to-fine (default), with f = coarse_mm_per_px / mm_per_px (4):
    1. Conservative coarse search: a coarse cell is occupied if any of its fine cells is, and the
       coarse kernel is the OR-pool of the fine kernel aligned to the grid, so every
       coarse-feasible placement is fine-feasible. Its best is the incumbent.
    2. Optimistic bound: a second coarse kernel keeps only the cells the object covers whatever
       its sub-cell offset (AND over a (2f - 1)^2 window). A block of f x f fine positions where
       even that kernel collides holds no feasible placement; a block's score plus the most the
       score changes inside a block bounds the fine scores there. No block left: infeasible.
    3. Full resolution: the incumbent's rotation and the rotations whose bound beats it (highest
       first, at most ``refine_rotations``), over the window of blocks that can beat it. When all
       such rotations are in, the result is the exact search's; otherwise the best of those.
       (Most-contact has no such bound: the coarse ranking picks the rotations, whole tray.)
    4. If nothing is verified, the exact search runs. So "no feasible placement" is proven,
       by the bound or by the exact search.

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
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import IntFlag
from pathlib import Path

import cv2
import numpy as np
import scipy.fft as sfft

from services.packing.config import (
    Corner,
    GripperSpec,
    PackingConfig,
    ScoringRule,
    SearchMode,
    Symmetry,
)

_FREE_BELOW = 0.5  # an FFT overlap count below this is zero (counts are integers)
_CONTACT_TIEBREAK = 0.1
_CIRCULAR_TEST_DEG = (20.0, 45.0, 70.0, 90.0, 135.0)
_ROTATION_CHUNK = 12  # rotations per batched FFT at full resolution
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


@dataclass(kw_only=True, frozen=True)
class Placement:
    """A planned placement, or ``feasible=False`` with the reason."""

    feasible: bool
    x_px: float  # reference point, tray-mask column
    y_px: float  # reference point, tray-mask row
    yaw_rad: float
    x_mm: float  # reference point in the tray frame (top-left inner corner, x along the width)
    y_mm: float
    score: float
    reason: str
    rotations_searched: int
    symmetry: Symmetry
    footprint: np.ndarray | None  # bool (H, W): the placed object's cells (no margin)
    clearance: np.ndarray | None  # bool (H, W): the gripper band's cells inside the tray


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


@dataclass(kw_only=True, frozen=True)
class _Level:
    """One resolution of the search over a lattice of canvas-centre positions."""

    factor: int
    rows: np.ndarray  # fine canvas-centre row of each lattice row
    cols: np.ndarray
    origin: tuple[int, int]  # FFT index of lattice (0, 0)
    fft_shape: tuple[int, int]
    centre: int
    flags: np.ndarray  # kernel bit flags at this resolution (coarse: OR-pooled, conservative)
    bound_flags: np.ndarray | None  # coarse only: cells certainly covered (optimistic kernel)
    occ_fft: np.ndarray  # objects only; zeros beyond the tray (the band may overhang the walls)
    high_fft: np.ndarray | None  # objects above the palm's lower face (None: none, or no palm)
    wall_fft: np.ndarray | None  # objects and walls (ones beyond the tray), for contact


# --- inputs -------------------------------------------------------------------------------------


def _as_mask(mask: np.ndarray, name: str) -> np.ndarray:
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
    mask = _as_mask(object_mask, "object_mask")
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


def _rotate(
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
    m = _as_mask(mask, "mask")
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
        rotated = _rotate(canvas, centre, math.radians(deg), cv2.INTER_NEAREST)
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
    m = _as_mask(mask, "mask").astype(np.uint8)
    ax, ay = about_xy
    h, w = m.shape
    # A canvas centred on the point, large enough for the mask turned about it.
    reach = int(math.ceil(max(ax + 1, w - ax, ay + 1, h - ay))) + 1
    x0, y0 = int(math.floor(ax)) - reach, int(math.floor(ay)) - reach
    canvas = np.zeros((2 * reach + 2, 2 * reach + 2), np.uint8)
    canvas[-y0 : -y0 + h, -x0 : -x0 + w] = m
    turned = _rotate(canvas, (ax - x0, ay - y0), math.pi, cv2.INTER_NEAREST)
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
    mask = _as_mask(object_mask, "object_mask")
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
        _rotate(exact if quarter else grown, centre, float(yaw), cv2.INTER_NEAREST, out=flags[i])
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


# --- FFT correlation ----------------------------------------------------------------------------


def _max_pool(stack: np.ndarray, factor: int, pad_value: int) -> np.ndarray:
    """OR-pool the last two axes by ``factor`` (bool or bit flags), padding bottom/right."""
    *lead, h, w = stack.shape
    hp, wp = -(-h // factor) * factor, -(-w // factor) * factor
    padded = np.full((*lead, hp, wp), pad_value, stack.dtype)
    padded[..., :h, :w] = stack
    rows = padded[..., 0::factor, :].copy()
    for i in range(1, factor):
        rows |= padded[..., i::factor, :]
    out = rows[..., 0::factor].copy()
    for j in range(1, factor):
        out |= rows[..., j::factor]
    return out


def _and_pool(stack: np.ndarray, factor: int) -> np.ndarray:
    """AND over the windows [f*a - (f - 1), f*a + (f - 1)] of the last two axes (f = factor).

    Coarse kernel cell a is set iff the fine kernel covers that whole window, i.e. iff it covers
    coarse tray cell a for every sub-cell offset of the placement; outside the canvas is empty.
    """
    *lead, h, w = stack.shape
    ch, cw = -(-h // factor), -(-w // factor)
    pad = factor - 1
    padded = np.zeros((*lead, h + 2 * pad + factor, w + 2 * pad + factor), stack.dtype)
    padded[..., pad : pad + h, pad : pad + w] = stack
    rows = padded[..., 0 : factor * ch : factor, :].copy()
    for e in range(1, 2 * factor - 1):
        rows &= padded[..., e : e + factor * ch : factor, :]
    out = rows[..., 0 : factor * cw : factor].copy()
    for e in range(1, 2 * factor - 1):
        out &= rows[..., e : e + factor * cw : factor]
    return out


def _wrapped(kernels: np.ndarray, centre: int, fft_shape: tuple[int, int]) -> np.ndarray:
    """Kernels as float32 arrays of ``fft_shape`` with canvas index ``centre`` moved to index 0."""
    n, k, _ = kernels.shape
    out = np.zeros((n, *fft_shape), np.float32)
    lo, hi = slice(0, centre), slice(centre, k)
    a, b = k - centre, centre
    n0, n1 = fft_shape
    out[:, :a, :a] = kernels[:, hi, hi]
    out[:, :a, n1 - b :] = kernels[:, hi, lo]
    out[:, n0 - b :, :a] = kernels[:, lo, hi]
    out[:, n0 - b :, n1 - b :] = kernels[:, lo, lo]
    return out


def _grid_fft(
    occupied: np.ndarray, fft_shape: tuple[int, int], outside: bool, workers: int
) -> np.ndarray:
    grid = np.full(fft_shape, outside, np.float32)
    grid[: occupied.shape[0], : occupied.shape[1]] = occupied
    return sfft.rfft2(grid, workers=workers)


def _correlate(
    grid_fft: np.ndarray, kernels: np.ndarray, level: _Level, config: PackingConfig
) -> np.ndarray:
    """Overlap counts (n, *fft_shape): entry [j, r, c] = kernel j with its centre at (r, c)."""
    spectrum = sfft.rfft2(
        _wrapped(kernels, level.centre, level.fft_shape), workers=config.fft_workers
    )
    np.conjugate(spectrum, out=spectrum)
    spectrum *= grid_fft
    return sfft.irfft2(spectrum, s=level.fft_shape, workers=config.fft_workers)


def _overlap(level: _Level, flags: np.ndarray, config: PackingConfig) -> np.ndarray:
    """Collision counts of kernel flags (n, side, side): body and band on occupied cells, plus
    the palm on high cells."""
    overlap = _correlate(level.occ_fft, (flags & KernelPart.UNION) != 0, level, config)
    if level.high_fft is not None:
        overlap += _correlate(level.high_fft, (flags & KernelPart.HAND) != 0, level, config)
    return overlap


def _make_level(
    occupied: np.ndarray,
    kernels: FootprintKernels,
    factor: int,
    config: PackingConfig,
    window: tuple[int, int, int, int] | None = None,
    high: np.ndarray | None = None,
) -> _Level:
    """The tray's FFTs (once per request and level) and the kernels at ``factor``.

    ``window`` (full resolution only) limits the canvas-centre positions searched to rows
    [r0, r1] and columns [c0, c1]; the tray is cropped to what the kernels can reach from there.
    ``high`` (same shape as ``occupied``) are the cells the palm must miss.
    """
    use_high = high is not None and high.any() and bool((kernels.flags & KernelPart.HAND).any())
    h, w = occupied.shape
    over_rows, over_cols = kernels.overhang_px
    radius = kernels.radius_px
    contact = config.scoring is ScoringRule.MOST_CONTACT
    if factor == 1:
        r0, r1, c0, c1 = window if window is not None else (0, h - 1, 0, w - 1)
        g0, g1 = max(0, r0 - radius), min(h, r1 + radius + 1)
        k0, k1 = max(0, c0 - radius), min(w, c1 + radius + 1)
        grid = wall_grid = occupied[g0:g1, k0:k1]  # kernels reach no cell beyond the crop
        high_grid = high[g0:g1, k0:k1] if use_high else None
        flags, bound_flags, centre = kernels.flags, None, radius
        rows, cols, origin = np.arange(r0, r1 + 1), np.arange(c0, c1 + 1), (r0 - g0, c0 - k0)
    else:
        grid = _max_pool(occupied, factor, pad_value=False)
        wall_grid = _max_pool(occupied, factor, pad_value=True)
        high_grid = _max_pool(high, factor, pad_value=False) if use_high else None
        flags = _max_pool(kernels.flags, factor, pad_value=0)
        bound_flags = _and_pool(kernels.flags, factor)
        centre, phase = radius // factor, radius % factor
        rows = factor * np.arange((h - 1 - phase) // factor + 1) + phase
        cols = factor * np.arange((w - 1 - phase) // factor + 1) + phase
        origin = (0, 0)
        over_rows, over_cols = -(-over_rows // factor) + 2, -(-over_cols // factor) + 2
    side = flags.shape[1]
    fft_shape = (
        sfft.next_fast_len(max(grid.shape[0] + over_rows, side), real=True),
        sfft.next_fast_len(max(grid.shape[1] + over_cols, side), real=True),
    )
    return _Level(
        factor=factor,
        rows=rows,
        cols=cols,
        origin=origin,
        fft_shape=fft_shape,
        centre=centre,
        flags=flags,
        bound_flags=bound_flags,
        occ_fft=_grid_fft(grid, fft_shape, False, config.fft_workers),
        high_fft=(
            _grid_fft(high_grid, fft_shape, False, config.fft_workers)
            if high_grid is not None
            else None
        ),
        wall_fft=_grid_fft(wall_grid, fft_shape, True, config.fft_workers) if contact else None,
    )


# --- scoring and search -------------------------------------------------------------------------


def _bottom_left_cost(
    rows: np.ndarray,
    cols: np.ndarray,
    box: np.ndarray,
    tray_shape: tuple[int, int],
    config: PackingConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Separable bottom-left cost, (n, rows) and (n, cols), normalised so that they sum to <= 1."""
    h, w = tray_shape
    top = config.anchor in (Corner.TOP_LEFT, Corner.TOP_RIGHT)
    left = config.anchor in (Corner.TOP_LEFT, Corner.BOTTOM_LEFT)
    depth = rows[None, :] + box[:, 1, None] + 1 if top else h - (rows[None, :] + box[:, 0, None])
    width = cols[None, :] + box[:, 3, None] + 1 if left else w - (cols[None, :] + box[:, 2, None])
    norm = h + config.width_weight * w
    depth_cost = (depth / norm).astype(np.float32)
    width_cost = (config.width_weight * width / norm).astype(np.float32)
    return depth_cost, width_cost


def rank_translations(
    overlap: np.ndarray,
    contact: np.ndarray | None,
    rotation_ids: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    kernels: FootprintKernels,
    tray_shape: tuple[int, int],
    config: PackingConfig,
) -> list[tuple[float, int, int, int]]:
    """Each rotation's best feasible translation as (score, rotation index, row, col).

    ``overlap`` is (len(rotation_ids), len(rows), len(cols)) counts of band/body cells on
    occupied cells with the canvas centre at fine (rows[t], cols[u]); ``contact`` the fraction of
    ring cells on walls or objects (most-contact scoring only).
    """
    h, w = tray_shape
    box = kernels.body_box[rotation_ids]
    blocked = overlap >= _FREE_BELOW
    outside_rows = (rows[None, :] + box[:, 0, None] < 0) | (rows[None, :] + box[:, 1, None] >= h)
    outside_cols = (cols[None, :] + box[:, 2, None] < 0) | (cols[None, :] + box[:, 3, None] >= w)
    blocked |= outside_rows[:, :, None] | outside_cols[:, None, :]
    depth_cost, width_cost = _bottom_left_cost(rows, cols, box, tray_shape, config)
    score = 1.0 - depth_cost[:, :, None] - width_cost[:, None, :]
    if config.scoring is ScoringRule.MOST_CONTACT:
        if contact is None:
            raise ValueError("most-contact scoring needs the contact fractions")
        score = contact + np.float32(_CONTACT_TIEBREAK) * score
    np.copyto(score, -np.inf, where=blocked)
    flat = score.reshape(len(rotation_ids), -1)
    arg = flat.argmax(axis=1)
    best = flat[np.arange(len(rotation_ids)), arg]
    return [
        (
            float(best[j]),
            int(rotation_ids[j]),
            int(rows[arg[j] // cols.size]),
            int(cols[arg[j] % cols.size]),
        )
        for j in np.flatnonzero(np.isfinite(best))
    ]


def _search(
    level: _Level,
    kernels: FootprintKernels,
    rotation_ids: Sequence[int],
    tray_shape: tuple[int, int],
    config: PackingConfig,
) -> list[tuple[float, int, int, int]]:
    """FFT overlap for the given rotations at one level; their best translations, best first."""
    (o0, o1), lh, lw = level.origin, level.rows.size, level.cols.size
    candidates: list[tuple[float, int, int, int]] = []
    ids = np.asarray(rotation_ids, int)
    chunk = _ROTATION_CHUNK * level.factor**2
    for start in range(0, ids.size, chunk):
        sel = ids[start : start + chunk]
        flags = level.flags[sel]
        overlap = _overlap(level, flags, config)
        contact = None
        if level.wall_fft is not None:
            ring = (flags & KernelPart.RING) != 0
            contact = _correlate(level.wall_fft, ring, level, config)[:, o0 : o0 + lh, o1 : o1 + lw]
            contact /= np.maximum(ring.sum(axis=(1, 2)), 1)[:, None, None]
        overlap = overlap[:, o0 : o0 + lh, o1 : o1 + lw]
        candidates += rank_translations(
            overlap, contact, sel, level.rows, level.cols, kernels, tray_shape, config
        )
    return sorted(candidates, key=lambda cand: -cand[0])


def _upper_bounds(
    level: _Level,
    kernels: FootprintKernels,
    tray_shape: tuple[int, int],
    config: PackingConfig,
    incumbent: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Per rotation, an upper bound of the bottom-left score of any fine-feasible placement,
    and the window (r0, r1, c0, c1) of canvas-centre positions that may beat ``incumbent``.

    A coarse block (the f x f fine positions from a lattice point) can hold a feasible placement
    only if the optimistic kernel (cells the object certainly covers) misses every coarse cell
    with an occupied fine cell. A block's bound is its score plus the most the score changes
    within a block; -inf (and an empty window, r0 > r1) where no block can.
    """
    h, w = tray_shape
    f = level.factor
    t, u = np.arange(-1, level.rows.size), np.arange(-1, level.cols.size)  # -1: low edge
    rows, cols = f * t + level.rows[0], f * u + level.cols[0]
    slack = (f - 1) * (1 + config.width_weight) / (h + config.width_weight * w)
    n = len(kernels.yaws_rad)
    bounds = np.full(n, -np.inf)
    windows = np.tile([h, -1, w, -1], (n, 1))
    ids = np.arange(n)
    for start in range(0, n, _ROTATION_CHUNK * f**2):
        sel = ids[start : start + _ROTATION_CHUNK * f**2]
        overlap = _overlap(level, level.bound_flags[sel], config)[:, t][:, :, u]
        box = kernels.body_box[sel]
        lo, hi = np.maximum(rows, 0), np.minimum(rows + f - 1, h - 1)
        fit_rows = np.maximum(lo, -box[:, 0, None]) <= np.minimum(hi, h - 1 - box[:, 1, None])
        lo, hi = np.maximum(cols, 0), np.minimum(cols + f - 1, w - 1)
        fit_cols = np.maximum(lo, -box[:, 2, None]) <= np.minimum(hi, w - 1 - box[:, 3, None])
        possible = (overlap < _FREE_BELOW) & fit_rows[:, :, None] & fit_cols[:, None, :]
        depth_cost, width_cost = _bottom_left_cost(rows, cols, box, tray_shape, config)
        score = np.where(
            possible, 1.0 + slack - depth_cost[:, :, None] - width_cost[:, None, :], -np.inf
        )
        bounds[sel] = score.reshape(sel.size, -1).max(axis=1)
        promising = score > incumbent
        for j in np.flatnonzero(promising.any(axis=(1, 2))):
            block_rows = rows[promising[j].any(axis=1)]
            block_cols = cols[promising[j].any(axis=0)]
            windows[sel[j]] = (
                max(block_rows.min(), 0),
                min(block_rows.max() + f - 1, h - 1),
                max(block_cols.min(), 0),
                min(block_cols.max() + f - 1, w - 1),
            )
    return bounds, windows


def _refine_ids(
    hits: list[tuple[float, int, int, int]], bounds: np.ndarray, config: PackingConfig
) -> list[int]:
    """Bottom-left: the best coarse placement's rotation, then the rotations whose upper bound
    beats it, highest bound first; at most ``refine_rotations`` (when they all fit in, the
    result is the exact optimum)."""
    incumbent = hits[0][0] if hits else -np.inf
    ranked = [hits[0][1]] if hits else []
    for j in np.argsort(-bounds, kind="stable"):
        if bounds[j] > incumbent and int(j) not in ranked:
            ranked.append(int(j))
    return sorted(ranked[: config.refine_rotations])


def _refine(
    occupied: np.ndarray,
    kernels: FootprintKernels,
    hits: list[tuple[float, int, int, int]],
    bounds: np.ndarray,
    windows: np.ndarray,
    config: PackingConfig,
    high: np.ndarray | None = None,
) -> list[tuple[float, int, int, int]]:
    """Full-resolution candidates around the coarse result.

    Bottom-left: the refined rotations over the window of blocks that can beat the incumbent.
    Most-contact (no bound): the ``refine_rotations`` best coarse placements, each in a window
    of +-2 coarse cells around it.
    """
    shape = occupied.shape
    if config.scoring is ScoringRule.MOST_CONTACT:
        reach = 2 * config.coarse_factor
        refined = []
        for _score, rotation, row, col in hits[: config.refine_rotations]:
            window = (
                max(row - reach, 0),
                min(row + reach, shape[0] - 1),
                max(col - reach, 0),
                min(col + reach, shape[1] - 1),
            )
            level = _make_level(occupied, kernels, 1, config, window, high)
            refined += _search(level, kernels, [rotation], shape, config)
        return refined
    ids = _refine_ids(hits, bounds, config)
    box = windows[ids]
    box = box[box[:, 0] <= box[:, 1]]
    if box.size == 0:
        return []
    window = (
        int(box[:, 0].min()),
        int(box[:, 1].max()),
        int(box[:, 2].min()),
        int(box[:, 3].max()),
    )
    level = _make_level(occupied, kernels, 1, config, window, high)
    return _search(level, kernels, ids, shape, config)


def collides(
    occupied: np.ndarray,
    kernels: FootprintKernels,
    rotation: int,
    row: int,
    col: int,
    high: np.ndarray | None = None,
) -> bool:
    """Exact boolean check: body outside the tray, body/band on an occupied cell, or the palm
    on a high cell."""
    h, w = occupied.shape
    r0, r1, c0, c1 = (int(v) for v in kernels.body_box[rotation])
    if row + r0 < 0 or row + r1 >= h or col + c0 < 0 or col + c1 >= w:
        return True
    union = kernels.planes(KernelPart.UNION, [rotation])[0]
    if (_paste(union, kernels.radius_px, row, col, (h, w)) & occupied).any():
        return True
    if high is None:
        return False
    hand = kernels.planes(KernelPart.HAND, [rotation])[0]
    return bool((_paste(hand, kernels.radius_px, row, col, (h, w)) & high).any())


def _paste(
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


def first_verified(
    occupied: np.ndarray,
    kernels: FootprintKernels,
    candidates: list[tuple[float, int, int, int]],
    high: np.ndarray | None = None,
) -> tuple[float, int, int, int] | None:
    """The first candidate that passes the exact boolean check."""
    for cand in candidates:
        if not collides(occupied, kernels, cand[1], cand[2], cand[3], high):
            return cand
    return None


def search_placement(
    occupied: np.ndarray,
    kernels: FootprintKernels,
    config: PackingConfig,
    high: np.ndarray | None = None,
) -> tuple[float, int, int, int] | None:
    """Best verified (score, rotation index, row, col) of ``kernels`` on ``occupied``, or None.

    (row, col) is where the canvas centre pixel lands in the tray mask. ``high``: the cells
    the palm must miss (see the module docstring).
    """
    n = len(kernels.yaws_rad)
    if high is not None and high.shape != occupied.shape:
        raise ValueError(f"high mask {high.shape} must match the tray mask {occupied.shape}")
    if config.search is SearchMode.COARSE_TO_FINE and config.coarse_factor > 1:
        coarse = _make_level(occupied, kernels, config.coarse_factor, config, high=high)
        hits = _search(coarse, kernels, range(n), occupied.shape, config)
        incumbent = hits[0][0] if hits else -np.inf
        if config.scoring is ScoringRule.MOST_CONTACT:
            incumbent = np.inf  # the bounds are bottom-left bounds: no windows from them
        bounds, windows = _upper_bounds(coarse, kernels, occupied.shape, config, incumbent)
        if not np.isfinite(bounds).any():
            return None  # no coarse block can hold it: proven infeasible
        refined = _refine(occupied, kernels, hits, bounds, windows, config, high)
        ranked = sorted(refined + hits, key=lambda c: -c[0])
        found = first_verified(occupied, kernels, ranked, high)
        if found is not None:
            return found
    fine = _make_level(occupied, kernels, 1, config, high=high)
    return first_verified(
        occupied, kernels, _search(fine, kernels, range(n), occupied.shape, config), high
    )


# --- the planner --------------------------------------------------------------------------------


def plan_placement(
    free_mask: np.ndarray,
    object_mask: np.ndarray,
    *,
    grasp_px: tuple[float, float] | None = None,
    grasp_axis_rad: float = 0.0,
    gripper: GripperSpec | None = None,
    high_mask: np.ndarray | None = None,
    config: PackingConfig = PackingConfig(),
) -> Placement:
    """Where to put ``object_mask`` on the tray whose free cells are ``free_mask``.

    ``high_mask`` (bool, the tray's shape): cells taken by objects taller than the palm's
    lower face at touch-down; the gripper's palm must miss them (needs a palm in ``gripper``).
    """
    free = _as_mask(free_mask, "free_mask")
    high = None if high_mask is None else _as_mask(high_mask, "high_mask")
    kernels = build_kernels(
        object_mask,
        grasp_px=grasp_px,
        grasp_axis_rad=grasp_axis_rad,
        gripper=gripper,
        config=config,
    )
    found = search_placement(~free, kernels, config, high)
    if found is None:
        return infeasible_placement(free, kernels, gripper, config, high)
    score, rotation, row, col = found
    return placement_at(
        kernels, rotation, row, col, free.shape, score=score, mm_per_px=config.mm_per_px
    )


def placement_at(
    kernels: FootprintKernels,
    rotation: int,
    row: int,
    col: int,
    tray_shape: tuple[int, int],
    *,
    score: float,
    mm_per_px: float,
) -> Placement:
    """The ``Placement`` of rotation index ``rotation`` with its canvas centre at (row, col)."""
    r = kernels.radius_px
    yaw = float(kernels.yaws_rad[rotation])
    rx, ry = kernels.reference_px[0] - r, kernels.reference_px[1] - r
    x_px = col + math.cos(yaw) * rx - math.sin(yaw) * ry
    y_px = row + math.sin(yaw) * rx + math.cos(yaw) * ry
    centre = (float(r), float(r))
    obj = _rotate(kernels.object0, centre, yaw, cv2.INTER_LINEAR) > 0
    band = _rotate(kernels.band0, centre, yaw, cv2.INTER_LINEAR) > 0
    return Placement(
        feasible=True,
        x_px=x_px,
        y_px=y_px,
        yaw_rad=yaw,
        x_mm=(x_px + 0.5) * mm_per_px,
        y_mm=(y_px + 0.5) * mm_per_px,
        score=score,
        reason="",
        rotations_searched=len(kernels.yaws_rad),
        symmetry=kernels.symmetry,
        footprint=_paste(obj, r, row, col, tray_shape),
        clearance=_paste(band, r, row, col, tray_shape),
    )


def infeasible_placement(
    free: np.ndarray,
    kernels: FootprintKernels,
    gripper: GripperSpec | None,
    config: PackingConfig,
    high: np.ndarray | None = None,
) -> Placement:
    """``feasible=False`` with the reason: too big for the tray, no room, or the gripper."""
    h, w = free.shape
    n = len(kernels.yaws_rad)
    sym = "" if kernels.symmetry is Symmetry.NONE else f" ({kernels.symmetry.value} symmetric)"
    rotations = (
        f"any of {n} rotation{'s' if n > 1 else ''}{sym} with {config.margin_mm:g} mm margin"
        f" ({config.wall_margin_mm:g} mm to the walls)"
    )
    what = "object {:.0f}x{:.0f} mm".format(*kernels.size_mm)
    box = kernels.body_box
    if not ((box[:, 1] - box[:, 0] < h) & (box[:, 3] - box[:, 2] < w)).any():
        tray = f"{w * config.mm_per_px:.0f}x{h * config.mm_per_px:.0f} mm tray"
        reason = f"{what} does not fit in the {tray} in {rotations}"
    elif gripper is not None and _fits_without_gripper(free, kernels, config):
        reason = (
            f"{what} fits, but the gripper clearance ({gripper.opening_mm:g} mm opening, "
            f"{gripper.finger_width_mm:g} mm wide fingers"
            + (", palm over taller objects" if high is not None and gripper.has_palm else "")
            + f") hits other objects in {rotations}"
        )
    else:
        reason = f"no free space for {what} in {rotations} (tray {free.mean():.0%} free)"
    return Placement(
        feasible=False,
        x_px=math.nan,
        y_px=math.nan,
        yaw_rad=math.nan,
        x_mm=math.nan,
        y_mm=math.nan,
        score=-math.inf,
        reason=f"no feasible placement: {reason}",
        rotations_searched=n,
        symmetry=kernels.symmetry,
        footprint=None,
        clearance=None,
    )


def _fits_without_gripper(
    free: np.ndarray, kernels: FootprintKernels, config: PackingConfig
) -> bool:
    body = kernels.flags & KernelPart.BODY
    without = ~np.uint8(KernelPart.UNION | KernelPart.HAND)
    bare = replace(kernels, flags=(kernels.flags & without) | body * KernelPart.UNION)
    return search_placement(~free, bare, replace(config, search=SearchMode.EXACT)) is not None


# --- tray frame to world ------------------------------------------------------------------------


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


# --- drawing ------------------------------------------------------------------------------------


def draw_plan(
    free_mask: np.ndarray, placement: Placement, *, scale: int = 2, path: Path | None = None
) -> np.ndarray:
    """The plan as a BGR image (and a PNG at ``path``, written atomically).

    Free cells white, occupied grey, the placed object filled and outlined in green, the gripper
    clearance outlined in orange, the reference point as a cross, a caption with yaw and score
    (or the reason when infeasible).
    """
    free = _as_mask(free_mask, "free_mask")
    if scale < 1:
        raise ValueError(f"scale must be >= 1, got {scale}")
    tray = np.where(free, 255, 150).astype(np.uint8)
    image = cv2.cvtColor(np.kron(tray, np.ones((scale, scale), np.uint8)), cv2.COLOR_GRAY2BGR)
    if placement.feasible and placement.footprint is not None and placement.clearance is not None:
        big = np.kron(placement.footprint.astype(np.uint8), np.ones((scale, scale), np.uint8))
        image[big > 0] = (image[big > 0] * 0.4 + np.array([120, 220, 120]) * 0.6).astype(np.uint8)
        _outline(image, placement.footprint, scale, (0, 140, 0))
        _outline(image, placement.clearance, scale, (0, 140, 255))
        x, y = ((placement.x_px + 0.5) * scale, (placement.y_px + 0.5) * scale)
        cv2.drawMarker(image, (round(x), round(y)), (0, 0, 200), cv2.MARKER_CROSS, 6 * scale, 2)
        score = round(placement.score, 3) + 0.0  # no "-0.000"
        caption = (
            f"x {placement.x_mm:.1f} mm  y {placement.y_mm:.1f} mm  "
            f"yaw {math.degrees(placement.yaw_rad):.1f} deg  score {score:.3f}"
        )
        colour = (0, 0, 0)
    else:
        caption, colour = placement.reason, (0, 0, 200)
    bar = np.full((28, image.shape[1], 3), 255, np.uint8)
    cv2.putText(bar, caption, (6, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
    image = np.vstack([bar, image])
    if path is not None:
        _write_png(Path(path), image)
    return image


def _outline(image: np.ndarray, mask: np.ndarray, scale: int, colour: tuple[int, int, int]) -> None:
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    scaled = [(c * scale + scale // 2).astype(np.int32) for c in contours]
    cv2.drawContours(image, scaled, -1, colour, 2)


def _write_png(path: Path, image: np.ndarray) -> None:
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise OSError(f"could not encode {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data.tobytes())
    os.replace(tmp, path)
