"""The robot as the orchestrator sees it: calls to the other services over the bus.

Nothing here touches the simulator: base and head moves are BaseGoal / JointTargets messages
whose completion the sim host reports by command id (JointState.done_ids), arm skills and
perception are queryables. Each call has a timeout and raises :class:`StepFailed` with the
reason when a service answers an error or nothing answers.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import numpy as np
import zenoh

from services.arm.kinematics import Chain
from services.arm.messages import (
    ArmReply,
    EffectorAction,
    EffectorCommand,
    PathGoal,
    PoseGoal,
)
from services.bus import keys
from services.bus.codec import NDArray, decode, encode
from services.bus.messages import (
    Ack,
    BaseGoal,
    CaptureRequest,
    JointState,
    JointTargets,
    RGBDFrame,
    next_command_id,
)
from services.bus.rpc import RpcError, call
from services.perception.messages import (
    ContainerReply,
    ContainerRequest,
    MarkersReply,
    MarkersRequest,
    ObjectsReply,
    ObjectsRequest,
    TrayReply,
    TrayRequest,
)
from services.robots.description import RobotDescription
from services.robots.fetch import FETCH
from services.task.errors import StepFailed, StepTimeout


class RobotClient:
    def __init__(
        self,
        session: zenoh.Session,
        *,
        robot: str = keys.DEFAULT_ROBOT,
        model: RobotDescription = FETCH,
    ) -> None:
        self.session = session
        self.robot = robot
        self.model = model
        self.head = (  # (None: a robot without a head, the UR5e)
            Chain.from_urdf(model.urdf_path(), model.root_link, model.head_camera_link, [])
            if model.head_camera_link is not None
            else None
        )
        self._state: JointState | None = None
        self._cv = threading.Condition()
        # Set by the orchestrator service: a reason to stop (a lost service), checked by
        # every wait and call.
        self.abort_check: Callable[[], str | None] = lambda: None
        # Set by the flow per step: (monotonic deadline, what to say when it passes). Every
        # wait and call stops there, a bus call's timeout is cut to it.
        self.deadline: tuple[float, str] | None = None
        self._sub = session.declare_subscriber(keys.joint_state(robot), self._on_state)

    def close(self) -> None:
        self._sub.undeclare()

    def _on_state(self, sample: zenoh.Sample) -> None:
        try:
            msg = decode(sample.payload.to_bytes(), JointState)
        except Exception:  # noqa: BLE001 - a malformed state is dropped (the sim logs its own)
            return
        with self._cv:
            self._state = msg
            self._cv.notify_all()

    # --- state ---------------------------------------------------------------------------
    def state(self, timeout_s: float = 10.0) -> JointState:
        with self._cv:
            if not self._cv.wait_for(lambda: self._state is not None, timeout_s):
                raise StepFailed(f"no joint state on {keys.joint_state(self.robot)}")
            assert self._state is not None
            return self._state

    def fresh_state(self, timeout_s: float = 10.0) -> JointState:
        """The next joint state published, not the last one seen (after a sim reset that
        one still carries the old clock: a run's first object was timed at -341 s)."""
        with self._cv:
            self._state = None
        return self.state(timeout_s)

    def joints(self) -> dict[str, float]:
        s = self.state()
        return dict(zip(s.names, s.positions, strict=True))

    def sim_time_s(self) -> float:
        return self.state().header.stamp_s

    def base_pose(self) -> tuple[float, float, float]:
        q = self.joints()
        x, y, yaw = self.model.base_joints
        return q[x], q[y], q[yaw]

    def _check_abort(self) -> None:
        reason = self.abort_check()
        if reason:
            raise StepFailed(reason)
        if self.deadline is not None and time.monotonic() > self.deadline[0]:
            raise StepTimeout(self.deadline[1])

    def _until_deadline(self, timeout_s: float) -> float:
        if self.deadline is None:
            return timeout_s
        return max(0.05, min(timeout_s, self.deadline[0] - time.monotonic()))

    def _wait_done(self, command_id: int, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s

        def over() -> bool:
            s = self._state
            return s is not None and (command_id in s.done_ids or command_id in s.refused)

        while True:
            self._check_abort()
            with self._cv:
                if self._cv.wait_for(over, 0.2):
                    assert self._state is not None
                    if command_id in self._state.refused:
                        raise StepFailed(f"{what} refused: {self._state.refused[command_id]}")
                    return
            if time.monotonic() > deadline:
                raise StepFailed(f"{what} did not finish within {timeout_s:g} s")

    # --- base and head -------------------------------------------------------------------
    def drive(
        self, x_m: float, y_m: float, yaw_rad: float, *, speed_m_s: float = 0.5, timeout_s=120.0
    ) -> None:
        """Drive the base to a planar pose and wait until it is there."""
        cid = next_command_id()
        x_m, y_m, yaw_rad = float(x_m), float(y_m), float(yaw_rad)
        goal = BaseGoal(x_m=x_m, y_m=y_m, yaw_rad=yaw_rad, max_speed_m_s=speed_m_s, command_id=cid)
        self.put(keys.base_goal(self.robot), goal)
        self._wait_done(cid, timeout_s, f"base move to ({x_m:.2f}, {y_m:.2f})")
        time.sleep(0.05)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:  # the drives converge just after the goal
            x, y, yaw = self.base_pose()
            if math.hypot(x - x_m, y - y_m) < 0.01:
                return
            time.sleep(0.05)
        raise StepFailed(f"base stopped at ({x:.2f}, {y:.2f}), goal ({x_m:.2f}, {y_m:.2f})")

    def set_joints(
        self, targets: dict[str, float], duration_s: float, timeout_s=60.0, wait: bool = True
    ) -> None:
        cid = next_command_id()
        msg = JointTargets(
            names=list(targets),
            positions=[float(v) for v in targets.values()],
            duration_s=duration_s,
            command_id=cid,
        )
        self.put(keys.joint_targets(self.robot), msg)
        if wait:
            self._wait_done(cid, timeout_s, f"joint move of {', '.join(targets)}")

    def head_angles_for(self, target_m: np.ndarray, q: dict[str, float]) -> dict[str, float]:
        """Pan and tilt that put ``target_m`` on the head camera's optical axis (URDF FK)."""
        if self.head is None or len(self.model.head_joints) != 2:
            raise StepFailed(f"{self.model.name} has no pan/tilt head")
        q = dict(q)
        pan, tilt = self.model.head_joints
        for _ in range(6):  # the camera sits off the pan/tilt axes: fixed-point steps
            pose, _ = self.head.fk(q)
            forward, to = pose[:3, 0], np.asarray(target_m, float) - pose[:3, 3]
            to /= np.linalg.norm(to)
            azimuth = math.atan2(to[1], to[0]) - math.atan2(forward[1], forward[0])
            q[pan] += (azimuth + math.pi) % (2 * math.pi) - math.pi
            q[tilt] += math.asin(np.clip(forward[2], -1, 1)) - math.asin(np.clip(to[2], -1, 1))
        return {pan: q[pan], tilt: q[tilt]}

    def look_at(self, target_m, duration_s: float = 0.6, wait: bool = True) -> None:
        """Point the head camera at ``target_m``; no move where it points there already
        (within 0.01 rad). ``wait=False``: start the move and return (the sim host runs it on
        the head's joints beside an arm motion)."""
        q = self.joints()
        angles = self.head_angles_for(np.asarray(target_m, float), q)
        if max(abs(v - q[n]) for n, v in angles.items()) < 0.01:
            return
        self.set_joints(angles, duration_s, wait=wait)
        if wait:
            time.sleep(0.05)

    # --- arm -----------------------------------------------------------------------------
    def move_tcp(
        self,
        tcp_to_world: np.ndarray,
        *,
        duration_s: float = 2.0,
        torso_m: float | None = None,
        relative_to_base: bool = False,
        frame: str | None = None,
    ) -> ArmReply:
        """The TCP (``frame``: that end effector's frame, e.g. the suction pad's) to a pose
        (world; ``relative_to_base``: in the base's frame, the base free to drive meanwhile),
        as one joint-space move (the arm service's ``move_pose``)."""
        goal = PoseGoal(
            tcp_to_world=NDArray.of(np.asarray(tcp_to_world, np.float64)),
            duration_s=duration_s,
            torso_m=torso_m,
            relative_to_base=relative_to_base,
            frame=frame,
        )
        return self.call("arm", keys.arm_skill("move_pose", self.robot), goal, ArmReply, 240.0)

    def move_path(
        self,
        poses: list[np.ndarray],
        *,
        duration_s: float = 2.0,
        torso_m: float | None = None,
        branch_from_end: bool = False,
        frame: str | None = None,
    ) -> ArmReply:
        """Through the TCP poses (``frame``: of that end effector's frame) in order, one
        motion (the arm service's ``move_path``)."""
        goal = PathGoal(
            tcp_to_world=NDArray.of(np.asarray(poses, np.float64).reshape(-1, 4, 4)),
            duration_s=duration_s,
            torso_m=torso_m,
            branch_from_end=branch_from_end,
            frame=frame,
        )
        return self.call("arm", keys.arm_skill("move_path", self.robot), goal, ArmReply, 240.0)

    def effector(self, cmd: EffectorCommand) -> ArmReply:
        """Grip or release with an end effector (the arm service's ``effector``); the reply's
        ``effector`` is its state after."""
        return self.call("arm", keys.arm_skill("effector", self.robot), cmd, ArmReply, 120.0)

    def gripper(self, opening_m: float, duration_s: float = 0.8) -> ArmReply:
        """The parallel gripper's fingers to a gap: 0 closes them on whatever is between
        (a grip), more opens them to that gap (a release)."""
        action = EffectorAction.GRIP if opening_m <= 0.0 else EffectorAction.RELEASE
        cmd = EffectorCommand(
            effector=self.model.gripper.name,
            action=action,
            opening_m=opening_m,
            duration_s=duration_s,
        )
        return self.effector(cmd)

    def effector_state(self) -> ArmReply:
        """The effector in use as it is now, no command (the reply's ``effector``)."""
        key = keys.arm_skill("effector_state", self.robot)
        return self.call("arm", key, Ack(), ArmReply, 30.0)

    def holding(self) -> bool:
        """Whether the effector holds something as it is now (no gripper command: a closing
        one to find out took 0.6 s)."""
        state = self.effector_state().effector
        return state is not None and state.holding

    def stop_arm(self, force: bool = False) -> ArmReply | None:
        """Hold the arm where it is. ``force``: command the sim's drives directly (the arm
        service answers skills one at a time, so its stop would wait for the current move),
        and stop the base where it is too."""
        if not force:
            return self.call("arm", keys.arm_skill("stop", self.robot), Ack(), ArmReply, 10.0)
        q = self.joints()
        names = [*self.model.arm_joints, *self.model.effector_joints, self.model.torso_joint]
        hold = JointTargets(names=names, positions=[q[n] for n in names], duration_s=0.0)
        self.put(keys.joint_targets(self.robot), hold)
        x, y, yaw = (q[n] for n in self.model.base_joints)
        self.put(keys.base_goal(self.robot), BaseGoal(x_m=x, y_m=y, yaw_rad=yaw))
        return None

    def snapshot(self, camera: str = "head") -> np.ndarray:
        """An RGB picture from a camera, for the run record (not for decisions)."""
        frame = self.call(
            "camera", keys.camera_capture(camera, self.robot), CaptureRequest(), RGBDFrame, 60.0
        )
        return frame.rgb.numpy()

    # --- perception ----------------------------------------------------------------------
    def objects(
        self, mm_per_px: float = 1.0, roi: tuple[float, float, float] | None = None
    ) -> ObjectsReply:
        req = ObjectsRequest(mm_per_px=mm_per_px, roi=roi)
        return self.call(
            "perception", keys.perception("objects", self.robot), req, ObjectsReply, 120.0
        )

    def tray(self, tray: str, mm_per_px: float = 1.0) -> TrayReply:
        req = TrayRequest(tray=tray, mm_per_px=mm_per_px)
        return self.call("perception", keys.perception("tray", self.robot), req, TrayReply, 120.0)

    # --- plumbing ------------------------------------------------------------------------
    def markers(self, req: MarkersRequest, timeout_s: float = 180.0) -> MarkersReply:
        """Products by their markers over ``req.window_s`` of the camera's frames."""
        return self.call(
            "perception", keys.perception("markers", self.robot), req, MarkersReply, timeout_s
        )

    def container(self, req: ContainerRequest, timeout_s: float = 60.0) -> ContainerReply:
        """The items in a container from its camera, in the request's layout's columns."""
        return self.call(
            "perception", keys.perception("container", self.robot), req, ContainerReply, timeout_s
        )

    def put(self, key: str, msg) -> None:
        self.session.put(key, encode(msg))

    def call(self, service: str, key: str, req, reply_type, timeout_s: float):
        """A request to ``service`` on ``key`` under the step's deadline; an error reply or
        no answer is a :class:`StepFailed` that names the service."""
        self._check_abort()
        try:
            timeout_s = self._until_deadline(timeout_s)
            reply = call(self.session, key, req, reply_type, timeout_s=timeout_s)
        except RpcError as exc:
            self._check_abort()  # an abort explains a failed call better
            raise StepFailed(f"{service} service: {exc.code}: {exc.message}") from None
        self._check_abort()
        return reply
