"""``stowbot bench perception``: prints ``bench.perception``'s accuracy figures."""

from __future__ import annotations

from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from bench.perception import (
    TARGET_CORNER_MM,
    TARGET_OBJECT_IOU,
    TIDYUP_TYPES,
    PerceptionFigures,
    run_perception,
    unknown_types,
)
from cli.bench.progress import progress_bar


def perception(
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
) -> None:
    """Perception accuracy: tray corners, object masks and the tray mask over seeded scenes."""
    types = [t.strip() for t in tray_objects.split(",") if t.strip()]
    unknown = unknown_types(types)
    if not types or unknown:
        raise typer.BadParameter(f"unknown object types: {', '.join(unknown) or '(none given)'}")
    console = Console()
    with progress_bar(console, transient=True) as progress:
        task = progress.add_task("rendering and scoring scenes", total=scenes)
        figures = run_perception(
            scene, scenes, first_seed, width, mm_per_px, types, lambda: progress.advance(task)
        )
    width_px, height_px = figures.camera
    title = (
        f"perception over {len(figures.seeds)} scenes of {scene} "
        f"(head camera {width_px}x{height_px})"
    )
    console.print(figures_table(figures, title))
    for seed, why in figures.skipped_seeds:
        console.print(f"seed {seed} skipped: {why}")


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else float("nan")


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
