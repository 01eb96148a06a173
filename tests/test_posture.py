"""Posture verification: prompt files, CLIP (tiny real checkpoint), geometry, fusion, base face,
and the bus service. Synthetic clouds come from the catalog's shapes; one test renders."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from services.bus import rpc
from services.bus.codec import NDArray
from services.common.geometry import rot_x, rot_y, rot_z
from services.common.yamlio import ConfigError
from services.perception.pointcloud import Plane
from services.posture.base_face import base_face_along_z, estimate_base_face, principal_frame
from services.posture.clip_verifier import ClipConfig, ClipVerifier, crop_to_mask, resolve_weights
from services.posture.fusion import Decision, FusionConfig, fuse
from services.posture.geometric import GeometricVerifier
from services.posture.messages import BaseFaceReply, BaseFaceRequest, PostureReply, PostureRequest
from services.posture.prompts import (
    DEFAULT_PROMPTS_DIR,
    Category,
    PromptEditError,
    PromptPair,
    category_path,
    load_all,
    load_category,
    load_category_map,
    save_category,
    with_pair_added,
    with_pair_removed,
    with_selected,
)
from services.posture.service import PostureService
from services.posture.shape import default_height_m, facing, model_surface
from services.posture.verdict import VerifierResult
from services.world.spec import load_catalog

CATALOG = load_catalog()
FLOOR = Plane(normal=np.array([0.0, 0.0, 1.0]), offset_m=0.0)
MIN_HEIGHT_M = 0.005  # perception keeps points this far above the support plane


# --- helpers shared with test_prompts_cli.py ------------------------------------------------
def copy_prompts(tmp_path: Path) -> Path:
    directory = tmp_path / "prompts"
    shutil.copytree(DEFAULT_PROMPTS_DIR, directory)
    return directory


TINY_CLIP_CONFIG = {
    "model_cfg": {
        "embed_dim": 16,
        "vision_cfg": {
            "image_size": 32,
            "layers": 1,
            "width": 32,
            "head_width": 16,
            "patch_size": 16,
        },
        "text_cfg": {
            "context_length": 77,
            "vocab_size": 49408,
            "width": 32,
            "heads": 2,
            "layers": 1,
        },
    },
    "preprocess_cfg": {
        "mean": [0.48145466, 0.4578275, 0.40821073],
        "std": [0.26862954, 0.26130258, 0.27577711],
    },
}


def write_tiny_clip(directory: Path) -> Path:
    """A real open_clip model, tiny and randomly initialised, saved as an open_clip folder."""
    import open_clip
    import torch

    directory.mkdir(parents=True, exist_ok=True)
    (directory / "open_clip_config.json").write_text(json.dumps(TINY_CLIP_CONFIG))
    torch.manual_seed(0)
    model = open_clip.create_model(f"local-dir:{directory}", load_weights=False)
    torch.save(model.state_dict(), directory / "open_clip_pytorch_model.bin")
    return directory


def resting_cloud(
    object_type: str, rotation: np.ndarray, yaw_deg: float = 30.0, elevation_deg: float = 40.0
) -> np.ndarray:
    """What a camera above sees of the object resting on the floor in ``rotation``."""
    points, normals = model_surface(CATALOG.objects[object_type], spacing_m=0.004)
    r = rot_z(math.radians(yaw_deg)) @ rotation
    p, n = points @ r.T, normals @ r.T
    p[:, 2] -= p[:, 2].min()
    e = math.radians(elevation_deg)
    seen = facing(n, np.array([-math.cos(e), 0.0, math.sin(e)]))
    p = p[seen & (p[:, 2] > MIN_HEIGHT_M)]
    return p + np.array([1.2, 0.1, 0.0])


# --- prompt files ---------------------------------------------------------------------------
def test_shipped_prompts_hold_table_one() -> None:
    prompts = load_all(DEFAULT_PROMPTS_DIR)
    assert prompts[Category.CAN].selected_pair == PromptPair(
        default="a can standing upright on its bottom on the floor",
        non_default="a can rolling on the floor, not standing",
        note="tidy-up paper, Table I",
    )
    assert prompts[Category.BOX].selected_pair.non_default == "a box lying flat on the floor"
    assert all(len(p.pairs) >= 2 for p in prompts.values())
    assert (
        load_category_map(DEFAULT_PROMPTS_DIR, CATALOG).types["mustard_bottle"] is Category.BOTTLE
    )


BROKEN_FILES = {
    "selected-out-of-range": ("selected: 1", "selected: 9", 6, "selected"),
    "selected-not-a-number": ("selected: 1", "selected: first", 6, "selected"),
    "empty-prompt": (
        "non_default: a photo of a can lying on its side on the floor",
        'non_default: ""',
        11,
        "pairs[1]",
    ),
    "unknown-field": (
        "  note: candidate\n- default: a cyl",
        "  colour: red\n- default: a cyl",
        13,
        "pairs[1].colour",
    ),
    "wrong-category": ("category: can", "category: box", 5, "category"),
    "not-a-category": ("category: can", "category: jar", 5, "category"),
}


@pytest.mark.parametrize("case", list(BROKEN_FILES), ids=list(BROKEN_FILES))
def test_prompt_file_errors_name_file_line_and_field(tmp_path: Path, case: str) -> None:
    old, new, line, field = BROKEN_FILES[case]
    directory = copy_prompts(tmp_path)
    path = category_path(Category.CAN, directory)
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_category(Category.CAN, directory)
    assert (err.value.path, err.value.line, err.value.field) == (path, line, field)
    assert f"can.yaml:{line}:" in str(err.value)


def test_category_map_names_unknown_type(tmp_path: Path) -> None:
    directory = copy_prompts(tmp_path)
    path = directory / "categories.yaml"
    path.write_text(path.read_text() + "  teapot: others\n")
    with pytest.raises(ConfigError) as err:
        load_category_map(directory, CATALOG)
    assert err.value.field == "types.teapot" and err.value.line == len(
        path.read_text().splitlines()
    )


def test_save_keeps_a_backup_and_reads_back(tmp_path: Path) -> None:
    directory = copy_prompts(tmp_path)
    before = category_path(Category.BOX, directory).read_text()
    pair = PromptPair(default="a box on its end", non_default="a box on its side")
    added = with_pair_added(load_category(Category.BOX, directory), pair, select=True)
    save_category(added, directory)
    assert load_category(Category.BOX, directory) == added
    assert (directory / "box.yaml.bak").read_text() == before


def test_interrupted_write_leaves_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A failure between writing the temporary file and renaming it over the old one."""
    directory = copy_prompts(tmp_path)
    path = category_path(Category.CAN, directory)
    before = path.read_text()
    changed = with_selected(load_category(Category.CAN, directory), 2)

    def crash(src: str, dst: str) -> None:
        assert Path(src).read_text() != before  # the new text was written, not yet renamed
        raise OSError("power cut")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="power cut"):
        save_category(changed, directory)
    assert path.read_text() == before
    assert not list(directory.glob(".*.tmp"))  # the temporary file is gone


EDITS = {
    "remove-selected": (lambda p: with_pair_removed(p, 1), "selected pair"),
    "remove-missing": (lambda p: with_pair_removed(p, 9), "no pair 9"),
    "select-missing": (lambda p: with_selected(p, 0), "no pair 0"),
    "add-duplicate": (lambda p: with_pair_added(p, p.pairs[0], select=False), "repeats pair 1"),
}


@pytest.mark.parametrize("edit", list(EDITS), ids=list(EDITS))
def test_invalid_edit_is_refused(edit: str) -> None:
    change, message = EDITS[edit]
    with pytest.raises(PromptEditError, match=message):
        change(load_category(Category.CAN, DEFAULT_PROMPTS_DIR))


def test_removing_a_pair_above_keeps_the_selection() -> None:
    prompts = with_selected(load_category(Category.CAN, DEFAULT_PROMPTS_DIR), 3)
    removed = with_pair_removed(prompts, 1)
    assert removed.selected == 2 and removed.selected_pair == prompts.selected_pair


@pytest.mark.parametrize(
    "pair",
    [
        dict(default=" padded", non_default="x"),
        dict(default="same", non_default="SAME"),
        dict(default="a" * 201, non_default="b"),
    ],
    ids=["padded", "equal", "too-long"],
)
def test_prompt_pair_checks(pair: dict[str, str]) -> None:
    with pytest.raises(ValueError):
        PromptPair(**pair)


# --- CLIP -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_tiny_clip(tmp_path_factory.mktemp("tiny_clip"))


def test_clip_scores_through_real_loading(tiny_clip: Path) -> None:
    verifier = ClipVerifier(config=ClipConfig(checkpoint=str(tiny_clip), device="auto"))
    assert verifier.status().startswith(f"open_clip folder {tiny_clip} on ")
    rng = np.random.default_rng(0)
    crops = [rng.integers(0, 256, (40 + 10 * i, 30, 3), dtype=np.uint8) for i in range(5)]
    pairs = load_category(Category.CAN, DEFAULT_PROMPTS_DIR).pairs
    scores = ClipVerifier(config=ClipConfig(checkpoint=str(tiny_clip), batch_size=2)).score(
        crops, pairs
    )
    assert scores.shape == (5, len(pairs), 2)
    np.testing.assert_allclose(scores.sum(axis=2), 1.0, atol=1e-9)
    assert np.all((scores > 0) & (scores < 1))
    np.testing.assert_allclose(verifier.score(crops, pairs), scores, atol=1e-5)  # batching


def test_clip_checkpoint_file_for_a_named_model(tiny_clip: Path, tmp_path: Path) -> None:
    """A weights file for a model name (here a tiny config registered with open_clip)."""
    import open_clip

    config_dir = tmp_path / "configs"
    config_dir.mkdir()
    (config_dir / "stowbot-tiny-test.json").write_text(json.dumps(TINY_CLIP_CONFIG["model_cfg"]))
    open_clip.add_model_config(config_dir)
    weights = tiny_clip / "open_clip_pytorch_model.bin"
    config = ClipConfig(model_name="stowbot-tiny-test", checkpoint=str(weights))
    assert resolve_weights(config).pretrained == str(weights)
    rgb = np.full((60, 80, 3), 128, np.uint8)
    mask = np.zeros((60, 80), bool)
    mask[20:40, 30:50] = True
    result = ClipVerifier(config=config).verify(
        rgb, mask, PromptPair(default="up", non_default="down")
    )
    assert result.available and 0 < result.p_default < 1


@pytest.mark.parametrize(
    "checkpoint, says",
    [
        (None, "no CLIP weights"),
        ("/nonexistent/clip.pt", "no such checkpoint"),
        ("not-a-tag", "neither a file nor a pretrained tag"),
        ("EMPTY_DIR", "open_clip_config.json"),
        ("CONFIG_ONLY", "holds no"),
    ],
    ids=["unset", "missing-file", "unknown-tag", "empty-folder", "folder-without-weights"],
)
def test_clip_without_weights_says_so(tmp_path: Path, checkpoint: str | None, says: str) -> None:
    if checkpoint == "EMPTY_DIR":
        checkpoint = str(tmp_path)
    elif checkpoint == "CONFIG_ONLY":
        (tmp_path / "open_clip_config.json").write_text(json.dumps(TINY_CLIP_CONFIG))
        checkpoint = str(tmp_path)
    verifier = ClipVerifier(config=ClipConfig(checkpoint=checkpoint))
    result = verifier.verify(
        np.zeros((8, 8, 3), np.uint8),
        np.ones((8, 8), bool),
        PromptPair(default="a", non_default="b"),
    )
    assert not result.available and result.p_default is None
    assert result.detail.startswith("unavailable: ") and says in result.detail
    assert "STOWBOT_CLIP_CHECKPOINT" in result.detail
    assert verifier.status() == result.detail


def test_clip_env_vars(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("STOWBOT_CLIP_MODEL", "RN50")
    monkeypatch.setenv("STOWBOT_CLIP_CHECKPOINT", "/x/y.pt")
    config = ClipConfig.from_env()
    assert (config.model_name, config.checkpoint) == ("RN50", "/x/y.pt")


def test_crop_is_a_square_around_the_mask_padded_at_the_border() -> None:
    rgb = np.zeros((50, 60, 3), np.uint8)
    rgb[..., 0] = np.arange(60)
    mask = np.zeros((50, 60), bool)
    mask[0:10, 50:60] = True  # in the top-right corner
    crop = crop_to_mask(rgb, mask, margin=0.5)
    assert crop.shape == (20, 20, 3)
    assert crop[..., 0].max() == 59  # edge-padded beyond the image


# --- geometric verifier ---------------------------------------------------------------------
RESTS = {
    "upright": (np.eye(3), True),
    "lying": (rot_x(math.pi / 2), False),
    "lying-other": (rot_y(math.pi / 2), False),
    "upside-down": (rot_x(math.pi), None),  # default for cans and boxes, not for the bottle
}
TIDYUP = ["tomato_soup_can", "coffee_can", "chips_can", "mustard_bottle", "cracker_box"]


@pytest.mark.parametrize("rest", list(RESTS), ids=list(RESTS))
@pytest.mark.parametrize("object_type", TIDYUP, ids=TIDYUP)
def test_geometric_verifier_on_synthetic_views(object_type: str, rest: str) -> None:
    rotation, expected = RESTS[rest]
    if expected is None:
        expected = object_type != "mustard_bottle"
    result = GeometricVerifier().verify(
        resting_cloud(object_type, rotation), FLOOR, object_type, CATALOG.objects[object_type]
    )
    assert result.available
    assert result.is_default == expected, result.detail
    assert result.margin > 0.9


def test_geometric_verifier_doubts_a_leaning_object() -> None:
    cloud = resting_cloud("cracker_box", rot_y(math.radians(35)))
    result = GeometricVerifier().verify(cloud, FLOOR, "cracker_box", CATALOG.objects["cracker_box"])
    assert result.margin < 0.3, result.detail
    assert "no resting posture fits" in result.detail


def test_geometric_verifier_needs_points() -> None:
    result = GeometricVerifier().verify(
        np.zeros((5, 3)), FLOOR, "coffee_can", CATALOG.objects["coffee_can"]
    )
    assert not result.available and "fewer than" in result.detail


# --- fusion ---------------------------------------------------------------------------------
def _r(name: str, p: float | None) -> VerifierResult:
    return VerifierResult(
        verifier=name, p_default=p, detail="" if p is not None else "unavailable: x"
    )


FUSION_CASES = {
    "agree": ([_r("clip", 0.9), _r("geometric", 0.99)], Decision.DEFAULT),
    "geometric-alone": ([_r("clip", None), _r("geometric", 0.02)], Decision.NON_DEFAULT),
    "disagree": ([_r("clip", 0.05), _r("geometric", 0.95)], Decision.ABSTAIN),
    "low-margin": ([_r("clip", 0.6), _r("geometric", None)], Decision.ABSTAIN),
    "none-available": ([_r("clip", None), _r("geometric", None)], Decision.ABSTAIN),
}


@pytest.mark.parametrize("case", list(FUSION_CASES), ids=list(FUSION_CASES))
def test_fusion(case: str) -> None:
    results, decision = FUSION_CASES[case]
    fused = fuse(results)
    assert fused.decision is decision, fused.reason
    assert fused.ask_another_view == (decision is Decision.ABSTAIN)


def test_fusion_weights_and_threshold_come_from_config() -> None:
    results = [_r("clip", 0.05), _r("geometric", 0.95)]
    only_geometric = fuse(results, FusionConfig(weights={"clip": 0.0, "geometric": 1.0}))
    assert only_geometric.decision is Decision.DEFAULT and only_geometric.used == ("geometric",)
    assert fuse([_r("clip", 0.6)], FusionConfig(min_margin=0.1)).decision is Decision.DEFAULT
    assert "no verifier available" in fuse([_r("clip", None)]).reason


# --- base face ------------------------------------------------------------------------------
def _whole(object_type: str, rotation: np.ndarray) -> np.ndarray:
    points, _ = model_surface(CATALOG.objects[object_type], spacing_m=0.004)
    return points @ rotation.T


@pytest.mark.parametrize(
    "rotation, base_is_bottom",
    [(np.eye(3), True), (rot_x(math.pi), False)],
    ids=["upright", "upside-down"],
)
def test_paper_rule_finds_the_bottle_bottom(rotation: np.ndarray, base_is_bottom: bool) -> None:
    found = base_face_along_z(_whole("mustard_bottle", rotation))
    assert found.face.normal[2] == (-1.0 if base_is_bottom else 1.0)
    turned = found.rotation @ rotation  # the bottle after the hand turns it
    np.testing.assert_allclose(turned @ [0, 0, 1.0], [0, 0, 1.0], atol=1e-9)  # cap up
    assert len(found.candidates) == 2
    top, bottom = found.candidates
    assert (bottom if base_is_bottom else top).spread_m2 > 4 * (
        top if base_is_bottom else bottom
    ).spread_m2


ORIENTATIONS = {
    "lying": rot_x(math.pi / 2),
    "lying-other": rot_y(-math.pi / 2),
    "upside-down": rot_x(math.pi),
    "tilted": rot_z(0.4) @ rot_y(1.1) @ rot_x(0.7),
    "tilted-2": rot_x(-2.2) @ rot_z(1.3) @ rot_y(0.3),
}


@pytest.mark.parametrize("view", ["whole", "one-view"], ids=["whole", "one-view"])
@pytest.mark.parametrize("orientation", list(ORIENTATIONS), ids=list(ORIENTATIONS))
@pytest.mark.parametrize("object_type", ["mustard_bottle", "cracker_box", "coffee_can"])
def test_base_face_of_a_turned_object(object_type: str, orientation: str, view: str) -> None:
    rotation = ORIENTATIONS[orientation]
    model = CATALOG.objects[object_type]
    points, normals = model_surface(model, spacing_m=0.004)
    p, n = points @ rotation.T, normals @ rotation.T
    if view == "one-view":
        p = p[facing(n, np.array([0.3, -0.5, 0.8]))]
    found = estimate_base_face(p, default_height_m=default_height_m(model))
    bases = [np.array([0, 0, -1.0])] + (
        [] if object_type == "mustard_bottle" else [np.array([0, 0, 1.0])]
    )
    n_object = rotation.T @ found.face.normal
    assert max(float(n_object @ b) for b in bases) > math.cos(math.radians(10))
    np.testing.assert_allclose(found.rotation @ found.face.normal, [0, 0, -1.0], atol=1e-9)
    np.testing.assert_allclose(found.rotation @ found.rotation.T, np.eye(3), atol=1e-9)


def test_base_face_without_a_type_is_the_widest_flat_face() -> None:
    found = estimate_base_face(_whole("cracker_box", rot_z(0.3) @ rot_y(0.5)))
    assert len(found.candidates) == 6
    assert found.face.spread_m2 == pytest.approx(0.160 * 0.210, rel=0.05)


def test_principal_frame_of_a_partial_box_follows_its_edges() -> None:
    rotation = rot_z(0.5) @ rot_x(0.9)
    points, normals = model_surface(CATALOG.objects["cracker_box"], spacing_m=0.004)
    seen = facing(normals @ rotation.T, np.array([0.5, 0.1, 0.86]))
    axes = principal_frame((points @ rotation.T)[seen])
    alignment = np.abs(axes.T @ rotation)  # |cos| between found and true axes
    assert np.all(alignment.max(axis=1) > math.cos(math.radians(3)))


# --- the bus service ------------------------------------------------------------------------
def test_service_answers_posture_and_base_face(bus_session, tmp_path: Path) -> None:
    service = PostureService(
        session=bus_session,
        clip=ClipVerifier(config=ClipConfig(checkpoint=None)),
        prompts_directory=copy_prompts(tmp_path),
    )
    with service:
        cloud = resting_cloud("chips_can", rot_x(math.pi / 2))
        request = PostureRequest(
            object_type="chips_can",
            points_world=NDArray.of(cloud),
            support_normal=(0.0, 0.0, 1.0),
            support_offset_m=0.0,
        )
        reply = rpc.call(bus_session, service.posture_key, request, PostureReply, timeout_s=5.0)
        assert reply.decision is Decision.NON_DEFAULT and reply.category == "can"
        clip = next(v for v in reply.verifiers if v.verifier == "clip")
        assert clip.p_default is None and "no image" in clip.detail
        assert reply.prompt_default == "a can standing upright on its bottom on the floor"

        face = rpc.call(
            bus_session,
            service.base_face_key,
            BaseFaceRequest(
                points=NDArray.of(_whole("mustard_bottle", rot_x(math.pi))),
                object_type="mustard_bottle",
            ),
            BaseFaceReply,
            timeout_s=5.0,
        )
        np.testing.assert_allclose(face.normal, [0, 0, 1.0], atol=0.05)  # the upturned bottom
        assert face.rotation.numpy().shape == (3, 3)

        with pytest.raises(rpc.RpcError) as err:
            rpc.call(
                bus_session,
                service.posture_key,
                PostureRequest(
                    object_type="teapot",
                    points_world=NDArray.of(cloud),
                    support_normal=(0.0, 0.0, 1.0),
                    support_offset_m=0.0,
                ),
                PostureReply,
                timeout_s=5.0,
            )
        assert err.value.code == "bad_request"


def test_posture_request_checks_its_arrays() -> None:
    with pytest.raises(ValueError, match="points_world"):
        PostureRequest(
            object_type="x",
            points_world=NDArray.of(np.zeros((4, 2))),
            support_normal=(0.0, 0.0, 1.0),
            support_offset_m=0.0,
        )
    with pytest.raises(ValueError, match="both rgb and mask"):
        PostureRequest(
            object_type="x",
            points_world=NDArray.of(np.zeros((4, 3))),
            support_normal=(0.0, 0.0, 1.0),
            support_offset_m=0.0,
            rgb=NDArray.of(np.zeros((4, 4, 3), np.uint8)),
        )


def test_posture_code_loads_no_simulator() -> None:
    """Principle 1: the verifiers work from pixels and points, so sapien never loads with them;
    and torch waits until CLIP weights are in sight (the CLI stays quick)."""
    code = (
        "import sys, services.posture.service, services.posture.evaluation, cli.prompts; "
        "assert 'sapien' not in sys.modules and 'torch' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).parents[1])


def _request(object_type: str, cloud: np.ndarray, **image: NDArray) -> PostureRequest:
    return PostureRequest(
        object_type=object_type,
        points_world=NDArray.of(cloud),
        support_normal=(0.0, 0.0, 1.0),
        support_offset_m=0.0,
        **image,
    )


def test_service_fuses_clip_when_the_request_has_an_image(tiny_clip: Path, tmp_path: Path) -> None:
    service = PostureService(
        clip=ClipVerifier(config=ClipConfig(checkpoint=str(tiny_clip))),
        prompts_directory=copy_prompts(tmp_path),
    )
    rgb = np.full((60, 80, 3), 90, np.uint8)
    mask = np.zeros((60, 80), bool)
    mask[10:50, 30:45] = True
    cloud = resting_cloud("mustard_bottle", np.eye(3))
    reply = service.verify(
        _request("mustard_bottle", cloud, rgb=NDArray.of(rgb), mask=NDArray.of(mask))
    )
    clip = next(v for v in reply.verifiers if v.verifier == "clip")
    assert clip.p_default is not None and 0 < clip.p_default < 1
    assert reply.prompt_default == "a bottle standing upright on its bottom on the floor"
    assert service.health_info()["clip"].startswith("open_clip folder")


def test_service_reports_a_broken_prompt_file(tmp_path: Path) -> None:
    directory = copy_prompts(tmp_path)
    path = category_path(Category.CAN, directory)
    path.write_text(path.read_text().replace("selected: 1", "selected: 0"))
    service = PostureService(clip=ClipVerifier(config=ClipConfig()), prompts_directory=directory)
    with pytest.raises(rpc.RpcError) as err:
        service.verify(_request("coffee_can", resting_cloud("coffee_can", np.eye(3))))
    assert err.value.code == "bad_config" and "can.yaml:6" in err.value.message
