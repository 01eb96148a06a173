"""The packing benchmark's tray and objects: the tidy-up tray (370 x 290 mm) and top-view
footprints of the tidy-up paper's YCB objects plus irregular ones, with the grasp each is held by.

Shared by ``bench.packing_timing`` and ``bench.packing_efficiency``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np

from services.packing.config import GripperSpec

TRAY_WIDTH_MM = 370.0
TRAY_DEPTH_MM = 290.0
RELEASE_CLEARANCE_MM = 20.0  # the gripper opens this much wider than the object to let go

Step = Callable[[], None]  # called once per unit of work (the CLI advances a progress bar)


def no_step() -> None:
    return None


def tray_shape(mm_per_px: float) -> tuple[int, int]:
    """The tray's free mask shape (rows, columns) at ``mm_per_px``."""
    return round(TRAY_DEPTH_MM / mm_per_px), round(TRAY_WIDTH_MM / mm_per_px)


def area_mm2(mask: np.ndarray, mm_per_px: float) -> float:
    return float(mask.sum()) * mm_per_px**2


def _px(mm: float, mm_per_px: float) -> float:
    return mm / mm_per_px


def _disc(diameter_mm: float, mm_per_px: float) -> np.ndarray:
    n = math.ceil(_px(diameter_mm, mm_per_px))
    c = (n - 1) / 2
    y, x = np.mgrid[:n, :n]
    return (x - c) ** 2 + (y - c) ** 2 <= (n / 2) ** 2


def _polygons(
    size_mm: tuple[float, float], polys_mm: list[np.ndarray], mm_per_px: float
) -> np.ndarray:
    w, h = (math.ceil(_px(v, mm_per_px)) for v in size_mm)
    out = np.zeros((h, w), np.uint8)
    for poly in polys_mm:  # one call per polygon: overlaps of one call would cancel out
        pts = np.round(poly / mm_per_px * 16).astype(np.int32)
        cv2.fillPoly(out, [pts], 1, lineType=cv2.LINE_8, shift=4)
    return out.astype(bool)


def _box_mm(x0: float, y0: float, w: float, h: float) -> np.ndarray:
    return np.array([[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h]])


def _rounded_rect(w_mm: float, h_mm: float, r_mm: float, mm_per_px: float) -> np.ndarray:
    mask = _polygons(
        (w_mm, h_mm),
        [_box_mm(r_mm, 0, w_mm - 2 * r_mm, h_mm), _box_mm(0, r_mm, w_mm, h_mm - 2 * r_mm)],
        mm_per_px,
    )
    d = _disc(2 * r_mm, mm_per_px)
    k = d.shape[0]
    for y0, x0 in (
        (0, 0),
        (0, mask.shape[1] - k),
        (mask.shape[0] - k, 0),
        (mask.shape[0] - k, mask.shape[1] - k),
    ):
        mask[y0 : y0 + k, x0 : x0 + k] |= d
    return mask


def _mug(mm_per_px: float) -> np.ndarray:
    body = _disc(80, mm_per_px)
    n = body.shape[0]
    handle_w, handle_h = math.ceil(_px(30, mm_per_px)), math.ceil(_px(12, mm_per_px))
    mask = np.zeros((n, n + handle_w), bool)
    mask[:, :n] = body
    top = (n - handle_h) // 2
    mask[top : top + handle_h, n - math.ceil(_px(4, mm_per_px)) : n + handle_w] = True
    return mask


def _banana(mm_per_px: float) -> np.ndarray:
    """Three 66 x 45 mm boxes along an arc, turned -20, 0, +20 deg: ~190 x 70 mm."""
    polys = []
    for i, deg in enumerate((-20.0, 0.0, 20.0)):
        a = math.radians(deg)
        centre = np.array([30 + 62 * i + 5, 22 + 24 * (1 - math.cos(a)) + 3])
        corners = np.array([[-33, -22.5], [33, -22.5], [33, 22.5], [-33, 22.5]])
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        polys.append(corners @ rot.T + centre)
    return crop(_polygons((200, 80), polys, mm_per_px))


def crop(mask: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(mask)
    return mask[rows.min() : rows.max() + 1, cols.min() : cols.max() + 1]


def footprint_masks(mm_per_px: float = 1.0) -> dict[str, np.ndarray]:
    """Top-view footprints of the benchmark objects (YCB sizes from the tidy-up paper)."""
    if mm_per_px <= 0:
        raise ValueError(f"mm_per_px must be > 0, got {mm_per_px}")
    return {
        "tomato_soup_can": _disc(66, mm_per_px),
        "coffee_can": _disc(102, mm_per_px),
        "chips_can": _disc(75, mm_per_px),
        "mustard_bottle": _rounded_rect(95, 58, 20, mm_per_px),
        "cracker_box": np.ones(
            (math.ceil(_px(60, mm_per_px)), math.ceil(_px(160, mm_per_px))), bool
        ),
        "l_shape": _polygons(
            (140, 140), [_box_mm(0, 90, 140, 50), _box_mm(0, 0, 50, 90)], mm_per_px
        ),
        "mug": _mug(mm_per_px),
        "banana": _banana(mm_per_px),
        "bowl": _disc(150, mm_per_px),
    }


def grasp_of(mask: np.ndarray, mm_per_px: float) -> tuple[tuple[float, float], float, GripperSpec]:
    """Grasp at the centroid across the narrow axis; the gripper opens to width + 20 mm."""
    rows, cols = np.nonzero(mask)
    cx, cy = float(cols.mean()), float(rows.mean())
    cov = np.cov(np.stack([cols - cx, rows - cy]))
    evals, evecs = np.linalg.eigh(cov)
    minor = evecs[:, 0] if evals[1] - evals[0] > 1e-6 * evals[1] else np.array([1.0, 0.0])
    axis = math.atan2(minor[1], minor[0])
    extent = (cols - cx) * minor[0] + (rows - cy) * minor[1]
    width_mm = (extent.max() - extent.min() + 1) * mm_per_px
    return (cx, cy), axis, GripperSpec(opening_mm=width_mm + RELEASE_CLEARANCE_MM)
