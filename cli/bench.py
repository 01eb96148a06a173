"""``stowbot bench ...``: benchmarks that print figures.

``bus`` is measured here (it needs a second process); the packing figures come from
``bench/packing.py``, and this module only prints them (Rich tables, progress).
"""

from __future__ import annotations

import multiprocessing
import statistics
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import msgspec
import numpy as np
import typer
import zenoh
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from services.bus import codec, keys
from services.bus.codec import DecodeError, NDArray
from services.bus.config import BusConfig, Mode, free_tcp_endpoint, open_session
from services.bus.messages import Header, RGBDFrame

if TYPE_CHECKING:
    from bench.packing_efficiency import EfficiencyReport
    from bench.packing_timing import TimingReport

app = typer.Typer(no_args_is_help=True, help="Benchmarks that print figures.")

TARGET_P99_MS = 15.0
TARGET_RATE_HZ = 15.0
FRAME_KEY = keys.camera_rgbd("bench")
STARTUP_S = 20.0  # spawning the publisher and matching it to the subscriber
DRAIN_S = 2.0  # after the publisher is done, how long stragglers may take


@app.command()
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
    endpoint = free_tcp_endpoint()
    router = open_session(BusConfig(mode=Mode.ROUTER, listen=[endpoint]))
    try:
        run = _measure(console, endpoint, frames, rate_hz, width, height)
    finally:
        router.close()
    if run.publisher_exit != 0:
        console.print(f"[bold red]error:[/] publisher process exited with {run.publisher_exit}")
        raise typer.Exit(1)
    if not run.latency_s:
        console.print("[bold red]error:[/] no frame arrived")
        raise typer.Exit(1)
    verdict = _verdict(run, frames, rate_hz, warmup)
    console.print(_table(run, frames, rate_hz, width, height, warmup, verdict, endpoint))
    if verdict is False:
        raise typer.Exit(1)


@dataclass
class _Run:
    latency_s: dict[int, float] = field(default_factory=dict)  # by seq
    frame_bytes: int = 0
    first_s: float = 0.0
    last_s: float = 0.0
    bad_payloads: int = 0
    publisher_exit: int | None = None
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def on_sample(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        try:
            frame = codec.decode(data, RGBDFrame)
        except DecodeError:
            with self.lock:
                self.bad_payloads += 1
            return
        now = time.monotonic()
        with self.lock:
            self.latency_s[frame.header.seq] = now - frame.header.stamp_s
            self.frame_bytes = len(data)
            self.first_s = self.first_s or now
            self.last_s = now

    @property
    def received(self) -> int:
        return len(self.latency_s)


def _measure(
    console: Console, endpoint: str, frames: int, rate_hz: float, width: int, height: int
) -> _Run:
    run = _Run()
    session = open_session(BusConfig(mode=Mode.CLIENT, connect=[endpoint]))
    subscriber = session.declare_subscriber(FRAME_KEY, run.on_sample)
    publisher = multiprocessing.get_context("spawn").Process(
        target=publish_frames, args=(endpoint, frames, rate_hz, width, height), daemon=True
    )
    sending_s = frames / rate_hz if rate_hz else frames * 0.05
    deadline = time.monotonic() + STARTUP_S + sending_s + DRAIN_S
    try:
        publisher.start()
        with _progress(console) as progress:
            task = progress.add_task(f"{width}x{height} RGB-D frames", total=frames)
            _wait(run, publisher, frames, deadline, lambda n: progress.update(task, completed=n))
    finally:
        publisher.join(timeout=DRAIN_S)
        if publisher.is_alive():
            publisher.terminate()
            publisher.join(timeout=5)
        subscriber.undeclare()
        session.close()
    run.publisher_exit = publisher.exitcode
    return run


def _wait(
    run: _Run,
    publisher: multiprocessing.process.BaseProcess,
    frames: int,
    deadline: float,
    show: Callable[[int], None],
) -> None:
    """Until every frame arrived, the publisher ended ``DRAIN_S`` ago, or the deadline."""
    ended_at: float | None = None
    while run.received < frames and time.monotonic() < deadline:
        show(run.received)
        if ended_at is None and not publisher.is_alive():
            ended_at = time.monotonic()
        if ended_at is not None and time.monotonic() - ended_at > DRAIN_S:
            break
        time.sleep(0.05)
    show(run.received)


def publish_frames(endpoint: str, frames: int, rate_hz: float, width: int, height: int) -> None:
    """The publisher process: ``frames`` RGB-D frames, stamped with CLOCK_MONOTONIC.

    ``time.monotonic()`` is system-wide on Linux, so the subscriber can compare stamps.
    """
    session = open_session(BusConfig(mode=Mode.CLIENT, connect=[endpoint]))
    try:
        publisher = session.declare_publisher(FRAME_KEY)  # as Service.publish declares it
        _wait_for_subscriber(publisher)
        template = _frame(width, height)
        start = time.monotonic()
        for seq in range(frames):
            if rate_hz:
                time.sleep(max(0.0, start + seq / rate_hz - time.monotonic()))
            header = Header(stamp_s=time.monotonic(), seq=seq, frame_id="bench")
            publisher.put(codec.encode(msgspec.structs.replace(template, header=header)))
        time.sleep(0.5)  # let the last frames leave before the session closes
    finally:
        session.close()


def _wait_for_subscriber(publisher: zenoh.Publisher, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not publisher.matching_status:
        if time.monotonic() > deadline:
            raise TimeoutError(f"no subscriber matched {FRAME_KEY} within {timeout_s:g} s")
        time.sleep(0.01)


def _frame(width: int, height: int) -> RGBDFrame:
    rng = np.random.default_rng(0)
    f = 0.8 * width
    return RGBDFrame(
        header=Header(stamp_s=0.0),
        camera="bench",
        rgb=NDArray.of(rng.integers(0, 256, (height, width, 3), dtype=np.uint8)),
        depth_m=NDArray.of(rng.uniform(0.3, 5.0, (height, width)).astype(np.float32)),
        intrinsics=NDArray.of(np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])),
        camera_to_world=NDArray.of(np.eye(4)),
        near_m=0.1,
        far_m=10.0,
    )


def _progress(console: Console, *, transient: bool = False) -> Progress:
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=transient,
    )


def _verdict(run: _Run, frames: int, rate_hz: float, warmup: int) -> bool | None:
    """True/False against the target; None when the run is not at the target's rate."""
    if rate_hz != TARGET_RATE_HZ:
        return None
    return _percentiles_ms(run, warmup)[2] < TARGET_P99_MS and run.received == frames


def _percentiles_ms(run: _Run, warmup: int) -> tuple[float, float, float, float]:
    measured = [v for seq, v in run.latency_s.items() if seq >= warmup]
    ms = np.asarray(measured or list(run.latency_s.values())) * 1e3
    p50, p90, p99 = np.percentile(ms, [50, 90, 99])
    return float(p50), float(p90), float(p99), float(ms.max())


def _table(
    run: _Run,
    frames: int,
    rate_hz: float,
    width: int,
    height: int,
    warmup: int,
    verdict: bool | None,
    endpoint: str,
) -> Table:
    p50, p90, p99, worst = _percentiles_ms(run, warmup)
    span_s = run.last_s - run.first_s
    fps = (run.received - 1) / span_s if span_s > 0 else float("nan")
    size_mb = run.frame_bytes / 1e6
    rate = f"{rate_hz:g} Hz" if rate_hz else "as fast as possible"
    table = Table(
        title=f"bus bench: {width}x{height} RGB-D ({size_mb:.2f} MB/frame) at {rate}, "
        f"publisher process -> router ({endpoint}) -> subscriber",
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
    table.add_row("latency p50", f"{p50:.2f} ms", "")
    table.add_row("latency p90", f"{p90:.2f} ms", "")
    table.add_row("latency p99", f"{p99:.2f} ms", _target_cell(verdict))
    table.add_row("latency max", f"{worst:.2f} ms", "")
    table.add_row("throughput", f"{fps * size_mb:.1f} MB/s", "")
    table.add_row("frames/s", f"{fps:.1f}", "")
    return table


def _target_cell(verdict: bool | None) -> str:
    target = f"p99 < {TARGET_P99_MS:g} ms at {TARGET_RATE_HZ:g} Hz, none lost"
    if verdict is None:
        return f"[dim]{target}: not checked at this rate[/]"
    return f"{target}: " + ("[bold green]PASS[/]" if verdict else "[bold red]FAIL[/]")


# --- packing ---------------------------------------------------------------------------------
@app.command("packing")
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
    with _progress(console, transient=True) as progress:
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
