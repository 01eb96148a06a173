"""``stowbot prompts ...``: the human in the loop of CLIP posture verification (paper, III.C).

list | show | add | remove | select edit ``prompts/<category>.yaml`` (validated, atomic, the
previous file kept as ``.bak``); capture renders the paper's Fig. 9 set (each tidy-up object in
2 default and 3 non-default postures, from the head camera); evaluate scores a set with every
candidate pair and the geometric verifier; tune lets an operator try pairs and keep one.

The prompt folder is ``--prompts-dir``, else ``$STOWBOT_PROMPTS``, else the repository's.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from cli.errors import config_errors
from cli.prompts_common import (
    CategoryArg,
    NumberArg,
    console,
    fail,
    folder_to_edit,
    pairs_table,
    prompt_folder,
)

# cli.experiment renders and scores the Fig. 9 set with these.
from cli.prompts_images import (  # noqa: F401
    CAPTURE_STANDOFF_M,
    capture_fig9,
    load_evaluation_inputs,
    write_sheet,
)
from cli.prompts_images import app as images_app
from services.posture.prompts import (
    Category,
    CategoryPrompts,
    PromptEditError,
    PromptPair,
    category_of,
    load_all,
    load_category,
    load_category_map,
    prompts_dir,
    save_category,
    with_pair_added,
    with_pair_removed,
    with_selected,
)
from services.world.spec import load_catalog

app = typer.Typer(
    no_args_is_help=True, help="CLIP prompt pairs per object category: edit, evaluate, tune."
)


@app.callback()
def main(
    ctx: typer.Context,
    prompts_dir_opt: Annotated[
        Path | None,
        typer.Option(
            "--prompts-dir",
            help="Prompt folder (default: $STOWBOT_PROMPTS, else ./prompts, else the shipped one).",
        ),
    ] = None,
) -> None:
    """CLIP prompt pairs per object category."""
    ctx.ensure_object(dict)["prompts_dir"] = prompts_dir(prompts_dir_opt)


# --- list / show / add / remove / select ------------------------------------------------------
@app.command("list")
def list_(ctx: typer.Context) -> None:
    """Every category: its pairs, the selected one, and the object types that use it."""
    directory = prompt_folder(ctx)
    with config_errors():
        catalog = load_catalog()
        everything = load_all(directory)
        category_map = load_category_map(directory, catalog)
    table = Table(title=f"prompt pairs in {directory}", title_justify="left")
    for column in (
        "category",
        "pairs",
        "selected",
        "default prompt",
        "non-default prompt",
        "object types",
    ):
        table.add_column(column)
    for category, prompts in everything.items():
        pair = prompts.selected_pair
        types = [t for t in catalog.objects if category_of(t, category_map, catalog) is category]
        table.add_row(
            category.value,
            str(len(prompts.pairs)),
            str(prompts.selected),
            pair.default,
            pair.non_default,
            ", ".join(types),
        )
    console.print(table)


@app.command()
def show(ctx: typer.Context, category: CategoryArg) -> None:
    """The candidate pairs of one category, numbered."""
    with config_errors():
        prompts = load_category(category, prompt_folder(ctx))
    console.print(pairs_table(prompts, f"{category.value} prompt pairs"))


def _edit(
    ctx: typer.Context,
    category: Category,
    change: Callable[[CategoryPrompts], CategoryPrompts],
    what: str,
) -> None:
    directory = prompt_folder(ctx)
    with config_errors():
        prompts = load_category(category, directory)
        try:
            changed = change(prompts)
        except (PromptEditError, ValueError) as exc:
            raise fail(f"{category.value}: {exc}") from None
        path = save_category(changed, folder_to_edit(ctx))
    console.print(f"{what}; wrote {path} (previous version: {path.name}.bak)")
    console.print(pairs_table(changed, f"{category.value} prompt pairs"))


@app.command()
def add(
    ctx: typer.Context,
    category: CategoryArg,
    default: Annotated[str, typer.Option("--default", help="Prompt for the default posture.")],
    non_default: Annotated[str, typer.Option("--non-default", help="Prompt for the others.")],
    note: Annotated[str, typer.Option(help="Where the pair comes from.")] = "added by an operator",
    select: Annotated[bool, typer.Option(help="Also make it the selected pair.")] = False,
) -> None:
    """Add a candidate pair (validated; the file is rewritten atomically)."""
    _edit(
        ctx,
        category,
        lambda p: with_pair_added(
            p, PromptPair(default=default, non_default=non_default, note=note), select
        ),
        f"added a pair to {category.value}" + (" and selected it" if select else ""),
    )


@app.command()
def remove(ctx: typer.Context, category: CategoryArg, number: NumberArg) -> None:
    """Remove candidate pair NUMBER (not the selected one)."""
    _edit(ctx, category, lambda p: with_pair_removed(p, number), f"removed pair {number}")


@app.command()
def select(ctx: typer.Context, category: CategoryArg, number: NumberArg) -> None:
    """Make pair NUMBER the one the posture verifier uses."""
    _edit(ctx, category, lambda p: with_selected(p, number), f"selected pair {number}")


app.add_typer(images_app)  # capture, evaluate, tune: no group of their own
