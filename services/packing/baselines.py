"""Baselines for the packing planner.

Fixed-point deposition (the tidy-up paper's Fig. 2): every object goes to a fixed spot - the tray
centre, or the next spot of a fixed grid - at yaw 0, whatever its shape and the tray's state.
Nothing is checked; the evaluator reports whether it collided or hung over the rim.

Direct search: the planner's search without FFTs. For every rotation the overlap count of every
translation is summed in the spatial domain: the kernel is split into row runs and each run's
count is a difference of a row-wise prefix sum of the occupancy, for all translations at once
(exact integers, O(runs x tray) per rotation instead of O(kernel x tray)). Same kernels, rotations,
feasibility rules and scores as ``plan_placement(..., search=exact)``; it is a timing baseline and
an independent check of the FFT path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.packing.config import GripperSpec, PackingConfig, ScoringRule
from services.packing.kernels import FootprintKernels, KernelPart, reference_point_px
from services.packing.planner import Placement, plan_with
from services.packing.search import first_verified, rank_translations


@dataclass(kw_only=True, frozen=True)
class Deposit:
    """Where fixed-point deposition put an object, and what went wrong."""

    x_px: float  # the object's centroid, tray-mask column
    y_px: float
    footprint: np.ndarray  # bool (H, W): the object's cells inside the tray
    collides: bool  # lands on an occupied cell (an object already there)
    out_of_tray: bool  # part of the object hangs outside the tray


def fixed_point_spots_px(
    tray_shape: tuple[int, int], *, grid: tuple[int, int] = (3, 2)
) -> list[tuple[float, float]]:
    """Spot centres (x, y px) of a ``grid`` = (columns, rows) over the tray, row by row.

    ``grid=(1, 1)`` is the tray centre.
    """
    columns, rows = grid
    if columns < 1 or rows < 1:
        raise ValueError(f"grid must be at least 1 x 1, got {grid}")
    h, w = tray_shape
    return [
        ((i + 0.5) * w / columns - 0.5, (j + 0.5) * h / rows - 0.5)
        for j in range(rows)
        for i in range(columns)
    ]


def deposit_fixed_point(
    free_mask: np.ndarray, object_mask: np.ndarray, spot_xy_px: tuple[float, float]
) -> Deposit:
    """Put the object's centroid on the spot at yaw 0 (nearest whole pixel), blind to the tray."""
    free = np.asarray(free_mask, bool)
    obj = np.asarray(object_mask, bool)
    cx, cy = reference_point_px(obj, None)
    dx, dy = round(spot_xy_px[0] - cx), round(spot_xy_px[1] - cy)
    rows, cols = np.nonzero(obj)
    rows, cols = rows + dy, cols + dx
    h, w = free.shape
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    footprint = np.zeros_like(free)
    footprint[rows[inside], cols[inside]] = True
    return Deposit(
        x_px=cx + dx,
        y_px=cy + dy,
        footprint=footprint,
        collides=bool((footprint & ~free).any()),
        out_of_tray=not bool(inside.all()),
    )


def direct_overlap_counts(
    occupied: np.ndarray, kernel: np.ndarray, centre: int, *, outside: bool
) -> np.ndarray:
    """Exact (H, W) counts of kernel cells on occupied cells, kernel centre at each tray cell.

    Cells beyond the tray count as occupied when ``outside`` is True (walls), else as free.
    """
    h, w = occupied.shape
    k = kernel.shape[0]
    padded = np.full((h + 2 * k, w + 2 * k), outside, np.int32)
    padded[k : k + h, k : k + w] = occupied
    prefix = np.zeros((padded.shape[0], padded.shape[1] + 1), np.int32)
    np.cumsum(padded, axis=1, out=prefix[:, 1:])
    edges = np.diff(np.pad(kernel.astype(np.int8), ((0, 0), (1, 1))), axis=1)
    counts = np.zeros((h, w), np.int32)
    for i, start in zip(*np.nonzero(edges == 1), strict=True):
        end = start + int(np.argmax(edges[i, start + 1 :] == -1)) + 1
        r0, a0, b0 = k - centre + i, k - centre + start, k - centre + end
        counts += prefix[r0 : r0 + h, b0 : b0 + w]
        counts -= prefix[r0 : r0 + h, a0 : a0 + w]
    return counts


def direct_search(
    occupied: np.ndarray,
    kernels: FootprintKernels,
    config: PackingConfig,
    high: np.ndarray | None = None,
) -> tuple[float, int, int, int] | None:
    """Best verified (score, rotation index, row, col), every rotation, no FFT."""
    h, w = occupied.shape
    rows, cols = np.arange(h), np.arange(w)
    candidates: list[tuple[float, int, int, int]] = []
    for j in range(len(kernels.yaws_rad)):
        union = kernels.planes(KernelPart.UNION, [j])[0]
        overlap = direct_overlap_counts(occupied, union, kernels.radius_px, outside=False)
        if high is not None:
            hand = kernels.planes(KernelPart.HAND, [j])[0]
            overlap += direct_overlap_counts(high, hand, kernels.radius_px, outside=False)
        contact = None
        if config.scoring is ScoringRule.MOST_CONTACT:
            ring = kernels.planes(KernelPart.RING, [j])[0]
            counts = direct_overlap_counts(occupied, ring, kernels.radius_px, outside=True)
            contact = (counts / max(int(ring.sum()), 1)).astype(np.float32)[None]
        ids = np.array([j])
        candidates += rank_translations(
            overlap[None], contact, ids, rows, cols, kernels, (h, w), config
        )
    candidates.sort(key=lambda cand: -cand[0])
    return first_verified(occupied, kernels, candidates, high)


def plan_placement_direct(
    free_mask: np.ndarray,
    object_mask: np.ndarray,
    *,
    grasp_px: tuple[float, float] | None = None,
    grasp_axis_rad: float = 0.0,
    gripper: GripperSpec | None = None,
    high_mask: np.ndarray | None = None,
    config: PackingConfig = PackingConfig(),
) -> Placement:
    """``plan_placement`` with the direct (non-FFT) search over the same rotations."""
    return plan_with(
        direct_search,
        free_mask,
        object_mask,
        grasp_px=grasp_px,
        grasp_axis_rad=grasp_axis_rad,
        gripper=gripper,
        high_mask=high_mask,
        config=config,
    )
