"""``stowbot experiment markers``: the store paper's marker accuracy test (Table II) beside its
figures, and the ablation of its filter chain on the same frames (``bench.markers``)."""

from __future__ import annotations

import json
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from bench.markers import (
    LABELS,
    PAPER_RATE_HZ,
    PAPER_TABLE_II,
    STAGES,
    TARGET_DEG,
    TARGET_MM,
    MarkerFigures,
    measure_markers,
)
from cli.bench.progress import progress_bar

console = Console()
progress_console = Console(stderr=True)  # the bar never mixes into --json


def _mean(values: list[float]) -> str:
    return f"{np.mean(values):.1f}" if values else "-"


def _worst(values: list[float]) -> str:
    return f"{np.max(values):.1f}" if values else "-"


def table_ii(f: MarkerFigures) -> Table:
    n = len(f.seeds)
    table = Table(
        title=f"Table II: position error (mm), {n} measurements of {f.frames} frames",
        title_justify="left",
    )
    table.add_column("marker")
    table.add_column("at", justify="right")
    table.add_column("each (mm)")
    table.add_column("mean", justify="right")
    table.add_column("paper", justify="right")
    for card, label in LABELS.items():
        errs = f.of(card, STAGES[-1][0])
        got = [e.position_mm for e in errs if e.position_mm is not None]
        each = " ".join(f"{e.position_mm:.1f}" if e.position_mm is not None else "-" for e in errs)
        at = f"{f.distance_m.get(card, 0) * 1e3:.0f} mm {f.angle_deg.get(card, 0):.0f} deg"
        table.add_row(label, at, each, _mean(got), f"{PAPER_TABLE_II[card][1]:.1f}")
    return table


def ablation(f: MarkerFigures) -> Table:
    table = Table(title="the chain on the same frames: mean / worst", title_justify="left")
    table.add_column("marker")
    table.add_column("stage")
    table.add_column("mm", justify="right")
    table.add_column("deg", justify="right")
    table.add_column("none", justify="right")
    for card, label in LABELS.items():
        for i, (stage, *_rest) in enumerate(STAGES):
            errs = f.of(card, stage)
            mm = [e.position_mm for e in errs if e.position_mm is not None]
            deg = [e.angle_deg for e in errs if e.angle_deg is not None]
            table.add_row(
                label if i == 0 else "",
                stage,
                f"{_mean(mm)} / {_worst(mm)}",
                f"{_mean(deg)} / {_worst(deg)}",
                str(sum(e.position_mm is None for e in errs)),
                end_section=i == len(STAGES) - 1,
            )
    return table


def markers(
    measurements: Annotated[
        int, typer.Option(min=1, max=50, help="Measurements (one seed each); paper: 5.")
    ] = 5,
    frames: Annotated[
        int,
        typer.Option(
            min=1,
            max=81,
            help=f"Frames per measurement, 1/{PAPER_RATE_HZ:g} s apart (paper's 3 s: 81).",
        ),
    ] = 8,
    as_json: Annotated[bool, typer.Option("--json", help="The figures as JSON.")] = False,
) -> None:
    """The store paper's marker test: three marker types 600 mm from the wrist camera's
    optics at 40 deg, each located by the perception's chain; error against the
    simulator's truth beside the paper's Table II, then each stage of the chain."""
    seeds = list(range(measurements))
    with progress_bar(progress_console, transient=True) as bar:
        task = bar.add_task("rendering and locating", total=measurements * frames)
        figures = measure_markers(seeds, frames, done=lambda: bar.advance(task))
    if as_json:
        out = {
            "seeds": figures.seeds,
            "frames": figures.frames,
            "distance_m": figures.distance_m,
            "angle_deg": figures.angle_deg,
            "errors": [e.__dict__ for e in figures.errors],
            "false_detections": figures.false_detections,
            "detect_ms_median": float(np.median(figures.detect_ms)),
            "render_s_median": float(np.median(figures.render_s)),
            "paper_table_ii_mm": {k: v[1] for k, v in PAPER_TABLE_II.items()},
        }
        typer.echo(json.dumps(out, indent=2))
        return
    console.print(table_ii(figures))
    console.print(ablation(figures))
    detect = float(np.median(figures.detect_ms))
    false = ", ".join(f"{k}: {v}" for k, v in sorted(figures.false_detections.items()))
    console.print(
        f"False detections: {false or 'none'} (ids no card carries, or 2 cm off its card).\n"
        f"Detection (filter, ArUco, corner refinement, PnP): {detect:.0f} ms a frame "
        f"({1e3 / detect:.0f} fps; the paper's camera gives {PAPER_RATE_HZ:g}); rendering "
        f"{np.median(figures.render_s):.1f} s a frame, apart. Targets: {TARGET_MM:g} mm, "
        f"{TARGET_DEG:g} deg for the chosen type.",
        highlight=False,
    )
