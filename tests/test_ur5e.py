"""The UR5e on a mobile base: its composed URDF in SAPIEN, closed-form IK against SAPIEN's
link poses, and the arm service driving it (a pose reached, an unreachable one refused, a
friction grasp lifting a box, the suction valve switched, the base driven)."""

from __future__ import annotations

import dataclasses
import functools
import time

import numpy as np
import pytest
import ur_analytic_ik
from conftest import running_sim, scene_file

from services.arm.ik import solve_path
from services.arm.kinematics import Chain
from services.arm.messages import ArmReply, EffectorAction, EffectorCommand, PoseGoal
from services.arm.service import ArmService, make_solver
from services.arm.ur_ik import UrAnalyticSolver
from services.bus import keys
from services.bus.codec import NDArray, encode
from services.bus.messages import BaseGoal, next_command_id
from services.bus.rpc import RpcError, call
from services.robots import by_name
from services.robots.description import JointGroup
from services.robots.ur5e import UR5E
from services.world.geometry import part_points

SCENE = """
name: ur5e_check
physics_hz: 500
robot:
  model: ur5e
  base: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
  gripper_opening_m: 0.085
objects:
  - {type: juice, pose: {x_m: 0.55, y_m: 0.10}, posture: default}
"""
TOP_DOWN = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]])  # TCP x (approach) along -z
CHAIN = Chain.from_urdf(UR5E.urdf_path(), UR5E.root_link, UR5E.tcp_link, list(UR5E.arm_joints))


def _top_down(xyz) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = TOP_DOWN, xyz
    return t


def _dist(a: dict[str, float], b: dict[str, float]) -> float:
    return sum((a[n] - b[n]) ** 2 for n in UR5E.arm_joints)


def _pose(link) -> np.ndarray:
    return link.entity_pose.to_transformation_matrix()


@pytest.fixture(scope="module")
def world():
    from services.sim.world import build_world
    from services.world.spec import load_scene

    return build_world(load_scene("store"))


def test_the_ur5e_description_is_consistent() -> None:
    d = UR5E
    assert d.torso_joint is None and d.head_joints == () and d.analytic_ik is not None
    assert set(d.stow_pose) == {*d.arm_joints, *d.effector_joints}
    assert set(d.ready_pose) == set(d.arm_joints) and not d.is_tucked(d.stow_pose)
    assert d.effector() is d.gripper and d.effector("suction") is d.suction_cup
    assert d.effector_joints == d.gripper.finger_joints  # (the cup has no joints)
    assert d.gripper.opening(d.gripper.finger_targets(0.05)) == pytest.approx(0.05)
    assert d.gripper.max_opening_m == pytest.approx(0.085)
    with pytest.raises(ValueError, match="a drive for every joint group"):
        dataclasses.replace(d, drives={JointGroup.BASE: d.drives[JointGroup.BASE]})


def test_the_store_scene_loads_the_ur5e(world) -> None:
    robot = world.robot
    assert by_name("ur5e") is UR5E and robot.description is UR5E
    groups = {n: UR5E.group(n).value for n in robot.joint_names}
    assert [n for n, g in groups.items() if g == "base"] == list(UR5E.base_joints)
    assert [n for n, g in groups.items() if g == "arm"] == list(UR5E.arm_joints)
    assert [n for n, g in groups.items() if g == "effector"] == list(UR5E.gripper.finger_joints)
    links = robot.links
    needed = {"ur_base", "ur_tool0", UR5E.tcp_link, UR5E.suction_cup.pad_link, "laser_link"}
    assert needed | {m.link for m in UR5E.sensors} <= links.keys()
    arm_kg = sum(lk.mass for n, lk in links.items() if n.startswith("ur_"))
    assert arm_kg == pytest.approx(20.99, abs=0.01)  # the UR5e's own links
    for n in UR5E.gripper.finger_joints:  # 0-42.5 mm each: the 85 mm stroke
        joint = next(j for j in robot.articulation.get_active_joints() if j.name == n)
        assert joint.get_limits()[0].tolist() == pytest.approx([0.0, 0.0425])
    # The LiDAR below the arm and the body's top, the arm on the body.
    assert _pose(links["laser_link"])[2, 3] < 0.3 < _pose(links["ur_base"])[2, 3]


def test_analytic_fk_and_the_urdf_chain_match_sapien(world) -> None:
    robot = world.robot
    links = robot.links
    rng = np.random.default_rng(0)
    lo, hi = CHAIN.limits(list(UR5E.arm_joints))
    for _ in range(10):
        q = robot.qpos().copy()
        arm = rng.uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi))
        for n, v in zip(UR5E.arm_joints, arm, strict=True):
            q[robot.index(n)] = v
        q[robot.index(UR5E.base_joints[2])] = rng.uniform(-np.pi, np.pi)
        robot.articulation.set_qpos(q)
        flange = np.linalg.inv(_pose(links["ur_base"])) @ _pose(links["ur_tool0"])
        np.testing.assert_allclose(ur_analytic_ik.ur5e.forward_kinematics(*arm), flange, atol=1e-5)
        tip, _ = CHAIN.fk(dict(zip(robot.joint_names, q.tolist(), strict=True)))
        np.testing.assert_allclose(tip, _pose(links[UR5E.tcp_link]), atol=1e-5)


def test_closed_form_ik_round_trips_random_reachable_poses() -> None:
    solver = make_solver(UR5E, CHAIN)
    assert isinstance(solver, UrAnalyticSolver)
    rng = np.random.default_rng(1)
    lo, hi = CHAIN.limits(list(UR5E.arm_joints))
    base = {"root_x_axis_joint": 0.4, "root_y_axis_joint": -0.2, "root_z_rotation_joint": 0.7}
    errors, seconds = [], 0.0
    for _ in range(200):
        q_goal = base | dict(zip(UR5E.arm_joints, rng.uniform(lo / 2, hi / 2), strict=True))
        target, _ = CHAIN.fk(q_goal)
        q_now = {n: v + rng.normal(0, 0.2) for n, v in q_goal.items()} | base
        t0 = time.perf_counter()
        res = solver.solve(target, q_now)
        seconds += time.perf_counter() - t0
        assert res.ok, res.reason
        tip, _ = CHAIN.fk(base | res.q)
        errors.append(np.linalg.norm(tip[:3, 3] - target[:3, 3]))
        assert all(lo[i] <= res.q[n] <= hi[i] for i, n in enumerate(UR5E.arm_joints))
        # The solution nearest the joints now: no farther than the goal's own configuration
        # (0.2 rad away per joint; near a wrist singularity another one may be as near).
        assert _dist(res.q, q_now) <= _dist(q_goal, q_now) + 1e-6
    assert max(errors) < 1e-6
    assert seconds / 200 < 0.005  # (about 0.1 ms measured)
    far = solve_path(solver, _top_down([2.5, 0.0, 0.5])[None], base)
    assert "no IK solution" in far.reason and "reach" in far.reason


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    scene = scene_file(tmp_path_factory.mktemp("scenes"), SCENE, "ur5e_check")
    with running_sim(scene, functools.partial(ArmService, UR5E)) as running:
        yield running


def _move(session, xyz, duration_s: float = 2.0) -> ArmReply:
    goal = PoseGoal(tcp_to_world=NDArray.of(_top_down(xyz)), duration_s=duration_s)
    return call(session, keys.arm_skill("move_pose"), goal, ArmReply, timeout_s=120)


def _effector(session, name: str, action: EffectorAction, opening_m=None) -> ArmReply:
    cmd = EffectorCommand(effector=name, action=action, opening_m=opening_m)
    return call(session, keys.arm_skill("effector"), cmd, ArmReply, timeout_s=60)


def test_the_arm_service_reaches_a_pose_and_refuses_an_unreachable_one(arm) -> None:
    host, session = arm
    robot = host.world.robot
    goal = [0.5, -0.15, 0.45]
    reply = _move(session, goal)
    assert reply.ok and reply.position_error_m < 0.005, reply.reason
    tcp = _pose(robot.links[UR5E.tcp_link])
    assert np.linalg.norm(tcp[:3, 3] - goal) < 0.005  # SAPIEN's link, as the evaluator sees
    assert np.degrees(np.arccos(np.clip(tcp[:3, 0] @ [0, 0, -1], -1, 1))) < 1.0
    time.sleep(0.3)  # (the last millimetres of settling)
    before = robot.targets.copy()
    far = _move(session, [2.5, 0.0, 0.5])
    assert not far.ok and "no IK solution" in far.reason and "reach" in far.reason
    time.sleep(0.3)
    np.testing.assert_array_equal(robot.targets, before)  # nothing was commanded
    assert not robot.trajectories
    with pytest.raises(Exception, match="no torso"):
        torso = PoseGoal(tcp_to_world=NDArray.of(_top_down(goal)), torso_m=0.2)
        call(session, keys.arm_skill("move_pose"), torso, ArmReply, timeout_s=60)


def test_the_two_slider_gripper_lifts_a_box(arm) -> None:
    host, session = arm
    juice = next(iter(host.world.objects.values()))[1]  # (the scene's only object)
    x, y, z0 = juice.pose.p
    # The carton's extents from the catalog: its top (the sealed fin) and its body's width
    # across the fingers (the body's walls, below the gable roof, are what they close on).
    pts = np.concatenate([part_points(p) for p in host.world.catalog.objects["juice"].parts])
    top = z0 + pts[:, 2].max()
    body_m = float(np.ptp(pts[:, 1]))
    opened = _effector(session, "gripper", EffectorAction.RELEASE).effector
    assert opened.opening_m == pytest.approx(0.085, abs=0.003) and not opened.holding
    assert _move(session, [x, y, top + 0.12], 2.5).ok
    down = _move(session, [x, y, top - 0.03], 1.5)
    assert down.ok, down.reason
    closed = _effector(session, "gripper", EffectorAction.GRIP, 0.0).effector
    assert closed.holding and closed.opening_m == pytest.approx(body_m, abs=0.004)
    lifted = _move(session, [x, y, top - 0.03 + 0.10], 2.0)
    assert lifted.ok and lifted.effector.holding
    time.sleep(0.5)
    assert juice.pose.p[2] - z0 > 0.09  # physics: the box rose with the hand
    _effector(session, "gripper", EffectorAction.RELEASE)


PAD_DOWN = TOP_DOWN  # the pad's outward normal (its frame's x) along -z


def test_a_goal_in_the_suction_pads_frame_puts_the_pad_there(arm) -> None:
    host, session = arm
    pad = _top_down([0.45, -0.15, 0.35])
    goal = PoseGoal(tcp_to_world=NDArray.of(pad), duration_s=2.0, frame="suction")
    reply = call(session, keys.arm_skill("move_pose"), goal, ArmReply, timeout_s=120)
    assert reply.ok and reply.position_error_m < 0.005, reply.reason
    at = _pose(host.world.robot.links[UR5E.suction_cup.pad_link])  # SAPIEN's pad link
    assert np.linalg.norm(at[:3, 3] - pad[:3, 3]) < 0.005
    assert np.degrees(np.arccos(np.clip(at[:3, 0] @ [0, 0, -1], -1, 1))) < 1.0
    tcp = _pose(host.world.robot.links[UR5E.tcp_link])
    assert np.linalg.norm(tcp[:3, 3] - pad[:3, 3]) > 0.05  # (not the gripper's TCP)
    with pytest.raises(RpcError) as err:
        wrong = PoseGoal(tcp_to_world=NDArray.of(pad), frame="vacuum")
        call(session, keys.arm_skill("move_pose"), wrong, ArmReply, timeout_s=60)
    assert err.value.code == "bad_request" and "no effector 'vacuum'" in err.value.message


def test_the_suction_valve_is_switched_on_and_off(arm) -> None:
    host, session = arm
    on = _effector(session, "suction", EffectorAction.GRIP).effector
    assert on.name == "suction" and on.vacuum_on
    assert host.world.robot.tool_outputs == {UR5E.suction_cup.tool_output}
    off = _effector(session, "suction", EffectorAction.RELEASE).effector
    assert off.vacuum_on is False and host.world.robot.tool_outputs == set()


def test_the_base_drives_to_a_base_goal(arm) -> None:
    host, session = arm
    robot = host.world.robot
    command_id = next_command_id()
    goal = BaseGoal(x_m=-0.4, y_m=0.3, yaw_rad=0.5, max_speed_m_s=1.0, command_id=command_id)
    session.put(keys.base_goal(), encode(goal))
    deadline = time.monotonic() + 60
    while command_id not in robot.done_ids and time.monotonic() < deadline:
        time.sleep(0.1)
    assert command_id in robot.done_ids
    time.sleep(0.5)
    base = _pose(robot.links["base_link"])
    np.testing.assert_allclose(base[:2, 3], [-0.4, 0.3], atol=0.01)
    assert np.arctan2(base[1, 0], base[0, 0]) == pytest.approx(0.5, abs=0.01)
    assert base[2, 3] == pytest.approx(0.0, abs=0.005)  # (the planar joints hold its height)


def _script(session, text: str):
    from services.arm.messages import ScriptReply, ScriptRequest

    return call(
        session, keys.arm_skill("script"), ScriptRequest(text=text), ScriptReply, timeout_s=120
    )


def _arm_q(session) -> np.ndarray:
    from services.bus.latest import Latest
    from services.bus.messages import JointState

    with Latest(session, keys.joint_state(), JointState) as states:
        state = states.get(10.0)
    q = dict(zip(state.names, state.positions, strict=True))
    return np.array([q[n] for n in UR5E.arm_joints])


def _still_q(session) -> np.ndarray:
    """The arm's joints once they have settled (the last move's drives converge after it is
    reported done)."""
    q = _arm_q(session)
    for _ in range(50):
        time.sleep(0.2)
        q, before = _arm_q(session), q
        if np.abs(q - before).max() < 2e-4:
            break
    return q


def test_a_urscript_program_moves_the_arm_and_reports_where_the_tcp_ended(arm) -> None:
    """movej to joints, then movel 5 cm down from where the TCP is (the program's poses are
    the TCP in the arm's base frame, as on a UR)."""
    _, session = arm
    ready = ", ".join(f"{v:.4f}" for v in (0.0, -1.2, 1.6, -1.97, -1.5708, 0.0))
    first = _script(session, f"def go():\n  movej([{ready}], a=1.4, v=1.05)\nend\n")
    assert first.ok, first.error
    np.testing.assert_allclose(_arm_q(session), [0.0, -1.2, 1.6, -1.97, -1.5708, 0.0], atol=0.01)
    down = (
        "def down():\n"
        "  p0 = get_actual_tcp_pose()\n"
        '  textmsg("from ", p0)\n'
        "  movel(pose_add(p0, p[0, 0, -0.05, 0, 0, 0]), a=0.5, v=0.1)\n"
        '  textmsg("at ", get_actual_tcp_pose())\n'
        "end\n"
    )
    second = _script(session, down)
    assert second.ok, second.error
    assert second.motions == second.motions_done == 1
    assert len(second.messages) == 2 and second.messages[1].startswith("at p[")
    x, y, z = [float(v) for v in second.messages[0].removeprefix("from p[").split(",")[:3]]
    # Where the first program ended, within the settle tolerance (5 mrad per joint: a few
    # mm at the hand; the arm may still have been settling when it reported).
    np.testing.assert_allclose(first.final_tcp_pose[:3], [x, y, z], atol=0.01)
    # 5 cm down from where the second one started, within the same tolerance.
    np.testing.assert_allclose(second.final_tcp_pose[:3], [x, y, z - 0.05], atol=0.005)


def test_after_set_tcp_a_programs_poses_are_the_suction_pads(arm) -> None:
    """set_tcp(the pad's pose in the flange's frame), as on a UR: get_actual_tcp_pose reads
    the pad, and movel takes the pad 5 cm straight down."""
    from services.arm.kinematics import fixed_offset
    from services.arm.urscript import Pose

    host, session = arm
    links = host.world.robot.links
    offset = Pose.from_matrix(fixed_offset(UR5E.urdf_path(), "ur_tool0", UR5E.suction_cup.pad_link))

    def pad_in_base() -> np.ndarray:
        return np.linalg.inv(_pose(links["ur_base"])) @ _pose(links[UR5E.suction_cup.pad_link])

    _still_q(session)
    before = pad_in_base()
    program = (
        "def pad_down():\n"
        f"  set_tcp({offset.to_script()})\n"
        "  p0 = get_actual_tcp_pose()\n"
        "  movel(pose_add(p0, p[0, 0, -0.05, 0, 0, 0]), a=0.5, v=0.1)\n"
        "end\n"
    )
    reply = _script(session, program)
    assert reply.ok, reply.error
    # Within the arm service's settle tolerance (5 mrad per joint: a few mm at the hand).
    np.testing.assert_allclose(reply.final_tcp_pose[:3], before[:3, 3] - [0, 0, 0.05], atol=0.005)
    _still_q(session)
    after = pad_in_base()
    assert np.degrees(np.arccos(np.clip(after[:3, 0] @ before[:3, 0], -1, 1))) < 1.0
    # At rest, the program's TCP is SAPIEN's pad link.
    read = _script(session, f"set_tcp({offset.to_script()})\n")
    np.testing.assert_allclose(Pose(*read.final_tcp_pose).to_matrix(), after, atol=1e-3)


def test_a_urscript_syntax_error_reports_its_line_and_nothing_moves(arm) -> None:
    _, session = arm
    q0 = _still_q(session)
    reply = _script(session, "def bad():\n  movej([0, -1.2, 1.6, -1.97, -1.57, 0]\nend\n")
    assert not reply.ok and reply.line == 2 and reply.column > 0
    assert "program.script:2:" in reply.error
    assert reply.statements == 0
    np.testing.assert_allclose(_arm_q(session), q0, atol=1e-3)


def test_a_movel_out_of_reach_fails_with_a_clear_reply_and_the_arm_stays(arm) -> None:
    _, session = arm
    q0 = _still_q(session)
    reply = _script(
        session, "def far():\n  movel(p[-2.0, 0, 0.3, 0, 3.1416, 0], a=0.5, v=0.1)\nend\n"
    )
    assert not reply.ok
    assert reply.line == 2 and "movel to p[-2" in reply.error
    assert "reach" in reply.error or "IK" in reply.error
    assert reply.motions == 1 and reply.motions_done == 0
    np.testing.assert_allclose(_arm_q(session), q0, atol=1e-3)
