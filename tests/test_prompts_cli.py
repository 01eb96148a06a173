"""``stowbot prompts ...`` and ``stowbot experiment posture`` through Typer's CliRunner.

Prompt files are a temporary copy (``$STOWBOT_PROMPTS``); image sets are synthetic (clouds from
the catalog's shapes) except in the capture test, which renders one object at 160x120.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import typer
import yaml
from test_posture import copy_prompts, resting_cloud, write_tiny_clip
from typer.testing import CliRunner

import cli.experiment
import cli.prompts
from services.common.geometry import rot_x
from services.perception.pointcloud import Plane
from services.posture.dataset import ImageLabel, ImageSet, load_labels, write_image, write_labels
from services.posture.prompts import Category, category_path, load_category
from services.world.spec import SCENES_DIR

app = typer.Typer()
app.add_typer(cli.prompts.app, name="prompts")
app.add_typer(cli.experiment.app, name="experiment")
runner = CliRunner()
FLOOR = Plane(normal=np.array([0.0, 0.0, 1.0]), offset_m=0.0)


@pytest.fixture(autouse=True)
def wide_console(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli.prompts.console, "width", 200)
    monkeypatch.setattr(cli.experiment.console, "width", 200)


@pytest.fixture
def prompts_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    directory = copy_prompts(tmp_path)
    monkeypatch.setenv("STOWBOT_PROMPTS", str(directory))
    monkeypatch.delenv("STOWBOT_CLIP_CHECKPOINT", raising=False)
    monkeypatch.delenv("STOWBOT_CLIP_MODEL", raising=False)
    return directory


@pytest.fixture(scope="module")
def tiny_clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_tiny_clip(tmp_path_factory.mktemp("tiny_clip"))


SYNTHETIC = [  # (object, posture, rotation, is_default)
    ("chips_can", "default", np.eye(3), True),
    ("chips_can", "lying", rot_x(math.pi / 2), False),
    ("mustard_bottle", "default", np.eye(3), True),
    ("mustard_bottle", "lying", rot_x(math.pi / 2), False),
]


@pytest.fixture
def images(tmp_path: Path) -> Path:
    """A labelled set with a flat-colour picture, a box mask and a synthetic cloud each."""
    out = tmp_path / "images"
    labels = []
    for k, (obj, posture, rotation, is_default) in enumerate(SYNTHETIC):
        rgb = np.full((60, 80, 3), 200, np.uint8)
        mask = np.zeros((60, 80), bool)
        mask[20:40, 30 + k : 50 + k] = True
        rgb[mask] = (200, 120, 20)
        category = Category.CAN if obj == "chips_can" else Category.BOTTLE
        label = ImageLabel(
            name=f"{obj}_{posture}",
            object_type=obj,
            category=category,
            commanded_posture=posture,
            yaw_deg=30.0,
            shown_posture=posture,
            is_default=is_default,
        )
        write_image(out, label, rgb, mask, resting_cloud(obj, rotation), FLOOR)
        labels.append(label)
    write_labels(
        out, ImageSet(scene="synthetic", seed=0, camera="none", width=80, height=60, images=labels)
    )
    return out


def invoke(*args: str, input: str | None = None, env: dict[str, str] | None = None):
    return runner.invoke(app, list(args), input=input, env=env)


# --- editing --------------------------------------------------------------------------------
def test_list_shows_the_selected_pairs_and_their_types(prompts_dir: Path) -> None:
    result = invoke("prompts", "list")
    assert result.exit_code == 0, result.output
    assert "a box standing upright on its bottom on the floor" in result.output
    assert "tomato_soup_can, coffee_can, chips_can" in result.output


def test_show_numbers_the_pairs(prompts_dir: Path) -> None:
    result = invoke("prompts", "show", "bottle")
    assert result.exit_code == 0, result.output
    assert (
        "a bottle lying on its side on the floor" in result.output and "selected" in result.output
    )


def test_add_select_remove(prompts_dir: Path) -> None:
    before = category_path(Category.CAN, prompts_dir).read_text()
    result = invoke(
        "prompts",
        "add",
        "can",
        "--default",
        "an upright tin",
        "--non-default",
        "a tin on its side",
        "--select",
    )
    assert result.exit_code == 0, result.output
    assert (prompts_dir / "can.yaml.bak").read_text() == before
    prompts = load_category(Category.CAN, prompts_dir)
    assert prompts.selected == 4 and prompts.selected_pair.default == "an upright tin"
    assert invoke("prompts", "select", "can", "2").exit_code == 0
    assert invoke("prompts", "remove", "can", "4").exit_code == 0
    prompts = load_category(Category.CAN, prompts_dir)
    assert len(prompts.pairs) == 3 and prompts.selected == 2


@pytest.mark.parametrize(
    "args, says",
    [
        (("add", "can", "--default", "same", "--non-default", "same"), "must differ"),
        (("add", "can", "--default", "", "--non-default", "x"), "must not be empty"),
        (("remove", "can", "1"), "select another one first"),
        (("select", "can", "7"), "no pair 7"),
    ],
    ids=["equal-prompts", "empty-prompt", "remove-selected", "select-missing"],
)
def test_bad_edit_exits_2_and_writes_nothing(
    prompts_dir: Path, args: tuple[str, ...], says: str
) -> None:
    path = category_path(Category.CAN, prompts_dir)
    before = path.read_text()
    result = invoke("prompts", *args)
    assert result.exit_code == 2 and says in result.output, result.output
    assert path.read_text() == before and not (prompts_dir / "can.yaml.bak").exists()


def test_broken_file_is_reported_with_line_and_field(prompts_dir: Path) -> None:
    path = category_path(Category.CAN, prompts_dir)
    path.write_text(path.read_text().replace("selected: 1", "selected: 5"))
    result = invoke("prompts", "show", "can")
    assert result.exit_code == 2
    assert (
        "can.yaml:6: field 'selected': selected must be a pair number from 1 to 3"
        in result.output.replace("\n", "")
    )


def test_prompts_dir_option(tmp_path: Path, prompts_dir: Path) -> None:
    other = copy_prompts(tmp_path / "other")
    assert invoke("prompts", "--prompts-dir", str(other), "select", "box", "3").exit_code == 0
    assert load_category(Category.BOX, other).selected == 3
    assert load_category(Category.BOX, prompts_dir).selected == 1


# --- evaluate / tune ------------------------------------------------------------------------
def test_evaluate_without_weights_says_so_and_uses_geometry(
    prompts_dir: Path, images: Path
) -> None:
    result = invoke("prompts", "evaluate", "--all", "--images", str(images))
    assert result.exit_code == 0, result.output
    assert "CLIP: unavailable: no CLIP weights; set STOWBOT_CLIP_CHECKPOINT=" in result.output
    assert "clip pair" not in result.output and "pair 1 " not in result.output  # no scores
    assert result.output.count("│ geometric │") == 2  # one accuracy table per category
    assert "2/2" in result.output
    sheet = cv2.imread(str(images / "contact_sheet.png"))
    assert sheet is not None and sheet.shape[1] == 5 * 200


def test_evaluate_scores_every_pair_with_a_checkpoint(
    prompts_dir: Path, images: Path, tiny_clip: Path
) -> None:
    result = invoke(
        "prompts",
        "evaluate",
        "can",
        "--images",
        str(images),
        env={"STOWBOT_CLIP_CHECKPOINT": str(tiny_clip)},
    )
    assert result.exit_code == 0, result.output
    assert f"CLIP: open_clip folder {tiny_clip}" in result.output
    for k in (1, 2, 3):
        assert f"clip pair {k}" in result.output
    assert "pair 1*" in result.output and "mustard" not in result.output
    assert (images / "contact_sheet_can.png").is_file()


def test_evaluate_needs_a_category_or_all(prompts_dir: Path, images: Path) -> None:
    assert invoke("prompts", "evaluate", "--images", str(images)).exit_code == 2


def test_tune_adds_a_typed_pair_and_saves_the_chosen_one(
    prompts_dir: Path, images: Path, tiny_clip: Path
) -> None:
    script = "\n".join(["x", "n", "a tall can on its end", "a can on its side", "4"]) + "\n"
    result = invoke(
        "prompts",
        "tune",
        "can",
        "--images",
        str(images),
        input=script,
        env={"STOWBOT_CLIP_CHECKPOINT": str(tiny_clip)},
    )
    assert result.exit_code == 0, result.output
    assert "not understood" in result.output
    assert result.output.count("clip pair 4") == 1  # re-evaluated with the typed pair
    prompts = load_category(Category.CAN, prompts_dir)
    assert prompts.selected == 4
    assert prompts.selected_pair.default == "a tall can on its end"
    assert prompts.selected_pair.note == "typed in `prompts tune`"
    assert (prompts_dir / "can.yaml.bak").is_file()


def test_tune_quit_saves_nothing(prompts_dir: Path, images: Path, tiny_clip: Path) -> None:
    before = category_path(Category.CAN, prompts_dir).read_text()
    result = invoke(
        "prompts",
        "tune",
        "can",
        "--images",
        str(images),
        input="n\nsame\nsame\nq\n",
        env={"STOWBOT_CLIP_CHECKPOINT": str(tiny_clip)},
    )
    assert result.exit_code == 0, result.output
    assert "rejected" in result.output and "nothing saved" in result.output
    assert category_path(Category.CAN, prompts_dir).read_text() == before


def test_tune_without_weights_stops(prompts_dir: Path, images: Path) -> None:
    result = invoke("prompts", "tune", "can", "--images", str(images), input="q\n")
    assert result.exit_code == 1
    assert "no CLIP weights" in result.output and "needs CLIP weights" in result.output


def test_experiment_prints_table_two(prompts_dir: Path, images: Path) -> None:
    result = invoke("experiment", "posture", "--images", str(images))
    assert result.exit_code == 0, result.output
    assert "22/25 = 88 %" in result.output
    assert "ours: geometric" in result.output and "ours: clip" not in result.output
    assert "4/4 = 100 %" in result.output
    assert "CLIP is not measured here" in result.output


# --- capture (renders) ----------------------------------------------------------------------
@pytest.mark.render
def test_capture_renders_and_labels_five_postures(prompts_dir: Path, tmp_path: Path) -> None:
    scene = yaml.safe_load((SCENES_DIR / "home_tidyup.yaml").read_text())
    scene.update(
        name="one_chips_can", furniture=[], non_default_count=0, objects=[{"type": "chips_can"}]
    )
    scene_path = tmp_path / "one_chips_can.yaml"
    scene_path.write_text(yaml.safe_dump(scene))
    out = tmp_path / "captured"
    result = invoke(
        "prompts", "capture", "--scene", str(scene_path), "--out", str(out), "--width", "160"
    )
    assert result.exit_code == 0, result.output
    labels = load_labels(out)
    assert [i.is_default for i in labels.images] == [True, True, False, False, False]
    assert (labels.width, labels.height) == (160, 120)
    assert cv2.imread(str(out / labels.images[0].mask_file), cv2.IMREAD_GRAYSCALE).any()
    result = invoke("prompts", "evaluate", "can", "--images", str(out))
    assert result.exit_code == 0, result.output
    assert "│ geometric │" in result.output and "5/5" in result.output


def test_an_edit_outside_the_project_copies_the_shipped_prompts_here_first(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without --prompts-dir or $STOWBOT_PROMPTS, an edit does not write the shipped prompts:
    the folder is copied to ./prompts, the edit goes there, and commands run here read it."""
    from services.posture.prompts import DEFAULT_PROMPTS_DIR

    monkeypatch.delenv("STOWBOT_PROMPTS", raising=False)
    monkeypatch.chdir(tmp_path)
    shipped = category_path(Category.CAN, DEFAULT_PROMPTS_DIR).read_text()
    result = invoke(
        "prompts",
        "add",
        "can",
        "--default",
        "a can on its base",
        "--non-default",
        "a can on its side",
    )
    assert result.exit_code == 0, result.output
    assert "the shipped prompts are not edited" in result.output
    assert category_path(Category.CAN, DEFAULT_PROMPTS_DIR).read_text() == shipped
    here = load_category(Category.CAN, tmp_path / "prompts")
    assert here.pairs[-1].default == "a can on its base"
    assert (tmp_path / "prompts" / "categories.yaml").is_file()  # the whole folder
    shown = invoke("prompts", "show", "can")
    assert "a can on its base" in shown.output
