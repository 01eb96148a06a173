"""Ground truth for container detection: each item's pixels, box centre and extent.

* Pixels: the renderer's entity per pixel (the camera driver's ``entity_ids``, the frame's
  own picture), one mask per item.
* Box: the item's catalog hull points at its true pose, in the container's frame (x along its
  columns, y across); the centre of their bounding box in the world, and its extent along the
  container's x (what a gripper closing along the columns spans) and y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.common.geometry import rot_z
from services.sim.world import World
from services.world.geometry import part_points


@dataclass(kw_only=True, frozen=True)
class TrueItem:
    name: str
    type: str
    mask: np.ndarray  # bool [H, W]: the item's pixels in the frame
    centre_m: np.ndarray  # [3] world: its hull's bounding-box centre (container frame)
    along_m: tuple[float, float]  # hull extent along the container's x (min, max), world-origin
    across_m: tuple[float, float]  # and along its y, in the container's frame
    upright: bool  # standing as placed (its z axis within 30 deg of the world's)


def true_items(
    world: World, entity_ids: np.ndarray, yaw_rad: float, names: list[str] | None = None
) -> list[TrueItem]:
    """The items ``names`` (default: every object in the world) as they are now; ``yaw_rad``
    is the container's yaw (its frame's x axis in the world)."""
    to_container = rot_z(yaw_rad)[:3, :3].T
    out = []
    for name in names if names is not None else list(world.objects):
        placed, entity = world.objects[name]
        pose = entity.pose.to_transformation_matrix().astype(np.float64)
        model = world.catalog.objects[placed.type]
        hull = np.concatenate([part_points(part, 90) for part in model.parts])
        hull_world = hull @ pose[:3, :3].T + pose[:3, 3]
        local = hull_world @ to_container.T  # container axes (origin: the world's)
        lo, hi = local.min(axis=0), local.max(axis=0)
        centre_local = 0.5 * (lo + hi)
        out.append(
            TrueItem(
                name=name,
                type=placed.type,
                mask=entity_ids == entity.per_scene_id,
                centre_m=to_container.T @ centre_local,
                along_m=(float(lo[0]), float(hi[0])),
                across_m=(float(lo[1]), float(hi[1])),
                upright=bool(pose[2, 2] > np.cos(np.deg2rad(30.0))),
            )
        )
    return out


MATCH_IOU = 0.5  # a found item is a true one's when their masks overlap this much


@dataclass(kw_only=True)
class ItemError:
    name: str
    column_ok: bool  # in the column of its type
    iou: float
    xy_mm: float  # its centre's horizontal error
    z_mm: float  # signed, found - true
    width_mm: float  # signed: found width along the columns - true extent
    off_axis_m: float  # horizontal distance of its true centre from the camera's axis


@dataclass(kw_only=True)
class GroupError:
    n: int
    xy_mm: float  # eq. 1 centroid against the mean of the true centres
    width_mm: float  # signed, against the true outer extent


@dataclass(kw_only=True)
class FrameScore:
    n_true: int  # items in view (upright and not)
    n_found: int  # regions the segmenter gave
    ious: list[float]  # per true item, its match's mask IoU (0: no match)
    columns_ok: bool  # every column's count and types right, the overturned left out
    problems: list[str]
    items: list[ItemError]
    groups: list[GroupError]
    overturned: int  # true items not upright
    overturned_left_out: int  # of them, left out
    upright_left_out: int  # upright items wrongly left out


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 0.0


def score_frame(result, truth: list[TrueItem], layout, camera_xy: np.ndarray) -> FrameScore:
    """A :class:`~services.perception.container_columns.ContainerResult` against the truth:
    found regions matched to true items by mask IoU (Hungarian), each column's count and
    types, the overturned left out, centre and width errors of items and groups."""
    from scipy.optimize import linear_sum_assignment

    truth = [t for t in truth if t.mask.any()]
    found = result.items
    iou = np.array([[_iou(f.mask, t.mask) for t in truth] for f in found]).reshape(
        len(found), len(truth)
    )
    match: dict[int, TrueItem] = {}  # found index -> true item
    ious = [0.0] * len(truth)
    if found and truth:
        for r, c in zip(*linear_sum_assignment(-iou), strict=True):
            if iou[r, c] >= MATCH_IOU:
                match[found[r].index] = truth[c]
                ious[c] = float(iou[r, c])
    problems = []
    # Slivers left out as a rim or wall (narrower than any product) are not counted.
    slivers = {o.item.index for o in result.left_out if o.item.width_m < layout.min_width_m}
    unmatched = len([f for f in found if f.index not in match and f.index not in slivers])
    if unmatched:
        problems.append(f"{unmatched} region(s) match no item")
    missed = sum(v == 0.0 for v in ious)
    if missed:
        problems.append(f"{missed} item(s) not found")
    left = {o.item.index for o in result.left_out}
    overturned = [t for t in truth if not t.upright]
    overturned_left_out = sum(1 for i, t in match.items() if not t.upright and i in left)
    upright_left_out = sum(1 for i, t in match.items() if t.upright and i in left)
    if overturned_left_out < len(overturned):
        problems.append(f"{len(overturned) - overturned_left_out} overturned item(s) kept")
    if upright_left_out:
        problems.append(f"{upright_left_out} upright item(s) left out")
    items, groups = [], []
    for column in result.columns:
        want = sum(1 for t in truth if t.upright and t.type == column.type)
        if len(column.items) != want:
            problems.append(f"{column.type}: {len(column.items)} found, {want} there")
        for item in column.items:
            t = match.get(item.index)
            if t is None:
                continue
            if t.type != column.type:
                problems.append(f"{t.name} ({t.type}) in the {column.type} column")
            items.append(
                ItemError(
                    name=t.name,
                    column_ok=t.type == column.type,
                    iou=float(iou[found.index(item), truth.index(t)]),
                    xy_mm=1e3 * float(np.linalg.norm(item.centre_m[:2] - t.centre_m[:2])),
                    z_mm=1e3 * float(item.centre_m[2] - t.centre_m[2]),
                    width_mm=1e3 * (item.width_m - (t.along_m[1] - t.along_m[0])),
                    off_axis_m=float(np.linalg.norm(t.centre_m[:2] - camera_xy)),
                )
            )
        for group in column.groups:
            ts = [match.get(i.index) for i in group.items]
            if any(t is None for t in ts):
                continue
            centre = np.mean([t.centre_m for t in ts], axis=0)
            extent = max(t.along_m[1] for t in ts) - min(t.along_m[0] for t in ts)
            groups.append(
                GroupError(
                    n=len(ts),
                    xy_mm=1e3 * float(np.linalg.norm(group.centroid_m[:2] - centre[:2])),
                    width_mm=1e3 * (group.width_m - extent),
                )
            )
    return FrameScore(
        n_true=len(truth),
        n_found=len(found),
        ious=ious,
        columns_ok=not problems,
        problems=problems,
        items=items,
        groups=groups,
        overturned=len(overturned),
        overturned_left_out=overturned_left_out,
        upright_left_out=upright_left_out,
    )
