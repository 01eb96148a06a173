"""Container detection's stages on synthetic depth images (store paper II.B.2): the floor, items
split where they nearly touch, column clustering, eq. 1 centroids and grasp widths, the
overturned left out, a learned segmenter's masks cut to the items; layouts and requests
checked, a bad layout file refused with file:line:field.

The synthetic frame: the store's container camera (640 x 480, 45 deg, looking straight down
from 1.04 m above the container floor) ray-cast against boxes standing on the floor, with
depth noise and dropped pixels; each box's pixels are its truth mask.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import msgspec
import numpy as np
import pytest

from services.bus.codec import DecodeError, decode, encode
from services.common.yamlio import ConfigError
from services.perception.container import NoContainerInView, SegmenterConfig
from services.perception.container_columns import locate_items, to_reply
from services.perception.container_layout import (
    ContainerColumn,
    ContainerGeometry,
    ContainerLayout,
    container_layout,
    load_containers,
)
from services.perception.messages import ContainerReply, ContainerRequest
from services.world.spec import load_scene

FLOOR_Z = 0.41
CAMERA = np.array([0.25, 0.85, 1.45])
GEOMETRY = ContainerGeometry(centre_xy_m=(0.25, 0.85), inner_size_m=(0.48, 0.34))
COLUMNS = [
    ContainerColumn(type="salmon", baseline_m=-0.11),
    ContainerColumn(type="tuna", baseline_m=0.0),
    ContainerColumn(type="kelp", baseline_m=0.11),
]
LAYOUT = ContainerLayout(container=GEOMETRY, columns=COLUMNS, max_width_m=0.055, max_area_m2=0.0055)


@dataclass
class Frame:
    rgb: np.ndarray
    depth_m: np.ndarray
    intrinsics: np.ndarray
    camera_to_world: np.ndarray


def _box(x: float, y: float, along: float = 0.036, across: float = 0.10, height: float = 0.09):
    """An item in the container's frame: centre (x, y) on the floor, its size."""
    cx, cy = GEOMETRY.centre_xy_m
    lo = np.array([cx + x - along / 2, cy + y - across / 2, FLOOR_Z])
    return lo, lo + np.array([along, across, height])


def _render(boxes, seed: int = 0, noise_m: float = 0.003, dropout: float = 0.005):
    """Depth of the container floor, its walls' tops and ``boxes`` seen from the camera, and
    each box's truth mask."""
    w, h = 640, 480
    f = (h / 2) / np.tan(np.deg2rad(22.5))
    k = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
    rot = np.array([[0.0, -1, 0], [-1, 0, 0], [0, 0, -1]])  # container_top's: image up = +x
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rot, CAMERA
    cols, rows = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    rays = np.stack([(cols - k[0, 2]) / f, (rows - k[1, 2]) / f, np.ones_like(cols)], -1) @ rot.T
    depth = (CAMERA[2] - FLOOR_Z) / -rays[..., 2]  # the floor (the camera's z per unit ray)
    owner = np.full((h, w), -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        for i, (lo, hi) in enumerate(boxes):
            t0, t1 = (lo - CAMERA) / rays, (hi - CAMERA) / rays
            near = np.minimum(t0, t1).max(axis=-1)
            far = np.maximum(t0, t1).min(axis=-1)
            hit = (near <= far) & (near > 0) & (near < depth)
            depth[hit], owner[hit] = near[hit], i
    rng = np.random.default_rng(seed)
    noisy = depth + rng.normal(0.0, noise_m, depth.shape)
    noisy[rng.random(depth.shape) < dropout] = 0.0
    rgb = np.full((h, w, 3), 200, np.uint8)
    frame = Frame(rgb, noisy.astype(np.float32), k, t)
    return frame, [owner == i for i in range(len(boxes))]


def _iou(a, b) -> float:
    return float((a & b).sum() / (a | b).sum())


def _three_columns(gap_m: float = 0.014):
    """Three columns of three, ``gap_m`` apart along each (the scene's: 14 mm)."""
    pitch = 0.036 + gap_m
    return [_box(x, y) for y in (-0.11, 0.0, 0.11) for x in (-pitch, 0.0, pitch)]


def test_the_floor_and_three_columns_of_items_are_found() -> None:
    boxes = _three_columns()
    frame, truth = _render(boxes)
    result = locate_items(frame, LAYOUT)
    assert result.floor_height_m == pytest.approx(FLOOR_Z, abs=0.002)
    assert [c.type for c in result.columns] == ["salmon", "tuna", "kelp"]
    assert [len(c.items) for c in result.columns] == [3, 3, 3] and not result.left_out
    for c, column in enumerate(result.columns):
        xs = [i.centre_m[0] for i in column.items]
        assert xs == sorted(xs)  # ordered from the column's -x end
        for j, item in enumerate(column.items):
            lo, hi = boxes[3 * c + j]
            assert _iou(item.mask, truth[3 * c + j]) > 0.9
            assert np.linalg.norm(item.centre_m[:2] - (lo + hi)[:2] / 2) < 0.002
            assert item.centre_m[2] == pytest.approx((lo[2] + hi[2]) / 2, abs=0.003)
            assert item.width_m == pytest.approx(0.036, abs=0.003)
            assert item.height_m == pytest.approx(0.09, abs=0.003)
            assert item.area_m2 == pytest.approx(0.036 * 0.10, rel=0.1)


def test_items_three_mm_apart_are_two() -> None:
    frame, _ = _render([_box(0.0, 0.0), _box(0.039, 0.0)])
    (column,) = [c for c in locate_items(frame, LAYOUT).columns if c.items]
    assert len(column.items) == 2
    assert column.items[1].along_m[0] - column.items[0].along_m[1] < 0.006


def test_groups_are_eq1_means_and_their_outer_edges() -> None:
    frame, _ = _render(_three_columns())
    tuna = locate_items(frame, LAYOUT).columns[1]
    assert [len(g.items) for g in tuna.groups] == [1, 2, 3]
    for group in tuna.groups:
        n = len(group.items)
        expected = np.mean([i.centre_m for i in tuna.items[:n]], axis=0)
        assert np.allclose(group.centroid_m, expected)
        assert group.width_m == pytest.approx(0.036 + (n - 1) * 0.05, abs=0.003)


def test_a_lying_item_is_left_out_and_said_why() -> None:
    lying = _box(0.15, 0.0, along=0.095, across=0.10, height=0.035)
    frame, _ = _render([*_three_columns(), lying])
    result = locate_items(frame, LAYOUT)
    assert [len(c.items) for c in result.columns] == [3, 3, 3]
    (out,) = result.left_out
    assert "overturned" in out.reason and out.item.width_m == pytest.approx(0.095, abs=0.004)


def test_an_item_too_large_from_above_is_left_out() -> None:
    big = _box(0.15, 0.0, along=0.05, across=0.16, height=0.03)  # 0.008 m^2
    frame, _ = _render([big])
    result = locate_items(frame, LAYOUT)
    assert not any(c.items for c in result.columns)
    assert "cm^2" in result.left_out[0].reason


def test_a_rim_seen_inside_is_left_out_as_no_product() -> None:
    """Through a calibrated pose a few tenths of a degree off, the container's 10 mm rim
    lands a few mm inside its walls: a strip as high as the walls, 10 mm wide along the
    columns. Narrower than any product, it is left out, and the items are counted right."""
    rim = _box(-0.222, 0.0, along=0.010, across=0.30, height=0.10)
    layout = msgspec.structs.replace(LAYOUT, min_width_m=0.02)
    frame, _ = _render([*_three_columns(), rim])
    result = locate_items(frame, layout)
    assert [len(c.items) for c in result.columns] == [3, 3, 3]
    (out,) = result.left_out
    assert "no product" in out.reason and out.item.width_m < 0.02
    # Without the minimum it is counted as an item of the middle column.
    assert [len(c.items) for c in locate_items(frame, LAYOUT).columns] == [3, 4, 3]


def test_an_empty_container_has_no_items_and_one_out_of_view_is_an_error() -> None:
    frame, _ = _render([])
    result = locate_items(frame, LAYOUT)
    assert not result.items and all(not c.groups for c in result.columns)
    elsewhere = ContainerGeometry(centre_xy_m=(3.0, 3.0), inner_size_m=(0.48, 0.34))
    away = ContainerLayout(container=elsewhere, columns=COLUMNS, max_width_m=0.05, max_area_m2=0.01)
    with pytest.raises(NoContainerInView, match="in the camera's view"):
        locate_items(frame, away)


class SpillingSegmenter:
    """A stand-in for a learned segmenter: the truth masks, each grown 6 px onto the floor."""

    def __init__(self, masks):
        import cv2

        kernel = np.ones((13, 13), np.uint8)
        self.masks = [cv2.dilate(m.astype(np.uint8), kernel).astype(bool) for m in masks]

    def segment(self, frame) -> list[np.ndarray]:
        return self.masks


def test_a_learned_segmenters_masks_are_cut_to_the_items() -> None:
    boxes = _three_columns(gap_m=0.03)
    frame, truth = _render(boxes)
    result = locate_items(frame, LAYOUT, segmenter=SpillingSegmenter(truth))
    assert [len(c.items) for c in result.columns] == [3, 3, 3]
    for item in result.items:
        assert item.width_m == pytest.approx(0.036, abs=0.003)
        assert max(_iou(item.mask, t) for t in truth) > 0.9


def test_the_reply_carries_the_items_and_their_labels() -> None:
    frame, _ = _render(_three_columns())
    result = locate_items(frame, LAYOUT)
    reply = decode(encode(to_reply(result, 1.5, 12.0)), ContainerReply)
    labels = reply.labels.numpy()
    assert labels.shape == (480, 640) and labels.dtype == np.uint16
    for column, got in zip(result.columns, reply.columns, strict=True):
        assert [i.index for i in column.items] == [i.index for i in got.items]
        for item in got.items:
            assert (labels == item.index).sum() == next(
                i.pixels for i in result.items if i.index == item.index
            )
        assert [g.items for g in got.groups][-1] == [i.index for i in column.items]


def test_a_layout_is_checked() -> None:
    with pytest.raises(ValueError, match="outside the container"):
        ContainerLayout(
            container=GEOMETRY,
            columns=[ContainerColumn(type="a", baseline_m=0.2)],
            max_width_m=0.05,
            max_area_m2=0.005,
        )
    with pytest.raises(ValueError, match="share a baseline"):
        ContainerLayout(
            container=GEOMETRY,
            columns=[ContainerColumn(type="a", baseline_m=0.0)] * 2,
            max_width_m=0.05,
            max_area_m2=0.005,
        )
    with pytest.raises(ValueError, match="max_width_m"):
        ContainerLayout(container=GEOMETRY, columns=COLUMNS, max_width_m=0, max_area_m2=0.005)
    with pytest.raises(ValueError, match="min_width_m"):
        ContainerLayout(
            container=GEOMETRY,
            columns=COLUMNS,
            max_width_m=0.05,
            max_area_m2=0.005,
            min_width_m=0.06,
        )
    with pytest.raises(ValueError, match="inner_size_m"):
        ContainerGeometry(centre_xy_m=(0, 0), inner_size_m=(0.0, 0.3))
    with pytest.raises(ValueError, match="seed_above_m"):
        SegmenterConfig(above_m=0.02, seed_above_m=0.01)


def test_a_bad_container_request_is_refused_at_decode() -> None:
    good = msgspec.to_builtins(ContainerRequest(layout=LAYOUT))
    assert decode(msgspec.msgpack.encode(good), ContainerRequest).layout == LAYOUT
    bad = msgspec.to_builtins(ContainerRequest(layout=LAYOUT))
    bad["layout"]["columns"][0]["baseline_m"] = 0.5
    with pytest.raises(DecodeError, match="outside the container"):
        decode(msgspec.msgpack.encode(bad), ContainerRequest)
    bad = msgspec.to_builtins(ContainerRequest(layout=LAYOUT))
    bad["layout"]["container"]["centre_xy_m"] = [float("nan"), 0.0]
    with pytest.raises(DecodeError, match="finite"):
        decode(msgspec.msgpack.encode(bad), ContainerRequest)


def test_a_bad_layout_file_names_file_line_and_field(tmp_path) -> None:
    path = tmp_path / "containers.yaml"
    path.write_text(
        "containers:\n"
        "  store_stock:\n"
        "    columns:\n"
        "      - {type: rice_ball, baseline_m: -0.11}\n"
        "      - {type: rice_ball_tuna, baseline_m: 0.0, colour: red}\n"
        "    max_width_m: 0.055\n"
        "    max_area_m2: 0.0055\n"
    )
    with pytest.raises(ConfigError) as info:
        load_containers(path)
    assert info.value.line == 5 and "colour" in str(info.value)
    path.write_text(path.read_text().replace(", colour: red", "").replace("0.055", "-1"))
    with pytest.raises(ConfigError) as info:
        load_containers(path)
    assert info.value.line == 2 and "max_width_m" in str(info.value)  # the entry's line
    path.write_text(path.read_text().replace("-1", "0.055") + "    labels_toward: up\n")
    with pytest.raises(ConfigError) as info:
        load_containers(path)
    assert info.value.line == 8 and "labels_toward" in str(info.value)
    path.write_text(path.read_text().replace("    labels_toward: up\n", ""))
    with pytest.raises(ValueError, match="no container layout for scene 'store'"):
        container_layout(load_scene("store"), path)


def test_the_shipped_layout_is_the_stock_scenes_columns() -> None:
    """layouts/containers.yaml's baselines are where scenes/store_stock.yaml puts each type,
    and the container is the scene's (on the side table, its walls inside)."""
    spec = load_scene("store_stock")
    layout = container_layout(spec)
    assert layout.container.centre_xy_m == pytest.approx((0.25, 0.85))
    assert layout.container.inner_size_m == pytest.approx((0.58, 0.38))
    placed = {}
    for o in spec.objects:
        if o.support == "container":
            placed.setdefault(o.type, set()).add(o.pose.y_m)
    assert {c.type: {c.baseline_m} for c in layout.columns} == placed
    # and the items' labels (their -y) look where the file says the crate is packed to
    sign = 1.0 if layout.labels_toward == "+x" else -1.0
    for o in spec.objects:
        if o.support == "container":
            yaw = math.radians(o.pose.yaw_deg)
            front = np.array([math.sin(yaw), -math.cos(yaw)])  # the item's -y, container frame
            np.testing.assert_allclose(front, [sign, 0.0], atol=1e-9)


def test_touching_items_are_one_region_too_wide_and_left_out() -> None:
    """Flush tops with no gap leave no depth edge between them: the region is twice an item's
    width, so it is left out rather than counted as one."""
    frame, _ = _render([_box(0.0, 0.0), _box(0.036, 0.0)])
    result = locate_items(frame, LAYOUT)
    assert not any(c.items for c in result.columns)
    (out,) = result.left_out
    assert out.item.width_m == pytest.approx(0.072, abs=0.004)
