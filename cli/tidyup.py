"""The tidy-up's commands: `stowbot run tidyup` (the tidy-up paper's Experiment II on the bus,
scored by the evaluator), `stowbot experiment tidyup` (its Table III) and `stowbot demo`.

It starts the services as separate processes (as `stowbot up` does), runs the orchestrator
service in this process, and for each trial resets the sim to a seed, runs the flow with a
Rich progress display, asks the sim for ground truth (the evaluator's only source) and writes
``runs/<id>/``: events.jsonl, items.jsonl, PNGs, report.md, summary.json.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from datetime import datetime
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from cli.errors import config_errors, err_console
from cli.stack import Stack
from cli.trials import reset, trial_progress, truth
from services.bus.config import (
    SecureOption,
    default_secure,
)
from services.bus.messages import SimTruth
from services.bus.rpc import RpcError
from services.evaluator.tidyup import fell, score
from services.security.certs import check_folder
from services.task.errors import StepFailed
from services.task.record import RunRecord, TrialResult, seconds
from services.task.runner import TaskEvent
from services.tidyup.context import System, TidyupConfig
from services.tidyup.report import TidyupReport
from services.tidyup.service import TidyupService
from services.tidyup.site import site_map
from services.tidyup.task import TASK
from services.world.spec import load_catalog, load_scene
from services.world.trays import load_trays

console = Console()


def _scores(truth: SimTruth, catalog, sizes, skip: set[str]) -> dict[str, dict]:
    """Scores of the objects the run had to tidy (``skip``: those on the tray from the
    start; they still count for overlaps)."""
    return {
        n: {**asdict(s), "success": s.success}
        for n, s in score(truth, catalog, sizes).items()
        if n not in skip
    }


class Hooks:
    """What an experiment adds to :func:`run_tidyup`'s trials (faults, soak); no-ops here."""

    def started(self, stack: Stack, svc: TidyupService) -> None:
        """The stack is up and the orchestrator is watching it."""

    def event(self, trial: int, e: TaskEvent) -> None:
        """Each of a trial's events, as it happens."""

    def trial_done(self, result: TrialResult) -> None:
        """A trial is over and in the record."""


def run_tidyup(
    *,
    scene: str,
    seed: int | None,
    objects: int | None,
    trials: int,
    system: System,
    out: Path,
    realtime_factor: float,
    config: TidyupConfig | None = None,
    quiet: bool = False,
    secure: Path | None = None,
    hooks: Hooks | None = None,
) -> RunRecord:
    """The whole run (processes up, trials, report); returns the record. ``secure`` (else
    ``$STOWBOT_SECURE``): the run's stack in secure mode, the orchestrator with its role's
    certificate and the trials' resets and scoring as the evaluator.

    The stack is supervised as in ``stowbot up``: a process that exits is restarted with a
    backoff, a trial it stopped is recorded as stopped, and the next trial waits for the
    services to be back (one given up ends the run).
    """
    secure = secure or default_secure()
    hooks = hooks or Hooks()
    with config_errors():
        spec = load_scene(scene)
        sizes = load_trays()
        if secure is not None:
            check_folder(secure)
    site = site_map(spec)
    catalog_all = load_catalog().objects
    catalog = {o.type: catalog_all[o.type] for o in spec.objects}
    cfg = config or TidyupConfig()
    cfg.system, cfg.max_objects = system, objects
    first_seed = spec.seed if seed is None else seed
    record = RunRecord(directory=out, system=system.value, scene=spec.name, report=TidyupReport())

    def say(message: str, log_tail: str) -> None:
        if not quiet:
            console.print(f"[yellow]{message}[/]", highlight=False)

    stack = Stack(
        TASK.services,
        scene=scene,
        seed=first_seed,
        realtime_factor=realtime_factor,
        log_dir=out / "logs",
        secure=secure,
        say=say,
    )
    svc = None
    try:
        with stack:
            session = stack.session
            svc = TidyupService(bus=stack.bus("orchestrator")).start()
            with console.status("starting the services (the first SAPIEN frame takes a while)"):
                svc.wait_for_services(180.0)
            hooks.started(stack, svc)
            for trial in range(trials):
                record.trial = trial
                trial_seed = first_seed + trial
                if trial:
                    _wait_back(stack, svc)
                    reset(session, trial_seed)
                result = _trial(
                    svc,
                    session,
                    record,
                    site,
                    catalog,
                    sizes,
                    cfg,
                    trial,
                    trial_seed,
                    quiet,
                    hooks,
                )
                record.trial_done(result)
                hooks.trial_done(result)
    finally:
        if svc is not None:
            svc.stop()
        record.close()
    return record


def _wait_back(stack: Stack, svc: TidyupService, timeout_s: float = 180.0) -> None:
    """After a lost service: until the supervisor has it back (or gave it up)."""
    deadline = time.monotonic() + timeout_s
    while svc.missing():
        if stack.supervisor.given_up:
            raise StepFailed(
                f"given up after repeated crashes: {', '.join(stack.supervisor.given_up)}"
            )
        if time.monotonic() > deadline:
            raise StepFailed(f"services not back in {timeout_s:g} s: {', '.join(svc.missing())}")
        time.sleep(0.2)


def _trial(
    svc, session, record, site, catalog, sizes, cfg, trial, seed, quiet, hooks
) -> TrialResult:
    t_wall = time.perf_counter()
    truth0 = truth(session)
    before = score(truth0, catalog, sizes)
    already = {n for n, s in before.items() if s.on_tray}
    n_total = cfg.max_objects or len(truth0.objects) - len(already)
    progress = trial_progress(console, "objects", quiet)
    stopped = ""
    with progress:
        task = progress.add_task("", total=n_total, trial=trial, seed=seed)

        def on_event(e: TaskEvent) -> None:
            record.event(e)
            hooks.event(trial, e)
            progress.update(task, description=f"object {e.item_index}: {e.step} {e.phase}")
            if e.phase in ("failed", "info") and not quiet:
                colour = "red" if e.phase == "failed" else "dim"
                progress.console.print(
                    f"[{colour}]  obj {e.item_index} {e.step}: {e.detail}[/]",
                    highlight=False,
                )

        fallen: list[str] = []
        last = {"scores": before}

        def after_object(o) -> None:
            # The evaluator after each object: did this placement knock anything over?
            try:
                now = score(truth(session), catalog, sizes)
            except RpcError:
                now = None
            if now is not None:
                knocked = [n for n in fell(last["scores"], now) if n not in fallen]
                fallen.extend(knocked)
                last["scores"] = now
                record.item_done(o, {"knocked_over": knocked})
            else:
                record.item_done(o, None)
            progress.advance(task)
            mark = "[green]placed[/]" if o.placed else f"[red]skipped[/]: {o.skipped_reason}"
            if not quiet:
                progress.console.print(
                    f"object {o.index} ({o.object_type}): {mark} — {o.sim_s:.1f} s sim, "
                    f"{o.wall_s:.1f} s wall"
                )

        sim0 = truth0.sim_time_s
        try:
            outcomes = svc.run(
                f"t{trial}",
                site,
                catalog,
                cfg,
                on_event=on_event,
                images=record.image,
                after_object=after_object,
            )
        except StepFailed as exc:
            outcomes, stopped = [], exc.reason
        lost = svc.lost_reason()
        if lost:
            stopped = lost
    try:
        truth1 = truth(session)
        scores = _scores(truth1, catalog, sizes, already)
        sim_s = truth1.sim_time_s - sim0
    except RpcError as exc:
        scores, sim_s = {}, 0.0
        stopped = stopped or f"no ground truth: {exc}"
    return TrialResult(
        trial=trial,
        seed=seed,
        outcomes=outcomes,
        scores=scores,
        fell=fallen,
        sim_s=sim_s,
        wall_s=time.perf_counter() - t_wall,
        stopped=stopped,
    )


def print_summary(record: RunRecord) -> None:
    s = record.summary()
    table = Table(title=f"tidy-up: {record.system} system", title_justify="left")
    table.add_column("trial")
    table.add_column("seed")
    table.add_column("success")
    table.add_column("placed")
    table.add_column("sim s")
    table.add_column("wall s")
    table.add_column("note")
    for t in record.trials:
        placed = sum(o.placed for o in t.outcomes)
        note = t.stopped or (f"fell: {', '.join(t.fell)}" if t.fell else "")
        table.add_row(
            str(t.trial),
            str(t.seed),
            f"{t.successes}/{len(t.scores)}",
            f"{placed}/{len(t.outcomes)}",
            f"{t.sim_s:.0f}",
            f"{t.wall_s:.0f}",
            note,
        )
    console.print(table)
    console.print(
        f"{s['successes']}/{s['objects']} objects tidied; median sim time per placed object "
        f"{seconds(s['median_sim_s_per_object'])} (paper: about 60 s)"
    )


def run(
    scene: Annotated[str, typer.Option(help="Scene name or YAML path.")] = TASK.default_scene,
    objects: Annotated[
        int | None, typer.Option(min=1, help="Stop after this many objects (default: all).")
    ] = None,
    seed: Annotated[
        int | None, typer.Option(help="First trial's seed (default: the scene's).")
    ] = None,
    trials: Annotated[int, typer.Option(min=1, help="Trials, seeds seed, seed+1, ...")] = 1,
    system: Annotated[System, typer.Option(help="Which system runs.")] = System.PROPOSED,
    out: Annotated[Path | None, typer.Option(help="Run folder (default runs/<id>).")] = None,
    realtime_factor: Annotated[
        float, typer.Option(help="Sim speed target (1 = real time; 0 = as fast as it goes).")
    ] = 1.0,
    secure: SecureOption = None,
) -> None:
    """Tidy the search area onto the tray: search, verify, adjust, grasp, pack, place."""
    run_id = f"tidyup-{system.value}-{datetime.now():%Y%m%d-%H%M%S}"
    out = out or Path("runs") / run_id
    try:
        record = run_tidyup(
            scene=scene,
            seed=seed,
            objects=objects,
            trials=trials,
            system=system,
            out=out,
            realtime_factor=realtime_factor,
            secure=secure,
        )
    except StepFailed as exc:
        err_console.print(f"[bold red]error:[/] {exc.reason}; logs in {out / 'logs'}")
        raise typer.Exit(1) from None
    print_summary(record)
    console.print(f"report: {record.directory / 'report.md'}")


# --- Experiment II: the tidy-up run (Table III) -----------------------------------------------
PAPER_TABLE_III = {
    "proposed": ([5, 5, 4], [0, 0, 1]),
    "previous": ([0, 0, 0], [1, 2, 0]),
}


def experiment(
    trials: Annotated[int, typer.Option(min=1, help="Trials per system (paper: 3).")] = 3,
    seed: Annotated[int, typer.Option(help="First trial's seed.")] = 0,
    systems: Annotated[
        list[str] | None, typer.Option("--system", help="Systems to run (default: all three).")
    ] = None,
    out: Annotated[Path, typer.Option(help="Where the runs go.")] = Path("runs/experiment_tidyup"),
    realtime_factor: Annotated[float, typer.Option(help="Sim speed target.")] = 1.0,
) -> None:
    """Tidy-up Table III: 3 trials x 5 objects (3 default + 2 non-default) for each system."""
    chosen = [System(s) for s in (systems or [s.value for s in System])]
    records = {}
    for system in chosen:
        console.rule(f"{system.value} system")
        records[system.value] = run_tidyup(
            scene=TASK.default_scene,
            seed=seed,
            objects=None,
            trials=trials,
            system=system,
            out=out / system.value,
            realtime_factor=realtime_factor,
        )
    table = Table(title="Experiment II (tidy-up paper Table III): successful placements / fell")
    for col in (
        "system",
        "trial",
        "seed",
        "ours: success /5",
        "ours: fell",
        "paper: success /5",
        "paper: fell",
    ):
        table.add_column(col)
    for name, record in records.items():
        paper = PAPER_TABLE_III.get(name)
        for t in record.trials:
            p_ok = str(paper[0][t.trial]) if paper and t.trial < 3 else "-"
            p_fell = str(paper[1][t.trial]) if paper and t.trial < 3 else "-"
            table.add_row(
                name,
                str(t.trial + 1),
                str(t.seed),
                str(t.successes),
                str(len(t.fell)),
                p_ok,
                p_fell,
            )
        s = record.summary()
        table.add_row(
            f"[bold]{name}[/]",
            "all",
            "",
            f"[bold]{s['successes']}/{s['objects']}[/]",
            "",
            f"{sum(paper[0])}/15" if paper else "-",
            "",
        )
    console.print(table)
    for name, record in records.items():
        s = record.summary()
        console.print(
            f"{name}: median sim time per placed object {seconds(s['median_sim_s_per_object'])} "
            f"(adjusted {seconds(s['median_sim_s_adjusted'])}, plain "
            f"{seconds(s['median_sim_s_plain'])};"
            f" paper ~60 s, +30 s with an adjustment); wall {s['wall_s']:.0f} s; report "
            f"{record.directory / 'report.md'}"
        )


def demo(
    out: Annotated[Path, typer.Option(help="The run folder.")] = Path("runs/demo"),
) -> None:
    """The main job on the default scene: the tidy-up run on home_tidyup, with its report."""
    record = run_tidyup(
        scene=TASK.default_scene,
        seed=None,
        objects=None,
        trials=1,
        system=System.PROPOSED,
        out=out,
        realtime_factor=1.0,
    )
    print_summary(record)
    console.print(f"demo done: the report is {record.directory / 'report.md'}")
