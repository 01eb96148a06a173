"""Arm control through the bus: IK pose goals, effector feedback, a real friction grasp in SAPIEN.

The service sees joint states only; the test reads the can's true pose as the evaluator would.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from conftest import running_sim, scene_file

from services.arm.kinematics import Chain
from services.arm.messages import (
    ArmReply,
    EffectorAction,
    EffectorCommand,
    PathGoal,
    PoseGoal,
)
from services.arm.service import ArmService
from services.bus import keys
from services.bus.codec import NDArray, decode
from services.bus.messages import Ack
from services.bus.rpc import RpcError, call
from services.robots.description import EffectorKind
from services.robots.fetch import FETCH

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
    from services.sim.world import build_world
    from services.world.spec import load_scene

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
    with running_sim(
        scene_file(tmp_path_factory.mktemp("scenes"), SCENE, "arm_check"), ArmService
    ) as running:
        yield running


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

    def effector(action: EffectorAction, opening_m: float) -> ArmReply:
        cmd = EffectorCommand(effector="gripper", action=action, opening_m=opening_m)
        return call(session, keys.arm_skill("effector"), cmd, ArmReply, timeout_s=60)

    def state() -> ArmReply:
        return call(session, keys.arm_skill("effector_state"), Ack(), ArmReply, timeout_s=30)

    opened = effector(EffectorAction.RELEASE, 0.12).effector
    assert opened.name == "gripper" and opened.kind is EffectorKind.PARALLEL_GRIPPER
    assert opened.opening_m == pytest.approx(0.12, abs=0.005) and not opened.holding
    assert opened.vacuum_kpa is None
    assert not state().effector.holding  # (open as commanded: nothing held)
    assert move(height + 0.15, 3.0).ok
    reply = move(height - 0.035, 1.5)
    assert reply.ok, reply.reason
    assert not reply.effector.holding  # (around the can, still open)
    closed = effector(EffectorAction.GRIP, 0.0).effector
    assert closed.holding and closed.opening_m == pytest.approx(0.066, abs=0.006)
    lifted = move(height + 0.25, 2.5)
    assert lifted.ok and lifted.effector.holding  # a move's reply says what the hand holds
    assert can.pose.p[2] > 0.2  # evaluator's view: the can left the floor with the hand
    held = state().effector
    assert held.name == "gripper" and held.kind is EffectorKind.PARALLEL_GRIPPER
    assert held.holding and held.opening_m == pytest.approx(closed.opening_m, abs=0.003)

    # The fingers are coupled (the Fetch's one-motor linkage): the can stays centred between
    # them with the closing axis tilted 45 deg one way, then the other (uncoupled fingers, both
    # at their force limit, let it slide 2 mm).
    tcp = host.world.robot.links[FETCH.tcp_link]
    for tilt_deg in (45.0, -45.0):
        goal = _pose([x, y, height + 0.25]).numpy().copy()
        c, s = np.cos(np.radians(tilt_deg)), np.sin(np.radians(tilt_deg))
        goal[:3, :3] = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ goal[:3, :3]
        turn = PoseGoal(tcp_to_world=NDArray.of(goal), duration_s=2.0, torso_m=0.0)
        assert call(session, keys.arm_skill("move_pose"), turn, ArmReply, timeout_s=120).ok
        t = tcp.entity_pose.to_transformation_matrix()
        off_axis = float((np.asarray(can.pose.p) - t[:3, 3]) @ t[:3, 1])
        assert abs(off_axis) < 0.0006, (tilt_deg, off_axis)


def test_an_unknown_effector_is_refused(arm) -> None:
    _, session = arm
    cmd = EffectorCommand(effector="suction", action=EffectorAction.GRIP)
    with pytest.raises(RpcError) as err:
        call(session, keys.arm_skill("effector"), cmd, ArmReply, timeout_s=30)
    assert err.value.code == "bad_request" and "no effector 'suction'" in err.value.message


def test_a_goal_in_the_frame_of_an_effector_the_fetch_lacks_is_refused(arm) -> None:
    _, session = arm
    goal = PoseGoal(tcp_to_world=_pose([0.6, 0.0, 0.5]), torso_m=0.2, frame="suction")
    with pytest.raises(RpcError) as err:
        call(session, keys.arm_skill("move_pose"), goal, ArmReply, timeout_s=30)
    assert err.value.code == "bad_request" and "no effector 'suction'" in err.value.message


def test_the_arm_chain_is_built_from_the_description() -> None:
    """The URDF's chains to the TCP and the head camera run through the description's joint
    groups: the base, the torso, then the arm (what IK moves) or the head."""
    chain = ArmService(session=None).chain
    body = [*FETCH.base_joints, FETCH.torso_joint]
    assert chain.movable_names == [*body, *FETCH.arm_joints]
    assert chain.active == list(FETCH.arm_joints)
    head = Chain.from_urdf(FETCH.urdf_path(), FETCH.root_link, FETCH.head_camera_link, [])
    assert head.movable_names == [*body, *FETCH.head_joints]


def _line(a, b, n: int) -> NDArray:
    return NDArray.of(
        np.stack(
            [
                _pose(np.asarray(a) + f * (np.asarray(b) - a)).numpy()
                for f in np.linspace(0, 1, n + 1)[1:]
            ]
        )
    )


def test_path_keeps_the_hand_on_the_line_a_single_move_leaves(arm) -> None:
    """60 cm sideways at a fixed height: through poses 3 cm apart the TCP stays within a few mm
    of the straight line (sampled from the simulator while it moves); one joint-space move
    between the same end poses strays from it (over 30 cm it sometimes happened not to)."""
    import threading

    host, session = arm
    tcp = host.world.robot.links[FETCH.tcp_link]
    a, b = np.array([0.55, 0.3, 0.45]), np.array([0.55, -0.3, 0.45])

    def deviation_during(goal, skill: str) -> tuple[ArmReply, float]:
        out: dict[str, ArmReply] = {}
        worker = threading.Thread(
            target=lambda: out.setdefault(
                "r", call(session, keys.arm_skill(skill), goal, ArmReply, timeout_s=120)
            )
        )
        worst = 0.0
        worker.start()
        while worker.is_alive():
            p = tcp.entity_pose.p
            worst = max(worst, float(np.hypot(p[0] - a[0], p[2] - a[2])))
            worker.join(0.01)
        return out["r"], worst

    for start in (a, b):  # to the start of the line, then along it and back by one move
        assert call(
            session,
            keys.arm_skill("move_pose"),
            PoseGoal(tcp_to_world=_pose(a), duration_s=2.0, torso_m=0.2),
            ArmReply,
            timeout_s=120,
        ).ok
        if start is b:
            break
        path, worst_path = deviation_during(
            PathGoal(tcp_to_world=_line(a, b, 20), duration_s=3.0, torso_m=0.2), "move_path"
        )
        assert path.ok, path.reason
        assert worst_path < 0.006, worst_path
    single, worst_single = deviation_during(
        PoseGoal(tcp_to_world=_pose(b), duration_s=3.0, torso_m=0.2), "move_pose"
    )
    assert single.ok
    print(f"off the line: path {worst_path * 1000:.1f} mm, one move {worst_single * 1000:.1f} mm")
    assert worst_single > 2 * worst_path, (worst_single, worst_path)


def test_path_with_a_joint_jump_is_refused(arm) -> None:
    _, session = arm
    far = _line([0.55, 0.3, 0.45], [0.55, -0.3, 0.45], 1)  # two poses 60 cm apart
    poses = NDArray.of(np.stack([_pose([0.55, 0.3, 0.45]).numpy(), far.numpy()[-1]]))
    reply = call(
        session,
        keys.arm_skill("move_path"),
        PathGoal(tcp_to_world=poses, duration_s=2.0, torso_m=0.2),
        ArmReply,
        timeout_s=60,
    )
    assert not reply.ok and "jumps" in reply.reason


def test_min_duration_keeps_each_joint_within_its_limit() -> None:
    from services.arm.service import min_duration_s

    # One joint 1 rad at 1 rad/s: the smoothstep's peak is 1.5 x the mean speed.
    assert min_duration_s(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([1.0, 1.0])) == 1.5
    # Round a corner: 2 rad of path, the second joint limited to 0.5 rad/s.
    corner = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    assert min_duration_s(corner, np.array([1.0, 0.5])) == pytest.approx(6.0)
    assert min_duration_s(corner, np.array([np.inf, np.inf])) == 0.0
    assert min_duration_s(np.zeros((3, 2)), np.array([1.0, 1.0])) == 0.0


def test_a_fast_turn_of_the_hand_is_slowed_to_the_joint_speed_limits(arm) -> None:
    """Half a turn of the hand about its approach axis asked for in 0.3 s: the move takes as
    long as the wrist's speed limit needs (URDF 2.27 rad/s), and no arm joint, sampled in the
    simulator while it moves, goes much faster than its limit."""
    import threading

    host, session = arm
    robot = host.world.robot
    chain = Chain.from_urdf(FETCH.urdf_path(), FETCH.root_link, FETCH.tcp_link, [])
    names = list(FETCH.arm_joints)
    limits = chain.velocity_limits(names)
    idx = [robot.index(n) for n in names]
    start = np.array([0.6, 0.0, 0.5])
    goal = PoseGoal(tcp_to_world=_pose(start), duration_s=2.0, torso_m=0.2)
    assert call(session, keys.arm_skill("move_pose"), goal, ArmReply, timeout_s=120).ok
    turned = np.eye(4)
    turned[:3, :3] = np.diag([-1.0, -1.0, 1.0]) @ TOP_DOWN  # a half turn about world z
    turned[:3, 3] = start
    out: dict[str, ArmReply] = {}
    fast = PoseGoal(tcp_to_world=NDArray.of(turned), duration_s=0.3, torso_m=0.2)
    worker = threading.Thread(
        target=lambda: out.setdefault(
            "r", call(session, keys.arm_skill("move_pose"), fast, ArmReply, timeout_s=120)
        )
    )
    t0, worst = host._sim_time_s, 0.0
    worker.start()
    while worker.is_alive():
        worst = max(worst, float((np.abs(robot.qvel()[idx]) / limits).max()))
        worker.join(0.005)
    assert out["r"].ok, out["r"].reason
    assert host._sim_time_s - t0 > 1.5 * np.pi / limits[names.index("wrist_roll_joint")] * 0.9
    assert worst < 1.2, f"a joint at {worst:.2f} x its speed limit"


def _chain() -> Chain:
    return Chain.from_urdf(
        FETCH.urdf_path(), FETCH.root_link, FETCH.tcp_link, list(FETCH.arm_joints)
    )


def test_a_change_of_arm_configuration_keeps_the_hand_pointing_down() -> None:
    """Two top-down hand poses solved in different arm configurations (IK from far-apart
    seeds): a plain joint-space blend between them tips the hand far off pointing down; the
    reconfiguration's waypoints (and the straight joint segments between them) keep it within
    3 deg, its height changing evenly, and end exactly at the goal configuration."""
    from services.arm.ik import reconfiguration, solve_ik

    chain = _chain()
    q0 = {j.name: 0.0 for j in chain.movable} | {FETCH.torso_joint: 0.3} | FETCH.ready_pose

    def tilt_deg(q) -> float:
        return float(np.degrees(np.arccos(np.clip(-chain.fk(q)[0][2, 0], -1, 1))))

    def blend(a, b, f):
        return {**a, **{n: a[n] + f * (b[n] - a[n]) for n in chain.active}}

    rng = np.random.default_rng(1)
    tested = 0
    for trial in range(120):
        a_xyz = [rng.uniform(0.4, 0.8), rng.uniform(-0.4, 0.4), rng.uniform(0.7, 1.1)]
        b_xyz = [rng.uniform(0.4, 0.8), rng.uniform(-0.4, 0.4), rng.uniform(0.7, 1.1)]
        a_yaw, b_yaw = rng.uniform(-3, 3), rng.uniform(-3, 3)
        seed = {**q0, **{n: rng.uniform(-2, 2) for n in chain.active}}
        ra = solve_ik(chain, _pose_at(a_xyz, a_yaw), q0, rest=FETCH.ready_pose)
        rb = solve_ik(chain, _pose_at(b_xyz, b_yaw), seed, rest=FETCH.ready_pose)
        if not (ra.ok and rb.ok):
            continue
        qa, qb = {**q0, **ra.q}, {**q0, **rb.q}
        plain = max(tilt_deg(blend(qa, qb, f)) for f in np.linspace(0, 1, 41))
        if plain < 30:
            continue
        waypoints = reconfiguration(chain, qa, qb)
        if waypoints is None:  # joint limits in the way: the caller moves as before
            continue
        tested += 1
        path = [qa] + [{**qa, **w} for w in waypoints]
        assert all(abs(path[-1][n] - qb[n]) < 1e-9 for n in chain.active)
        worst = max(
            tilt_deg(blend(p, q, f))
            for p, q in zip(path[:-1], path[1:], strict=True)
            for f in np.linspace(0, 1, 5)
        )
        assert worst < 3.0, (trial, plain, worst)
        z = [chain.fk(p)[0][2, 3] for p in path]
        lo, hi = min(z[0], z[-1]), max(z[0], z[-1])
        assert lo - 0.015 < min(z) and max(z) < hi + 0.015
        if tested == 4:
            break
    assert tested == 4


def _pose_at(xyz, yaw: float) -> np.ndarray:
    from services.skills.motions import top_down_pose

    return top_down_pose(xyz, yaw)


def test_only_the_folded_arm_counts_as_tucked() -> None:
    """The untuck template runs only from the folded stow posture, not from a hand held high
    beside the base with a wide shoulder pan (it swung a held object 65 deg there)."""
    assert FETCH.is_tucked(FETCH.stow_pose)
    carry = {**FETCH.ready_pose, "shoulder_pan_joint": 1.2, "shoulder_lift_joint": -0.3}
    assert not FETCH.is_tucked(carry)
    assert not FETCH.is_tucked({**FETCH.stow_pose, "elbow_flex_joint": 1.0})


def test_a_continuous_joint_is_solved_the_nearest_turn_from_where_it_is() -> None:
    """IK from an arm whose roll joints have turned past +-pi: a solution found from another
    seed puts each continuous joint within half a turn of where it is (a whole turn more, the
    same hand pose, was commanded as a 6-9 rad swing of the arm)."""
    from services.arm.ik import solve_ik

    chain = _chain()
    names = chain.active
    lo, hi = chain.limits(names)
    endless = [
        n for n, a, b in zip(names, lo, hi, strict=True) if not (np.isfinite(a) or np.isfinite(b))
    ]
    assert len(endless) == 3  # upper arm, forearm and wrist roll
    rng = np.random.default_rng(3)
    base = {j.name: 0.0 for j in chain.movable} | {FETCH.torso_joint: 0.3}
    other_seed = 0
    for _ in range(30):
        q_now = base | FETCH.ready_pose | {n: rng.uniform(-3 * np.pi, 3 * np.pi) for n in endless}
        goal = base | {
            n: rng.uniform(max(a, -2), min(b, 2)) for n, a, b in zip(names, lo, hi, strict=True)
        }
        target, _ = chain.fk(goal)
        res = solve_ik(chain, target, q_now, rest=FETCH.ready_pose)
        if not res.ok:
            continue
        reached = chain.fk({**q_now, **res.q})[0]  # (the same pose, within IK's tolerances)
        assert np.allclose(reached[:3, 3], target[:3, 3], atol=3e-3)
        assert np.allclose(reached[:3, :3], target[:3, :3], atol=0.02)
        for n in endless:
            assert abs(res.q[n] - q_now[n]) <= np.pi + 1e-9, (n, res.q[n], q_now[n])
        other_seed += any(abs(res.q[n] - goal[n]) > 1.0 for n in endless)
    assert other_seed >= 5  # (most solutions came from a seed other than where the arm is)


def test_the_straight_way_down_to_a_can_on_the_floor_from_a_wound_up_arm_has_no_jump() -> None:
    """A case from a demo run: the arm as it was after an adjusted cracker box (its roll
    joints wound past a turn), the pre-grasp 22 cm above a soup can 0.62 m ahead of the base,
    then straight down to the grasp. Near the stretched arm's limit the pull toward the rest
    posture held IK 2.0 mm from the goal (the tolerance is 2 mm), the solution taken from
    another seed lay 1.31 rad away, and the joint-space move made instead stopped 54 mm above
    the can (three runs of seed 0 in four: a demo and two replays)."""
    from services.arm.ik import DlsSolver, solve_path

    chain = _chain()
    q = {j.name: 0.0 for j in chain.movable} | {
        "root_x_axis_joint": 0.42,
        "root_y_axis_joint": 0.315,
        "torso_lift_joint": 0.0,
        "shoulder_pan_joint": 1.409,
        "shoulder_lift_joint": -1.141,
        "upperarm_roll_joint": -0.638,
        "elbow_flex_joint": 1.656,
        "forearm_roll_joint": -6.008,
        "wrist_flex_joint": 1.147,
        "wrist_roll_joint": 8.548,
    }
    yaw = -0.1289
    grasp, hover = np.array([1.0409, 0.316, 0.0754]), np.array([1.0409, 0.316, 0.2954])

    def pose(xyz) -> np.ndarray:  # pointing down, the closing axis at ``yaw``
        c, s = np.cos(yaw), np.sin(yaw)
        t = np.eye(4)
        t[:3, :3] = [[0.0, c, s], [0.0, s, -c], [-1.0, 0.0, 0.0]]
        t[:3, 3] = xyz
        return t

    at_hover = solve_path(DlsSolver(chain=chain, rest=FETCH.ready_pose), pose(hover)[None], q)
    assert isinstance(at_hover, list), at_hover
    down = np.stack([pose(hover + f * (grasp - hover)) for f in np.linspace(0, 1, 9)[1:]])
    path = solve_path(DlsSolver(chain=chain, rest=FETCH.ready_pose), down, {**q, **at_hover[0]})
    assert isinstance(path, list), path.reason


def test_a_pose_relative_to_the_base_is_reached_while_the_base_drives(arm) -> None:
    """The hand to a pose given in the base's frame while the base drives 40 cm back: the
    reply checks it in the base's frame at the end (ok), and the sim's hand stands there
    relative to the base (as the flow turns a held object during the drive to the tray);
    the same world pose, not relative, is reported missed by as much as the base drove."""
    import threading

    from services.bus.codec import encode
    from services.bus.messages import BaseGoal

    host, session = arm
    robot = host.world.robot
    tcp, base = robot.links[FETCH.tcp_link], robot.links["base_link"]
    start = call(
        session,
        keys.arm_skill("move_pose"),
        PoseGoal(tcp_to_world=_pose([0.5, 0.3, 0.7]), duration_s=2.0, torso_m=0.2),
        ArmReply,
        timeout_s=120,
    )
    assert start.ok, start.reason
    goal = _pose([0.45, 0.35, 0.75]).numpy()  # (the base stands at the origin: base frame)

    def drive_while(move: PoseGoal, x_m: float) -> ArmReply:
        out: dict[str, ArmReply] = {}
        worker = threading.Thread(
            target=lambda: out.setdefault(
                "r", call(session, keys.arm_skill("move_pose"), move, ArmReply, timeout_s=120)
            )
        )
        worker.start()
        session.put(keys.base_goal(), encode(BaseGoal(x_m=x_m, y_m=0.0, yaw_rad=0.0)))
        worker.join(120)
        deadline = time.monotonic() + 30
        while abs(base.entity_pose.p[0] - x_m) > 0.01 and time.monotonic() < deadline:
            time.sleep(0.05)
        return out["r"]

    moved = drive_while(
        PoseGoal(tcp_to_world=NDArray.of(goal), duration_s=3.0, torso_m=0.2, relative_to_base=True),
        -0.4,
    )
    assert moved.ok, moved.reason
    in_base = np.linalg.inv(base.entity_pose.to_transformation_matrix()) @ (
        tcp.entity_pose.to_transformation_matrix()
    )
    assert np.linalg.norm(in_base[:3, 3] - goal[:3, 3]) < 0.01, in_base[:3, 3]
    back = np.eye(4)
    back[0, 3] = -0.4  # the base now stands 40 cm back: the same pose in the world
    world = drive_while(
        PoseGoal(tcp_to_world=NDArray.of(back @ goal), duration_s=3.0, torso_m=0.2), 0.0
    )
    assert not world.ok and world.position_error_m > 0.3, world


def test_the_robot_client_grips_and_releases_with_the_descriptions_gripper(bus_session) -> None:
    """RobotClient.gripper(opening_m) keeps its signature: 0 is a grip (close on what is
    between), more a release to that gap; holding() reads the effector state."""
    from services.arm.messages import EffectorState
    from services.bus.service import Service
    from services.skills.client import RobotClient

    got: list[EffectorCommand] = []

    class FakeArm(Service):
        def on_start(self) -> None:
            self.serve(keys.arm_skill("effector"), EffectorCommand, self.effector)
            self.serve(keys.arm_skill("effector_state"), Ack, self.state)

        def _reply(self, holding: bool) -> ArmReply:
            kind = EffectorKind.PARALLEL_GRIPPER
            state = EffectorState(name="gripper", kind=kind, holding=holding, opening_m=0.07)
            return ArmReply(ok=True, effector=state)

        def effector(self, cmd: EffectorCommand) -> ArmReply:
            got.append(cmd)
            return self._reply(holding=cmd.action is EffectorAction.GRIP)

        def state(self, _req: Ack) -> ArmReply:
            return self._reply(holding=bool(got) and got[-1].action is EffectorAction.GRIP)

    arm = FakeArm("arm", session=bus_session).start()
    client = RobotClient(bus_session)
    try:
        assert not client.gripper(0.12).effector.holding
        assert not client.holding()
        closed = client.gripper(0.0, duration_s=0.3)
        assert closed.effector.holding and closed.effector.opening_m == 0.07
        assert client.holding()
        assert [(c.effector, c.action, c.opening_m, c.duration_s) for c in got] == [
            ("gripper", EffectorAction.RELEASE, 0.12, 0.8),
            ("gripper", EffectorAction.GRIP, 0.0, 0.3),
        ]
        with pytest.raises(ValueError, match="opening_m"):
            client.gripper(-0.01)
    finally:
        client.close()
        arm.stop()


def test_every_bad_input_of_the_catalogue_is_rejected_and_nothing_moves(arm) -> None:
    """The catalogue `stowbot bench inputs` sends (non-finite, out of range, not rigid,
    malformed, garbage; puts to the sim host and queries to the arm): each one rejected at
    decode, refused by the sim host or answered bad_request; the robot does not move."""
    from bench.inputs import catalogue, run
    from services.bus.messages import JointState
    from services.robots.fetch import FETCH

    _, session = arm
    states = []
    sub = session.declare_subscriber(
        keys.joint_state(), lambda s: states.append(decode(s.payload.to_bytes(), JointState))
    )
    try:
        deadline = time.monotonic() + 30
        while not states and time.monotonic() < deadline:
            time.sleep(0.05)
        first = states[-1]
        items = catalogue(FETCH.arm_joints[1], FETCH.base_joints[0])
        outcomes = run(session, items, lambda: None)
        time.sleep(0.5)
        last = states[-1]
    finally:
        sub.undeclare()
    accepted = [(o.item.kind, o.item.label) for o in outcomes if o.how.startswith("ACCEPTED")]
    assert accepted == []
    kinds = {o.item.kind for o in outcomes}
    assert {"joint target: non-finite", "base goal: out of range", "garbage"} <= kinds
    assert {o.how.split(":")[0] for o in outcomes} == {"decode", "refused", "bad_request"}
    assert np.abs(np.subtract(last.positions, first.positions)).max() < 1e-3
