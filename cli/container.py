"""``stowbot experiment container``: container detection (store paper II.B.2) over seeded
store_stock layouts emptied as in a run, scored against the simulator's truth
(``bench.container``), beside the issue's targets."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from bench.container import (
    TARGET_CENTROID_MM,
    TARGET_FRAMES_OK,
    TARGET_IOU,
    ContainerFigures,
    measure_container,
)
from cli.bench.progress import progress_bar
from cli.errors import config_errors, err_console
from services.calibration.file import load_calibration

console = Console()
progress_console = Console(stderr=True)  # the bar never mixes into --json
OFF_AXIS_BANDS_M = ((0.0, 0.1), (0.1, 0.2), (0.2, 1.0))


def _stats(values: list[float], signed: bool = False) -> str:
    if not values:
        return "-"
    v = np.asarray(values)
    if signed:
        return f"{v.mean():+.1f} +- {v.std():.1f}"
    return f"{v.mean():.1f} / {np.percentile(v, 95):.1f} / {v.max():.1f}"


def _seeds(seeds: list[int]) -> str:
    """0-9 for a run of seeds, else the list."""
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return ", ".join(map(str, seeds))


def summary(f: ContainerFigures) -> dict:
    """The experiment's figures (what --json prints and the table shows)."""
    ious = f.ious()
    items = f.item_errors()
    n_frames = len(f.frames)
    found = sum(sum(v > 0 for v in r.score.ious) for r in f.frames)
    out = {
        "seeds": f.seeds,
        "frames": n_frames,
        "frames_ok": f.frames_ok(),
        "frames_ok_fraction": f.frames_ok() / n_frames if n_frames else None,
        "items_in_view": int(sum(r.score.n_true for r in f.frames)),
        "items_found": int(found),
        "regions": int(sum(r.score.n_found for r in f.frames)),
        "iou_mean": float(ious.mean()) if ious.size else None,
        "iou_p5": float(np.percentile(ious, 5)) if ious.size else None,
        "iou_min": float(ious.min()) if ious.size else None,
        "assigned_items": len(items),
        "assigned_right": sum(e.column_ok for e in items),
        "overturned": sum(r.score.overturned for r in f.frames),
        "overturned_left_out": sum(r.score.overturned_left_out for r in f.frames),
        "upright_left_out": sum(r.score.upright_left_out for r in f.frames),
        "centroid_xy_mm": [e.xy_mm for e in items],
        "centroid_z_mm": [e.z_mm for e in items],
        "width_mm": [e.width_mm for e in items],
        "groups": {
            n: {
                "xy_mm": [g.xy_mm for g in f.group_errors(n)],
                "width_mm": [g.width_mm for g in f.group_errors(n)],
            }
            for n in (1, 2, 3)
        },
        "off_axis": [
            {
                "from_m": lo,
                "to_m": hi,
                "xy_mm": [e.xy_mm for e in items if lo <= e.off_axis_m < hi],
            }
            for lo, hi in OFF_AXIS_BANDS_M
        ],
        "segment_ms_median": float(np.median([r.segment_ms for r in f.frames])),
        "render_s_median": float(np.median([r.render_s for r in f.frames])),
        "problems": [
            {"seed": r.seed, "step": r.step, "problems": r.score.problems}
            for r in f.frames
            if r.score.problems
        ],
        "calibration": f.calibration,
        "centroid_xy_mm_corrected": [
            e.xy_mm for r in f.frames if r.corrected is not None for e in r.corrected.items
        ],
        "off_axis_corrected": [
            {
                "from_m": lo,
                "to_m": hi,
                "xy_mm": [
                    e.xy_mm
                    for r in f.frames
                    if r.corrected is not None
                    for e in r.corrected.items
                    if lo <= e.off_axis_m < hi
                ],
            }
            for lo, hi in OFF_AXIS_BANDS_M
        ],
        "targets": {
            "frames_ok_fraction": TARGET_FRAMES_OK,
            "iou": TARGET_IOU,
            "centroid_mm_after_corrections": TARGET_CENTROID_MM,
        },
    }
    return out


def table(s: dict) -> Table:
    t = Table(
        title=f"Container detection: {s['frames']} frames, seeds {_seeds(s['seeds'])}",
        title_justify="left",
        caption="mm: mean / 95th percentile / worst, or mean +- sd (signed). Centroid "
        + (
            f"error through the calibration {s['calibration']} (its camera pose), then after "
            "its oblique-view correction."
            if s["calibration"]
            else "error raw: the installed camera pose, before the oblique-view correction."
        ),
        caption_justify="left",
    )
    t.add_column("measure")
    t.add_column("ours", justify="right")
    t.add_column("target", justify="right")
    ok = s["frames_ok_fraction"]
    t.add_row(
        "right count and type per column",
        f"{s['frames_ok']}/{s['frames']} ({100 * ok:.0f} %)" if ok is not None else "-",
        f">= {100 * TARGET_FRAMES_OK:.0f} %",
    )
    t.add_row("items found / in view", f"{s['items_found']}/{s['items_in_view']}", "")
    t.add_row("regions given", str(s["regions"]), "")
    iou = s["iou_mean"]
    t.add_row(
        "mask IoU: mean (5th pct, worst)",
        f"{iou:.3f} ({s['iou_p5']:.3f}, {s['iou_min']:.3f})" if iou is not None else "-",
        f">= {TARGET_IOU:.2f}",
    )
    t.add_row("column / type right", f"{s['assigned_right']}/{s['assigned_items']}", "")
    t.add_row(
        "overturned left out",
        f"{s['overturned_left_out']}/{s['overturned']}"
        + (f", {s['upright_left_out']} upright" if s["upright_left_out"] else ""),
        "",
    )
    corrected = s["centroid_xy_mm_corrected"]
    how = "calibrated" if s["calibration"] else "raw"
    t.add_row(
        f"centroid xy (mm, {how})",
        _stats(s["centroid_xy_mm"]),
        "" if corrected else f"<= {TARGET_CENTROID_MM:g} corrected",
    )
    if corrected:
        t.add_row("  after the oblique correction", _stats(corrected), f"<= {TARGET_CENTROID_MM:g}")
    t.add_row("centroid z (mm)", _stats(s["centroid_z_mm"], signed=True), "")
    t.add_row("grasp width n = 1 (mm)", _stats(s["width_mm"], signed=True), "")
    for n in (2, 3):
        g = s["groups"][n]
        t.add_row(f"n = {n}: centroid (mm)", _stats(g["xy_mm"]), "")
        t.add_row(f"n = {n}: grasp width (mm)", _stats(g["width_mm"], signed=True), "")
    bands = s["off_axis"]
    after = s["off_axis_corrected"] if corrected else [None] * len(bands)
    for band, fixed in zip(bands, after, strict=True):
        lo = f"{band['from_m'] * 100:.0f}"
        span = f"{lo}-{band['to_m'] * 100:.0f}" if band["to_m"] < 1 else f"{lo}+"
        t.add_row(f"  xy at {span} cm off axis", _stats(band["xy_mm"]), "")
        if fixed is not None:
            t.add_row("    corrected", _stats(fixed["xy_mm"]), "")
    return t


def container(
    seeds: Annotated[int, typer.Option(min=1, max=50, help="Seeded layouts (0, 1, ...).")] = 3,
    frames: Annotated[
        int, typer.Option(min=1, max=40, help="Frames per layout at most (taken until empty).")
    ] = 20,
    knock_over: Annotated[
        bool, typer.Option(help="Knock one ball over per layout (it must be left out).")
    ] = True,
    calibration: Annotated[
        Path | None,
        typer.Option(
            help="A calibration file (stowbot calibrate): measure through its camera pose, "
            "then score again after its oblique correction."
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="The figures as JSON.")] = False,
) -> None:
    """Container detection (store paper II.B.2): the container camera's frames of seeded
    store_stock layouts, balls taken out a few at a time between frames; items found, mask
    IoU, column and type, centroid and grasp width error against the simulator's truth."""
    seed_list = list(range(seeds))
    cal = None
    if calibration is not None:
        with config_errors():
            cal = load_calibration(calibration)
        if "container" not in cal.areas:
            err_console.print(
                f"[bold red]error:[/] {calibration}: no area 'container' "
                f"(has {', '.join(cal.areas)})",
                highlight=False,
                soft_wrap=True,
            )
            raise typer.Exit(2)
    with progress_bar(progress_console, transient=True) as bar:
        task = bar.add_task("rendering and locating", total=seeds * frames)
        figures, _ = measure_container(
            seed_list,
            frames,
            knock_over=knock_over,
            done=lambda: bar.advance(task),
            calibration=cal,
        )
    if calibration is not None:
        figures.calibration = str(calibration)
    s = summary(figures)
    if as_json:
        typer.echo(json.dumps(s, indent=2))
        return
    console.print(table(s))
    for p in s["problems"][:10]:
        console.print(f"seed {p['seed']} frame {p['step']}: {'; '.join(p['problems'])}")
    console.print(
        f"Segmentation, measuring and clustering: {s['segment_ms_median']:.0f} ms a frame; "
        f"rendering {s['render_s_median']:.1f} s a frame, apart.",
        highlight=False,
    )
