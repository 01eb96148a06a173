"""The UR5e's two tools on store products in the sim. The suction cup: the arm puts its 30 mm
pad on a product's top, the vacuum switches on, and physics decides what follows
(services/sim/suction.py on the pad link): a rigid-lidded lunch box is held through a 20 cm
lift and a 0.5 m/s move; a film-wrapped rice ball leaks and stays on the table; the vacuum
state comes back from the cup's sensor. The parallel gripper: it lifts a rice ball, and two
side by side in one grasp (the store paper's multi-item grasp)."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import sapien
from conftest import running_sim, scene_file

from services.arm.messages import ArmReply, EffectorAction, EffectorCommand, PoseGoal
from services.arm.service import ArmService
from services.bus import keys
from services.bus.codec import NDArray
from services.bus.rpc import call
from services.robots.ur5e import SUCTION, UR5E

pytestmark = [pytest.mark.slow]

SCENE = """
name: ur5e_suction
physics_hz: 500
robot:
  model: ur5e
  base: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
  gripper_opening_m: 0.085
furniture:
  - {kind: table, name: table, pose: {x_m: 0.62, y_m: 0.0}, size_m: [0.4, 0.6, 0.40]}
objects:
  - {type: lunch_box, support: table, pose: {x_m: -0.05, y_m: -0.12}, posture: default}
  - {type: rice_ball, support: table, pose: {x_m: -0.05, y_m: 0.14}, posture: default}
  - {type: rice_ball, support: table, pose: {x_m: 0.13, y_m: -0.10}, posture: default}
  - {type: rice_ball, support: table, pose: {x_m: 0.13, y_m: 0.06}, posture: default}
  - {type: rice_ball, support: table, pose: {x_m: 0.13, y_m: 0.097}, posture: default}
"""

# The pad's face down: its outward normal (the pad link's +x) along -z.
PAD_DOWN = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]])


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    scene = scene_file(tmp_path_factory.mktemp("scenes"), SCENE, "ur5e_suction")
    with running_sim(scene, functools.partial(ArmService, UR5E)) as running:
        yield running


def _pad_to(session, xyz, duration_s: float = 2.0) -> ArmReply:
    """Move the arm so the pad's face is at ``xyz``, facing down (a goal in its frame)."""
    pad = np.eye(4)
    pad[:3, :3], pad[:3, 3] = PAD_DOWN, xyz
    goal = PoseGoal(tcp_to_world=NDArray.of(pad), duration_s=duration_s, frame=SUCTION.name)
    return call(session, keys.arm_skill("move_pose"), goal, ArmReply, timeout_s=120)


def _vacuum(session, on: bool) -> ArmReply:
    action = EffectorAction.GRIP if on else EffectorAction.RELEASE
    cmd = EffectorCommand(effector="suction", action=action)
    return call(session, keys.arm_skill("effector"), cmd, ArmReply, timeout_s=60)


def _state(session) -> ArmReply:
    from services.bus.messages import Ack

    return call(session, keys.arm_skill("effector_state"), Ack(), ArmReply, timeout_s=30)


def _top(host, kind: str) -> tuple[str, np.ndarray]:
    """An object's top-face centre (simulator truth: the test's setup, not the robot's)."""
    name, (placed, entity) = next(
        (n, v) for n, v in host.world.objects.items() if v[0].type == kind
    )
    body = entity.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent)
    top_z = float(body.compute_global_aabb_tight()[1][2])  # its highest point (a box's lid)
    return name, np.array([*entity.pose.p[:2], top_z])


def _z(host, name: str) -> float:
    return float(host.world.objects[name][1].pose.p[2])


def _pick(host, session, kind: str):
    name, top = _top(host, kind)
    assert _pad_to(session, top + [0, 0, 0.06]).ok
    assert _pad_to(session, top + [0, 0, 0.001], duration_s=1.5).ok  # the lip 1 mm above
    switched = _vacuum(session, True)
    assert switched.ok
    import time

    time.sleep(0.5)
    reading = _state(session).effector
    z0 = _z(host, name)
    lifted = _pad_to(session, top + [0, 0, 0.20], duration_s=1.5)
    return name, z0, reading, lifted


def test_suction_holds_a_lunch_box_through_a_lift_and_a_move(arm) -> None:
    host, session = arm
    name, z0, reading, lifted = _pick(host, session, "lunch_box")
    assert reading.vacuum_on and reading.holding, reading
    assert reading.vacuum_kpa == pytest.approx(10.1, abs=0.5)
    assert lifted.ok, lifted.reason
    assert _z(host, name) - z0 > 0.17  # it came up with the pad
    _, top = _top(host, "lunch_box")
    moved = _pad_to(session, top + [0, 0.15, 0.0], duration_s=0.45)  # ~0.5 m/s sideways
    assert moved.ok, moved.reason
    assert _z(host, name) - z0 > 0.15 and _state(session).effector.holding
    assert _vacuum(session, False).ok
    import time

    time.sleep(1.0)
    assert _z(host, name) - z0 < 0.05  # let go: it fell back to the table


def test_suction_does_not_hold_a_film_wrapped_rice_ball(arm) -> None:
    host, session = arm
    name, z0, reading, lifted = _pick(host, session, "rice_ball")
    assert reading.vacuum_on and not reading.holding, reading
    assert reading.vacuum_kpa < 8.0
    assert abs(_z(host, name) - z0) < 0.02  # the pad came up alone
    _vacuum(session, False)


TOP_DOWN = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]])  # TCP x (approach) down, y closing


def _tcp_to(session, xyz, duration_s: float = 2.0) -> ArmReply:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = TOP_DOWN, xyz
    goal = PoseGoal(tcp_to_world=NDArray.of(t), duration_s=duration_s)
    return call(session, keys.arm_skill("move_pose"), goal, ArmReply, timeout_s=120)


def _gripper(session, action: EffectorAction, opening_m=None) -> ArmReply:
    cmd = EffectorCommand(effector="gripper", action=action, opening_m=opening_m)
    return call(session, keys.arm_skill("effector"), cmd, ArmReply, timeout_s=60)


def _balls_at(host, x_rel: float) -> list[str]:
    """The rice balls on the table's row at ``x_rel``, by y (truth: the test's setup)."""
    row = [
        (float(e.pose.p[1]), n)
        for n, (p, e) in host.world.objects.items()
        if p.type == "rice_ball" and abs(e.pose.p[0] - (0.62 + x_rel)) < 0.02
    ]
    return [n for _, n in sorted(row)]


def _grasp_lift(host, session, names: list[str]) -> tuple[ArmReply, list[float], ArmReply]:
    """Open, come down over the middle of ``names`` across their 35 mm sides, close, lift
    10 cm; how far each rose."""
    ps = np.array([host.world.objects[n][1].pose.p for n in names], float)
    middle = ps.mean(axis=0)
    top = middle[2] + 0.085 / 2
    z0 = ps[:, 2].copy()
    assert _gripper(session, EffectorAction.RELEASE).ok
    assert _tcp_to(session, [middle[0], middle[1], top + 0.12], 2.5).ok
    down = _tcp_to(session, [middle[0], middle[1], top - 0.03], 1.5)
    assert down.ok, down.reason
    closed = _gripper(session, EffectorAction.GRIP, 0.0)
    lifted = _tcp_to(session, [middle[0], middle[1], top + 0.07], 2.0)
    import time

    time.sleep(0.5)
    rose = [float(host.world.objects[n][1].pose.p[2] - z) for n, z in zip(names, z0, strict=True)]
    return closed, rose, lifted


def test_the_parallel_gripper_lifts_a_rice_ball_and_two_side_by_side(arm) -> None:
    host, session = arm
    (single,) = _balls_at(host, 0.13)[:1]
    closed, rose, lifted = _grasp_lift(host, session, [single])
    assert closed.effector.holding and closed.effector.opening_m == pytest.approx(0.035, abs=0.004)
    assert lifted.ok and rose[0] > 0.08, rose
    assert _gripper(session, EffectorAction.RELEASE).ok
    pair = _balls_at(host, 0.13)[-2:]
    closed, rose, lifted = _grasp_lift(host, session, pair)
    assert closed.effector.holding and closed.effector.opening_m == pytest.approx(0.071, abs=0.006)
    assert lifted.ok and min(rose) > 0.08, rose  # both came up in the one grasp
    _gripper(session, EffectorAction.RELEASE)
