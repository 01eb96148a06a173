"""``stowbot bench bus``: prints ``bench.bus``'s latency and throughput figures."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from bench.bus import (
    TARGET_P99_MS,
    TARGET_RATE_HZ,
    BusRun,
    figures,
    run_bus,
    verdict,
)
from cli.bench.progress import progress_bar


def bus(
    frames: Annotated[int, typer.Option(min=1, help="Frames to publish.")] = 300,
    rate_hz: Annotated[
        float, typer.Option(min=0, help="Publish rate; 0 = as fast as possible.")
    ] = TARGET_RATE_HZ,
    width: Annotated[int, typer.Option(min=1, max=8192)] = 640,
    height: Annotated[int, typer.Option(min=1, max=8192)] = 480,
    warmup: Annotated[
        int, typer.Option(min=0, help="First frames left out of the latency figures.")
    ] = 10,
) -> None:
    """RGB-D frames from a second process through a Zenoh router: latency and throughput.

    Exits 1 when the target (p99 < 15 ms at 15 Hz, no frame lost) is checked and missed.
    """
    if warmup >= frames:
        raise typer.BadParameter(f"--warmup ({warmup}) must be below --frames ({frames})")
    console = Console()
    with progress_bar(console) as progress:
        task = progress.add_task(f"{width}x{height} RGB-D frames", total=frames)
        run = run_bus(frames, rate_hz, width, height, lambda n: progress.update(task, completed=n))
    if run.publisher_exit != 0:
        console.print(f"[bold red]error:[/] publisher process exited with {run.publisher_exit}")
        raise typer.Exit(1)
    if not run.latency_s:
        console.print("[bold red]error:[/] no frame arrived")
        raise typer.Exit(1)
    passed = verdict(run, frames, rate_hz, warmup)
    console.print(_table(run, frames, rate_hz, width, height, warmup, passed))
    if passed is False:
        raise typer.Exit(1)


def _table(
    run: BusRun,
    frames: int,
    rate_hz: float,
    width: int,
    height: int,
    warmup: int,
    passed: bool | None,
) -> Table:
    f = figures(run, warmup)
    rate = f"{rate_hz:g} Hz" if rate_hz else "as fast as possible"
    table = Table(
        title=f"bus bench: {width}x{height} RGB-D ({f.frame_mb:.2f} MB/frame) at {rate}, "
        f"publisher process -> router ({run.endpoint}) -> subscriber",
        title_justify="left",
        caption=f"latency = publish stamp to decoded frame; first {warmup} frames left out",
        caption_justify="left",
    )
    table.add_column("measure")
    table.add_column("value", justify="right")
    table.add_column("target")
    lost = frames - run.received
    table.add_row("frames received", f"{run.received} / {frames}", "")
    table.add_row("frames lost", f"[red]{lost}[/]" if lost else "0", "")
    if run.bad_payloads:
        table.add_row("undecodable payloads", f"[red]{run.bad_payloads}[/]", "")
    table.add_row("latency p50", f"{f.p50_ms:.2f} ms", "")
    table.add_row("latency p90", f"{f.p90_ms:.2f} ms", "")
    table.add_row("latency p99", f"{f.p99_ms:.2f} ms", _target_cell(passed))
    table.add_row("latency max", f"{f.max_ms:.2f} ms", "")
    table.add_row("throughput", f"{f.throughput_mb_s:.1f} MB/s", "")
    table.add_row("frames/s", f"{f.frames_per_s:.1f}", "")
    return table


def _target_cell(passed: bool | None) -> str:
    target = f"p99 < {TARGET_P99_MS:g} ms at {TARGET_RATE_HZ:g} Hz, none lost"
    if passed is None:
        return f"[dim]{target}: not checked at this rate[/]"
    return f"{target}: " + ("[bold green]PASS[/]" if passed else "[bold red]FAIL[/]")
