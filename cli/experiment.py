"""``stowbot experiment posture``: the tidy-up paper's Experiment I (IV.A) beside its Table II.

The 25-image set (five objects x 2 default + 3 non-default postures) is captured in the sim
unless ``--images`` names one made by ``stowbot prompts capture``; every available verifier
scores it: the geometric verifier always, CLIP with each category's selected prompt pair when
weights are available, and their fusion then. Without CLIP weights the table says so: CLIP's
figure is then not measured, and no number stands in for it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from cli import calibration_experiment, container, faults, markers, soak
from cli.errors import config_errors
from cli.prompts import (
    CAPTURE_STANDOFF_M,
    capture_fig9,
    load_evaluation_inputs,
    write_sheet,
)
from services.posture.clip_verifier import ClipVerifier
from services.posture.evaluation import Evaluation, ImageResult, Verifiers, evaluate
from services.posture.fusion import Decision
from services.posture.prompts import prompts_dir
from services.task.registry import tasks

app = typer.Typer(no_args_is_help=True, help="Rerun the papers' experiments in simulation.")
console = Console()


@dataclass(kw_only=True, frozen=True)
class TableIIRow:
    """One row of the paper's Table II (CLIP, their prompts, real images)."""

    name: str
    default_ok: int  # of 2
    non_default_ok: int  # of 3
    incorrect: int  # of 5, as printed


PAPER_TABLE_II = {
    "tomato_soup_can": TableIIRow(name="Tomato can", default_ok=2, non_default_ok=2, incorrect=1),
    "coffee_can": TableIIRow(name="Coffee can", default_ok=2, non_default_ok=3, incorrect=0),
    "chips_can": TableIIRow(name="Chip can", default_ok=2, non_default_ok=2, incorrect=1),
    "mustard_bottle": TableIIRow(
        name="Mustard bottle", default_ok=2, non_default_ok=3, incorrect=0
    ),
    "cracker_box": TableIIRow(name="Cracker box", default_ok=1, non_default_ok=2, incorrect=1),
}
PAPER_CORRECT, PAPER_TOTAL = 22, 25  # "correctly predicted the posture of 22 of 25" (88 %)
PAPER_NOTE = (
    "Paper's cracker-box row: 1 + 2 correct yet 1 incorrect (of 5); its total, 22/25 = 88 %, "
    "matches the incorrect column."
)


@dataclass(kw_only=True, frozen=True)
class Tally:
    default_ok: int
    n_default: int
    non_default_ok: int
    n_non_default: int
    abstained: int

    @property
    def incorrect(self) -> int:
        return (
            self.n_default
            + self.n_non_default
            - self.default_ok
            - self.non_default_ok
            - self.abstained
        )

    @property
    def correct(self) -> int:
        return self.default_ok + self.non_default_ok


Predict = Callable[[ImageResult], bool | None]  # True = default, None = abstained


def _tally(rows: list[ImageResult], predict: Predict) -> Tally:
    preds = [(r.truth, predict(r)) for r in rows]
    return Tally(
        default_ok=sum(t and p is True for t, p in preds),
        n_default=sum(t for t, _ in preds),
        non_default_ok=sum((not t) and p is False for t, p in preds),
        n_non_default=sum(not t for t, _ in preds),
        abstained=sum(p is None for _, p in preds),
    )


def _fused(r: ImageResult) -> bool | None:
    if r.fused.decision is Decision.ABSTAIN:
        return None
    return r.fused.decision is Decision.DEFAULT


def verifier_columns(evaluation: Evaluation) -> dict[str, Predict]:
    """The verifiers that produced an answer, and how to read each one's prediction."""
    columns: dict[str, Predict] = {"geometric": lambda r: r.geometric.is_default}
    if evaluation.clip_available:
        columns["clip"] = lambda r: r.clip.is_default
        columns["fused"] = _fused
    return columns


def _cell(t: Tally) -> str:
    text = f"{t.default_ok}/{t.n_default}  {t.non_default_ok}/{t.n_non_default}  {t.incorrect}"
    return text + (f"  ({t.abstained} abst.)" if t.abstained else "")


def table_ii(evaluation: Evaluation) -> Table:
    columns = verifier_columns(evaluation)
    table = Table(
        title="Experiment I (tidy-up paper IV.A, Table II): posture predictions per object",
        title_justify="left",
        caption="cells: correct default / 2, correct non-default / 3, incorrect / 5. "
        "Paper: CLIP on real photos; ours: simulated head-camera renders.",
        caption_justify="left",
    )
    table.add_column("object")
    table.add_column("paper (CLIP)")
    for name in columns:
        table.add_column(f"ours: {name}")
    objects = list(dict.fromkeys(r.image.label.object_type for r in evaluation.results))
    for obj in objects:
        rows = [r for r in evaluation.results if r.image.label.object_type == obj]
        paper = PAPER_TABLE_II.get(obj)
        paper_cell = (
            f"{paper.default_ok}/2  {paper.non_default_ok}/3  {paper.incorrect}" if paper else "-"
        )
        table.add_row(
            paper.name if paper else obj,
            paper_cell,
            *(_cell(_tally(rows, predict)) for predict in columns.values()),
        )
    n = len(evaluation.results)
    totals = [_tally(evaluation.results, predict) for predict in columns.values()]
    table.add_row(
        "[bold]accuracy[/]",
        f"[bold]{PAPER_CORRECT}/{PAPER_TOTAL} = {100 * PAPER_CORRECT / PAPER_TOTAL:.0f} %[/]",
        *(f"[bold]{t.correct}/{n} = {100 * t.correct / n:.0f} %[/]" for t in totals),
    )
    return table


@app.command()
def posture(
    images: Annotated[
        Path | None, typer.Option(help="Image set from `prompts capture` (default: capture one).")
    ] = None,
    out: Annotated[Path, typer.Option(help="Where to capture when --images is not given.")] = Path(
        "runs/experiment_posture"
    ),
    scene: Annotated[str, typer.Option(help="Scene to capture from.")] = "home_tidyup",
    seed: Annotated[int | None, typer.Option(help="Seed (default: the scene's).")] = None,
    width: Annotated[int | None, typer.Option(help="Head camera width (keeps aspect).")] = None,
    prompts: Annotated[
        Path | None,
        typer.Option("--prompts-dir", help="Prompt folder (default: $STOWBOT_PROMPTS)."),
    ] = None,
) -> None:
    """Experiment I: 25 images, each verifier available, beside the paper's Table II."""
    if images is None:
        with config_errors():
            capture_fig9(scene, out, seed=seed, width=width, standoff_m=CAPTURE_STANDOFF_M)
        images = out
        console.print(f"captured the 25-image set into {out}")
    with config_errors():
        prompt_sets, catalog, loaded, category_map = load_evaluation_inputs(
            prompts_dir(prompts), images
        )
    clip = ClipVerifier()
    with console.status(f"scoring {len(loaded)} images"):
        evaluation = evaluate(
            loaded,
            prompts=prompt_sets,
            category_map=category_map,
            catalog=catalog,
            verifiers=Verifiers(clip=clip),
        )
    console.print(f"CLIP: {evaluation.clip_status}", highlight=False, soft_wrap=True)
    if not evaluation.clip_available:
        console.print(
            "[yellow]CLIP is not measured here[/]: without weights there is no CLIP figure to "
            "set beside the paper's 88 %; the geometric verifier is what runs.",
            soft_wrap=True,
        )
    console.print(table_ii(evaluation))
    console.print(PAPER_NOTE, style="dim", soft_wrap=True)
    write_sheet(evaluation, images / "contact_sheet.png")


app.command("faults")(faults.faults)
app.command("soak")(soak.soak)
app.command("markers")(markers.markers)
app.command("container")(container.container)
app.command("calibration")(calibration_experiment.calibration)

for _spec in tasks().values():
    _module = _spec.cli_module()
    if hasattr(_module, "experiment"):
        app.command(_spec.name, help=_module.experiment.__doc__)(_module.experiment)
