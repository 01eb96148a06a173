"""The stock task's CHECK step as plain functions: the view the wrist camera takes of the slots
just filled, and the slots judged against the products the markers query located."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.bus.codec import NDArray
from services.perception.messages import LocatedProduct
from services.robots.ur5e import UR5E
from services.stock import check as ck
from services.world.display import Slot

CFG = ck.CheckConfig()
FRONT = np.array([-1.0, 0.0])  # the shelf's front looks to the world's -x


def _slot(index: int, x: float, type_: str = "rice_ball") -> Slot:
    return Slot(
        row=0,
        index=index,
        tier=1,
        type=type_,
        board_xyz_m=(0.0, 0.0, 0.0),
        shelf_xyz_m=(0.0, 0.0, 0.0),
        world_xyz_m=(x, 0.30, 0.79),
        yaw_deg=0.0,
        world_yaw_deg=-90.0,
    )


def _located(xy, type_: str = "rice_ball", tilt_deg: float = 0.0, name="a") -> LocatedProduct:
    t = math.radians(tilt_deg)
    pose = np.eye(4)
    pose[:3, :3] = [[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]]
    pose[:3, 3] = [xy[0], xy[1], 0.79]
    return LocatedProduct(
        name=name,
        type=type_,
        product_to_world=NDArray.of(pose),
        dictionary="DICT_6X6_250",
        marker_id=0,
        sightings=4,
        kept=4,
        frames=4,
        position_std_mm=0.3,
        angle_std_deg=0.2,
    )


@pytest.mark.parametrize("roll", [0.0, 90.0, 180.0])
def test_the_camera_looks_at_the_target_from_before_and_above(roll) -> None:
    target = np.array([0.5, 0.3, 0.84])
    pose = ck.camera_view(target, FRONT, CFG, roll)
    R, c = pose[:3, :3], pose[:3, 3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert np.linalg.norm(c - target) == pytest.approx(CFG.distance_m)
    np.testing.assert_allclose(R[:, 2], (target - c) / CFG.distance_m, atol=1e-12)
    # before the shelf (its -x) and up by the elevation
    assert c[0] < target[0] and c[1] == pytest.approx(target[1])
    up = math.degrees(math.atan2(c[2] - target[2], target[0] - c[0]))
    assert up == pytest.approx(CFG.elevation_deg)
    if roll == 0.0:
        assert R[:, 1] @ [0, 0, -1] > 0.5  # the image's down is the world's down


def test_a_view_needs_a_horizontal_direction() -> None:
    with pytest.raises(ValueError, match="horizontal"):
        ck.camera_view(np.zeros(3), np.zeros(2), CFG)


def test_the_wrist_camera_looks_along_the_approach() -> None:
    mount = ck.tcp_to_camera(UR5E)
    np.testing.assert_allclose(mount[:3, 2], [1.0, 0.0, 0.0], atol=1e-6)  # TCP x: the approach
    assert 0.03 < np.linalg.norm(mount[:3, 3]) < 0.2  # on the wrist, behind the fingers


def test_the_front_slot_is_aimed_at() -> None:
    target = ck.view_target([_slot(2, 0.50), _slot(1, 0.45)], CFG)
    np.testing.assert_allclose(target, [0.45, 0.30, 0.79 + CFG.aim_up_m])


def test_an_item_on_its_slot_passes_and_one_off_or_tilted_fails() -> None:
    slots = [_slot(0, 0.45)]
    (on,) = ck.check_slots([_located((0.453, 0.302))], slots, CFG)
    assert on.seen and on.ok and on.item == "a"
    assert on.distance_mm == pytest.approx(math.hypot(3, 2), abs=1e-6)
    (off,) = ck.check_slots([_located((0.465, 0.30))], slots, CFG)
    assert off.ok is False and off.distance_mm == pytest.approx(15.0)
    (tilted,) = ck.check_slots([_located((0.45, 0.30), tilt_deg=30.0)], slots, CFG)
    assert tilted.ok is False and tilted.tilt_deg == pytest.approx(30.0)


def test_the_nearest_of_the_type_counts_and_other_types_do_not() -> None:
    slots = [_slot(0, 0.45)]
    located = [
        _located((0.45, 0.30), type_="rice_ball_tuna", name="tuna"),
        _located((0.52, 0.30), name="far"),
        _located((0.452, 0.30), name="near"),
    ]
    (c,) = ck.check_slots(located, slots, CFG)
    assert c.ok and c.item == "near"
    (none,) = ck.check_slots(located[:1], slots, CFG)
    assert none.seen and none.ok is False and none.item is None and none.distance_mm is None


def test_items_behind_the_front_one_are_not_judged() -> None:
    checks = ck.check_slots([_located((0.45, 0.30))], [_slot(1, 0.505), _slot(0, 0.45)], CFG)
    assert [(c.index, c.seen, c.ok) for c in checks] == [(0, True, True), (1, False, None)]
