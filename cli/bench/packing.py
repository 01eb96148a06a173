"""``stowbot bench packing``: prints ``bench.packing``'s figures (Rich tables, progress)."""

from __future__ import annotations

import statistics
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.console import Console
from rich.table import Table

from cli.bench.progress import progress_bar

if TYPE_CHECKING:
    from bench.packing_efficiency import EfficiencyReport
    from bench.packing_timing import TimingReport


def packing(
    seed: int = typer.Option(0, help="Seed of the tray states and object sequences."),
    placements: int = typer.Option(30, min=1, help="Timed requests (random tray states)."),
    direct: int = typer.Option(
        6, min=1, help="How many of the timed requests the slow direct baseline also plans."
    ),
    repeats: int = typer.Option(3, min=1, help="Timings per request; the best one counts."),
    gripper: bool = typer.Option(
        True, "--gripper/--no-gripper", help="Timed requests include the gripper clearance."
    ),
    sequences: int = typer.Option(5, min=1, help="Object sequences for space efficiency."),
    length: int = typer.Option(14, min=2, help="Objects per sequence."),
    spyrrow_evals: int = typer.Option(
        1_000_000, min=1000, help="spyrrow's evaluation budget per solve (reproducible per seed)."
    ),
    out: Path | None = typer.Option(None, help="Directory for each sequence's final plan (PNG)."),
) -> None:
    """Packing: ms per placement (ours vs direct) and objects placed / area used (vs spyrrow)."""
    from bench.footprints import TRAY_DEPTH_MM, TRAY_WIDTH_MM
    from bench.packing import PackingRun, run_packing, spyrrow_available, write_plans

    console = Console()
    has_spyrrow = spyrrow_available()
    run = PackingRun(
        seed=seed,
        placements=placements,
        direct=direct,
        repeats=repeats,
        gripper=gripper,
        sequences=sequences,
        length=length,
        spyrrow_evaluations=spyrrow_evals if has_spyrrow else None,
    )
    with progress_bar(console, transient=True) as progress:
        task = progress.add_task("packing benchmark", total=run.steps)
        figures = run_packing(run, step=lambda: progress.advance(task))
    console.print(_timing_table(figures.timing, (TRAY_WIDTH_MM, TRAY_DEPTH_MM)))
    console.print(_efficiency_table(figures.efficiency))
    if not has_spyrrow:
        console.print("[yellow]spyrrow is not installed (pip install spyrrow): no reference[/]")
    if out is not None:
        write_plans(figures.efficiency, out)
        console.print(f"plans written to {out}/packing_seq*.png")


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def _timing_table(report: TimingReport, tray_mm: tuple[float, float]) -> Table:
    from bench.packing_timing import TARGET_MS

    ours, _exact, direct = report.rows
    n = report.direct_cases
    direct_median = statistics.median(direct.times_ms)
    table = Table(
        title=(
            f"Planning time per placement: {tray_mm[0]:.0f} x {tray_mm[1]:.0f} mm tray, "
            f"1 mm/px, 5 deg steps, seed {report.seed}, gripper clearance "
            f"{'on' if report.gripper else 'off'}, best of {report.repeats} per request"
        )
    )
    table.add_column("method")
    for col in ("requests", "median ms", "p90 ms", "median ms, 72 rotations", "feasible"):
        table.add_column(col, justify="right")
    table.add_column(f"direct / method (first {n} requests)", justify="right")
    for row in report.rows:
        table.add_row(
            row.method,
            str(len(row.times_ms)),
            _ms(row.median_ms),
            _ms(row.p90_ms),
            _ms(row.median_at_rotations(72)),
            f"{row.feasible}/{len(row.times_ms)}",
            f"{direct_median / statistics.median(row.times_ms[:n]):.1f}x",
        )
    verdict = "[green]PASS[/]" if ours.median_ms <= TARGET_MS else "[red]FAIL[/]"
    table.caption = (
        f"target <= {TARGET_MS:.0f} ms per placement (ours, median): {verdict} "
        f"({ours.median_ms:.1f} ms). Feasibility agrees on {report.exact_agreement}/{n}; "
        f"worst score gap exact - ours {report.worst_score_gap:.4f}"
    )
    return table


def _efficiency_table(report: EfficiencyReport) -> Table:
    from bench.packing_efficiency import SPYRROW

    has_ref = SPYRROW in report.results
    table = Table(
        title=(
            f"Space efficiency on the {_tray_name()} tray: {len(report.sequences)} sequences of "
            f"{len(report.sequences[0])} objects (YCB + irregular), seed {report.seed}"
        )
    )
    table.add_column("method")
    for col in ("placed (mean)", "utilisation", "placed / spyrrow", "util. / spyrrow"):
        table.add_column(col, justify="right")
    table.add_column("per sequence")
    table.add_column("skipping misfits")
    for method, results in report.results.items():
        placed, util = report.mean_placed(method), report.mean_utilisation(method)
        ratio_placed = ratio_util = "-"
        if has_ref:
            ratio_placed = f"{placed / max(report.mean_placed(SPYRROW), 1e-9):.2f}"
            ratio_util = f"{util / max(report.mean_utilisation(SPYRROW), 1e-9):.2f}"
        skipping = [r.placed_skipping for r in results]
        table.add_row(
            method,
            f"{placed:.1f}",
            f"{util:.1%}",
            ratio_placed,
            ratio_util,
            " ".join(str(r.placed) for r in results),
            " ".join("-" if v is None else str(v) for v in skipping),
        )
    notes = [f"{m}: {rs[0].note}" for m, rs in report.results.items() if rs[0].note]
    table.caption = (
        "placed = objects placed before the first failure; utilisation = their area / tray "
        "area. Sequence 0: " + "; ".join(notes)
    )
    return table


def _tray_name() -> str:
    from bench.footprints import TRAY_DEPTH_MM, TRAY_WIDTH_MM

    return f"{TRAY_WIDTH_MM:.0f} x {TRAY_DEPTH_MM:.0f} mm"
