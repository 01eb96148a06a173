"""URScript programs on the sim's arm: the :class:`~services.arm.urscript.Controller` the arm
service runs a program against (``arm/script``).

Frames as on a UR controller: a program's poses are the robot's TCP in the arm's base frame
(``AnalyticIK.mount_link``, a UR's ``base``), which rides on the mobile base. The TCP is the
description's ``tcp_link`` (the installation's, as it were) until ``set_tcp(p)`` sets it to
``p`` in the flange's frame (``AnalyticIK.flange_link``, a UR's ``tool0``), for the rest of
the program: moves and ``get_actual_tcp_pose`` are then of that point (a suction pad's face,
say), and ``movel`` keeps it on the straight line. Motions as on a UR: ``movej`` is one
joint-space move (to a pose: to the IK solution nearest the current joints), ``movel`` a
straight line of the TCP (IK per 1 cm step, one trajectory); their time from ``t`` when
given, else from the speed and the acceleration as a trapezoid (the longest joint's, or the
line's length and turn), never faster than the joints' speed limits. ``sleep`` waits sim
time. ``set_tool_digital_out`` switches the tool output (a suction cup's vacuum); ``rq_*``
drive the gripper.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Literal

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from services.arm.messages import EffectorAction, EffectorCommand, PathGoal
from services.arm.urscript import ControllerError, Pose
from services.bus.codec import NDArray
from services.bus.rpc import RpcError
from services.robots.description import ParallelGripper, SuctionCup

if TYPE_CHECKING:
    from services.arm.service import ArmService

LINE_STEP_M = 0.01
LINE_STEP_RAD = 0.05
MAX_TCP_OFFSET_M = 1.0  # a set_tcp farther from the flange is refused (no tool is that long)


def trapezoid_s(distance: float, v: float, a: float) -> float:
    """The time of a rest-to-rest move over ``distance`` at speed ``v`` and acceleration
    ``a`` (a triangle when it never reaches ``v``)."""
    distance = abs(distance)
    if distance <= v * v / a:
        return 2.0 * math.sqrt(distance / a)
    return distance / v + v / a


class SimArmController:
    """The arm service's robot as a URScript controller (runs on the service's worker)."""

    def __init__(self, arm: ArmService) -> None:
        self.arm = arm
        ik = arm.model.analytic_ik
        if ik is None:
            raise RpcError("unsupported", f"{arm.model.name} takes no URScript (not a UR arm)")
        self.mount = arm.solver.mount  # root -> the UR's base frame (the base joints move it)
        self._flange_to_tcp = arm.solver.flange_to_tcp  # the description's tcp_link
        self._tcp = np.eye(4)  # the program's TCP in tcp_link's frame (set_tcp changes it)

    # --- frames ------------------------------------------------------------------------
    def _mount(self, q: dict[str, float]) -> np.ndarray:
        m, _ = self.mount.fk(q)
        return m

    def _world(self, pose: Pose, q: dict[str, float]) -> np.ndarray:
        return self._mount(q) @ pose.to_matrix()

    def _tcp_link(self, tcp: np.ndarray) -> np.ndarray:
        """The pose of the description's tcp_link that puts the program's TCP at ``tcp``."""
        return tcp @ np.linalg.inv(self._tcp)

    def tcp_pose(self) -> Pose:
        q = self.arm.joints()
        tcp, _ = self.arm.chain.fk(q)
        return Pose.from_matrix(np.linalg.inv(self._mount(q)) @ tcp @ self._tcp)

    def set_tcp(self, offset: Pose) -> None:
        far = math.dist((offset.x, offset.y, offset.z), (0.0, 0.0, 0.0))
        if far > MAX_TCP_OFFSET_M:
            raise ControllerError(
                f"set_tcp: {far:.2f} m from the flange is beyond {MAX_TCP_OFFSET_M} m"
            )
        self._tcp = np.linalg.inv(self._flange_to_tcp) @ offset.to_matrix()

    def tcp_offset(self) -> Pose:
        return Pose.from_matrix(self._flange_to_tcp @ self._tcp)

    def joint_positions(self) -> list[float]:
        q = self.arm.joints()
        return [q[n] for n in self.arm.model.arm_joints]

    # --- motions -----------------------------------------------------------------------
    def movej(self, q: list[float] | Pose, a: float, v: float, t: float) -> None:
        now = self.arm.joints()
        if isinstance(q, Pose):
            solved = self.arm.solver.solve(self._tcp_link(self._world(q, now)), now)
            if not solved.ok:
                raise ControllerError(f"movej: no IK solution for {q.to_script()}: {solved.reason}")
            target = {n: solved.q[n] for n in self.arm.model.arm_joints}
        else:
            target = dict(zip(self.arm.model.arm_joints, q, strict=True))
        lo, hi = self.arm.chain.limits(list(target))
        for (name, value), low, high in zip(target.items(), lo, hi, strict=True):
            if not low - 1e-9 <= value <= high + 1e-9:
                raise ControllerError(
                    f"movej: {name} {value:.3f} rad is outside [{low:.3f}, {high:.3f}]"
                )
        longest = max(abs(target[n] - now[n]) for n in target)
        duration = t if t > 0 else trapezoid_s(longest, v, a)
        self.arm._move_joints(target, max(duration, 0.05))

    def movel(self, pose: Pose, a: float, v: float, t: float) -> None:
        q = self.arm.joints()
        start, _ = self.arm.chain.fk(q)
        start = start @ self._tcp
        goal = self._world(pose, q)
        length = float(np.linalg.norm(goal[:3, 3] - start[:3, 3]))
        turn = float(
            np.linalg.norm(Rotation.from_matrix(start[:3, :3].T @ goal[:3, :3]).as_rotvec())
        )
        steps = max(1, math.ceil(max(length / LINE_STEP_M, turn / LINE_STEP_RAD)))
        s = np.linspace(0.0, 1.0, steps + 1)[1:]
        rotations = Slerp([0.0, 1.0], Rotation.from_matrix([start[:3, :3], goal[:3, :3]]))(s)
        poses = np.repeat(np.eye(4)[None], len(s), axis=0)
        poses[:, :3, :3] = rotations.as_matrix()
        poses[:, :3, 3] = start[:3, 3] + s[:, None] * (goal[:3, 3] - start[:3, 3])
        # A turn in place at the tool's speed over the pad radius-ish lever of 0.1 m.
        duration = t if t > 0 else trapezoid_s(max(length, 0.1 * turn), v, a)
        reply = self.arm.move_path(
            PathGoal(
                tcp_to_world=NDArray.of(self._tcp_link(poses)),
                duration_s=min(max(duration, 0.05), 60.0),
            )
        )
        if not reply.ok:
            raise ControllerError(f"movel to {pose.to_script()}: {reply.reason}")

    def sleep(self, s: float) -> None:
        """Wait ``s`` of sim time (the joint state's clock)."""
        t0 = self.arm.sim_time_s()
        deadline = time.monotonic() + 10.0 + 10.0 * s
        while self.arm.sim_time_s() < t0 + s:
            if time.monotonic() > deadline:
                raise ControllerError("sleep: the sim's clock does not advance")
            time.sleep(0.005)

    # --- tools -------------------------------------------------------------------------
    def set_tool_digital_out(self, n: int, on: bool) -> None:
        cups = [e for e in self.arm.model.effectors if isinstance(e, SuctionCup)]
        cup = next((c for c in cups if c.tool_output == n), None)
        if cup is None:
            raise ControllerError(f"tool output {n} is not connected on {self.arm.model.name}")
        self._effector(cup.name, EffectorAction.GRIP if on else EffectorAction.RELEASE)

    def set_digital_out(self, n: int, on: bool) -> None:
        raise ControllerError(f"standard digital output {n}: none is connected on this robot")

    def gripper(self, command: float | Literal["open", "close"]) -> None:
        grippers = [e for e in self.arm.model.effectors if isinstance(e, ParallelGripper)]
        if not grippers:
            raise ControllerError(f"{self.arm.model.name} has no gripper")
        name = grippers[0].name
        if command == "open":
            self._effector(name, EffectorAction.RELEASE)
        elif command == "close":
            self._effector(name, EffectorAction.GRIP)
        else:
            if command > grippers[0].max_opening_m:
                raise ControllerError(
                    f"rq_move: {command * 1000:.0f} mm is wider than the gripper's "
                    f"{grippers[0].max_opening_m * 1000:.0f} mm"
                )
            action = EffectorAction.RELEASE if command > 0 else EffectorAction.GRIP
            self._effector(name, action, opening_m=command or None)

    def _effector(self, name: str, action: EffectorAction, opening_m: float | None = None) -> None:
        try:
            reply = self.arm.command_effector(
                EffectorCommand(effector=name, action=action, opening_m=opening_m)
            )
        except RpcError as exc:
            raise ControllerError(f"{name}: {exc.message}") from None
        if not reply.ok:
            raise ControllerError(f"{name}: {reply.reason}")
