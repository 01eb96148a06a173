"""`stowbot layout list | show | add | edit | remove | validate | render`: shelf layouts.

Layouts live in ``layouts/shelves.yaml`` (or the file ``--file`` / ``$STOWBOT_LAYOUTS`` names).
Every change is checked against the layout's scene (the tier exists, the product is in the
catalog, every item stands on the board and none overlaps another) before the file is
rewritten atomically; a rejected change leaves the file as it was, byte for byte.

A row is given as ``key=value`` pairs joined by commas:
``tier=1,type=rice_ball,count=9,x=-0.16,y=-0.162,spacing=0.04[,along=y][,yaw=0]``
(x, y: the first item's centre on the board, m; spacing: centre to centre, m).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import msgspec
import typer
from rich.console import Console
from rich.table import Column, Table

from cli.errors import config_errors, refused
from services.world.display import display_positions
from services.world.shelf_layouts import (
    LAYOUTS_ENV,
    NAME_PATTERN,
    NAME_RULE,
    Along,
    Row,
    ShelfLayout,
    layouts_path,
    layouts_to_edit,
    load_layouts,
    save_layouts,
)
from services.world.spec import load_scene

app = typer.Typer(no_args_is_help=True)
console = Console()

NameArg = Annotated[str, typer.Argument(help="Layout name.")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")]
RowOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--row",
        help="A row, keys comma-separated: tier=1, type=rice_ball, count=9, x=-0.16, "
        "y=-0.162, spacing=0.04 [, along=x|y] [, yaw=0] (x, y: the first item's centre on "
        "the board, m); repeat for more rows.",
    ),
]
ROW_KEYS = {
    "tier": "tier",
    "type": "type",
    "count": "count",
    "x": "x",
    "y": "y",
    "spacing": "spacing_m",
    "along": "along",
    "yaw": "yaw_deg",
}
NEEDED = ("tier", "type", "count", "x", "y", "spacing")


@app.callback()
def main(
    ctx: typer.Context,
    file: Annotated[
        Path | None,
        typer.Option(
            "--file",
            envvar=LAYOUTS_ENV,
            help="Layouts file (default: ./layouts/shelves.yaml, else the shipped one).",
        ),
    ] = None,
) -> None:
    """List, edit, check and draw shelf layouts (which product goes where on the shelf)."""
    ctx.obj = file or layouts_path()


def _load(path: Path) -> dict[str, ShelfLayout]:
    with config_errors():
        return load_layouts(path)


def _layout(path: Path, name: str) -> tuple[dict[str, ShelfLayout], ShelfLayout]:
    layouts = _load(path)
    if name not in layouts:
        raise refused(
            f"no layout named {name!r} in {path}; layouts: {', '.join(layouts) or 'none'}"
        )
    return layouts, layouts[name]


def _row_fields(text: str, base: dict | None = None) -> dict:
    """``key=value,...`` -> Row fields (over ``base``, a row's fields, for an edit)."""
    fields = dict(base or {})
    given: set[str] = set()
    for part in filter(None, (p.strip() for p in text.split(","))):
        key, eq, value = part.partition("=")
        key = key.strip()
        if not eq or key not in ROW_KEYS:
            raise ValueError(f"row {text!r}: {part!r} is not one of {', '.join(ROW_KEYS)}=VALUE")
        if key in given:
            raise ValueError(f"row {text!r}: {key} given twice")
        given.add(key)
        value = value.strip()
        try:
            if key in ("tier", "count"):
                fields[key] = int(value)
            elif key in ("x", "y", "spacing", "yaw"):
                fields[ROW_KEYS[key]] = float(value)
            elif key == "along":
                fields[key] = Along(value).value
            else:
                fields[key] = value
        except ValueError:
            raise ValueError(f"row {text!r}: {key}={value!r} is not valid") from None
    have = set(fields) | ({"x", "y"} if "reference_m" in fields else set())
    missing = [k for k in NEEDED if ROW_KEYS[k] not in have]
    if missing:
        raise ValueError(f"row {text!r}: give {', '.join(missing)}")
    return fields


def _row(fields: dict) -> Row:
    fields = dict(fields)
    ref = list(fields.pop("reference_m", (None, None)))
    if "x" in fields:
        ref[0] = fields.pop("x")
    if "y" in fields:
        ref[1] = fields.pop("y")
    try:
        return msgspec.convert({**fields, "reference_m": ref}, Row)
    except msgspec.ValidationError as exc:
        raise ValueError(str(exc)) from None


def _save(path: Path, layouts: dict[str, ShelfLayout], message: str) -> None:
    target, made = layouts_to_edit(path)
    try:
        save_layouts(layouts, target)
    except (ValueError, msgspec.ValidationError) as exc:
        raise refused(unchanged=target, problem=str(exc)) from None
    console.print(message, highlight=False)
    if made:
        console.print(
            f"the shipped layouts are not edited: wrote {target}, a copy with this change "
            "(commands run in this folder read it)",
            soft_wrap=True,
            highlight=False,
        )


def _types(layout: ShelfLayout) -> str:
    return ", ".join(dict.fromkeys(r.type for r in layout.rows))


@app.command("list")
def list_(ctx: typer.Context, as_json: JsonOpt = False) -> None:
    """List the layouts."""
    path: Path = ctx.obj
    layouts = _load(path)
    if as_json:
        typer.echo(
            json.dumps({n: msgspec.to_builtins(lay) for n, lay in layouts.items()}, indent=2)
        )
        return
    table = Table(
        Column("layout", no_wrap=True),
        Column("scene / shelf", no_wrap=True),
        Column("rows", justify="right"),
        Column("items", justify="right"),
        Column("tiers"),
        Column("types"),
        title=str(path),
        pad_edge=False,
    )
    for name, lay in layouts.items():
        table.add_row(
            name,
            f"{lay.scene} / {lay.shelf}",
            str(len(lay.rows)),
            str(lay.item_count),
            " ".join(str(t) for t in sorted({r.tier for r in lay.rows})),
            _types(lay),
        )
    console.print(table)


@app.command()
def show(
    ctx: typer.Context,
    name: NameArg,
    as_json: JsonOpt = False,
    slots: Annotated[bool, typer.Option("--slots", help="Also list every item's slot.")] = False,
) -> None:
    """Show a layout's rows (and with --slots each item's position on the board and in the
    world); --json gives the layout and all its slots."""
    path: Path = ctx.obj
    _, lay = _layout(path, name)
    with config_errors():
        scene = load_scene(lay.scene)
    positions = display_positions(lay, scene)
    if as_json:
        doc = {"name": name, **msgspec.to_builtins(lay)}
        doc["slots"] = [s.to_dict() for s in positions]
        typer.echo(json.dumps(doc, indent=2))
        return
    table = Table(
        Column("row", justify="right"),
        Column("tier", justify="right"),
        Column("type", no_wrap=True),
        Column("count", justify="right"),
        Column("x", justify="right", no_wrap=True),
        Column("y", justify="right", no_wrap=True),
        Column("spacing", justify="right", no_wrap=True),
        Column("along"),
        Column("yaw", justify="right"),
        title=f"{name}: scene {lay.scene}, shelf {lay.shelf} (m, deg)",
        caption="x, y: the first item's centre on its board (x along it, y to the back)",
        pad_edge=False,
    )
    for i, r in enumerate(lay.rows):
        table.add_row(
            str(i),
            str(r.tier),
            r.type,
            str(r.count),
            f"{r.reference_m[0]:.3f}",
            f"{r.reference_m[1]:.3f}",
            f"{r.spacing_m:.3f}",
            r.along.value,
            f"{r.yaw_deg:g}",
        )
    console.print(table)
    console.print(f"{len(positions)} items: {_types(lay)}", highlight=False)
    if slots:
        st = Table(
            Column("row", justify="right"),
            Column("#", justify="right"),
            Column("type", no_wrap=True),
            Column("board x, y", no_wrap=True),
            Column("world x, y, z", no_wrap=True),
            Column("yaw", justify="right"),
            title="slots (board at rest; world yaw)",
            pad_edge=False,
        )
        for s in positions:
            bx, by, _ = s.board_xyz_m
            st.add_row(
                str(s.row),
                str(s.index),
                s.type,
                f"{bx:.3f}, {by:.3f}",
                ", ".join(f"{v:.3f}" for v in s.world_xyz_m),
                f"{s.world_yaw_deg:g}",
            )
        console.print(st)


@app.command()
def add(
    ctx: typer.Context,
    name: NameArg,
    scene: Annotated[str, typer.Option("--scene", help="The scene the layout is for.")],
    row: RowOpt = None,
    shelf: Annotated[str, typer.Option("--shelf", help="The scene's shelf.")] = "shelf",
) -> None:
    """Add a layout (one --row per row)."""
    path: Path = ctx.obj
    layouts = _load(path)
    if not NAME_PATTERN.match(name):
        raise refused(unchanged=path, problem=f"layout name {name!r} must {NAME_RULE}")
    if name in layouts:
        raise refused(
            unchanged=path, problem=f"layout {name!r} exists (use `stowbot layout edit {name}`)"
        )
    if not row:
        raise refused(
            unchanged=path,
            problem="give the rows: --row tier=..,type=..,count=..,x=..,y=..,spacing=..",
        )
    try:
        rows = [_row(_row_fields(r)) for r in row]
    except ValueError as exc:
        raise refused(unchanged=path, problem=str(exc)) from None
    try:
        lay = ShelfLayout(scene=scene, shelf=shelf, rows=rows)
    except ValueError as exc:
        raise refused(unchanged=path, problem=str(exc)) from None
    _save(path, {**layouts, name: lay}, f"added {name}: {len(rows)} rows, {lay.item_count} items")


@app.command()
def edit(
    ctx: typer.Context,
    name: NameArg,
    scene: Annotated[str | None, typer.Option("--scene", help="A new scene.")] = None,
    shelf: Annotated[str | None, typer.Option("--shelf", help="A new shelf.")] = None,
    row: RowOpt = None,
    set_row: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help="Change some fields of one row: I:key=value,... (e.g. --set 0:count=8,y=-0.15).",
        ),
    ] = None,
    drop: Annotated[
        list[int] | None, typer.Option("--drop", help="Remove row I (after --set).")
    ] = None,
) -> None:
    """Change a layout: --row replaces all its rows, --set changes fields of one row, --drop
    removes a row."""
    path: Path = ctx.obj
    layouts, lay = _layout(path, name)
    if not (scene or shelf or row or set_row or drop):
        raise refused(
            unchanged=path,
            problem="nothing to change: give --scene, --shelf, --row, --set or --drop",
        )
    rows = list(lay.rows)
    try:
        if row:
            rows = [_row(_row_fields(r)) for r in row]
        for change in set_row or []:
            index, colon, text = change.partition(":")
            if not colon or not index.strip().isdigit() or int(index) >= len(rows):
                raise ValueError(
                    f"--set {change!r}: give I:key=value,... with I 0 to {len(rows) - 1}"
                )
            i = int(index)
            rows[i] = _row(_row_fields(text, msgspec.to_builtins(rows[i])))
        for i in sorted(set(drop or []), reverse=True):
            if not 0 <= i < len(rows):
                raise ValueError(f"--drop {i}: rows are 0 to {len(rows) - 1}")
            del rows[i]
        new = ShelfLayout(scene=scene or lay.scene, shelf=shelf or lay.shelf, rows=rows)
    except ValueError as exc:
        raise refused(unchanged=path, problem=str(exc)) from None
    _save(path, {**layouts, name: new}, f"edited {name}: {len(rows)} rows, {new.item_count} items")


@app.command()
def remove(ctx: typer.Context, name: NameArg) -> None:
    """Remove a layout."""
    path: Path = ctx.obj
    layouts, _ = _layout(path, name)
    _save(path, {k: v for k, v in layouts.items() if k != name}, f"removed {name}")


@app.command()
def validate(file: Annotated[Path, typer.Argument(help="A layouts file to check.")]) -> None:
    """Check a layouts file against its scenes (exit 2 naming file:line: field on a problem)."""
    layouts = _load(file)
    items = sum(lay.item_count for lay in layouts.values())
    console.print(f"{file}: ok, {len(layouts)} layouts, {items} items", highlight=False)


@app.command()
def render(
    ctx: typer.Context,
    name: NameArg,
    out: Annotated[Path, typer.Option("--out", help="The PNG to write.")] = Path("layout.png"),
) -> None:
    """Draw a layout over its shelf: the front view and each tier's top view."""
    from cli.layout_render import render_layout

    if out.suffix.lower() != ".png":
        raise refused(f"--out {out}: give a file name ending in .png")
    if not out.parent.is_dir():
        raise refused(f"--out {out}: no folder {out.parent}")
    path: Path = ctx.obj
    _, lay = _layout(path, name)
    with config_errors():
        scene = load_scene(lay.scene)
    size = render_layout(name, lay, scene, out)
    console.print(f"wrote {out} ({size[0]} x {size[1]} px)", highlight=False)
