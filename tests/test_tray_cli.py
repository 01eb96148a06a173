"""`stowbot tray`: tray sizes validated, written atomically; a rejected edit changes nothing."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from cli import tray
from services.world.trays import TRAYS_PATH, TraySize, load_trays

app = typer.Typer()
app.add_typer(tray.app, name="tray")
runner = CliRunner()


@pytest.fixture
def trays_file(tmp_path: Path) -> Path:
    path = tmp_path / "trays.yaml"
    shutil.copy(TRAYS_PATH, path)
    return path


def _run(path: Path, *args: str):
    return runner.invoke(app, ["tray", "--file", str(path), *args])


def test_list_shows_the_trays(trays_file: Path) -> None:
    result = _run(trays_file, "list")
    assert result.exit_code == 0, result.output
    assert "tray_37x29" in result.output and "370" in result.output


def test_add_then_edit_then_remove(trays_file: Path) -> None:
    assert (
        _run(trays_file, "add", "tray_40x30", "--width-mm", "400", "--depth-mm", "300").exit_code
        == 0
    )
    assert load_trays(trays_file)["tray_40x30"] == TraySize(width_mm=400, depth_mm=300)
    result = _run(
        trays_file, "edit", "tray_40x30", "--depth-mm", "250", "--color", "0.2", "0.6", "0.3"
    )
    assert result.exit_code == 0, result.output
    assert load_trays(trays_file)["tray_40x30"] == TraySize(
        width_mm=400, depth_mm=250, color=(0.2, 0.6, 0.3)
    )
    assert _run(trays_file, "remove", "tray_40x30").exit_code == 0
    assert trays_file.read_bytes() == TRAYS_PATH.read_bytes()  # the file reads as it did


BAD_ADDS = {
    "zero width": (["--width-mm", "0", "--depth-mm", "290"], "width_mm"),
    "negative depth": (["--width-mm", "370", "--depth-mm", "-5"], "depth_mm"),
    "absurd width": (["--width-mm", "5000", "--depth-mm", "290"], "width_mm"),
    "not a number": (["--width-mm", "wide", "--depth-mm", "290"], "--width-mm"),
    "nan": (["--width-mm", "nan", "--depth-mm", "290"], "width_mm"),
    "rim too high": (
        ["--width-mm", "370", "--depth-mm", "290", "--rim-height-mm", "500"],
        "rim_height_mm",
    ),
    "colour out of range": (
        ["--width-mm", "370", "--depth-mm", "290", "--color", "2", "0", "0"],
        "color",
    ),
}


@pytest.mark.parametrize("case", list(BAD_ADDS), ids=str)
def test_bad_size_rejected_and_file_unchanged(trays_file: Path, case: str) -> None:
    args, field = BAD_ADDS[case]
    before = trays_file.read_bytes()
    result = _run(trays_file, "add", "tray_new", *args)
    assert result.exit_code == 2
    assert field in result.output
    assert trays_file.read_bytes() == before


@pytest.mark.parametrize(
    "args",
    [
        ["edit", "tray_37x29", "--width-mm", "-1"],
        ["edit", "tray_37x29"],  # nothing to change
        ["edit", "no_such_tray", "--width-mm", "300"],
        ["add", "tray_37x29", "--width-mm", "300", "--depth-mm", "200"],  # exists
        ["add", "bad name", "--width-mm", "300", "--depth-mm", "200"],
        ["remove", "no_such_tray"],
        ["remove", "tray_37x29"],  # home_tidyup uses it
    ],
    ids=[
        "bad-edit",
        "empty-edit",
        "edit-unknown",
        "add-existing",
        "bad-name",
        "remove-unknown",
        "remove-used",
    ],
)
def test_rejected_command_leaves_file_unchanged(trays_file: Path, args: list[str]) -> None:
    before = trays_file.read_bytes()
    result = _run(trays_file, *args)
    assert result.exit_code == 2
    assert "unchanged" in result.output
    assert trays_file.read_bytes() == before


def test_trays_file_from_environment(trays_file: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("STOWBOT_TRAYS", str(trays_file))
    result = runner.invoke(
        app, ["tray", "add", "tray_50x40", "--width-mm", "500", "--depth-mm", "400"]
    )
    assert result.exit_code == 0, result.output
    assert "tray_50x40" in load_trays()  # the default path follows the variable too
    assert "tray_50x40" not in load_trays(TRAYS_PATH)


def test_an_edit_outside_the_project_goes_to_this_folder_not_the_shipped_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without --file or $STOWBOT_TRAYS, an edit lands where the operator is: a copy of the
    shipped trays in ./layouts/trays.yaml, which commands run there then read; the shipped
    file is not written."""
    monkeypatch.delenv("STOWBOT_TRAYS", raising=False)
    monkeypatch.chdir(tmp_path)
    shipped = TRAYS_PATH.read_bytes()
    result = runner.invoke(
        app, ["tray", "add", "tray_50x40", "--width-mm", "500", "--depth-mm", "400"]
    )
    assert result.exit_code == 0, result.output
    local = tmp_path / "layouts" / "trays.yaml"
    assert "the shipped trays are not edited" in result.output and local.name in result.output
    assert TRAYS_PATH.read_bytes() == shipped
    here = load_trays()
    assert here["tray_50x40"] == TraySize(width_mm=500, depth_mm=400)
    assert set(load_trays(TRAYS_PATH)) < set(here)  # the shipped ones, and the new one
    listed = runner.invoke(app, ["tray", "list"])
    assert "tray_50x40" in listed.output and "shipped" not in listed.output
    again = runner.invoke(app, ["tray", "edit", "tray_50x40", "--depth-mm", "350"])
    assert again.exit_code == 0 and "not edited" not in again.output  # (the copy is in use)
    assert load_trays()["tray_50x40"].depth_mm == 350
