"""A packing plan drawn for inspection: a BGR image, optionally written as a PNG."""

from __future__ import annotations

import math
import os
from pathlib import Path

import cv2
import numpy as np

from services.packing.kernels import as_mask
from services.packing.planner import Placement


def draw_plan(
    free_mask: np.ndarray, placement: Placement, *, scale: int = 2, path: Path | None = None
) -> np.ndarray:
    """The plan as a BGR image (and a PNG at ``path``, written atomically).

    Free cells white, occupied grey, the placed object filled and outlined in green, the gripper
    clearance outlined in orange, the reference point as a cross, a caption with yaw and score
    (or the reason when infeasible).
    """
    free = as_mask(free_mask, "free_mask")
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
