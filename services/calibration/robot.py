"""The few robot moves a calibration needs, over the bus only: drive the base, move the TCP
(the arm service's ``move_pose``), open and close the gripper, and read the joints, with the
robot's own forward kinematics (the URDF chain) for where its TCP and its arm's base are."""

from __future__ import annotations

import math
import time

import numpy as np
import zenoh

from services.arm.kinematics import Chain
from services.arm.messages import ArmReply, EffectorAction, EffectorCommand, PathGoal, PoseGoal
from services.bus import keys
from services.bus.codec import NDArray, encode
from services.bus.latest import Latest
from services.bus.messages import BaseGoal, JointState, next_command_id
from services.bus.rpc import call
from services.robots.description import RobotDescription


class MoveFailed(RuntimeError):
    """A move the calibration needed did not happen (its reason)."""


class BusRobot:
    def __init__(self, session: zenoh.Session, model: RobotDescription) -> None:
        if model.analytic_ik is None or model.gripper is None:
            raise ValueError(f"robot {model.name!r}: calibration needs a UR arm with a gripper")
        self.session, self.model = session, model
        joints = [*model.base_joints, *model.arm_joints]
        urdf = model.urdf_path()
        self._tcp = Chain.from_urdf(urdf, model.root_link, model.tcp_link, joints)
        self._arm_base = Chain.from_urdf(
            urdf, model.root_link, model.analytic_ik.mount_link, list(model.base_joints)
        )
        self._states = Latest(session, keys.joint_state(), JointState)

    def close(self) -> None:
        self._states.close()

    def joints(self, timeout_s: float = 30.0) -> dict[str, float]:
        s = self._states.get(timeout_s)
        return dict(zip(s.names, s.positions, strict=True))

    def still_joints(self, tol_rad: float = 2e-4, timeout_s: float = 10.0) -> dict[str, float]:
        """The joints once the arm has settled (its drives converge after a move is done)."""
        q = self.joints()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            time.sleep(0.1)
            q, before = self.joints(), q
            if max(abs(q[n] - before[n]) for n in self.model.arm_joints) < tol_rad:
                break
        return q

    def tcp_to_world(self, q: dict[str, float]) -> np.ndarray:
        return self._tcp.fk(q)[0]

    def arm_base_to_world(self, q: dict[str, float]) -> np.ndarray:
        """The UR controller's base frame (the paper's UR coordinates) in the world."""
        return self._arm_base.fk(q)[0]

    def drive(self, x_m: float, y_m: float, yaw_rad: float, timeout_s: float = 120.0) -> None:
        cid = next_command_id()
        goal = BaseGoal(x_m=x_m, y_m=y_m, yaw_rad=yaw_rad, max_speed_m_s=0.5, command_id=cid)
        self.session.put(keys.base_goal(), encode(goal))
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            s = self._states.get(timeout_s)
            if cid in s.refused:
                raise MoveFailed(f"base move refused: {s.refused[cid]}")
            if cid in s.done_ids:
                break
            time.sleep(0.1)
        else:
            raise MoveFailed(f"base move to ({x_m:.2f}, {y_m:.2f}) not done in {timeout_s:g} s")
        for _ in range(100):  # the drives converge just after the goal
            q = self.joints()
            x, y, _ = (q[n] for n in self.model.base_joints)
            if math.hypot(x - x_m, y - y_m) < 0.01:
                return
            time.sleep(0.05)
        raise MoveFailed(f"base stopped at ({x:.3f}, {y:.3f}), goal ({x_m:.3f}, {y_m:.3f})")

    def move_tcp(self, tcp_to_world: np.ndarray, duration_s: float = 2.0) -> ArmReply:
        goal = PoseGoal(
            tcp_to_world=NDArray.of(np.asarray(tcp_to_world, float)), duration_s=duration_s
        )
        reply = call(self.session, keys.arm_skill("move_pose"), goal, ArmReply, timeout_s=240.0)
        if not reply.ok:
            raise MoveFailed(f"arm: {reply.reason}")
        return reply

    def move_line(self, start: np.ndarray, goal: np.ndarray, duration_s: float = 2.0) -> ArmReply:
        """The TCP along the straight line between two poses of the same rotation (the arm
        service's ``move_path`` through points 2 cm apart)."""
        steps = max(2, int(np.ceil(np.linalg.norm(goal[:3, 3] - start[:3, 3]) / 0.02)) + 1)
        poses = np.repeat(np.asarray(goal, float)[None], steps - 1, axis=0)
        for k, a in enumerate(np.linspace(0.0, 1.0, steps)[1:]):
            poses[k, :3, 3] = (1 - a) * start[:3, 3] + a * goal[:3, 3]
        path = PathGoal(tcp_to_world=NDArray.of(poses), duration_s=duration_s)
        reply = call(self.session, keys.arm_skill("move_path"), path, ArmReply, timeout_s=240.0)
        if not reply.ok:
            raise MoveFailed(f"arm: {reply.reason}")
        return reply

    def gripper(self, opening_m: float) -> ArmReply:
        """0 closes the fingers on what is between them; more opens them to that gap."""
        action = EffectorAction.GRIP if opening_m <= 0 else EffectorAction.RELEASE
        cmd = EffectorCommand(
            effector=self.model.gripper.name, action=action, opening_m=max(opening_m, 0.0)
        )
        reply = call(self.session, keys.arm_skill("effector"), cmd, ArmReply, timeout_s=120.0)
        if not reply.ok:
            raise MoveFailed(f"gripper: {reply.reason}")
        return reply
