"""``stowbot bench camera``: the store scene's camera captures and physics real-time factor on
this machine (``bench.camera``), the wrist camera beside the paper's ~27 fps."""

from __future__ import annotations

import json
from dataclasses import asdict
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from bench.camera import CAPTURE_ROWS, PAPER_CAMERA_FPS, CameraFigures, measure_camera
from cli.bench.progress import progress_bar

console = Console()


def camera(
    frames: Annotated[int, typer.Option(min=1, help="Frames timed per camera row.")] = 3,
    scale: Annotated[
        float, typer.Option(min=0.01, max=1.0, help="Shrink every camera (1: the scene's).")
    ] = 1.0,
    sim_s: Annotated[
        float, typer.Option(min=0.01, help="Sim seconds stepped, standing and moving.")
    ] = 2.0,
    as_json: Annotated[bool, typer.Option("--json", help="The figures as JSON.")] = False,
) -> CameraFigures:
    """Store-scene camera captures (render + read into numpy + noise) and physics speed."""
    with progress_bar(console, transient=True) as bar:
        total = 2 + CAPTURE_ROWS * frames
        task = bar.add_task("building the store, stepping, rendering", total=total)
        figures = measure_camera(frames, scale, sim_s, lambda: bar.advance(task))
    if as_json:
        data = asdict(figures)
        data["paper_camera_fps"] = PAPER_CAMERA_FPS
        for arm in ("standing", "moving"):
            data[f"streaming_realtime_factor_{arm}"] = figures.streaming_realtime_factor(arm)
        typer.echo(json.dumps(data, indent=2))
        return figures
    console.print(cameras_table(figures))
    console.print(noise_table(figures))
    console.print(physics_table(figures))
    console.print(
        "a physics step: the robot's drives, one PhysX step, the suction cup's update; moving: "
        "the arm swinging between its stow and ready poses, one way a second.",
        highlight=False,
    )
    streaming = ", ".join(
        f"{arm} {figures.streaming_realtime_factor(arm):.2f}" for arm in ("standing", "moving")
    )
    console.print(
        f"with its streaming cameras (head 2 Hz, container 1 Hz) the sim host would run at "
        f"about {streaming} x real time (an estimate: physics plus those frames; no LiDAR, no "
        f"bus). Medians of {frames} frame{'s' * (frames > 1)} after a warm-up one (the first "
        f"of all took {figures.cameras[0].warmup_s:.1f} s: the renderer starting); CPU "
        f"rendering (lavapipe) on {figures.cpus} CPUs, load average {figures.load:.1f} at the "
        "end: a busy machine reads slower.",
        highlight=False,
    )
    return figures


def cameras_table(f: CameraFigures) -> Table:
    table = Table(title="store cameras: one capture", title_justify="left")
    for column in ("camera", "size", "noise", "ms", "fps", "paper"):
        table.add_column(column, justify="right" if column in ("ms", "fps") else "left")
    for c in f.cameras:
        paper = f"~{PAPER_CAMERA_FPS:g} fps" if c.camera == "wrist" else ""
        table.add_row(
            c.camera,
            f"{c.width}x{c.height}",
            c.noise,
            f"{1000 * c.median_s:.0f}",
            f"{1 / c.median_s:.1f}",
            paper,
        )
    return table


def noise_table(f: CameraFigures) -> Table:
    table = Table(title="the noise model alone, on a clean frame", title_justify="left")
    for column in ("camera", "part", "ms"):
        table.add_column(column, justify="right" if column == "ms" else "left")
    for n in f.noise:
        table.add_row(n.camera, n.what, f"{1000 * n.median_s:.0f}")
    return table


def physics_table(f: CameraFigures) -> Table:
    table = Table(title=f"store physics at {f.physics_hz:g} Hz", title_justify="left")
    for column in ("UR5e", "sim s", "wall s", "x real time"):
        table.add_column(column, justify="left" if column == "UR5e" else "right")
    for p in f.physics:
        table.add_row(p.arm, f"{p.sim_s:.1f}", f"{p.wall_s:.2f}", f"{p.realtime_factor:.2f}")
    return table
