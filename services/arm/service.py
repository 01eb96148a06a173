"""The arm-control service: TCP pose goals -> IK -> joint targets for the sim host's drives.

It sees the robot only through the bus: joint states in, joint targets out. Kinematics come
from the robot's URDF (services/arm/kinematics.py); the base pose is read from the planar
base joints in the joint state. Skills are queryables answered one at a time on the
service's own worker thread (a move waits for the joints to settle, so it must not block
Zenoh's callback threads):

- ``arm/move_pose``: PoseGoal -> ArmReply (the TCP's pose, or with ``frame`` an effector's:
  a suction pad's, resolved from the URDF)
- ``arm/move_path``: PathGoal -> ArmReply (through several poses in one motion; a joint jump
  between neighbouring IK solutions is refused)
- ``arm/effector``: EffectorCommand -> ArmReply (its ``effector`` state: ``holding`` = a
  gripper's fingers stopped on an object)
- ``arm/effector_state``: Ack -> ArmReply (the effector in use as it is, no command)
- ``arm/stop``: Ack -> ArmReply (hold where the joints are now)

A move takes the duration asked for, or longer where a joint would exceed its URDF speed
limit (a branch change at the start of a path can swing the wrist several radians). The way
from the arm's configuration to a move's first pose keeps the hand pointing as it turns
toward the goal (``ik.reconfiguration``) rather than blending the joints plainly,
which swung a held object up to 65 deg off vertical; where joint limits leave no such way,
the plain blend is made and logged.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from services.arm import urscript
from services.arm.ik import DlsSolver, IKSolver, PathFailure, reconfiguration, solve_path
from services.arm.kinematics import Chain, fixed_offset
from services.arm.messages import (
    ArmReply,
    EffectorAction,
    EffectorCommand,
    EffectorState,
    PathGoal,
    PoseGoal,
    ScriptReply,
    ScriptRequest,
)
from services.arm.script_runner import SimArmController
from services.arm.ur_ik import UrAnalyticSolver
from services.bus import keys
from services.bus.codec import NDArray
from services.bus.messages import Ack, JointState, JointTargets, ToolOutput, next_command_id
from services.bus.rpc import QueuedServer, RpcError
from services.bus.service import Service
from services.robots.description import (
    EndEffector,
    ParallelGripper,
    RobotDescription,
    SuctionCup,
)
from services.robots.fetch import FETCH

log = logging.getLogger(__name__)


def min_duration_s(points: np.ndarray, velocity_limits: np.ndarray) -> float:
    """The shortest duration of the sim host's trajectory through ``points`` (K x n joint
    positions: start, via points, goal) that keeps every joint within its speed limit.

    The trajectory runs along the polyline at a joint-space speed that is a smoothstep in
    time: its peak is 1.5 x length / duration, and a joint's share of it on a segment is its
    change there over the segment's length."""
    steps = np.diff(points, axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    moving = lengths > 0
    if not moving.any():
        return 0.0
    share = (np.abs(steps[moving]) / lengths[moving, None]).max(axis=0)
    return float(1.5 * lengths.sum() * (share / velocity_limits).max())


def make_solver(model: RobotDescription, chain: Chain) -> IKSolver:
    """The arm's IK: its closed-form solver where the description names one (a UR), else
    damped least squares on ``chain`` pulled toward the ready pose."""
    if model.analytic_ik is not None:
        return UrAnalyticSolver.from_urdf(
            model.urdf_path(),
            model.root_link,
            model.tcp_link,
            list(model.arm_joints),
            model.analytic_ik,
        )
    return DlsSolver(chain=chain, rest=model.ready_pose)


class ArmService(Service):
    def __init__(
        self, model: RobotDescription = FETCH, *, settle_tol: float = 0.005, **kwargs
    ) -> None:
        super().__init__("arm", **kwargs)
        self.model = model
        self._urdf = model.urdf_path()
        self.chain = Chain.from_urdf(
            self._urdf, model.root_link, model.tcp_link, list(model.arm_joints)
        )
        self._frames: dict[str, np.ndarray] = {}  # per frame link: its pose in the TCP frame
        self.solver = make_solver(model, self.chain)
        self.settle_tol = settle_tol  # rad for revolute joints, m for the torso
        # Not at the targets but moved less than still_tol over still_window_s of sim time:
        # blocked (contact, a limit, a payload the drives cannot quite hold); the move ends.
        self.still_window_s = 0.3
        self.still_tol = 0.002
        # A path's neighbouring IK solutions may differ by this much per joint at most.
        self.max_path_step_rad = 0.8
        # A move to a configuration farther than this (any joint) keeps the hand's pointing.
        self.reconfigure_above_rad = 0.2
        self._state: JointState | None = None
        self._state_event = threading.Condition()
        self._servers: list[QueuedServer] = []
        self._worker: threading.Thread | None = None
        self._quit = threading.Event()
        self._moves = 0
        self._failures = 0
        # The effector in use (the last one commanded) and each gripper's last commanded
        # opening (absent: none since the last stop).
        self._effector: EndEffector = model.effector()
        self._finger_goal_m: dict[str, float] = {}

    # --- lifecycle -----------------------------------------------------------------------
    def on_start(self) -> None:
        self.subscribe(keys.joint_state(self.robot), JointState, self._on_state)
        self._servers = [
            self.serve_queued(keys.arm_skill("move_pose", self.robot), PoseGoal, self.move_pose),
            self.serve_queued(keys.arm_skill("move_path", self.robot), PathGoal, self.move_path),
            self.serve_queued(
                keys.arm_skill("effector", self.robot), EffectorCommand, self.command_effector
            ),
            self.serve_queued(
                keys.arm_skill("effector_state", self.robot), Ack, self.effector_state
            ),
            self.serve_queued(keys.arm_skill("stop", self.robot), Ack, self.stop_arm),
            self.serve_queued(keys.arm_skill("script", self.robot), ScriptRequest, self.script),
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
    def sim_time_s(self) -> float:
        """The sim time of the latest joint state."""
        self.joints()  # (waits for a first state)
        with self._state_event:
            assert self._state is not None
            return self._state.header.stamp_s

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

    def _send(
        self,
        targets: dict[str, float],
        duration_s: float,
        via: list[dict[str, float]] = (),
    ) -> int:
        command_id = next_command_id()
        self.publish(
            keys.joint_targets(self.robot),
            JointTargets(
                names=list(targets),
                positions=[float(v) for v in targets.values()],
                duration_s=duration_s,
                command_id=command_id,
                via=[[float(p[n]) for n in targets] for p in via],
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
        window: list[tuple[float, np.ndarray]] = []  # (sim time, joints) over the last while
        while True:
            with self._state_event:
                state = self._state
            assert state is not None
            q = dict(zip(state.names, state.positions, strict=True))
            if max(abs(q[n] - v) for n, v in targets.items()) <= tol:
                return q
            vec, now = np.array([q[n] for n in targets]), state.header.stamp_s
            if not window or now > window[-1][0]:
                window.append((now, vec))
            while len(window) > 2 and now - window[1][0] >= self.still_window_s:
                window.pop(0)
            if now - window[0][0] >= self.still_window_s:
                spread = np.ptp(np.stack([v for _, v in window]), axis=0).max()
                if spread < self.still_tol:  # blocked (contact) or at a limit, in sim time
                    return q
            if time.monotonic() > deadline:
                return q
            with self._state_event:
                self._state_event.wait(0.1)

    def _move_joints(
        self, targets: dict[str, float], duration_s: float, via: list[dict[str, float]] = ()
    ) -> dict[str, float]:
        q = self.joints()
        names = list(targets)
        points = np.array([[p.get(n, q[n]) for n in names] for p in (q, *via, targets)])
        duration_s = max(duration_s, min_duration_s(points, self.chain.velocity_limits(names)))
        command_id = self._send(targets, duration_s, via)
        return self._wait_settled(
            targets, command_id, timeout_s=30.0 + 10 * duration_s, tol=self.settle_tol
        )

    def _solve_path(
        self, poses: np.ndarray, q: dict[str, float]
    ) -> list[dict[str, float]] | ArmReply:
        solved = solve_path(self.solver, poses, q, max_step_rad=self.max_path_step_rad)
        if isinstance(solved, PathFailure):
            return ArmReply(
                ok=False, reason=solved.reason, position_error_m=solved.position_error_m
            )
        return solved

    # --- skills ----------------------------------------------------------------------------
    def move_pose(self, goal: PoseGoal) -> ArmReply:
        path = PathGoal(
            tcp_to_world=NDArray.of(goal.tcp_to_world.numpy()[None]),
            duration_s=goal.duration_s,
            torso_m=goal.torso_m,
            relative_to_base=goal.relative_to_base,
            frame=goal.frame,
        )
        return self.move_path(path)

    def frame_in_tcp(self, frame: str | None) -> np.ndarray | None:
        """The pose (4x4) in the TCP's frame of the frame of the effector named ``frame``
        (from the URDF: the links are bolted together), None for the TCP itself; a robot
        without that effector, or one whose frame moves relative to the TCP, is refused."""
        if frame is None:
            return None
        try:
            link = self.model.frame_link(frame)
        except KeyError as exc:
            raise RpcError("bad_request", f"frame {frame!r}: {exc.args[0]}") from None
        if link not in self._frames:
            try:
                self._frames[link] = fixed_offset(self._urdf, self.model.tcp_link, link)
            except ValueError as exc:
                raise RpcError("unsupported", f"frame {frame!r}: {exc}") from None
        return self._frames[link]

    def move_path(self, goal: PathGoal) -> ArmReply:
        q = self.joints()
        torso = self.model.torso_joint
        if goal.torso_m is not None:
            if torso is None:
                raise RpcError("bad_request", f"{self.model.name} has no torso (torso_m given)")
            q[torso] = goal.torso_m
        base = self.model.base_to_world(q)  # (where the base stands as the goal arrives)
        poses = goal.tcp_to_world.numpy()
        if goal.relative_to_base:
            poses = base @ poses
        frame_goal = poses  # (of the goal's frame; ``poses`` are the TCP's from here)
        offset = self.frame_in_tcp(goal.frame)
        if offset is not None:
            poses = poses @ np.linalg.inv(offset)
        self._moves += 1
        solved = self._solve_path(poses, q)
        if isinstance(solved, ArmReply) and goal.branch_from_end and len(poses) > 1:
            # Solve from the end backwards: the configuration that reaches the end is kept
            # along the path, and any change of configuration happens before its first pose.
            end = self.solver.solve(poses[-1], q)
            if end.ok:
                back = self._solve_path(poses[::-1], {**q, **end.q})
                solved = back[::-1] if isinstance(back, list) else solved
        if isinstance(solved, ArmReply):
            self._failures += 1
            return solved
        solutions = solved
        if self.model.is_tucked(self.joints()):
            for waypoint in self.model.untuck_path:
                self._move_joints(waypoint, 2.0)
        if goal.torso_m is not None and abs(self.joints()[torso] - goal.torso_m) > 0.005:
            # Torso first, arm second: moving both at once sweeps the arm through the base.
            self._move_joints({torso: goal.torso_m}, 1.5)
        # The way to the first pose (all of a single-pose move): the hand keeps pointing as
        # it turns evenly toward the goal's direction, not swung by a plain joint-space move.
        now = self.joints()
        if max(abs(solutions[0][n] - now[n]) for n in solutions[0]) > self.reconfigure_above_rad:
            lead = reconfiguration(self.chain, now, {**now, **solutions[0]})
            if lead is None:
                log.info(
                    "no pointing-keeping way to the path's first pose was found:"
                    " a plain joint-space move of up to %.2f rad",
                    max(abs(solutions[0][n] - now[n]) for n in solutions[0]),
                )
            solutions = (lead or solutions[:1]) + solutions[1:]
        q = self._move_joints(solutions[-1], goal.duration_s, via=solutions[:-1])
        tip, _ = self.chain.fk(q)
        if goal.relative_to_base:  # (where the base is now: it may have driven meanwhile)
            tip = base @ np.linalg.inv(self.model.base_to_world(q)) @ tip
        if offset is not None:
            tip = tip @ offset
        err = float(np.linalg.norm(tip[:3, 3] - frame_goal[-1][:3, 3]))
        ok = err < 0.01
        if not ok:
            self._failures += 1
        return ArmReply(
            ok=ok,
            reason="" if ok else f"stopped {err * 1000:.0f} mm from the goal (contact?)",
            position_error_m=err,
            effector=self._state_of(self._effector, q),
        )

    def command_effector(self, cmd: EffectorCommand) -> ArmReply:
        try:
            effector = self.model.effector(cmd.effector)
        except KeyError as exc:
            raise RpcError("bad_request", str(exc.args[0])) from None
        if isinstance(effector, SuctionCup):
            return self._switch_vacuum(effector, cmd.action is EffectorAction.GRIP)
        if not isinstance(effector, ParallelGripper):
            raise RpcError("unsupported", f"no {effector.kind.value} control yet ({effector.name})")
        if cmd.opening_m is not None:
            opening = cmd.opening_m
        else:
            opening = 0.0 if cmd.action is EffectorAction.GRIP else effector.max_opening_m
        self._effector = effector
        targets = effector.finger_targets(opening)
        self._finger_goal_m[effector.name] = opening
        command_id = self._send(targets, cmd.duration_s)
        q = self._wait_settled(targets, command_id, timeout_s=30.0 + 10 * cmd.duration_s, tol=0.002)
        return ArmReply(ok=True, effector=self._state_of(effector, q))

    def _switch_vacuum(self, cup: SuctionCup, on: bool) -> ArmReply:
        """Switch the cup's tool output and wait until the joint state reports it so (what the
        vacuum then holds is the sim's suction physics)."""
        self._effector = cup
        self.publish(keys.tool_output(self.robot), ToolOutput(output=cup.tool_output, on=on))
        with self._state_event:
            if not self._state_event.wait_for(
                lambda: (
                    self._state is not None and (cup.tool_output in self._state.tool_outputs) == on
                ),
                5.0,
            ):
                raise RpcError("timeout", f"the sim host did not switch {cup.name} within 5 s")
        return ArmReply(ok=True, effector=self._state_of(cup, self.joints()))

    def effector_state(self, _req: Ack) -> ArmReply:
        """The effector in use as it is, no command: whether it holds something (a gripper:
        stopped wider than its last command asked and than its empty closed gap)."""
        return ArmReply(ok=True, effector=self._state_of(self._effector, self.joints()))

    def _state_of(self, effector: EndEffector, q: dict[str, float]) -> EffectorState:
        if isinstance(effector, SuctionCup):
            with self._state_event:
                state = self._state
            on = state is not None and effector.tool_output in state.tool_outputs
            kpa = state.vacuum_kpa.get(effector.tool_output, 0.0) if state is not None else 0.0
            return EffectorState(
                name=effector.name,
                kind=effector.kind,
                vacuum_on=on,
                vacuum_kpa=kpa if on else None,
                holding=on and kpa >= effector.hold_vacuum_kpa,  # the cup's vacuum switch
            )
        if not isinstance(effector, ParallelGripper):
            return EffectorState(name=effector.name, kind=effector.kind)
        opening = effector.opening(q)
        goal = self._finger_goal_m.get(effector.name)
        holding = (
            goal is not None
            and goal < opening - 0.004
            and opening > effector.empty_closed_m + 0.004
        )
        return EffectorState(
            name=effector.name, kind=effector.kind, holding=holding, opening_m=opening
        )

    def script(self, req: ScriptRequest) -> ScriptReply:
        """Run a URScript program (``services.arm.urscript``'s subset) on this arm: checked
        before anything moves, stopped at the first failing statement."""
        try:
            program = urscript.parse(req.text, req.filename)
        except urscript.ScriptError as exc:
            return ScriptReply(ok=False, error=str(exc), line=exc.line, column=exc.column)
        t0 = self.sim_time_s()
        report = urscript.execute(program, SimArmController(self))
        err = report.error
        return ScriptReply(
            ok=report.ok,
            error=str(err) if err else "",
            line=err.line if err else 0,
            column=err.column if err else 0,
            statements=report.statements,
            motions=len(report.motions),
            motions_done=sum(m.done for m in report.motions),
            final_tcp_pose=report.final_tcp_pose.as_list() if report.final_tcp_pose else [],
            tool_outputs={str(k): v for k, v in report.tool_outputs.items()},
            messages=report.messages,
            sim_s=self.sim_time_s() - t0,
        )

    def stop_arm(self, _req: Ack) -> ArmReply:
        q = self.joints()
        self._send({n: q[n] for n in (*self.model.arm_joints, *self.model.effector_joints)}, 0.0)
        self._finger_goal_m.clear()
        return ArmReply(
            ok=True, reason="holding position", effector=self._state_of(self._effector, q)
        )
