"""The arm-control service: TCP pose goals -> IK -> joint targets for the sim host's drives.

It sees the robot only through the bus: joint states in, joint targets out. Kinematics come
from the robot's URDF (services/arm/kinematics.py); the base pose is read from the planar
base joints in the joint state. Skills are queryables answered one at a time on the
service's own worker thread (a move waits for the joints to settle, so it must not block
Zenoh's callback threads):

- ``arm/move_pose``: PoseGoal -> ArmReply
- ``arm/gripper``: GripperCommand -> ArmReply (``holding`` = fingers stopped on an object)
- ``arm/stop``: Ack -> ArmReply (hold where the joints are now)
"""

from __future__ import annotations

import threading
import time

import numpy as np

from services.arm.kinematics import Chain, IKConfig, solve_ik
from services.arm.messages import ArmReply, GripperCommand, PoseGoal
from services.arm.robot_model import FETCH, RobotModel
from services.bus import keys
from services.bus.messages import Ack, JointState, JointTargets, next_command_id
from services.bus.rpc import QueuedServer, RpcError
from services.bus.service import Service


class ArmService(Service):
    def __init__(self, model: RobotModel = FETCH, *, settle_tol: float = 0.005, **kwargs) -> None:
        super().__init__("arm", **kwargs)
        self.model = model
        self.chain = Chain.from_urdf(
            model.urdf_path(), model.root_link, model.tcp_link, list(model.arm_joints)
        )
        self.settle_tol = settle_tol  # rad for revolute joints, m for the torso
        self._state: JointState | None = None
        self._state_event = threading.Condition()
        self._servers: list[QueuedServer] = []
        self._worker: threading.Thread | None = None
        self._quit = threading.Event()
        self._moves = 0
        self._failures = 0

    # --- lifecycle -----------------------------------------------------------------------
    def on_start(self) -> None:
        self.subscribe(keys.joint_state(self.robot), JointState, self._on_state)
        self._servers = [
            self.serve_queued(keys.arm_skill("move_pose", self.robot), PoseGoal, self.move_pose),
            self.serve_queued(keys.arm_skill("gripper", self.robot), GripperCommand, self.gripper),
            self.serve_queued(keys.arm_skill("stop", self.robot), Ack, self.stop_arm),
        ]
        self._worker = threading.Thread(target=self._work, name="arm-worker", daemon=True)
        self._worker.start()

    def on_stop(self) -> None:
        self._quit.set()
        if self._worker is not None:
            self._worker.join(timeout=5.0)

    def health_info(self) -> dict[str, str | int | float | bool]:
        return {
            "moves": self._moves,
            "failures": self._failures,
            "have_state": self._state is not None,
        }

    def _work(self) -> None:
        while not self._quit.is_set():
            if not sum(s.poll(1) for s in self._servers):
                time.sleep(0.005)

    def _on_state(self, msg: JointState) -> None:
        with self._state_event:
            self._state = msg
            self._state_event.notify_all()

    # --- state ---------------------------------------------------------------------------
    def joints(self, timeout_s: float = 2.0) -> dict[str, float]:
        with self._state_event:
            if self._state is None and not self._state_event.wait_for(
                lambda: self._state is not None, timeout_s
            ):
                raise RpcError(
                    "unavailable",
                    f"no joint state on {keys.joint_state(self.robot)} within {timeout_s} s",
                )
            return dict(zip(self._state.names, self._state.positions, strict=True))

    def _send(self, targets: dict[str, float], duration_s: float) -> int:
        command_id = next_command_id()
        self.publish(
            keys.joint_targets(self.robot),
            JointTargets(
                names=list(targets),
                positions=[float(v) for v in targets.values()],
                duration_s=duration_s,
                command_id=command_id,
            ),
        )
        return command_id

    def _wait_settled(
        self, targets: dict[str, float], command_id: int, timeout_s: float, tol: float
    ) -> dict[str, float]:
        """Once the sim host reports the trajectory ``command_id`` done, wait until the named
        joints are within ``tol`` of their targets or stop moving (blocked by contact, at a
        limit)."""
        deadline = time.monotonic() + timeout_s
        with self._state_event:
            if not self._state_event.wait_for(
                lambda: self._state is not None and command_id in self._state.done_ids,
                timeout_s,
            ):
                raise RpcError(
                    "timeout", f"the sim host did not finish joint command within {timeout_s} s"
                )
        last, still_since = None, None
        while True:
            with self._state_event:
                state = self._state
            assert state is not None
            q = dict(zip(state.names, state.positions, strict=True))
            if max(abs(q[n] - v) for n, v in targets.items()) <= tol:
                return q
            vec, now = np.array([q[n] for n in targets]), state.header.stamp_s
            if last is not None and np.max(np.abs(vec - last)) < 1e-4:
                still_since = now if still_since is None else still_since
                if now - still_since > 0.3:  # blocked (contact) or at a limit, in sim time
                    return q
            else:
                still_since = None
            last = vec
            if time.monotonic() > deadline:
                return q
            with self._state_event:
                self._state_event.wait(0.1)

    def _move_joints(self, targets: dict[str, float], duration_s: float) -> dict[str, float]:
        command_id = self._send(targets, duration_s)
        return self._wait_settled(
            targets, command_id, timeout_s=30.0 + 10 * duration_s, tol=self.settle_tol
        )

    # --- skills ----------------------------------------------------------------------------
    def move_pose(self, goal: PoseGoal) -> ArmReply:
        q = self.joints()
        if goal.torso_m is not None:
            q[self.model.torso_joint] = goal.torso_m
        target = goal.tcp_to_world.numpy()
        res = solve_ik(self.chain, target, q, rest=self.model.ready_pose, config=IKConfig())
        self._moves += 1
        if not res.ok:
            self._failures += 1
            return ArmReply(
                ok=False,
                reason=f"no IK solution: {res.position_error_m * 1000:.0f} mm, "
                f"{np.rad2deg(res.rotation_error_rad):.1f} deg from the goal",
                position_error_m=res.position_error_m,
            )
        targets = dict(res.q)
        if self.model.is_tucked(self.joints()):
            for waypoint in self.model.untuck_path:
                self._move_joints(waypoint, 2.0)
        torso = self.model.torso_joint
        if goal.torso_m is not None and abs(self.joints()[torso] - goal.torso_m) > 0.005:
            # Torso first, arm second: moving both at once sweeps the arm through the base.
            self._move_joints({torso: goal.torso_m}, 1.5)
        q = self._move_joints(targets, goal.duration_s)
        tip, _ = self.chain.fk(q)
        err = float(np.linalg.norm(tip[:3, 3] - target[:3, 3]))
        ok = err < 0.01
        if not ok:
            self._failures += 1
        return ArmReply(
            ok=ok,
            reason="" if ok else f"stopped {err * 1000:.0f} mm from the goal (contact?)",
            position_error_m=err,
            opening_m=self.model.opening(q),
        )

    def gripper(self, cmd: GripperCommand) -> ArmReply:
        targets = self.model.finger_targets(cmd.opening_m)
        command_id = self._send(targets, cmd.duration_s)
        q = self._wait_settled(targets, command_id, timeout_s=30.0 + 10 * cmd.duration_s, tol=0.002)
        opening = self.model.opening(q)
        holding = cmd.opening_m < opening - 0.004 and opening > self.model.empty_closed_m + 0.004
        return ArmReply(ok=True, opening_m=opening, holding=holding)

    def stop_arm(self, _req: Ack) -> ArmReply:
        q = self.joints()
        self._send({n: q[n] for n in (*self.model.arm_joints, *self.model.finger_joints)}, 0.0)
        return ArmReply(ok=True, reason="holding position", opening_m=self.model.opening(q))
