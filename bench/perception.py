"""Perception accuracy over seeded scenes, scored by the evaluator against ground truth.

Per seed: the scene's search-area layout (and postures) comes from the seed; the objects the
scene rests on the tray are redrawn too — types from ``--tray-objects``, default postures,
random yaw and non-overlapping spots inside the tray. The robot looks at the search area
(object detection + Fig. 4 masks, IoU against each object's true footprint) and at the tray
(corner error against the true inner rim corners; dynamic tray mask IoU against the true
footprints of the objects on it). Perception sees only the rendered frames.

``stowbot bench perception`` prints the figures (a table, a progress bar).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import msgspec
import numpy as np

from services.perception.config import MaskConfig, TrayConfig
from services.perception.masks import object_mask
from services.perception.objects import detect_objects
from services.perception.tray import TrayNotFound, perceive_tray
from services.world.spec import ObjectPlacement, Pose2D, Posture, Scene, load_scene
from services.world.trays import load_trays, tray_name, tray_size

if TYPE_CHECKING:
    from services.sim.staging import Views

TIDYUP_TYPES = (
    "tomato_soup_can,coffee_can,chips_can,mustard_bottle,cracker_box,l_block,mug,banana,bowl"
)
TRAY_CLEARANCE_M = 0.01  # between footprints drawn on the tray, so dropped objects do not touch
TARGET_CORNER_MM = 5.0  # issue 3
TARGET_OBJECT_IOU = 0.85  # issue 3


@dataclass(kw_only=True)
class PerceptionFigures:
    seeds: list[int]  # the seeds scored
    scene: str = ""  # the scene the seeds were drawn from
    camera: tuple[int, int] = (0, 0)  # the head camera's width and height (px)
    skipped_seeds: list[tuple[int, str]] = field(default_factory=list)  # (seed, why)
    corner_errors_mm: list[float] = field(default_factory=list)  # 4 per located tray
    object_ious: list[float] = field(default_factory=list)  # per true object (0 = missed)
    object_default: list[bool] = field(default_factory=list)  # posture of each of those
    objects_true: int = 0
    objects_detected: int = 0
    false_positives: int = 0
    tray_occupied_ious: list[float] = field(default_factory=list)
    tray_free_ious: list[float] = field(default_factory=list)
    trays_missed: int = 0
    detect_s: list[float] = field(default_factory=list)
    tray_s: list[float] = field(default_factory=list)


def tray_objects_for_seed(spec: Scene, seed: int, types: list[str], tries: int = 1000) -> Scene:
    """The scene with its on-tray objects redrawn for ``seed`` (see the module docstring):
    whole draws are repeated until every footprint circle fits the tray clear of the others."""
    from services.common.geometry import rot_z
    from services.sim.layout import footprint_radius_m
    from services.world.spec import FurnitureKind, load_catalog

    catalog = load_catalog().objects
    trays = {f.name: load_trays()[f.tray] for f in spec.furniture if f.kind is FurnitureKind.TRAY}
    rng = np.random.default_rng([seed, 3])  # a stream apart from the layout's
    for _ in range(tries):
        objects: list[ObjectPlacement] = []
        taken: list[tuple[str, float, float, float]] = []  # support, x, y, radius
        for obj in spec.objects:
            if obj.support not in trays:
                objects.append(obj)
                continue
            half = np.array([trays[obj.support].width_mm, trays[obj.support].depth_mm]) / 2000.0
            kind = str(rng.choice(types))
            yaw = float(rng.uniform(-180.0, 180.0))
            radius = footprint_radius_m(catalog[kind], rot_z(np.deg2rad(yaw)))
            if np.any(half <= radius):
                raise ValueError(
                    f"a {kind} (footprint radius {radius:.3f} m) never fits {obj.support!r}"
                )
            x, y = rng.uniform(-(half - radius), half - radius)
            taken.append((obj.support, float(x), float(y), radius))
            pose = Pose2D(x_m=float(x), y_m=float(y), yaw_deg=yaw)
            objects.append(
                msgspec.structs.replace(obj, type=kind, posture=Posture.DEFAULT, pose=pose)
            )
        clear = all(
            s1 != s2 or np.hypot(x1 - x2, y1 - y2) >= r1 + r2 + TRAY_CLEARANCE_M
            for i, (s1, x1, y1, r1) in enumerate(taken)
            for (s2, x2, y2, r2) in taken[i + 1 :]
        )
        if clear:
            return msgspec.structs.replace(spec, objects=objects)
    raise ValueError(f"seed {seed}: the objects drawn for the tray do not fit it in {tries} tries")


def score_seed(views: Views, mm_per_px: float, figures: PerceptionFigures) -> None:
    """Render the search area and the tray of a built world, perceive, score into ``figures``."""
    from services.evaluator.perception import (
        corner_errors_mm,
        score_objects,
        score_tray_mask,
        true_tray,
    )

    spec = views.world.spec
    frame = views.capture_objects()
    t0 = time.perf_counter()
    found = detect_objects(frame).objects
    masks = [object_mask(o.points_world, MaskConfig(mm_per_px=mm_per_px)) for o in found]
    figures.detect_s.append(time.perf_counter() - t0)
    scores, false_positives = score_objects(views.world, masks)
    figures.object_ious += [s.iou for s in scores]
    figures.object_default += [s.default_posture for s in scores]
    figures.objects_true += len(scores)
    figures.objects_detected += sum(s.detection is not None for s in scores)
    figures.false_positives += false_positives

    name = tray_name(spec, None)
    size = tray_size(spec, name, load_trays())
    frame = views.capture_tray(name)
    t0 = time.perf_counter()
    try:
        state = perceive_tray(frame, size, config=TrayConfig(mask=MaskConfig(mm_per_px=mm_per_px)))
    except TrayNotFound:
        figures.trays_missed += 1
        return
    figures.tray_s.append(time.perf_counter() - t0)
    truth = true_tray(views.world, name)
    figures.corner_errors_mm += corner_errors_mm(
        state.tray.corners_world_m, truth.corners_m()
    ).tolist()
    mask_score = score_tray_mask(views.world, name, state)
    figures.tray_occupied_ious.append(mask_score.occupied_iou)
    figures.tray_free_ious.append(mask_score.free_iou)


def unknown_types(types: list[str]) -> list[str]:
    """Those of ``types`` the object catalog does not have (sorted)."""
    from services.world.spec import load_catalog

    return sorted(set(types) - set(load_catalog().objects))


def run_perception(
    scene: str,
    scenes: int,
    first_seed: int,
    width: int | None,
    mm_per_px: float,
    types: list[str],
    step: Callable[[], None] = lambda: None,
) -> PerceptionFigures:
    """Score ``scenes`` seeds of ``scene`` from ``first_seed`` on (a seed the sim finds no
    layout for is skipped, up to ``scenes`` of them); ``step()`` after each scored seed."""
    from services.sim.staging import build_views, head_camera

    base = load_scene(scene)
    cam = head_camera(base, width)
    figures = PerceptionFigures(seeds=[], scene=scene, camera=(cam.width, cam.height))
    seed = first_seed
    views = None
    while len(figures.seeds) < scenes and len(figures.skipped_seeds) <= scenes:
        spec = tray_objects_for_seed(base, seed, types)
        try:
            # `views` keeps the last world alive while the next is built: with no SAPIEN
            # scene left the renderer is torn down and the next frame recompiles shaders.
            views = build_views(spec, seed, width)
        except ValueError as exc:  # the sim found no layout for this seed
            figures.skipped_seeds.append((seed, str(exc)))
        else:
            score_seed(views, mm_per_px, figures)
            figures.seeds.append(seed)
            step()
        seed += 1
    return figures
