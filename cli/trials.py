"""What every task's `run` command does around its trials: the evaluator's ground truth, the
sim reset to a trial's seed, and the trial's progress bar."""

from __future__ import annotations

import zenoh
from rich.console import Console
from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

from services.bus import keys
from services.bus.messages import SimCommand, SimOp, SimStatus, SimTruth, TruthRequest
from services.bus.rpc import call


def truth(session: zenoh.Session) -> SimTruth:
    """The sim's ground truth (the evaluator's only source)."""
    return call(session, keys.SIM_TRUTH, TruthRequest(), SimTruth, timeout_s=60)


def reset(session: zenoh.Session, seed: int) -> SimStatus:
    """The sim back to its scene, laid out by ``seed``."""
    return call(
        session, keys.SIM_CONTROL, SimCommand(op=SimOp.RESET, seed=seed), SimStatus, timeout_s=120
    )


def trial_progress(console: Console, items: str, quiet: bool) -> Progress:
    """A trial's bar: its number and seed (``trial=``, ``seed=`` fields of the task), the
    ``items`` done of the total, the current step (the description) and the time."""
    return Progress(
        SpinnerColumn(),
        TextColumn("[bold]trial {task.fields[trial]}[/] seed {task.fields[seed]}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} " + items),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=console,
        disable=quiet,
    )
