"""`stowbot perceive objects|tray --scene SCENE --seed S --out DIR`: run perception on one frame.

The command builds the scene in the sim, puts the robot where its head camera sees the search
area (``objects``) or the tray (``tray``) — the sim's business: the base joints are set to the
viewpoint and the head is aimed — renders one RGB-D frame and hands only that frame to
``services.perception``. It writes PNGs and prints a table. ``--score`` adds the evaluator's
figures against ground truth (read by ``services.evaluator`` only).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import cv2
import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from cli.errors import config_errors, err_console
from services.perception.config import MaskConfig, TrayConfig
from services.perception.masks import TopDownMask, dot_mask, object_mask
from services.perception.objects import DetectedObject, detect_objects
from services.perception.tray import CORNER_NAMES, TrayNotFound, TrayState, perceive_tray
from services.sim.staging import build_views
from services.world.spec import Scene, load_scene
from services.world.trays import TraySize, load_trays, tray_name, tray_size

app = typer.Typer(no_args_is_help=True)
console = Console()


def scene_with_tray(scene: str, tray: str | None) -> tuple[Scene, str, TraySize]:
    """The scene, its tray furniture ``tray`` (default: the first) and that tray's size; a bad
    file exits 2 with the config error, a scene without such a tray exits 2 saying so."""
    with config_errors():
        spec = load_scene(scene)
        sizes = load_trays()
    try:
        name = tray_name(spec, tray)
        return spec, name, tray_size(spec, name, sizes)
    except ValueError as exc:
        err_console.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False)
        raise typer.Exit(2) from None


# --- pictures -------------------------------------------------------------------------------
PALETTE = [
    (230, 25, 75),
    (60, 180, 75),
    (255, 225, 25),
    (0, 130, 200),
    (245, 130, 48),
    (145, 30, 180),
    (70, 240, 240),
    (240, 50, 230),
    (210, 245, 60),
    (250, 190, 212),
]


def _write_rgb(path: Path, rgb: np.ndarray) -> None:
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def _write_mask(path: Path, mask: np.ndarray) -> None:
    cv2.imwrite(str(path), mask.astype(np.uint8) * 255)


def objects_overlay(rgb: np.ndarray, objects: list[DetectedObject]) -> np.ndarray:
    out = rgb.copy()
    for i, obj in enumerate(objects):
        colour = np.array(PALETTE[i % len(PALETTE)], float)
        out[obj.image_mask] = (0.45 * out[obj.image_mask] + 0.55 * colour).astype(np.uint8)
        x0, y0, x1, y1 = obj.box_px
        cv2.rectangle(out, (x0, y0), (x1, y1), PALETTE[i % len(PALETTE)], 1)
        cv2.putText(
            out, str(i), (x0, max(10, y0 - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1
        )
    return out


def fig4_panel(obj: DetectedObject, mask: TopDownMask) -> np.ndarray:
    """The Fig. 4 steps side by side: sparse dots, filled mask (white on black)."""
    dots = dot_mask(obj.points_world[:, :2], mask)
    return (
        np.hstack([dots.mask, np.ones((mask.mask.shape[0], 2), bool), mask.mask]).astype(np.uint8)
        * 255
    )


def tray_overlay(rgb: np.ndarray, state: TrayState) -> np.ndarray:
    out = rgb.copy()
    seg = state.tray.segmentation
    out[seg] = (0.6 * out[seg] + 0.4 * np.array([0, 255, 255])).astype(np.uint8)
    px = state.tray.corners_px
    outline = np.rint(px[[0, 1, 3, 2]]).astype(np.int32)
    cv2.polylines(out, [outline], True, (255, 0, 0), 1)
    for name, (u, v) in zip(CORNER_NAMES, px, strict=True):
        cv2.circle(out, (int(round(u)), int(round(v))), 3, (255, 0, 0), -1)
        cv2.putText(
            out, name, (int(u) + 4, int(v) - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1
        )
    return out


def tray_mask_overlay(state: TrayState) -> np.ndarray:
    out = state.top_view.copy()
    taken = ~state.free.mask
    out[taken] = (0.4 * out[taken] + 0.6 * np.array([255, 0, 0])).astype(np.uint8)
    return out


# --- commands -------------------------------------------------------------------------------
SceneOpt = Annotated[str, typer.Option(help="Scene name or path to a scene YAML.")]
SeedOpt = Annotated[int | None, typer.Option(help="Layout seed (default: the scene's).")]
OutOpt = Annotated[Path, typer.Option(help="Folder for the PNGs.")]
WidthOpt = Annotated[
    int | None, typer.Option(help="Override the head camera's width (keeps aspect).")
]
MmOpt = Annotated[float, typer.Option(help="Mask resolution, mm per pixel.")]
ScoreOpt = Annotated[bool, typer.Option(help="Also score against ground truth (evaluator).")]


@app.command()
def objects(
    scene: SceneOpt = "home_tidyup",
    seed: SeedOpt = None,
    out: OutOpt = Path("runs/perceive"),
    width: WidthOpt = None,
    mm_per_px: MmOpt = 1.0,
    score: ScoreOpt = False,
) -> None:
    """Detect the objects in the search area and make each one's top-down mask (Fig. 4)."""
    with config_errors():
        spec = load_scene(scene)
    mask_config = MaskConfig(mm_per_px=mm_per_px)
    with console.status(f"building {spec.name} and rendering the search area"):
        views = build_views(spec, seed, width)
        frame = views.capture_objects()
    with console.status("detecting objects"):
        found = detect_objects(frame).objects
        masks = [object_mask(o.points_world, mask_config) for o in found]
    out.mkdir(parents=True, exist_ok=True)
    _write_rgb(out / "objects_rgb.png", frame.rgb)
    _write_rgb(out / "objects_overlay.png", objects_overlay(frame.rgb, found))
    for i, (obj, mask) in enumerate(zip(found, masks, strict=True)):
        _write_mask(out / f"object_{i}_mask.png", mask.mask)
        cv2.imwrite(str(out / f"object_{i}_fig4.png"), fig4_panel(obj, mask))
    ious: dict[int, float] = {}
    if score:
        from services.evaluator.perception import score_objects

        scores, _ = score_objects(views.world, masks)
        ious = {s.detection: s.iou for s in scores if s.detection is not None}
    table = Table(
        "#",
        "pixels",
        "box (px)",
        "centroid x, y (m)",
        "height (mm)",
        "extent x × y (mm)",
        "area (cm²)",
        *(["IoU"] if score else []),
        title=f"{len(found)} objects in {spec.name}",
    )
    for i, (obj, mask) in enumerate(zip(found, masks, strict=True)):
        c = obj.centroid_m
        rows, cols = np.nonzero(mask.mask)
        table.add_row(
            str(i),
            str(int(obj.image_mask.sum())),
            "{} {} {} {}".format(*obj.box_px),
            f"{c[0]:.3f}, {c[1]:.3f}",
            f"{obj.height_m * 1000:.0f}",
            f"{(np.ptp(cols) + 1) * mm_per_px:.0f} x {(np.ptp(rows) + 1) * mm_per_px:.0f}",
            f"{mask.area_mm2 / 100:.1f}",
            *([f"{ious[i]:.3f}" if i in ious else "unmatched"] if score else []),
        )
    console.print(table)
    console.print(f"wrote {out}/objects_overlay.png and {len(found)} object masks")


@app.command()
def tray(
    scene: SceneOpt = "home_tidyup_tray_occupied",
    seed: SeedOpt = None,
    out: OutOpt = Path("runs/perceive"),
    width: WidthOpt = None,
    mm_per_px: MmOpt = 1.0,
    tray_furniture: Annotated[
        str | None, typer.Option("--tray", help="Tray furniture name (default: the first).")
    ] = None,
    score: ScoreOpt = False,
) -> None:
    """Find the tray and its corners, warp it to a top view, build the dynamic tray mask."""
    spec, name, size = scene_with_tray(scene, tray_furniture)
    config = TrayConfig(mask=MaskConfig(mm_per_px=mm_per_px))
    with console.status(f"building {spec.name} and rendering the tray"):
        views = build_views(spec, seed, width)
        frame = views.capture_tray(name)
    out.mkdir(parents=True, exist_ok=True)
    _write_rgb(out / "tray_rgb.png", frame.rgb)
    with console.status("locating the tray and building its mask"):
        try:
            state = perceive_tray(frame, size, config=config)
        except TrayNotFound as exc:
            console.print(
                f"[bold red]tray not found:[/] {escape(str(exc))} (frame: {out}/tray_rgb.png)"
            )
            raise typer.Exit(1) from None
    _write_rgb(out / "tray_overlay.png", tray_overlay(frame.rgb, state))
    _write_rgb(out / "tray_top_view.png", state.top_view)
    _write_mask(out / "tray_mask.png", state.free.mask)
    _write_rgb(out / "tray_mask_overlay.png", tray_mask_overlay(state))
    errors = None
    if score:
        from services.evaluator.perception import corner_errors_mm, score_tray_mask, true_tray

        errors = corner_errors_mm(
            state.tray.corners_world_m, true_tray(views.world, name).corners_m()
        )
        mask_score = score_tray_mask(views.world, name, state)
    table = Table(
        "corner",
        "pixel (u, v)",
        "world x, y, z (m)",
        *(["error (mm)"] if score else []),
        title=f"tray {name} ({size.width_mm:g} x {size.depth_mm:g} mm) in {spec.name}",
    )
    for i, (label, px, xyz) in enumerate(
        zip(CORNER_NAMES, state.tray.corners_px, state.tray.corners_world_m, strict=True)
    ):
        table.add_row(
            label,
            f"{px[0]:.1f}, {px[1]:.1f}",
            "{:.4f}, {:.4f}, {:.4f}".format(*xyz),
            *([f"{errors[i]:.1f}"] if errors is not None else []),
        )
    console.print(table)
    ow, od = state.tray.outer_size_mm
    console.print(
        f"outline {ow:.0f} x {od:.0f} mm; free {100 * state.free_fraction:.1f}% of "
        f"{size.width_mm:g} x {size.depth_mm:g} mm at {mm_per_px:g} mm/px"
    )
    if score:
        console.print(
            f"tray mask IoU: occupied {mask_score.occupied_iou:.3f}, free {mask_score.free_iou:.3f}"
        )
    console.print(f"wrote {out}/tray_overlay.png, tray_top_view.png, tray_mask.png")
