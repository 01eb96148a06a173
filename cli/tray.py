"""`stowbot tray list | add NAME --width-mm W --depth-mm D | edit NAME ... | remove NAME`.

Tray sizes live in ``layouts/trays.yaml`` (or the file ``--file`` / ``$STOWBOT_TRAYS`` names).
Every change is validated (sizes 50-2000 mm, rim 0-200 mm, colour in [0, 1]) before the file
is rewritten atomically; a rejected change leaves the file as it was, byte for byte.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import msgspec
import typer
from rich.console import Console
from rich.table import Column, Table

from cli.errors import config_errors, refused
from services.world.spec import list_scenes
from services.world.trays import (
    TRAYS_ENV,
    TraySize,
    check_tray_name,
    load_trays,
    save_trays,
    trays_path,
    trays_to_edit,
)

app = typer.Typer(no_args_is_help=True)
console = Console()

WidthOpt = Annotated[float, typer.Option("--width-mm", help="Inner width (the tray's x), mm.")]
DepthOpt = Annotated[float, typer.Option("--depth-mm", help="Inner depth (the tray's y), mm.")]
RimOpt = Annotated[float, typer.Option("--rim-height-mm", help="Rim height above the floor, mm.")]
ColorOpt = Annotated[
    tuple[float, float, float] | None,
    typer.Option("--color", help="RGB in [0, 1], e.g. --color 0.15 0.35 0.75."),
]
NameArg = Annotated[str, typer.Argument(help="Tray name (as scenes refer to it).")]


@app.callback()
def main(
    ctx: typer.Context,
    file: Annotated[
        Path | None,
        typer.Option(
            "--file",
            envvar=TRAYS_ENV,
            help="Trays file (default: ./layouts/trays.yaml, else the shipped one).",
        ),
    ] = None,
) -> None:
    """List and edit tray sizes."""
    ctx.obj = file or trays_path()


def _scenes_using(name: str) -> list[str]:
    """Scenes whose furniture names this tray size (text search: scenes may be invalid)."""
    return [p.stem for p in list_scenes() if f"tray: {name}" in p.read_text(encoding="utf-8")]


def _save(path: Path, trays: dict[str, TraySize], message: str) -> None:
    target, made = trays_to_edit(path)
    try:
        save_trays(trays, target)
    except (ValueError, msgspec.ValidationError) as exc:
        raise refused(unchanged=target, problem=str(exc)) from None
    console.print(message)
    if made:
        console.print(
            f"the shipped trays are not edited: wrote {target}, a copy with this change "
            "(commands run in this folder read it)",
            soft_wrap=True,  # (a path broken across lines cannot be copied)
            highlight=False,
        )


def _size(path: Path, name: str, **fields: object) -> TraySize:
    try:
        return TraySize(**fields)  # type: ignore[arg-type]
    except (ValueError, TypeError) as exc:
        raise refused(unchanged=path, problem=f"tray {name!r}: {exc}") from None


def _trays_with(ctx: typer.Context, name: str) -> tuple[Path, dict[str, TraySize]]:
    """The trays file in use and its trays, which must hold ``name`` (else exit 2)."""
    path: Path = ctx.obj
    with config_errors():
        trays = load_trays(path)
    if name not in trays:
        raise refused(
            unchanged=path, problem=f"no tray named {name!r}; trays: {', '.join(trays) or 'none'}"
        )
    return path, trays


@app.command("list")
def list_(ctx: typer.Context) -> None:
    """List the tray sizes."""
    path: Path = ctx.obj
    with config_errors():
        trays = load_trays(path)
    table = Table(
        Column("tray", no_wrap=True),
        Column("width", justify="right", min_width=5, no_wrap=True),
        Column("depth", justify="right", min_width=5, no_wrap=True),
        Column("rim", justify="right", min_width=3, no_wrap=True),
        Column("color", no_wrap=True),
        Column("scenes", no_wrap=True),
        title=f"{path} (sizes in mm)",
        pad_edge=False,
    )
    for name, t in trays.items():
        table.add_row(
            name,
            f"{t.width_mm:g}",
            f"{t.depth_mm:g}",
            f"{t.rim_height_mm:g}",
            " ".join(f"{c:g}" for c in t.color),
            "\n".join(_scenes_using(name)),
        )
    console.print(table)


@app.command()
def add(
    ctx: typer.Context,
    name: NameArg,
    width_mm: WidthOpt,
    depth_mm: DepthOpt,
    rim_height_mm: RimOpt = 15.0,
    color: ColorOpt = None,
) -> None:
    """Add a tray size."""
    path: Path = ctx.obj
    with config_errors():
        trays = load_trays(path)
    try:
        check_tray_name(name)
    except ValueError as exc:
        raise refused(unchanged=path, problem=str(exc)) from None
    if name in trays:
        raise refused(
            unchanged=path, problem=f"tray {name!r} exists (use `stowbot tray edit {name}`)"
        )
    extra = {"color": color} if color is not None else {}
    size = _size(
        path, name, width_mm=width_mm, depth_mm=depth_mm, rim_height_mm=rim_height_mm, **extra
    )
    _save(path, {**trays, name: size}, f"added {name}: {width_mm:g} x {depth_mm:g} mm")


@app.command()
def edit(
    ctx: typer.Context,
    name: NameArg,
    width_mm: Annotated[
        float | None, typer.Option("--width-mm", help="New inner width, mm.")
    ] = None,
    depth_mm: Annotated[
        float | None, typer.Option("--depth-mm", help="New inner depth, mm.")
    ] = None,
    rim_height_mm: Annotated[
        float | None, typer.Option("--rim-height-mm", help="New rim height, mm.")
    ] = None,
    color: ColorOpt = None,
) -> None:
    """Change a tray size's fields (the others keep their values)."""
    path, trays = _trays_with(ctx, name)
    changes = {
        k: v
        for k, v in (
            ("width_mm", width_mm),
            ("depth_mm", depth_mm),
            ("rim_height_mm", rim_height_mm),
            ("color", color),
        )
        if v is not None
    }
    if not changes:
        raise refused(
            unchanged=path,
            problem="nothing to change: give --width-mm, --depth-mm, --rim-height-mm or --color",
        )
    size = _size(path, name, **{**msgspec.structs.asdict(trays[name]), **changes})
    _save(
        path,
        {**trays, name: size},
        f"edited {name}: " + ", ".join(f"{k}={v}" for k, v in changes.items()),
    )


@app.command()
def remove(
    ctx: typer.Context,
    name: NameArg,
    force: Annotated[bool, typer.Option(help="Remove even if scenes use it.")] = False,
) -> None:
    """Remove a tray size (refused while a scene uses it, unless --force)."""
    path, trays = _trays_with(ctx, name)
    users = _scenes_using(name)
    if users and not force:
        raise refused(
            unchanged=path,
            problem=f"tray {name!r} is used by scenes {', '.join(users)} (--force removes it)",
        )
    _save(path, {k: v for k, v in trays.items() if k != name}, f"removed {name}")
