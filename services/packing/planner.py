"""The planner: a tray mask and an object mask in, a ``Placement`` (or why there is none) out."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import cv2
import numpy as np

from services.packing.config import GripperSpec, PackingConfig, SearchMode, Symmetry
from services.packing.kernels import (
    FootprintKernels,
    KernelPart,
    as_mask,
    build_kernels,
    paste,
    rotate,
)
from services.packing.search import search_placement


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


# A search of the kernels' placements on the occupied cells: (occupied, kernels, config, high)
# to the best verified (score, rotation index, row, col), or None (``search_placement``).
PlacementSearch = Callable[
    [np.ndarray, FootprintKernels, PackingConfig, np.ndarray | None],
    tuple[float, int, int, int] | None,
]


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
    return plan_with(
        search_placement,
        free_mask,
        object_mask,
        grasp_px=grasp_px,
        grasp_axis_rad=grasp_axis_rad,
        gripper=gripper,
        high_mask=high_mask,
        config=config,
    )


def plan_with(
    search: PlacementSearch,
    free_mask: np.ndarray,
    object_mask: np.ndarray,
    *,
    grasp_px: tuple[float, float] | None = None,
    grasp_axis_rad: float = 0.0,
    gripper: GripperSpec | None = None,
    high_mask: np.ndarray | None = None,
    config: PackingConfig = PackingConfig(),
) -> Placement:
    """``plan_placement`` with ``search`` finding the placement: the masks checked, the kernels
    built, and what ``search`` found (or why nothing fits) as a ``Placement``."""
    free = as_mask(free_mask, "free_mask")
    high = None if high_mask is None else as_mask(high_mask, "high_mask")
    kernels = build_kernels(
        object_mask,
        grasp_px=grasp_px,
        grasp_axis_rad=grasp_axis_rad,
        gripper=gripper,
        config=config,
    )
    found = search(~free, kernels, config, high)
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
    obj = rotate(kernels.object0, centre, yaw, cv2.INTER_LINEAR) > 0
    band = rotate(kernels.band0, centre, yaw, cv2.INTER_LINEAR) > 0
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
        footprint=paste(obj, r, row, col, tray_shape),
        clearance=paste(band, r, row, col, tray_shape),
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
