"""Generic arm and base motions over the bus, for any task: straight lines of the hand pointing
down, one-motion paths with joint-space fallbacks, IK reachability checks, points beside the
base, a drive around a point.

The TCP frame: x = approach (pointing down for a top grasp), y = the fingers' closing axis,
z = x × y; a pose's yaw is the world heading of its closing axis. Everything here is computed
from the joint state (URDF kinematics) and done by the arm service and the base; nothing reads
the simulator.
"""

from __future__ import annotations

import math

import numpy as np

from services.arm.ik import IKConfig, solve_ik
from services.arm.kinematics import Chain
from services.arm.messages import ArmReply
from services.skills.client import RobotClient


def top_down_pose(position_m, yaw_rad: float) -> np.ndarray:
    """Gripper x (approach) along world -z, y (closing axis) at heading ``yaw_rad``."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    y = np.array([c, s, 0.0])
    x = np.array([0.0, 0.0, -1.0])
    t = np.eye(4)
    t[:3, :3] = np.stack([x, y, np.cross(x, y)], axis=1)
    t[:3, 3] = position_m
    return t


def yaw_of(tcp: np.ndarray) -> float:
    """The world heading of a TCP pose's closing axis (its y column)."""
    return math.atan2(tcp[1, 1], tcp[0, 1])


def line(start, goal, yaw_rad: float, step_m: float = 0.03) -> list[np.ndarray]:
    """Poses pointing down (yaw ``yaw_rad``) along the straight line from ``start`` (not
    included) to ``goal``, at most ``step_m`` apart."""
    a, b = np.asarray(start, float), np.asarray(goal, float)
    n = max(2, math.ceil(np.linalg.norm(b - a) / step_m))
    return [top_down_pose(a + f * (b - a), yaw_rad) for f in np.linspace(0.0, 1.0, n + 1)[1:]]


class Motions:
    """Motions of one robot's arm and base through its :class:`RobotClient`."""

    def __init__(self, robot: RobotClient) -> None:
        self.robot = robot
        m = robot.model
        self.chain = Chain.from_urdf(m.urdf_path(), m.root_link, m.tcp_link, list(m.arm_joints))

    # --- where things are ------------------------------------------------------------------
    def tcp(self, q: dict[str, float]):
        return self.chain.fk(q)

    def hand(self) -> tuple[np.ndarray, float]:
        """The TCP pose now (URDF FK of the joint state) and its yaw (closing-axis heading)."""
        tcp, _ = self.tcp(self.robot.joints())
        return tcp, yaw_of(tcp)

    def reachable(self, tcp_to_world: np.ndarray, torso_m: float) -> bool:
        """Whether IK reaches the pose with the torso at ``torso_m``, the base where it is."""
        q = self.robot.joints()
        q[self.robot.model.torso_joint] = torso_m
        rest = self.robot.model.ready_pose
        return solve_ik(self.chain, tcp_to_world, q, rest=rest, config=IKConfig()).ok

    def beside_base(self, forward_m: float, left_m: float) -> np.ndarray:
        """A point given in the base frame (ahead, to the left), in world x, y."""
        x, y, yaw = self.robot.base_pose()
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([x + forward_m * c - left_m * s, y + forward_m * s + left_m * c])

    def side_of(self, xyz) -> float:
        """+1 for a point to the left of the base (or straight ahead), -1 to the right."""
        x, y, yaw = self.robot.base_pose()
        left = -(xyz[0] - x) * math.sin(yaw) + (xyz[1] - y) * math.cos(yaw)
        return 1.0 if left >= 0 else -1.0

    # --- arm -----------------------------------------------------------------------------
    def path(
        self,
        poses: list[np.ndarray],
        *,
        duration_s: float,
        torso_m: float | None,
        fallback: list[np.ndarray] | None = None,
        fallback_s: float | None = None,
        branch_from_end: bool = False,
    ) -> ArmReply:
        """One motion through ``poses``; when it has no IK solution or no path without a
        joint jump (not when the arm stopped against something), joint-space moves through
        ``fallback`` instead (default: the last pose; [] for none, the reply says why),
        taking ``fallback_s`` (default ``duration_s``) together."""
        r = self.robot.move_path(
            poses, duration_s=duration_s, torso_m=torso_m, branch_from_end=branch_from_end
        )
        if r.ok or r.reason.startswith("stopped"):
            return r
        targets = [poses[-1]] if fallback is None else fallback
        for pose in targets:
            r = self.robot.move_tcp(
                pose, duration_s=(fallback_s or duration_s) / len(targets), torso_m=torso_m
            )
        return r

    def translate(self, pose: np.ndarray, points, duration_s: float, torso_m: float) -> ArmReply:
        """The TCP from where it is in straight lines through ``points`` in turn, as one
        motion, keeping ``pose``'s orientation."""
        start = self.hand()[0][:3, 3]
        poses = []
        for xyz in points:
            goal = np.asarray(xyz, float)
            n = max(2, math.ceil(np.linalg.norm(goal - start) / 0.03))
            for f in np.linspace(0.0, 1.0, n + 1)[1:]:
                p = pose.copy()
                p[:3, 3] = start + f * (goal - start)
                poses.append(p)
            start = goal
        return self.path(poses, duration_s=duration_s, torso_m=torso_m)

    def straight(
        self,
        xyz,
        yaw_rad: float,
        *,
        duration_s: float,
        torso_m: float | None,
        step_m: float = 0.03,
        step_rad: float = 0.15,
        from_free_space: bool = False,
        fallback_moves: int = 0,
    ) -> ArmReply:
        """The TCP from where it is along a straight line to ``xyz``, pointing down, its yaw
        turned evenly on the way (the short way round): one motion through poses ``step_m``
        apart (a single joint-space move would swing the hand, and what it holds, on a curve).
        A torso change comes first (the arm service lifts it alone, moving the hand straight
        up or down), so the line starts where the hand is after it.

        When the line has no IK solution or no path without a joint jump (not when the arm
        stopped against something), ``fallback_moves`` joint-space moves through points
        evenly along it are made instead (0: none, the reply says why)."""
        q = self.robot.joints()
        if torso_m is not None:
            q[self.robot.model.torso_joint] = torso_m
        tcp, _ = self.tcp(q)
        hand_yaw = yaw_of(tcp)
        start, goal = tcp[:3, 3], np.asarray(xyz, float)
        turn = math.remainder(yaw_rad - hand_yaw, 2 * math.pi)
        n = max(1, math.ceil(max(np.linalg.norm(goal - start) / step_m, abs(turn) / step_rad)))

        def along(count: int) -> list[np.ndarray]:
            return [
                top_down_pose(start + f * (goal - start), hand_yaw + f * turn)
                for f in np.linspace(0.0, 1.0, count + 1)[1:]
            ]

        return self.path(
            along(n),
            duration_s=float(duration_s),
            torso_m=torso_m,
            fallback=along(fallback_moves) if fallback_moves else [],
            branch_from_end=from_free_space,
        )

    def lift_to(self, xyz: np.ndarray, dz: float, torso: float | None) -> None:
        _, yaw = self.hand()
        self.straight(np.asarray(xyz) + [0, 0, dz], yaw, duration_s=1.5, torso_m=torso)

    # --- base ----------------------------------------------------------------------------
    def drive_around(self, around_xy, x_m: float, y_m: float, yaw_rad: float) -> None:
        """Drive the base to (x, y, yaw) around the point ``around_xy`` (an object on the
        floor): along the circle about it no nearer than either end, in chords of at most
        45 deg (they pass 0.92 of that radius from it), facing it, then to the goal."""
        bx, by, _ = self.robot.base_pose()
        c = np.asarray(around_xy, float)
        a0, a1 = math.atan2(by - c[1], bx - c[0]), math.atan2(y_m - c[1], x_m - c[0])
        radius = max(math.hypot(bx - c[0], by - c[1]), math.hypot(x_m - c[0], y_m - c[1]))
        turn = math.remainder(a1 - a0, 2 * math.pi)
        steps = math.ceil(abs(turn) / math.radians(45.0))
        for k in range(1, steps):
            a = a0 + turn * k / steps
            self.robot.drive(c[0] + radius * math.cos(a), c[1] + radius * math.sin(a), a + math.pi)
        self.robot.drive(x_m, y_m, yaw_rad)
