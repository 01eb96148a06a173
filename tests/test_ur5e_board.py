"""The UR5e pulls a sliding shelf board out by its handle with its gripper and pushes it back,
in physics, through the arm service (services/skills/board.py): the fingers close on the
handle's bar, the hand moves in a straight line along the slide and lets go. The board, from
the sim's truth, is out by the distance the hand moved, stays there, carries its product,
and goes back in; the other boards do not move."""

from __future__ import annotations

import functools
import time

import numpy as np
import pytest
from conftest import running_sim, scene_file

from services.arm.service import ArmService
from services.bus import keys
from services.bus.messages import SimTruth, TruthRequest
from services.bus.rpc import call
from services.robots.ur5e import UR5E
from services.skills.board import (
    BoardGrip,
    handle_grasp_pose,
    line_poses,
    pull_board,
    push_board,
)
from services.skills.client import RobotClient
from services.world.shelf import handle_in_world, slide_out_direction
from services.world.spec import load_scene

# The store's shelf and robot placement (scenes/store.yaml), a product on each tier.
SCENE = """
name: ur5e_board
physics_hz: 500
robot:
  model: ur5e
  base: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
  gripper_opening_m: 0.085
furniture:
  - kind: shelf
    name: shelf
    pose: {x_m: 0.95, y_m: 0.0, yaw_deg: -90}
    size_m: [0.9, 0.4, 1.25]
    tiers_m: [0.40, 0.75, 1.10]
    sliding:
      slide_m: 0.25
      friction: 0.3
      damping_n_s_m: 20
      board_mass_kg: 2.0
      handle: {width_m: 0.20, standoff_m: 0.035, bar_m: 0.012}
objects:
  - type: lunch_box
    support: "shelf:0"
    pose: {x_m: -0.15, y_m: -0.05, yaw_deg: 90}
    posture: default
  - {type: juice, support: "shelf:1", pose: {x_m: -0.15, y_m: -0.10}, posture: default}
  - {type: rice_ball, support: "shelf:2", pose: {x_m: 0.15, y_m: -0.10}, posture: default}
"""
PULL_M = 0.20


def _truth(session) -> SimTruth:
    return call(session, keys.SIM_TRUTH, TruthRequest(), SimTruth, timeout_s=30)


def _slides(truth: SimTruth) -> list[float]:
    return next(f for f in truth.furniture if f.name == "shelf").slide_m


def _later(session, truth: SimTruth, sim_s: float) -> SimTruth:
    """The truth once ``sim_s`` more of sim time has passed."""
    deadline = time.monotonic() + 60
    while (now := _truth(session)).sim_time_s < truth.sim_time_s + sim_s:
        assert time.monotonic() < deadline, "the sim's clock does not advance"
        time.sleep(0.1)
    return now


def _tilt_deg(rotation) -> float:
    return float(np.degrees(np.arccos(np.clip(np.asarray(rotation)[2, 2], -1, 1))))


def test_the_grasp_points_into_the_shelf_its_fingers_closing_up_and_down() -> None:
    out = np.array([-1.0, 0.0, 0.0])  # (the store's shelf slides out along world -x)
    t = handle_grasp_pose([0.724, 0.0, 0.74], out, 0.012)
    np.testing.assert_allclose(t[:3, :3].T @ t[:3, :3], np.eye(3), atol=1e-12)
    assert np.linalg.det(t[:3, :3]) == pytest.approx(1.0)
    np.testing.assert_allclose(t[:3, 0], [1, 0, 0])  # approach: into the shelf
    np.testing.assert_allclose(t[:3, 1], [0, 0, 1])  # closing axis: vertical
    np.testing.assert_allclose(t[:3, 3], [0.712, 0.0, 0.74])  # 12 mm before the bar
    with pytest.raises(ValueError, match="horizontally"):
        handle_grasp_pose([0, 0, 0], [0.0, 0.6, 0.8], 0.0)
    steps = line_poses(t, [-0.2, 0.0, 0.0], 0.01)
    assert len(steps) == 20
    np.testing.assert_allclose(steps[-1][:3, 3], [0.512, 0.0, 0.74])
    assert all(np.array_equal(p[:3, :3], t[:3, :3]) for p in steps)
    with pytest.raises(ValueError, match="speed_m_s"):
        BoardGrip(speed_m_s=0.0)


@pytest.mark.slow
@pytest.mark.parametrize("tier", [0, 1, 2])
def test_the_ur5e_pulls_a_board_out_by_its_handle_and_pushes_it_back(tmp_path, tier) -> None:
    path = scene_file(tmp_path, SCENE, "ur5e_board")
    shelf = next(f for f in load_scene(str(path)).furniture if f.name == "shelf")
    out = slide_out_direction(shelf)
    with running_sim(path, functools.partial(ArmService, UR5E)) as (_, session):
        robot = RobotClient(session, model=UR5E)
        try:
            start = _truth(session)
            product = next(o for o in start.objects if o.name.endswith(f"_{tier}"))
            pulled = pull_board(robot, handle_in_world(shelf, tier), out, PULL_M)
            assert pulled.ok, pulled.reason
            assert pulled.grip_m == pytest.approx(0.012, abs=0.002)  # closed on the 12 mm bar
            assert pulled.moved_m == pytest.approx(PULL_M, abs=0.005)
            left = _later(session, _truth(session), 0.5)  # let go, the hand backed off
            slide = _slides(left)[tier]
            assert slide == pytest.approx(pulled.moved_m, abs=0.003)  # no slip in the fingers
            others = [s for i, s in enumerate(_slides(left)) if i != tier]
            assert max(others) < 0.001
            rode = next(o for o in left.objects if o.name == product.name)
            moved = np.subtract(rode.position_m, product.position_m)
            assert moved @ out == pytest.approx(slide, abs=0.005), product.name
            assert abs(moved[2]) < 0.003 and _tilt_deg(rode.rotation) < 3.0, product.name
            stayed = _later(session, left, 5.0)
            assert abs(_slides(stayed)[tier] - slide) < 0.0005, "a board left out moved"

            pushed = push_board(robot, handle_in_world(shelf, tier, slide), out, slide)
            assert pushed.ok, pushed.reason
            back = _later(session, _truth(session), 0.5)
            assert _slides(back)[tier] < 0.003
            assert max(s for i, s in enumerate(_slides(back)) if i != tier) < 0.001
        finally:
            robot.close()
