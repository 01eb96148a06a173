"""``stowbot bench posture``: prints ``bench.posture``'s verifier and base-face figures."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from bench.posture import (
    BASE_FACE_TOLERANCE_DEG,
    BASE_FACE_TYPES,
    SHAPE_VIEW,
    TARGET_BASE_FACE,
    TARGET_VERIFIER,
    FaceTrial,
    Sample,
    base_face_rate,
    rendered_samples,
    synthetic_base_faces,
    verifier_rate,
)
from cli.bench.progress import progress_bar


def posture(
    scenes: Annotated[int, typer.Option(min=1, help="Rendered scenes (5 objects each).")] = 24,
    orientations: Annotated[
        int, typer.Option(min=1, help="Random orientations per base-face object type.")
    ] = 200,
    seed: Annotated[int, typer.Option(help="Seed of the postures, spots and orientations.")] = 0,
    width: Annotated[
        int | None, typer.Option(help="Head camera width (default: the scene's).")
    ] = None,
) -> None:
    """Geometric verifier over rendered random postures; base faces of random orientations.

    Exits 1 when a target (verifier >= 96 %, base face of the 3D shape >= 98 %) is missed.
    """
    console = Console()
    with progress_bar(console, transient=True) as progress:
        task = progress.add_task("rendering random postures", total=scenes)
        samples = rendered_samples(scenes, seed, width, lambda: progress.advance(task))
    console.print(verifier_table(samples))
    with progress_bar(console, transient=True) as progress:
        task = progress.add_task(
            "base faces of random orientations", total=len(BASE_FACE_TYPES) * orientations
        )
        trials = synthetic_base_faces(orientations, seed, step=lambda: progress.advance(task))
    console.print(base_face_table(trials))
    if verifier_rate(samples) < TARGET_VERIFIER or base_face_rate(trials) < TARGET_BASE_FACE:
        raise typer.Exit(1)


def _pct(ok: int, n: int) -> str:
    return f"{ok}/{n} = {100 * ok / n:.1f} %" if n else "-"


def _verdict(value: float, target: float) -> str:
    return "[bold green]PASS[/]" if value >= target else "[bold red]FAIL[/]"


def verifier_table(samples: list[Sample]) -> Table:
    table = Table(
        "object",
        "default",
        "non-default",
        "missed",
        "correct",
        "base face (seen)",
        title=f"geometric verifier on {len(samples)} rendered random postures (head camera)",
        title_justify="left",
    )
    for obj_type in dict.fromkeys(s.object_type for s in samples):
        rows = [s for s in samples if s.object_type == obj_type]
        faces = [s.base_face_ok for s in rows if s.base_face_ok is not None]
        table.add_row(
            obj_type,
            _pct(sum(s.correct for s in rows if s.truth), sum(s.truth for s in rows)),
            _pct(sum(s.correct for s in rows if not s.truth), sum(not s.truth for s in rows)),
            str(sum(s.p_default is None for s in rows)),
            _pct(sum(s.correct for s in rows), len(rows)),
            _pct(sum(faces), len(faces)),
        )
    faces = [s.base_face_ok for s in samples if s.base_face_ok is not None]
    table.add_row(
        "[bold]all[/]",
        "",
        "",
        str(sum(s.p_default is None for s in samples)),
        f"[bold]{_pct(sum(s.correct for s in samples), len(samples))}[/] "
        f"(target >= {TARGET_VERIFIER:.0%}: "
        f"{_verdict(verifier_rate(samples), TARGET_VERIFIER)})",
        _pct(sum(faces), len(faces)),
    )
    return table


def base_face_table(trials: list[FaceTrial]) -> Table:
    views = list(dict.fromkeys(t.view for t in trials))
    table = Table(
        "object",
        *views,
        title=f"base face of random orientations (normal within {BASE_FACE_TOLERANCE_DEG:g} deg "
        "of a true base; a can's or box's top counts)",
        title_justify="left",
    )
    for obj_type in dict.fromkeys(t.object_type for t in trials):
        cells = []
        for v in views:
            rows = [t for t in trials if t.object_type == obj_type and t.view == v]
            cells.append(_pct(sum(t.ok for t in rows), len(rows)))
        table.add_row(obj_type, *cells)
    totals = []
    for v in views:
        rows = [t for t in trials if t.view == v]
        cell = f"[bold]{_pct(sum(t.ok for t in rows), len(rows))}[/]"
        if v == SHAPE_VIEW:
            rate = base_face_rate(trials, v)
            cell += f" (target >= {TARGET_BASE_FACE:.0%}: {_verdict(rate, TARGET_BASE_FACE)})"
        totals.append(cell)
    table.add_row("[bold]all[/]", *totals)
    return table
