"""Score perception against simulator ground truth (the only code allowed to read it).

* Tray corners: the true inner rim corners come from the built world's tray (centre, yaw,
  floor height) and the tray's size in ``layouts/trays.yaml``; each perceived corner is
  matched to a true one (Hungarian, on 3D distance) and the error is reported in mm.
* Object footprints: every catalog part of an object is taken at the object's true pose
  (boxes by their 8 corners, cylinders by two rims of 360 points), projected to the floor
  and its convex hull rasterised exactly (cell centres inside all half-planes). The union
  over parts is the true footprint; IoU is computed on a grid shared with the perceived mask.
* Tray mask: the true occupied area is the union of the footprints of the objects resting on
  the tray, in the true tray frame; the perceived mask is read back through the *perceived*
  tray frame (so a corner error shows up as a mask error, as it would for the packer).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import ConvexHull

from services.common.geometry import rot_z, rpy_to_matrix
from services.world.trays import TraySize, load_trays
from services.perception.masks import TopDownMask, grid_around
from services.perception.tray import TrayState, tray_grid
from services.world.spec import ObjectModel, Part, Shape
from services.sim.world import World

RIM_POINTS = 360  # cylinder rims: the polygon's area is within 0.005% of the circle's


# --- geometry of the truth -----------------------------------------------------------------
def _part_hull_points(part: Part) -> np.ndarray:
    if part.shape is Shape.BOX:
        h = np.asarray(part.size_m) / 2
        pts = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    else:
        a = np.linspace(0, 2 * np.pi, RIM_POINTS, endpoint=False)
        ring = np.stack([np.cos(a), np.sin(a)], 1) * part.radius_m
        hz = part.height_m / 2
        pts = np.concatenate([np.c_[ring, np.full(len(a), -hz)], np.c_[ring, np.full(len(a), hz)]])
    return pts @ rpy_to_matrix(np.deg2rad(part.rpy_deg)).T + np.asarray(part.xyz_m)


def footprint_polygons(model: ObjectModel, object_to_world: np.ndarray) -> list[np.ndarray]:
    """Convex polygons [K, 2] (world x, y, counter-clockwise), one per part, of the footprint."""
    polygons = []
    for part in model.parts:
        xy = (_part_hull_points(part) @ object_to_world[:3, :3].T + object_to_world[:3, 3])[:, :2]
        polygons.append(xy[ConvexHull(xy).vertices])
    return polygons


def rasterize(polygons: list[np.ndarray], grid: TopDownMask) -> np.ndarray:
    """Bool mask on ``grid``: cells whose centre lies inside any of the convex polygons."""
    out = np.zeros(grid.mask.shape, bool)
    h, w = out.shape
    for poly in polygons:
        px = grid.to_px(poly)
        c0, r0 = np.maximum(np.floor(px.min(axis=0)).astype(int), 0)
        c1, r1 = np.minimum(np.ceil(px.max(axis=0)).astype(int) + 1, (w, h))
        if c0 >= c1 or r0 >= r1:
            continue
        cols, rows = np.meshgrid(np.arange(c0, c1), np.arange(r0, r1))
        centres = grid.to_xy(np.stack([cols.ravel(), rows.ravel()], axis=1))
        edge = np.roll(poly, -1, axis=0) - poly
        inside = np.ones(len(centres), bool)
        for p0, e in zip(poly, edge, strict=True):  # left of every counter-clockwise edge
            inside &= e[0] * (centres[:, 1] - p0[1]) - e[1] * (centres[:, 0] - p0[0]) >= 0
        out[r0:r1, c0:c1] |= inside.reshape(rows.shape)
    return out


def object_to_world(world: World, name: str) -> np.ndarray:
    return world.objects[name][1].pose.to_transformation_matrix()


def true_footprint_polygons(world: World, name: str) -> list[np.ndarray]:
    placed, _ = world.objects[name]
    return footprint_polygons(world.catalog.objects[placed.type], object_to_world(world, name))


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


# --- objects -------------------------------------------------------------------------------
@dataclass(kw_only=True)
class ObjectScore:
    name: str
    type: str
    default_posture: bool
    detection: int | None  # index of the matched detection; None when not detected
    iou: float  # 0 when not detected


def footprint_iou(mask: TopDownMask, polygons: list[np.ndarray]) -> float:
    """IoU of a perceived world-frame mask and a true footprint, on a grid holding both."""
    rows, cols = np.nonzero(mask.mask)
    if len(rows) == 0:
        return 0.0
    corners = mask.to_xy(np.array([[cols.min(), rows.min()], [cols.max(), rows.max()]]))
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    truth = np.concatenate(polygons)
    if np.any(truth.max(axis=0) < lo) or np.any(truth.min(axis=0) > hi):
        return 0.0  # disjoint boxes
    grid = grid_around(np.concatenate([corners, truth]), mask.mm_per_px, margin_px=2)
    return _iou(mask.sample(grid.cell_centres_xy()), rasterize(polygons, grid))


def score_objects(world: World, masks: list[TopDownMask]) -> tuple[list[ObjectScore], int]:
    """Per true object on the floor, the footprint IoU of the detection matched to it
    (Hungarian on IoU, ``masks`` in detection order); and the number of detections matched to
    no object (false positives)."""
    names = [n for n, (p, _) in world.objects.items() if p.support == "floor"]
    polys = {n: true_footprint_polygons(world, n) for n in names}
    iou = np.array([[footprint_iou(m, polys[n]) for m in masks] for n in names]).reshape(
        len(names), len(masks)
    )
    rows, cols = linear_sum_assignment(-iou) if iou.size else (np.array([], int), np.array([], int))
    matched = {int(r): int(c) for r, c in zip(rows, cols, strict=True) if iou[r, c] > 0}
    scores = []
    for i, n in enumerate(names):
        placed, _ = world.objects[n]
        j = matched.get(i)
        scores.append(
            ObjectScore(
                name=n,
                type=placed.type,
                default_posture=placed.posture.is_default,
                detection=j,
                iou=float(iou[i, j]) if j is not None else 0.0,
            )
        )
    return scores, len(masks) - len(matched)


# --- tray ----------------------------------------------------------------------------------
@dataclass(kw_only=True, frozen=True)
class TrueTray:
    name: str  # the tray's furniture name (objects on it have ``support == name``)
    size: TraySize
    center_xy_m: np.ndarray
    yaw_rad: float
    floor_z_m: float

    def corners_m(self) -> np.ndarray:
        """Inner rim corners on the tray floor [4, 3] (any order: errors are matched)."""
        hw, hd = self.size.width_mm / 2000, self.size.depth_mm / 2000
        local = np.array([[-hw, hd], [hw, hd], [-hw, -hd], [hw, -hd]])
        xy = local @ rot_z(self.yaw_rad)[:2, :2].T + self.center_xy_m
        return np.c_[xy, np.full(4, self.floor_z_m)]

    def world_to_tray_xy(self, xy_m: np.ndarray) -> np.ndarray:
        return (np.asarray(xy_m) - self.center_xy_m) @ rot_z(self.yaw_rad)[:2, :2]

    def tray_to_world_xy(self, xy_m: np.ndarray) -> np.ndarray:
        return np.asarray(xy_m) @ rot_z(self.yaw_rad)[:2, :2].T + self.center_xy_m


def true_tray(world: World, tray_name: str) -> TrueTray:
    f = world.furniture[tray_name]
    if f.spec.tray is None:
        raise ValueError(f"furniture {tray_name!r} is not a tray")
    return TrueTray(
        name=tray_name,
        size=load_trays()[f.spec.tray],
        center_xy_m=np.asarray(f.center_m, float),
        yaw_rad=float(f.yaw_rad),
        floor_z_m=float(f.top_z_m),
    )


def corner_errors_mm(perceived_m: np.ndarray, truth_m: np.ndarray) -> np.ndarray:
    """For each perceived corner [4, 3], the 3D distance in mm to the true corner matched to
    it (Hungarian on distance, so a corner named differently is still compared)."""
    d = np.linalg.norm(perceived_m[:, None, :] - truth_m[None, :, :], axis=2)
    rows, cols = linear_sum_assignment(d)
    errors = np.empty(len(perceived_m))
    errors[rows] = d[rows, cols] * 1000.0
    return errors


@dataclass(kw_only=True)
class TrayMaskScore:
    occupied_iou: float  # perceived vs true area taken by objects on the tray
    free_iou: float  # perceived vs true free area
    true_occupied_fraction: float


def true_occupied(world: World, tray: TrueTray, grid: TopDownMask) -> np.ndarray:
    """Cells of ``grid`` (in the true tray frame) covered by an object resting on the tray."""
    polygons = []
    for name, (placed, _) in world.objects.items():
        if placed.support == tray.name:
            polygons += [tray.world_to_tray_xy(p) for p in true_footprint_polygons(world, name)]
    return rasterize(polygons, grid)


def score_tray_mask(world: World, tray_name: str, state: TrayState) -> TrayMaskScore:
    truth = true_tray(world, tray_name)
    grid = tray_grid(truth.size, state.free.mm_per_px)
    occupied_true = true_occupied(world, truth, grid)
    world_xy = truth.tray_to_world_xy(grid.cell_centres_xy().reshape(-1, 2))
    free_seen = state.free.sample(state.world_to_tray_xy(world_xy)).reshape(grid.mask.shape)
    return TrayMaskScore(
        occupied_iou=_iou(~free_seen, occupied_true),
        free_iou=_iou(free_seen, ~occupied_true),
        true_occupied_fraction=float(occupied_true.mean()),
    )
