"""The store's fixtures in physics: sliding shelf boards that stay where they are left and carry
their products, the stock task's container of rice balls, the disposal bin, the store scenes
settling, and the scene-file errors of the new fields. No rendering, no robot."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
import sapien

from services.common.geometry import rot_z
from services.common.yamlio import ConfigError
from services.sim.fixtures import handle_center_m
from services.sim.truth import world_truth
from services.sim.world import World, build_world, settle
from services.world.shelf import handle_in_world, slide_out_direction
from services.world.spec import load_scene


def _store(name: str = "store", seed: int = 0) -> World:
    world = build_world(load_scene(name), seed=seed, with_robot=False)
    settle(world, 0.3)
    return world


def _steps(world: World, seconds: float) -> None:
    for _ in range(int(round(seconds * world.spec.physics_hz))):
        world.scene.step()


def _move_board(world: World, tier: int, to_m: float, speed_m_s: float = 0.1) -> None:
    """Pull (or push) a board by its handle to ``to_m`` out, as a gripper would: a force on
    the handle bar along the slide that keeps the board near ``speed_m_s`` (at most 40 N),
    easing off over the last 2 cm; let go there."""
    shelf = world.furniture["shelf"]
    link = shelf.board_links()[tier]
    out = rot_z(shelf.yaw_rad) @ np.array([0.0, -1.0, 0.0])  # the direction a board slides out
    handle = handle_center_m(shelf.spec)
    for _ in range(int(10.0 * world.spec.physics_hz)):
        q, v = shelf.slide_m()[tier], float(shelf.boards.get_qvel()[tier])
        left = to_m - q
        if abs(left) < 0.001:
            return
        want = np.sign(left) * min(speed_m_s, 5.0 * abs(left) + 0.005)
        force = float(np.clip(300.0 * (want - v), -40.0, 40.0))
        link.add_force_at_point(force * out, (link.entity_pose * sapien.Pose(handle)).p)
        world.scene.step()
    raise AssertionError(f"board {tier} did not reach {to_m} m (at {shelf.slide_m()[tier]:.3f})")


def _on(world: World, support: str) -> list[str]:
    return [n for n, (p, _) in world.objects.items() if p.support == support]


def _tilt_deg(entity) -> float:
    return float(
        np.degrees(np.arccos(np.clip(entity.pose.to_transformation_matrix()[2, 2], -1, 1)))
    )


def test_a_pulled_board_stays_out_and_pushes_back() -> None:
    world = _store()
    shelf = world.furniture["shelf"]
    _move_board(world, 0, 0.20)
    _steps(world, 0.2)  # let go: it stops within millimetres
    left = shelf.slide_m()[0]
    assert 0.195 < left < 0.21, left
    _steps(world, 5.0)
    assert abs(shelf.slide_m()[0] - left) < 0.0005, "a board left out drifts or springs back"
    assert max(shelf.slide_m()[1:]) < 0.001  # the others stay in
    _move_board(world, 0, 0.0)
    _steps(world, 0.2)
    assert shelf.slide_m()[0] < 0.003
    assert world_truth(world, 0.0).furniture[0].slide_m == pytest.approx(shelf.slide_m())


def test_the_maps_handle_is_where_the_sims_bar_is_in_and_out() -> None:
    """services/world/shelf.py (what a robot's task reads from the scene file) against the
    built boards: the bar's middle per tier, and along the slide when a board is out."""
    world = _store()
    shelf = world.furniture["shelf"]
    out = slide_out_direction(shelf.spec)
    np.testing.assert_allclose(out, rot_z(shelf.yaw_rad) @ [0.0, -1.0, 0.0], atol=1e-12)
    _move_board(world, 2, 0.15)
    _steps(world, 0.2)
    for tier, link in enumerate(shelf.board_links()):
        bar = (link.entity_pose * sapien.Pose(handle_center_m(shelf.spec))).p
        expected = handle_in_world(shelf.spec, tier, shelf.slide_m()[tier])
        np.testing.assert_allclose(bar, expected, atol=1e-4)
    with pytest.raises(ValueError, match="tiers 0 to 2"):
        handle_in_world(shelf.spec, 3)
    with pytest.raises(ValueError, match="no sliding boards"):
        handle_in_world(world.furniture["side_table"].spec, 0)


def test_the_products_on_a_board_come_out_with_it() -> None:
    world = _store()
    shelf = world.furniture["shelf"]
    out = rot_z(shelf.yaw_rad) @ np.array([0.0, -1.0, 0.0])
    before = {n: e.pose.p.copy() for n, (_, e) in world.objects.items()}
    _move_board(world, 1, 0.22)
    _steps(world, 0.5)
    slide = shelf.slide_m()[1]
    for name, (_, entity) in world.objects.items():
        moved = entity.pose.p - before[name]
        if name in _on(world, "shelf:1"):
            assert np.dot(moved, out) == pytest.approx(slide, abs=0.005), name
            assert abs(moved[2]) < 0.002 and _tilt_deg(entity) < 3.0, name
        else:
            assert np.linalg.norm(moved) < 0.002, name


def test_the_container_holds_27_rice_balls_in_three_columns() -> None:
    world = _store("store_stock")
    settle(world, 1.0)
    container = world.furniture["container"]
    truth = world_truth(world, 1.3)
    assert len(truth.objects_in("container")) == 27
    to_local = rot_z(container.yaw_rad)[:2, :2].T
    columns: dict[float, set[str]] = {}
    for placed, entity in world.objects.values():
        spec_y = round(float((to_local @ (placed.position_m[:2] - container.center_m))[1]), 2)
        y = float((to_local @ (entity.pose.p[:2] - container.center_m))[1])
        assert abs(y - spec_y) < 0.005, (placed.name, y, spec_y)  # its column's line (3 mm jitter)
        assert _tilt_deg(entity) < 3.0, placed.name  # standing
        assert entity.pose.p[2] > container.top_z_m + 0.04, placed.name  # none fallen
        columns.setdefault(spec_y, set()).add(placed.type)
    assert sorted(columns) == [-0.12, 0.0, 0.12]
    assert all(len(types) == 1 for types in columns.values())  # one type a column


def test_the_store_settles_and_tells_what_the_bin_holds() -> None:
    world = _store()
    before = {n: (e.pose.p.copy()) for n, (_, e) in world.objects.items()}
    settle(world, 2.0)
    for name, (_, entity) in world.objects.items():
        assert np.linalg.norm(entity.pose.p - before[name]) < 0.003, name  # none falls off
        assert _tilt_deg(entity) < 3.0, name
    types = {p.type for p, _ in world.objects.values()}
    assert len(types) == 9
    assert sum(p.support.startswith("shelf:") for p, _ in world.objects.values()) == 18
    truth = world_truth(world, 2.3)
    assert len(truth.objects_in("container")) == 9 and truth.objects_in("bin") == []
    # Dropped from above the bin, a product lands inside it.
    name = _on(world, "shelf:2")[0]
    entity = world.objects[name][1]
    bin_ = world.furniture["bin"]
    entity.set_pose(sapien.Pose([*bin_.center_m, bin_.size_m[2] + 0.1], entity.pose.q))
    settle(world, 1.5)
    assert world_truth(world, 3.8).objects_in("bin") == [name]


def test_seeds_vary_the_store_by_millimetres() -> None:
    a, b = (build_world(load_scene("store"), seed=s, with_robot=False) for s in (0, 1))
    again = build_world(load_scene("store"), seed=0, with_robot=False)
    moved = [np.abs(a.objects[n][0].position_m - b.objects[n][0].position_m) for n in a.objects]
    assert 0.0 < max(float(m.max()) for m in moved) <= 0.016  # 8 mm jitter each way
    assert all(
        np.array_equal(a.objects[n][0].position_m, again.objects[n][0].position_m)
        for n in a.objects
    )


SHELF = """
    name: broken
    furniture:
      - kind: {kind}
        name: s
        size_m: [0.9, 0.4, 1.2]
        tiers_m: [0.4, 0.8]
        sliding:
          {field}
"""
BROKEN = {
    "sliding_table": ("table", "slide_m: 0.2", 8, "furniture[0].sliding", "only a shelf"),
    "slide_too_far": ("shelf", "slide_m: 0.39", 9, "furniture[0].sliding.slide_m", "90%"),
    "slide_negative": ("shelf", "slide_m: -0.1", 9, "furniture[0].sliding.slide_m", "within"),
    "friction": ("shelf", "friction: 3", 9, "furniture[0].sliding.friction", "within"),
    "handle_bar": (
        "shelf",
        "handle: {bar_m: 0.1}",
        9,
        "furniture[0].sliding.handle.bar_m",
        "bar_m must be within",
    ),
    "handle_wide": (
        "shelf",
        "handle: {width_m: 0.9}",
        9,
        "furniture[0].sliding.handle.width_m",
        "wider than the board",
    ),
}


@pytest.mark.parametrize("kind,field,line,where,problem", BROKEN.values(), ids=BROKEN.keys())
def test_a_bad_sliding_field_is_named_with_its_line(
    tmp_path, kind, field, line, where, problem
) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text(textwrap.dedent(SHELF).format(kind=kind, field=field))
    with pytest.raises(ConfigError) as info:
        load_scene(str(path))
    assert (info.value.line, info.value.field) == (line, where), str(info.value)
    assert problem in info.value.problem, str(info.value)


def test_a_bad_jitter_is_named_with_its_line(tmp_path) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text("name: broken\njitter:\n  xy_m: 0.01\n  yaw_deg: 90\n")
    with pytest.raises(ConfigError) as info:
        load_scene(str(path))
    assert (info.value.line, info.value.field) == (4, "jitter.yaw_deg"), str(info.value)
