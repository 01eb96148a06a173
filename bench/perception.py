"""Perception accuracy over seeded scenes, scored by the evaluator against ground truth.

Per seed: the scene's search-area layout (and postures) comes from the seed; the objects the
scene rests on the tray are redrawn too — types from ``--tray-objects``, default postures,
random yaw and non-overlapping spots inside the tray. The robot looks at the search area
(object detection + Fig. 4 masks, IoU against each object's true footprint) and at the tray
(corner error against the true inner rim corners; dynamic tray mask IoU against the true
footprints of the objects on it). Perception sees only the rendered frames.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Annotated

import msgspec
import numpy as np
import typer
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from services.perception.config import MaskConfig, TrayConfig
from services.perception.masks import object_mask
from services.perception.objects import detect_objects
from services.perception.tray import TrayNotFound, perceive_tray
from services.world.spec import ObjectPlacement, Pose2D, Posture, Scene, load_scene
from services.world.trays import load_trays, tray_name, tray_size

if TYPE_CHECKING:
    from services.sim.staging import Views

console = Console()

TIDYUP_TYPES = (
    "tomato_soup_can,coffee_can,chips_can,mustard_bottle,cracker_box,l_block,mug,banana,bowl"
)
TRAY_CLEARANCE_M = 0.01  # between footprints drawn on the tray, so dropped objects do not touch
TARGET_CORNER_MM = 5.0  # issue 3
TARGET_OBJECT_IOU = 0.85  # issue 3


@dataclass(kw_only=True)
class PerceptionFigures:
    seeds: list[int]  # the seeds scored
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


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else float("nan")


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


def figures_table(f: PerceptionFigures, title: str) -> Table:
    ious = np.array(f.object_ious)
    default = np.array(f.object_default, bool)
    corners = np.array(f.corner_errors_mm)
    table = Table("figure", "ours", "target", title=title)
    table.add_row(
        "tray corner error, median (mm)",
        f"{_median(f.corner_errors_mm):.2f}",
        f"<= {TARGET_CORNER_MM:g}",
    )
    if len(corners):
        table.add_row(
            "tray corner error, 95th pct / max (mm)",
            f"{np.percentile(corners, 95):.2f} / {corners.max():.2f}",
            "",
        )
    table.add_row("trays not found", f"{f.trays_missed} of {len(f.seeds)}", "0")
    table.add_row(
        "object-mask IoU, median (all objects)",
        f"{_median(f.object_ious):.3f}",
        f">= {TARGET_OBJECT_IOU:g}",
    )
    table.add_row("  default postures", f"{_median(ious[default].tolist()):.3f}", "")
    table.add_row(
        "  non-default postures (before adjustment)", f"{_median(ious[~default].tolist()):.3f}", ""
    )
    table.add_row("objects detected", f"{f.objects_detected} of {f.objects_true}", "all")
    table.add_row("false detections", str(f.false_positives), "0")
    table.add_row(
        "tray-mask IoU, occupied area, median", f"{_median(f.tray_occupied_ious):.3f}", ""
    )
    table.add_row("tray-mask IoU, free area, median", f"{_median(f.tray_free_ious):.3f}", "")
    table.add_row(
        "detection + masks per frame, median (ms)", f"{1000 * _median(f.detect_s):.0f}", ""
    )
    table.add_row("tray + tray mask per frame, median (ms)", f"{1000 * _median(f.tray_s):.0f}", "")
    return table


def bench_perception(
    scenes: Annotated[int, typer.Option(min=1, help="Number of seeded scenes.")] = 20,
    scene: Annotated[str, typer.Option(help="Scene with a search area and objects on a tray.")] = (
        "home_tidyup_tray_occupied"
    ),
    first_seed: Annotated[int, typer.Option(help="Seeds run first_seed, first_seed + 1, ...")] = 0,
    width: Annotated[
        int | None, typer.Option(help="Head camera width (default: the scene's).")
    ] = None,
    mm_per_px: Annotated[float, typer.Option(help="Mask resolution, mm per pixel.")] = 1.0,
    tray_objects: Annotated[
        str, typer.Option(help="Types drawn for the objects on the tray.")
    ] = TIDYUP_TYPES,
) -> PerceptionFigures:
    """Perception accuracy: tray corners, object masks and the tray mask over seeded scenes."""
    from services.sim.staging import build_views, head_camera
    from services.world.spec import load_catalog

    base = load_scene(scene)
    types = [t.strip() for t in tray_objects.split(",") if t.strip()]
    unknown = sorted(set(types) - set(load_catalog().objects))
    if not types or unknown:
        raise typer.BadParameter(f"unknown object types: {', '.join(unknown) or '(none given)'}")
    figures = PerceptionFigures(seeds=[])
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("rendering and scoring scenes", total=scenes)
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
                progress.advance(task)
            seed += 1
    cam = head_camera(base, width)
    title = (
        f"perception over {len(figures.seeds)} scenes of {scene} "
        f"(head camera {cam.width}x{cam.height})"
    )
    console.print(figures_table(figures, title))
    for seed, why in figures.skipped_seeds:
        console.print(f"seed {seed} skipped: {why}")
    return figures
