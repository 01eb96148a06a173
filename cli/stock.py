"""The stock task's commands: `stowbot run stock` (rice balls from the container onto the shelf
by its layout, on the bus, scored by the evaluator) and `stowbot experiment stock` (the store
paper's Table I, and the timing of a whole container).

It starts the services as separate processes (as `stowbot up` does), runs the orchestrator
service in this process, and for each trial resets the sim to a seed, runs the flow with a
Rich progress display, asks the sim for ground truth (the evaluator's only source) and writes
``runs/<id>/``: events.jsonl, items.jsonl, PNGs, report.md, summary.json.
"""

from __future__ import annotations

import json
import time
from datetime import datetime
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from cli.errors import config_errors, err_console
from cli.stack import Stack
from cli.trials import reset, trial_progress, truth
from services.bus.rpc import RpcError
from services.calibration.file import calibration_path, load_calibration
from services.evaluator.stock import fallen, score_slots, shelf_picture
from services.perception.container_layout import container_layout
from services.stock.flow import Request, StockConfig, TransportOutcome
from services.stock.report import (
    PAPER_TABLE_I,
    StockReport,
    by_n,
    by_request,
    check_text,
    trial_times,
)
from services.stock.service import StockService
from services.stock.site import stock_site
from services.stock.task import TASK
from services.task.errors import StepFailed
from services.task.record import RunRecord, TrialResult, seconds
from services.task.runner import TaskEvent
from services.world.shelf_layouts import load_layouts
from services.world.spec import load_scene

console = Console()
TYPES_IN_TABLE_I = (1, 2, 3)  # a set: per type one trial each of 1, 2 and 3 at once


def layout_requests(layout, per_type: int | None) -> list[Request]:
    """Every type of the layout in its rows' order, as many as its slots (or ``per_type``)."""
    counts: dict[str, int] = {}
    for row in layout.rows:
        counts[row.type] = counts.get(row.type, 0) + row.count
    return [Request(type=t, n=min(c, per_type or c)) for t, c in counts.items()]


def table_requests(layout) -> list[Request]:
    """One set of Table I: per type, one trial each of 1, 2 and 3 at once."""
    return [
        Request(type=r.type, n=n) for r in layout_requests(layout, None) for n in TYPES_IN_TABLE_I
    ]


def _wait_ready(svc: StockService, timeout_s: float = 240.0) -> None:
    """Until the services are on the bus and the sim publishes joint states (its first
    rendered frames take a while)."""
    svc.wait_for_services(timeout_s)
    deadline = time.monotonic() + timeout_s
    assert svc.robot_client is not None
    while True:
        try:
            svc.robot_client.fresh_state(10.0)
            svc.robot_client.fresh_state(10.0)
            return
        except StepFailed:
            if time.monotonic() > deadline:
                raise


def run_stock(
    *,
    scene: str,
    layout: str,
    seed: int | None,
    trials: int,
    requests: list[Request] | None,
    out: Path,
    realtime_factor: float,
    calibration: Path | None = None,
    config: StockConfig | None = None,
    quiet: bool = False,
) -> RunRecord:
    """The whole run (processes up, trials, report); returns the record. ``requests``: the
    trials' transports (default: the layout's whole stock)."""
    cfg = config or StockConfig(failures_per_request=1 if requests else 3)
    with config_errors():
        spec = load_scene(scene)
        layouts = load_layouts()
        if layout not in layouts:
            raise typer.BadParameter(
                f"no layout {layout!r}; layouts: {', '.join(layouts)}", param_hint="--layout"
            )
        lay = layouts[layout]
        if lay.scene != spec.name:
            raise typer.BadParameter(
                f"layout {layout!r} is for scene {lay.scene!r}, not {spec.name!r}",
                param_hint="--layout",
            )
        cal = load_calibration(calibration or calibration_path(cfg.camera))
        try:
            site = stock_site(spec, lay, container_layout(spec), cal, cfg.pull_m)
        except ValueError as exc:
            raise typer.BadParameter(str(exc), param_hint="--scene") from None
    wanted = requests or layout_requests(lay, None)
    first_seed = spec.seed if seed is None else seed
    record = RunRecord(directory=out, system="stock", scene=spec.name, report=StockReport())
    stack = Stack(
        TASK.services,
        scene=scene,
        seed=first_seed,
        realtime_factor=realtime_factor,
        log_dir=out / "logs",
        say=lambda m, t: None if quiet else console.print(f"[yellow]{escape(m)}[/]"),
    )
    svc = None
    try:
        with stack:
            svc = StockService(bus=stack.bus("orchestrator")).start()
            with console.status("starting the services (the first SAPIEN frame takes a while)"):
                _wait_ready(svc)
            for trial in range(trials):
                record.trial = trial
                trial_seed = first_seed + trial
                if trial:
                    reset(stack.session, trial_seed)
                    svc.robot_client.fresh_state(60.0)
                result = _trial(
                    svc,
                    stack.session,
                    record,
                    site,
                    spec,
                    lay,
                    wanted,
                    cfg,
                    trial,
                    trial_seed,
                    quiet,
                )
                record.trial_done(result)
    finally:
        if svc is not None:
            svc.stop()
        record.close()
    return record


def _trial(svc, session, record, site, spec, lay, wanted, cfg, trial, seed, quiet) -> TrialResult:
    t_wall = time.perf_counter()
    truth0 = truth(session)
    total = sum(r.n for r in wanted)
    progress = trial_progress(console, "rice balls", quiet)
    stopped = ""
    shown = {"images": 0}

    def images(name: str, image) -> None:
        if shown["images"] < 2:  # the first transports' detections (the rest look alike)
            shown["images"] += 1
            record.image(name, image)

    with progress:
        task = progress.add_task("", total=total, trial=trial, seed=seed)

        def on_event(e: TaskEvent) -> None:
            record.event(e)
            progress.update(task, description=f"{e.step} {e.phase}")
            if e.phase == "failed" and not quiet:
                progress.console.print(
                    f"[red]  transport {e.item_index} {e.step}: {escape(e.detail)}[/]",
                    highlight=False,
                )

        def after(o: TransportOutcome) -> None:
            try:
                now = [s.to_dict() for s in score_slots(truth(session), lay, spec, o.slots)]
            except RpcError:
                now = None
            record.item_done(o, {"slots": now})
            progress.advance(task, o.n if o.displayed else 0)
            if not quiet:
                ok = now is not None and now and all(s["success"] for s in now)
                if ok:
                    mark = f"[green]{'on its slot' if o.n == 1 else f'{o.n} on their slots'}[/]"
                elif o.displayed:
                    mark = "[red]off its slot[/]" if o.n == 1 else "[red]off their slots[/]"
                else:
                    mark = f"[red]not displayed[/]: {escape(o.skipped_reason)}"
                progress.console.print(
                    f"{o.index:>3} {o.type} ({o.n} of {o.want}): {mark}; check "
                    f"{escape(check_text(o))}; arm {o.arm_sim_s:.1f} s sim",
                    highlight=False,
                )

        try:
            outcomes = svc.run(
                f"t{trial}",
                site,
                wanted,
                cfg,
                on_event=on_event,
                images=images,
                after_transport=after,
            )
        except StepFailed as exc:
            outcomes, stopped = [], exc.reason
        lost = svc.lost_reason()
        if lost:
            stopped = lost
    scores: dict[str, dict] = {}
    fell: list[str] = []
    try:
        truth1 = truth(session)
        filled = [k for o in outcomes for k in o.slots]
        for s in score_slots(truth1, lay, spec, filled):
            scores[f"{s.row}:{s.index}"] = s.to_dict()
        fell = fallen(truth1, lay, spec, site.container_name)
        record.image("shelf", shelf_picture(lay, spec, truth1, filled))
        sim_s = truth1.sim_time_s - truth0.sim_time_s
    except RpcError as exc:
        sim_s = 0.0
        stopped = stopped or f"no ground truth: {exc}"
    return TrialResult(
        trial=trial,
        seed=seed,
        outcomes=outcomes,
        scores=scores,
        fell=fell,
        sim_s=sim_s,
        wall_s=time.perf_counter() - t_wall,
        stopped=stopped,
    )


def print_summary(record: RunRecord) -> None:
    s = record.summary()
    table = Table(title="stock: rice balls on their slots", title_justify="left")
    for col in ("trial", "seed", "on slot", "fell", "transports", "sim s", "wall s", "note"):
        table.add_column(col)
    for t in record.trials:
        table.add_row(
            str(t.trial),
            str(t.seed),
            f"{t.successes}/{len(t.scores)}",
            str(len(t.fell)),
            str(len(t.outcomes)),
            f"{t.sim_s:.0f}",
            f"{t.wall_s:.0f}",
            escape(t.stopped),
        )
    console.print(table)
    console.print(
        f"{s['on_slot']}/{s['slots']} on their slots; median time per trial "
        f"{seconds(s['median_trial_sim_s'])} sim (paper: about 20 s)",
        highlight=False,
    )


def run(
    scene: Annotated[str, typer.Option(help="Scene name or YAML path.")] = TASK.default_scene,
    layout: Annotated[
        str, typer.Option(help="Shelf layout (stowbot layout list).")
    ] = "store_stock",
    per_type: Annotated[
        int | None, typer.Option(min=1, help="Rice balls of each type (default: all its slots).")
    ] = None,
    seed: Annotated[
        int | None, typer.Option(help="First trial's seed (default: the scene's).")
    ] = None,
    trials: Annotated[int, typer.Option(min=1, help="Trials, seeds seed, seed+1, ...")] = 1,
    calibration: Annotated[
        Path | None,
        typer.Option(help="Calibration file (default: the container camera's, in calibration/)."),
    ] = None,
    out: Annotated[Path | None, typer.Option(help="Run folder (default runs/<id>).")] = None,
    realtime_factor: Annotated[
        float, typer.Option(help="Sim speed target (1 = real time; 0 = as fast as it goes).")
    ] = 0.0,
    as_json: Annotated[bool, typer.Option("--json", help="The summary as JSON.")] = False,
) -> None:
    """Stock the shelf from the container by the layout: detect, plan (up to three at once),
    grasp, display on the pulled-out board; scored by the evaluator."""
    out = out or Path("runs") / f"stock-{datetime.now():%Y%m%d-%H%M%S}"
    with config_errors():
        lay = load_layouts().get(layout)
    requests = layout_requests(lay, per_type) if lay is not None and per_type else None
    try:
        record = run_stock(
            scene=scene,
            layout=layout,
            seed=seed,
            trials=trials,
            requests=requests,
            out=out,
            realtime_factor=realtime_factor,
            calibration=calibration,
            quiet=as_json,
        )
    except StepFailed as exc:
        err_console.print(f"[bold red]error:[/] {escape(exc.reason)}; logs in {out / 'logs'}")
        raise typer.Exit(1) from None
    if as_json:
        typer.echo(
            json.dumps(
                {**record.summary(), "report": str(out / "report.md")}, indent=2, default=float
            )
        )
        return
    print_summary(record)
    console.print(f"report: {record.directory / 'report.md'}", soft_wrap=True, highlight=False)


def experiment(
    sets: Annotated[
        int, typer.Option(min=1, help="Sets of 18 rice balls (paper: 5; ~7 min a set on 2 cores).")
    ] = 5,
    seed: Annotated[int, typer.Option(help="First set's seed.")] = 0,
    whole: Annotated[
        bool,
        typer.Option(help="Also stock the whole layout (24) and time it (FCSC: 54 in 10 min)."),
    ] = False,
    out: Annotated[Path, typer.Option(help="Where the runs go.")] = Path("runs/experiment_stock"),
    realtime_factor: Annotated[float, typer.Option(help="Sim speed target.")] = 0.0,
    as_json: Annotated[bool, typer.Option("--json", help="The figures as JSON.")] = False,
) -> None:
    """Store paper Table I: per set and type one trial each of 1, 2 and 3 rice balls at once
    (18 a set), success by how many were taken together, time per trial."""
    with config_errors():
        lay = load_layouts()["store_stock"]
    record = run_stock(
        scene=TASK.default_scene,
        layout="store_stock",
        seed=seed,
        trials=sets,
        requests=table_requests(lay),
        out=out / "table_i",
        realtime_factor=realtime_factor,
        quiet=as_json,
    )
    whole_record = None
    if whole:
        whole_record = run_stock(
            scene=TASK.default_scene,
            layout="store_stock",
            seed=seed,
            trials=1,
            requests=None,
            out=out / "whole",
            realtime_factor=realtime_factor,
            quiet=as_json,
        )
    figures = table_i_figures(record, whole_record)
    if as_json:
        typer.echo(json.dumps(figures, indent=2, default=float))
        return
    print_table_i(figures)


def table_i_figures(record: RunRecord, whole: RunRecord | None) -> dict:
    s = record.summary()
    rows = by_n(record.trials)
    out = {
        "sets": s["trials"],
        "table": [
            {
                "n": n,
                "attempts": rows.get(n, (0, 0))[0],
                "successes": rows.get(n, (0, 0))[1],
                "paper_attempts": PAPER_TABLE_I[n][0],
                "paper_successes": PAPER_TABLE_I[n][1],
            }
            for n in (3, 2, 1)
        ],
        "trials": [
            {"n": n, "trials": a, "successes": ok}
            for n, (a, ok) in sorted(by_request(record.trials).items(), reverse=True)
        ],
        "on_slot": s["on_slot"],
        "slots": s["slots"],
        "fell": s["fell"],
        "check_agrees": s["check_agrees"],
        "checked": s["checked"],
        "median_trial_sim_s": s["median_trial_sim_s"],
        "trial_sim_s": trial_times(record.trials),
        "report": str(record.directory / "report.md"),
    }
    if whole is not None:
        w = whole.summary()
        first = [o for t in whole.trials for o in t.outcomes if o.displayed]
        span = (
            (max(o.placed_at_s for o in first) - min(o.arm_at_s for o in first)) if first else 0.0
        )
        out["whole"] = {
            "on_slot": w["on_slot"],
            "slots": w["slots"],
            "sim_s_first_move_to_last_placement": span,
            "estimate_54_sim_s": span * 54 / max(1, w["slots"]),
            "report": str(whole.directory / "report.md"),
        }
    return out


def _rate(ok: int, n: int) -> str:
    return f"{100 * ok / n:.1f}" if n else "-"


def print_table_i(f: dict) -> None:
    table = Table(
        title=f"Store paper Table I: grasps by rice balls taken at once ({f['sets']} sets)",
        title_justify="left",
        caption="grasps: attempts with that many in the fingers (a trial of 3 the gripper "
        "cannot open over is split into smaller grasps, as in the paper); ok: every one of "
        "them on its slot, upright, after the run.",
        caption_justify="left",
    )
    for col in ("at once", "grasps", "ok", "rate %", "paper grasps", "paper ok", "paper %"):
        table.add_column(col, justify="right")
    for r in f["table"]:
        table.add_row(
            str(r["n"]),
            str(r["attempts"]),
            str(r["successes"]),
            _rate(r["successes"], r["attempts"]),
            str(r["paper_attempts"]),
            str(r["paper_successes"]),
            _rate(r["paper_successes"], r["paper_attempts"]),
        )
    console.print(table)
    trials = Table(
        title="Trials by rice balls asked for at once",
        title_justify="left",
        caption="ok: as many as asked on their slots, however many grasps it took.",
        caption_justify="left",
    )
    for col in ("asked", "trials", "ok", "rate %"):
        trials.add_column(col, justify="right")
    for r in f["trials"]:
        trials.add_row(
            str(r["n"]), str(r["trials"]), str(r["successes"]), _rate(r["successes"], r["trials"])
        )
    console.print(trials)
    console.print(
        f"the robot's own check agreed with the evaluator on {f['check_agrees']} of "
        f"{f['checked']} transports it looked at",
        highlight=False,
    )
    console.print(
        f"{f['on_slot']}/{f['slots']} rice balls on their slots, {f['fell']} fell; median "
        f"time per trial {seconds(f['median_trial_sim_s'])} sim (paper: about 20 s)",
        highlight=False,
    )
    if "whole" in f:
        w = f["whole"]
        console.print(
            f"whole container: {w['on_slot']}/{w['slots']} on their slots in "
            f"{w['sim_s_first_move_to_last_placement']:.0f} s sim; at that pace 54 take "
            f"{w['estimate_54_sim_s'] / 60:.1f} min (paper's estimate: about 6; FCSC allows 10)",
            highlight=False,
        )
    console.print(f"report: {f['report']}", soft_wrap=True, highlight=False)
