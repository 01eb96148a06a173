"""Arm control through the bus: IK pose goals, gripper feedback, a real friction grasp in SAPIEN.

The service sees joint states only; the test reads the can's true pose as the evaluator would.
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from services.arm.kinematics import Chain
from services.arm.messages import ArmReply, GripperCommand, PoseGoal
from services.arm.robot_model import FETCH
from services.arm.service import ArmService
from services.bus import keys
from services.bus.codec import NDArray
from services.bus.config import BusConfig, open_session
from services.bus.rpc import call
from services.sim.host import SimHost, SimHostConfig

SCENE = """
name: arm_check
physics_hz: 500
robot:
  base: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
objects:
  - {type: tomato_soup_can, pose: {x_m: 0.6, y_m: 0.0}, posture: default}
"""
TOP_DOWN = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]])  # gripper x (approach) along -z


def _pose(xyz) -> NDArray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = TOP_DOWN, xyz
    return NDArray.of(t)


def test_fk_matches_the_simulated_robot() -> None:
    from services.sim.spec import load_scene
    from services.sim.world import build_world

    world = build_world(load_scene("home_tidyup"))
    robot = world.robot
    chain = Chain.from_urdf(
        FETCH.urdf_path(), FETCH.root_link, FETCH.tcp_link, list(FETCH.arm_joints)
    )
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = robot.qpos() + rng.uniform(-0.3, 0.3, len(robot.joint_names))
        robot.articulation.set_qpos(q)
        tip, _ = chain.fk(dict(zip(robot.joint_names, robot.articulation.get_qpos(), strict=True)))
        sim = robot.links[FETCH.tcp_link].entity_pose.to_transformation_matrix()
        np.testing.assert_allclose(tip, sim, atol=1e-4)


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    path = tmp_path_factory.mktemp("scenes") / "arm_check.yaml"
    path.write_text(textwrap.dedent(SCENE))
    session = open_session(BusConfig())
    host = SimHost(SimHostConfig(scene=str(path), realtime_factor=0.0), session=session)
    host.start()
    host.run_in_thread()
    arm = ArmService(session=session).start()
    yield host, session
    arm.stop()
    host.stop()
    session.close()


def test_unreachable_goal_is_refused_with_a_reason(arm) -> None:
    _, session = arm
    reply = call(
        session,
        keys.arm_skill("move_pose"),
        PoseGoal(tcp_to_world=_pose([2.5, 0, 0.5])),
        ArmReply,
        timeout_s=60,
    )
    assert not reply.ok and "no IK solution" in reply.reason


def test_top_down_grasp_lifts_the_can(arm) -> None:
    host, session = arm
    can = next(iter(host.world.objects.values()))[1]
    x, y, _ = can.pose.p
    height = 0.101

    def move(z: float, duration_s: float) -> ArmReply:
        goal = PoseGoal(tcp_to_world=_pose([x, y, z]), duration_s=duration_s, torso_m=0.0)
        return call(session, keys.arm_skill("move_pose"), goal, ArmReply, timeout_s=120)

    opened = call(
        session, keys.arm_skill("gripper"), GripperCommand(opening_m=0.12), ArmReply, timeout_s=60
    )
    assert opened.opening_m == pytest.approx(0.12, abs=0.005) and not opened.holding
    assert move(height + 0.15, 3.0).ok
    reply = move(height - 0.035, 1.5)
    assert reply.ok, reply.reason
    closed = call(
        session, keys.arm_skill("gripper"), GripperCommand(opening_m=0.0), ArmReply, timeout_s=60
    )
    assert closed.holding and closed.opening_m == pytest.approx(0.066, abs=0.006)
    assert move(height + 0.25, 2.5).ok
    assert can.pose.p[2] > 0.2  # evaluator's view: the can left the floor with the hand
