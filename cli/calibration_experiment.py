"""``stowbot experiment calibration``: ``stowbot calibrate``'s run (its stack and procedure,
:func:`cli.calibrate.run_on_stack`) per pose count and seed, each fit scored against the
camera's true pose by the evaluator (``bench.calibration``); no calibration file is written.
Each run's scene and logs go to ``runs/experiment-calibration-<time>/``."""

from __future__ import annotations

import json
from dataclasses import asdict
from datetime import datetime
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from bench.calibration import (
    CAMERA,
    SCENE,
    TARGET_RMS_MM,
    CalibrationFigures,
    CalibrationRun,
    measure_calibration,
    summarise,
)
from cli.bench.progress import progress_bar
from cli.calibrate import prepare, run_on_stack
from cli.errors import config_errors, err_console
from services.calibration.rigid import CalibrationError

console = Console()
progress_console = Console(stderr=True)  # the bar and the status lines never mix into --json


def _f(v: float | None, digits: int = 1) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def runs_table(figures: CalibrationFigures) -> Table:
    table = Table(
        title=f"Camera calibration ({figures.camera}, {figures.frames} frames a pose)",
        title_justify="left",
        caption="RMS, max: the pairs' residuals. cam: the fitted camera's position and "
        "rotation off its true pose. floor: a point on the container's floor through the "
        "fitted camera, worst of its centre and two corners. SE: jackknife standard errors "
        "of the camera and that point (none at 5 pairs). wall: the run, stack included.",
        caption_justify="left",
    )
    for header in ("poses", "seed", "pairs"):
        table.add_column(header, justify="right")
    for header in (
        "RMS\nmm",
        "max\nmm",
        "cam\nmm",
        "cam\ndeg",
        "floor\nmm",
        "SE mm\ncam/floor",
        "wall\ns",
    ):
        table.add_column(header, justify="right")
    for r in figures.runs:
        if r.residual_rms_mm is None:
            table.add_row(str(r.poses), str(r.seed), "-", *["-"] * 6, f"{r.wall_s:.0f}")
            continue
        se = (
            "-"
            if r.jackknife_camera_mm is None
            else f"{r.jackknife_camera_mm:.1f}/{_f(r.jackknife_floor_mm)}"
        )
        table.add_row(
            str(r.poses),
            str(r.seed),
            str(r.pairs),
            _f(r.residual_rms_mm, 2),
            _f(r.residual_max_mm, 2),
            _f(r.camera_mm),
            _f(r.camera_deg, 2),
            _f(r.floor_worst_mm),
            se,
            f"{r.wall_s:.0f}",
        )
    return table


def summary_table(figures: CalibrationFigures) -> Table:
    table = Table(title="Medians per pose count, beside the issue's target", title_justify="left")
    table.add_column("poses", justify="right")
    table.add_column("runs", justify="right")
    for header in ("RMS\nmm", "target\nRMS mm", "cam\nmm", "cam\ndeg", "floor\nmm"):
        table.add_column(header, justify="right")
    for s in summarise(figures):
        runs = str(s.runs) + (f" ({s.failed} failed)" if s.failed else "")
        verdict = {None: "-", True: "met", False: "[red]not met[/]"}[s.meets_target]
        table.add_row(
            str(s.poses),
            runs,
            _f(s.residual_rms_mm, 2),
            f"<= {TARGET_RMS_MM:g}: {verdict}",
            _f(s.camera_mm),
            _f(s.camera_deg, 2),
            _f(s.floor_worst_mm),
        )
    return table


def failures(figures: CalibrationFigures) -> list[str]:
    return [
        f"{r.poses} poses, seed {r.seed} failed: {r.error}"
        for r in figures.runs
        if r.residual_rms_mm is None
    ]


def status_line(r: CalibrationRun) -> str:
    """A run's line as it ends (its pairs when the camera missed the marker in a pose)."""
    head = f"{r.poses} poses, seed {r.seed}:"
    if r.residual_rms_mm is None:
        return f"{head} [red]failed[/] after {r.wall_s:.0f} s: {r.error}"
    pairs = f" ({r.pairs} pairs)" if r.pairs != r.poses else ""
    return (
        f"{head} RMS {r.residual_rms_mm:.2f} mm, cam {r.camera_mm:.1f} mm "
        f"{r.camera_deg:.2f} deg, floor {r.floor_worst_mm:.1f} mm, {r.wall_s:.0f} s{pairs}"
    )


def to_json(figures: CalibrationFigures) -> dict:
    return {
        "scene": figures.scene,
        "camera": figures.camera,
        "frames": figures.frames,
        "target_residual_rms_mm": TARGET_RMS_MM,
        "runs": [{**asdict(r), "floor_worst_mm": r.floor_worst_mm} for r in figures.runs],
        "summary": [{**asdict(s), "meets_target": s.meets_target} for s in summarise(figures)],
    }


def _pose_counts(text: str) -> list[int]:
    try:
        counts = [int(p) for p in text.split(",") if p.strip()]
    except ValueError:
        counts = []
    if not counts:
        raise CalibrationError(f"--poses takes pose counts like 5,8,12, got {text!r}")
    return list(dict.fromkeys(counts))


def calibration(
    poses: Annotated[
        str, typer.Option(help="Pose counts, comma-separated (each at least 5).")
    ] = "5,8,12",
    seeds: Annotated[
        int, typer.Option(min=1, max=20, help="Seeds per pose count (0, 1, ...).")
    ] = 1,
    frames: Annotated[int, typer.Option(min=1, max=30, help="Frames measured per pose.")] = 3,
    as_json: Annotated[bool, typer.Option("--json", help="The figures as JSON.")] = False,
) -> None:
    """The store paper's calibration (SVD from point pairs) on the sim robot per pose count
    and seed: residuals, the fitted camera against its true pose, a container floor point
    through it (1-2 min a run)."""
    try:
        with config_errors():
            counts = _pose_counts(poses)
            setups = {n: prepare(SCENE, CAMERA, n, frames) for n in counts}
    except (CalibrationError, ValueError) as exc:
        err_console.print(
            f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True
        )
        raise typer.Exit(2) from None
    root = Path("runs") / f"experiment-calibration-{datetime.now():%Y%m%d-%H%M%S}"
    with progress_bar(progress_console) as bar:
        task = bar.add_task("calibrating", total=len(counts) * seeds)

        def one(n: int, seed: int, say):
            return run_on_stack(setups[n], root / f"poses{n}-seed{seed}", seed=seed, say=say).result

        def said(n: int, seed: int, message: str) -> None:
            text = "starting the stack" if message.startswith("starting") else message
            bar.update(task, description=f"{n} poses, seed {seed}: {text}")

        def done(run: CalibrationRun) -> None:
            bar.advance(task)
            bar.console.print(status_line(run), highlight=False)

        with config_errors():
            figures = measure_calibration(
                counts, list(range(seeds)), calibrate=one, frames=frames, say=said, done=done
            )
    if as_json:
        typer.echo(json.dumps(to_json(figures), indent=2))
    else:
        console.print(runs_table(figures))
        console.print(summary_table(figures))
        for line in failures(figures):
            console.print(f"[yellow]{line}[/]", highlight=False, soft_wrap=True)
        console.print(f"[dim]runs' scenes and logs: {root}[/]", highlight=False)
    if all(r.residual_rms_mm is None for r in figures.runs):
        raise typer.Exit(1)
