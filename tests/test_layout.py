"""Shelf layouts: display positions from a reference point, the checks against the scene's
shelf (file:line:field), and `stowbot layout` (a rejected change leaves the file unchanged)."""

from __future__ import annotations

import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from cli import layout
from services.common.yamlio import ConfigError
from services.world.display import display_positions
from services.world.shelf import SHELF_SIDE_M
from services.world.shelf_layouts import (
    LAYOUTS_PATH,
    Along,
    Row,
    ShelfLayout,
    load_layouts,
    product_footprint,
)
from services.world.spec import load_scene

app = typer.Typer()
app.add_typer(layout.app, name="layout")
runner = CliRunner()


@pytest.fixture(scope="module")
def scene():
    return load_scene("store_stock")


@pytest.fixture
def layouts_file(tmp_path: Path) -> Path:
    path = tmp_path / "shelves.yaml"
    shutil.copy(LAYOUTS_PATH, path)
    return path


def _run(path: Path, *args: str):
    return runner.invoke(app, ["layout", "--file", str(path), *args])


def test_the_default_layout_holds_24_rice_balls(scene) -> None:
    lay = load_layouts(LAYOUTS_PATH)["store_stock"]
    slots = display_positions(lay, scene)
    assert len(slots) == 24
    assert {s.type for s in slots} == {"rice_ball", "rice_ball_tuna", "rice_ball_kelp"}
    assert all(sum(s.type == t for s in slots) == 8 for t in {s.type for s in slots})


def test_positions_step_from_the_reference_point(scene) -> None:
    row = Row(tier=1, type="rice_ball", count=3, reference_m=(-0.1, -0.15), spacing_m=0.05)
    across = Row(
        tier=0, type="rice_ball", count=2, reference_m=(-0.3, 0.0), spacing_m=0.12, along=Along.X
    )
    slots = display_positions(ShelfLayout(scene="store_stock", rows=[row, across]), scene)
    board = np.array([s.board_xyz_m[:2] for s in slots])
    expected = [(-0.1, -0.15), (-0.1, -0.10), (-0.1, -0.05), (-0.3, 0), (-0.18, 0)]
    np.testing.assert_allclose(board, expected, atol=1e-12)
    # the shelf stands at (0.95, 0) turned -90 deg: its x is the world's -y, its front (-y)
    # faces the world's -x; a board's centre is SHELF_SIDE_M / 2 before the shelf's
    shelf = next(f for f in scene.furniture if f.name == "shelf")
    s = slots[1]
    fp = product_footprint("rice_ball")
    assert s.world_xyz_m[0] == pytest.approx(0.95 + (-0.10 - SHELF_SIDE_M / 2))
    assert s.world_xyz_m[1] == pytest.approx(0.1)
    assert s.world_xyz_m[2] == pytest.approx(shelf.tiers_m[1] - fp.z_m[0])  # on the board
    assert s.world_yaw_deg == pytest.approx(-90)
    # a board pulled out moves every slot towards the front (the world's -x here)
    out = display_positions(ShelfLayout(scene="store_stock", rows=[row]), scene, slide_m=0.2)
    assert out[1].world_xyz_m[0] == pytest.approx(s.world_xyz_m[0] - 0.2)


def _write_row(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


BAD_FILES = {
    # rice balls are 36 mm thick: 30 mm apart they overlap
    "overlap in a row": ("spacing_m: 0.055", "spacing_m: 0.03", "rows[0].spacing_m", "overlaps"),
    "off the board": ("count: 4", "count: 12", "rows[0].count", "off the board"),
    "reference off": ("[-0.3, -0.162]", "[-0.46, -0.162]", "rows[0].reference_m", "off the"),
    "rows overlap": ("[-0.18, -0.162]", "[-0.24, -0.162]", "rows[1].reference_m", "row 0's item"),
    "no such tier": ("tier: 1", "tier: 3", "rows[0].tier", "tiers 0 to 2"),
    "no such product": ("type: rice_ball,", "type: onigiri,", "rows[0].type", "onigiri"),
    "unknown field": ("yaw_deg: 0}", "yaw_deg: 0, colour: red}", "rows[0].colour", "unknown"),
    "no such shelf": ("shelf: shelf", "shelf: rack", "store_stock.shelf", "no shelf 'rack'"),
}


@pytest.mark.parametrize("case", list(BAD_FILES), ids=str)
def test_a_bad_layout_is_refused_with_file_line_and_field(layouts_file: Path, case: str) -> None:
    old, new, field, words = BAD_FILES[case]
    _write_row(layouts_file, old, new)
    line = next(i for i, t in enumerate(layouts_file.read_text().splitlines(), 1) if new in t)
    with pytest.raises(ConfigError) as err:
        load_layouts(layouts_file)
    assert err.value.line == line and field in err.value.field and words in err.value.problem
    result = runner.invoke(app, ["layout", "validate", str(layouts_file)])
    assert result.exit_code == 2 and f"{layouts_file}:{line}" in result.output


def test_validate_says_ok() -> None:
    result = runner.invoke(app, ["layout", "validate", str(LAYOUTS_PATH)])
    assert result.exit_code == 0 and "ok, 1 layouts, 24 items" in result.output


ROW = "tier=0,type=rice_ball_tuna,count=4,x=-0.3,y=-0.1,spacing=0.1,along=x"


def test_add_show_edit_remove(layouts_file: Path) -> None:
    before = layouts_file.read_bytes()
    result = _run(layouts_file, "add", "low", "--scene", "store_stock", "--row", ROW)
    assert result.exit_code == 0, result.output
    lay = load_layouts(layouts_file)["low"]
    assert lay.rows == [
        Row(
            tier=0,
            type="rice_ball_tuna",
            count=4,
            reference_m=(-0.3, -0.1),
            spacing_m=0.1,
            along=Along.X,
        )
    ]
    listed = json.loads(_run(layouts_file, "list", "--json").output)
    assert set(listed) == {"store_stock", "low"}
    shown = _run(layouts_file, "show", "low", "--json")
    doc = json.loads(shown.output)
    assert [s["board_xyz_m"][0] for s in doc["slots"]] == pytest.approx([-0.3, -0.2, -0.1, 0.0])
    table = _run(layouts_file, "show", "low", "--slots").output
    assert "rice_ball_tuna" in table and "-0.300" in table
    assert max(len(line) for line in table.splitlines()) <= 80
    result = _run(layouts_file, "edit", "low", "--set", "0:count=2,yaw=90", "--row", ROW)
    assert result.exit_code == 0, result.output
    row = load_layouts(layouts_file)["low"].rows[0]
    assert (row.count, row.yaw_deg, row.spacing_m) == (2, 90, 0.1)
    assert _run(layouts_file, "remove", "low").exit_code == 0
    assert layouts_file.read_bytes() == before  # the file reads as it did


BAD_CHANGES = {
    "overlapping rows": (
        ["add", "x", "--scene", "store_stock", "--row", ROW, "--row", ROW],
        "overlaps",
    ),
    "off the board": (
        ["add", "x", "--scene", "store_stock", "--row", ROW.replace("count=4", "count=9")],
        "off the board",
    ),
    "not a number": (
        ["add", "x", "--scene", "store_stock", "--row", ROW.replace("x=-0.3", "x=left")],
        "x='left'",
    ),
    "missing key": (
        ["add", "x", "--scene", "store_stock", "--row", "tier=0,type=rice_ball"],
        "give count",
    ),
    "unknown key": (["add", "x", "--scene", "store_stock", "--row", ROW + ",colour=red"], "colour"),
    "nan spacing": (
        ["add", "x", "--scene", "store_stock", "--row", ROW.replace("spacing=0.1", "spacing=nan")],
        "spacing_m",
    ),
    "no such scene": (["add", "x", "--scene", "moon", "--row", ROW], "moon"),
    "bad name": (["add", "a b", "--scene", "store_stock", "--row", ROW], "layout name"),
    "exists": (["add", "store_stock", "--scene", "store_stock", "--row", ROW], "exists"),
    "edit overlap": (["edit", "store_stock", "--set", "1:x=-0.12"], "overlaps"),
    "edit no row": (["edit", "store_stock", "--set", "7:count=1"], "--set"),
    "edit nothing": (["edit", "store_stock"], "nothing to change"),
    "remove unknown": (["remove", "nope"], "no layout named"),
}


@pytest.mark.parametrize("case", list(BAD_CHANGES), ids=str)
def test_a_bad_change_is_refused_and_the_file_unchanged(layouts_file: Path, case: str) -> None:
    args, words = BAD_CHANGES[case]
    before = layouts_file.read_bytes()
    result = _run(layouts_file, *args)
    assert result.exit_code == 2, result.output
    assert words in " ".join(result.output.split())
    assert layouts_file.read_bytes() == before


def test_render_writes_a_png(tmp_path: Path) -> None:
    out = tmp_path / "layout.png"
    result = runner.invoke(
        app, ["layout", "--file", str(LAYOUTS_PATH), "render", "store_stock", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    head = out.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", head[16:24])
    assert (width, height) == (1600, 750)


def test_an_edit_elsewhere_goes_to_this_folder_not_the_shipped_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without --file or $STOWBOT_LAYOUTS an edit lands in ./layouts/shelves.yaml, a copy of
    the shipped layouts that commands run there then read."""
    monkeypatch.delenv("STOWBOT_LAYOUTS", raising=False)
    monkeypatch.chdir(tmp_path)
    shipped = LAYOUTS_PATH.read_bytes()
    result = runner.invoke(app, ["layout", "add", "low", "--scene", "store_stock", "--row", ROW])
    assert result.exit_code == 0, result.output
    assert "the shipped layouts are not edited" in " ".join(result.output.split())
    assert LAYOUTS_PATH.read_bytes() == shipped
    assert set(load_layouts(tmp_path / "layouts" / "shelves.yaml")) == {"store_stock", "low"}
    assert "low" in runner.invoke(app, ["layout", "list"]).output


def test_a_bad_value_shows_in_the_error_as_given(layouts_file: Path) -> None:
    """The problem text reaches the terminal as written: list values such as [nan, -0.16]
    are not taken for console markup and dropped."""
    row = ",".join("x=nan" if part.startswith("x=") else part for part in ROW.split(","))
    result = _run(layouts_file, "add", "x", "--scene", "store_stock", "--row", row)
    assert result.exit_code == 2
    assert "nan" in result.output and "[" in result.output


@pytest.mark.parametrize("out", ["layout.jpgg", "layout", "no/such/folder/layout.png"])
def test_render_refuses_what_is_not_a_png_file(tmp_path: Path, out: str) -> None:
    target = tmp_path / out
    result = runner.invoke(
        app, ["layout", "--file", str(LAYOUTS_PATH), "render", "store_stock", "--out", str(target)]
    )
    assert result.exit_code == 2, result.output
    assert "error:" in result.output and not target.exists()
