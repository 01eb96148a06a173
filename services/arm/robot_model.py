"""What the arm service knows about a robot: URDF, joint groups, TCP, gripper geometry.

No simulator here: the URDF comes from the robot-model package (mani-skill ships Fetch's).
"""

from __future__ import annotations

import importlib.resources
import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(kw_only=True, frozen=True)
class RobotModel:
    package: str
    urdf: str
    root_link: str
    tcp_link: str
    arm_joints: tuple[str, ...]  # what IK moves (the torso is set per task, not solved)
    torso_joint: str
    finger_joints: tuple[str, ...]
    finger_offset_m: float  # gap contributed per finger at joint = 0 (pad face to TCP plane)
    base_joints: tuple[str, str, str]  # planar base: x, y, yaw
    head_joints: tuple[str, str]  # pan, tilt
    head_camera_link: str
    ready_pose: dict[str, float] = field(default_factory=dict)  # IK's preferred posture
    # Semi-static path template out of the tucked (stowed) posture: joint-space waypoints
    # checked in the sim to clear the base and torso (no contacts on the way).
    untuck_path: tuple[dict[str, float], ...] = ()
    # The folded posture beside the body (the sim's stow); the arm is in it when each of
    # these joints is within ``tucked_tol_rad`` of it (a hand held up beside the base with a
    # wide shoulder pan is not: the untuck template from there swung a held object 65 deg).
    tucked_pose: dict[str, float] = field(default_factory=dict)
    tucked_tol_rad: float = 0.3
    # The palm (the gripper body behind the fingers) seen along the approach: its length along
    # the fingers' closing axis, its width across, and how far behind the TCP it starts.
    palm_size_m: tuple[float, float] = (0.0, 0.0)
    palm_offset_m: float = 0.0

    def is_tucked(self, q: dict[str, float]) -> bool:
        return bool(self.tucked_pose) and all(
            abs(q.get(n, 0.0) - v) <= self.tucked_tol_rad for n, v in self.tucked_pose.items()
        )

    def urdf_path(self) -> str:
        path = importlib.resources.files(self.package) / self.urdf
        if not path.is_file():
            raise FileNotFoundError(f"robot model not found: {path}")
        return str(path)

    def base_to_world(self, q: dict[str, float]) -> np.ndarray:
        """The base's pose (4x4) in the world from its planar joints in ``q``."""
        x, y, yaw = (q.get(n, 0.0) for n in self.base_joints)
        t = np.eye(4)
        c, s = math.cos(yaw), math.sin(yaw)
        t[:2, :2] = [[c, -s], [s, c]]
        t[:2, 3] = x, y
        return t

    def opening(self, q: dict[str, float]) -> float:
        """Gap between the finger pads (m)."""
        return sum(q[n] + self.finger_offset_m for n in self.finger_joints)

    @property
    def empty_closed_m(self) -> float:
        return max(0.0, len(self.finger_joints) * self.finger_offset_m)

    def finger_targets(self, opening_m: float) -> dict[str, float]:
        per = max(0.0, opening_m / len(self.finger_joints) - self.finger_offset_m)
        return {n: per for n in self.finger_joints}


FETCH = RobotModel(
    package="mani_skill",
    urdf="assets/robots/fetch/fetch.urdf",
    root_link="root",
    tcp_link="gripper_link",
    arm_joints=(
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "upperarm_roll_joint",
        "elbow_flex_joint",
        "forearm_roll_joint",
        "wrist_flex_joint",
        "wrist_roll_joint",
    ),
    torso_joint="torso_lift_joint",
    finger_joints=("r_gripper_finger_joint", "l_gripper_finger_joint"),
    # At joint 0 each pad's inner face lies 0.3 mm past the TCP plane (finger mesh, URDF
    # origin +-15.4 mm): the gap is the sum of the two joints minus 0.6 mm.
    finger_offset_m=-0.0003,
    base_joints=("root_x_axis_joint", "root_y_axis_joint", "root_z_rotation_joint"),
    head_joints=("head_pan_joint", "head_tilt_joint"),
    head_camera_link="head_camera_link",
    # gripper_link collision mesh: x (approach) -0.154..-0.032, y (closing) +-0.063, z +-0.040.
    palm_size_m=(0.126, 0.080),
    palm_offset_m=0.032,
    ready_pose={
        "shoulder_pan_joint": 0.0,
        "shoulder_lift_joint": 0.4,
        "upperarm_roll_joint": 0.0,
        "elbow_flex_joint": 0.8,
        "forearm_roll_joint": 0.0,
        "wrist_flex_joint": 0.9,
        "wrist_roll_joint": 0.0,
    },
    tucked_pose={
        "shoulder_pan_joint": 1.32,
        "shoulder_lift_joint": 1.40,
        "elbow_flex_joint": 1.72,
        "wrist_flex_joint": 1.66,
    },
    untuck_path=(
        {"shoulder_lift_joint": -0.6, "elbow_flex_joint": 1.72, "wrist_flex_joint": 1.66},
        {
            "shoulder_pan_joint": 0.0,
            "upperarm_roll_joint": 0.0,
            "forearm_roll_joint": 0.0,
            "wrist_roll_joint": 0.0,
        },
    ),
)
