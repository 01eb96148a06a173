"""Closing the loop after a placement (the tidy-up paper's future work): where did it land?

The tray masks before and after the placement are both in the tray frame (each from its own
frame's detected corners), so they compare cell by cell. The object's observed footprint is the
cells that were free before and are taken after, within ``search_mm`` of the planned footprint
(farther away, a change is another view's occlusion, not this object). Its offset is the
centroid of those cells minus the planned footprint's centroid; its coverage how much of the
plan they fill, and its moved coverage how much of the plan moved by that offset they fill
(an upright object that landed off its plan fills its moved footprint, not its plan: a can
4 cm off covers 21-29 % of the plan). A tall object hides part of its own footprint from the
side, so the offset is a lower bound on how well the view can tell: at 640 x 480 and ~1 m it
is good to ~5-10 mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class PlacementOffset:
    dx_mm: float  # tray frame: seen centroid minus planned centroid
    dy_mm: float
    seen_x_mm: float  # tray frame: the seen centroid
    seen_y_mm: float
    seen_cells: int
    coverage: float  # fraction of the planned footprint seen taken
    moved_coverage: float  # the same for the planned footprint moved by the offset

    @property
    def error_mm(self) -> float:
        return math.hypot(self.dx_mm, self.dy_mm)


def placement_offset(
    before_free: np.ndarray,
    after_free: np.ndarray,
    planned: np.ndarray,
    mm_per_px: float,
    *,
    search_mm: float = 60.0,
    min_cells: int = 20,
) -> PlacementOffset | None:
    """The placed object's offset from the plan (tray-frame masks, True = free), or None when
    too few new cells are seen near the plan."""
    if not (before_free.shape == after_free.shape == planned.shape):
        raise ValueError(
            f"masks differ in shape: {before_free.shape}, {after_free.shape}, {planned.shape}"
        )
    if not planned.any():
        raise ValueError("the planned footprint is empty")
    r = max(1, round(search_mm / mm_per_px))
    near = cv2.dilate(
        planned.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1,) * 2)
    ).astype(bool)
    new = before_free & ~after_free & near
    if new.sum() < min_cells:
        return None
    ys, xs = np.nonzero(new)
    py, px = np.nonzero(planned)
    dx, dy = float(xs.mean() - px.mean()), float(ys.mean() - py.mean())
    shift = np.array([[1.0, 0.0, round(dx)], [0.0, 1.0, round(dy)]])
    h, w = planned.shape
    moved = cv2.warpAffine(planned.astype(np.uint8), shift, (w, h), flags=cv2.INTER_NEAREST) > 0
    return PlacementOffset(
        dx_mm=dx * mm_per_px,
        dy_mm=dy * mm_per_px,
        seen_x_mm=(float(xs.mean()) + 0.5) * mm_per_px,
        seen_y_mm=(float(ys.mean()) + 0.5) * mm_per_px,
        seen_cells=int(new.sum()),
        coverage=float((new & planned).sum() / planned.sum()),
        moved_coverage=float((new & moved).sum() / max(1, moved.sum())),
    )
