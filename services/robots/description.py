"""What a robot is, as data: joint groups, URDF, links, postures, drives, end effectors.

One description per robot (``services/robots/fetch.py``), read by the sim host (which loads
it into SAPIEN: services/sim/robot.py) and by the bus-only services (the arm service's IK
chain, the robot client). No simulator here: this package must stay importable without
SAPIEN.
"""

from __future__ import annotations

import enum
import importlib.resources
import math
from dataclasses import dataclass, field

import numpy as np


class EffectorKind(enum.Enum):
    PARALLEL_GRIPPER = "parallel_gripper"
    SUCTION_CUP = "suction_cup"


@dataclass(frozen=True)
class Drive:
    """A PD joint drive: stiffness, damping and force limit (SI units of the joint)."""

    stiffness: float
    damping: float
    force_limit: float


class JointGroup(enum.Enum):
    """What a joint belongs to (a drive per group; an effector's joints: its own drive)."""

    BASE = "base"
    TORSO = "torso"
    ARM = "arm"
    HEAD = "head"
    EFFECTOR = "effector"


@dataclass(kw_only=True, frozen=True)
class UrdfSource:
    """A URDF shipped inside an installed Python package."""

    package: str
    path: str

    def resolve(self) -> str:
        file = importlib.resources.files(self.package) / self.path
        if not file.is_file():
            raise FileNotFoundError(f"robot model not found: {file} (is {self.package} installed?)")
        return str(file)


@dataclass(kw_only=True, frozen=True)
class SensorMount:
    """A sensor the robot carries: its kind (``camera``, ``lidar``) and the link it is on."""

    name: str
    kind: str
    link: str


@dataclass(kw_only=True, frozen=True)
class EndEffector:
    """A tool at the end of the arm. Subclasses: :class:`ParallelGripper`, :class:`SuctionCup`."""

    name: str
    kind: EffectorKind = field(init=False)
    drive: Drive | None = None  # for its joints (None: it has none)

    @property
    def joints(self) -> tuple[str, ...]:
        return ()


@dataclass(kw_only=True, frozen=True)
class ParallelGripper(EndEffector):
    kind: EffectorKind = field(init=False, default=EffectorKind.PARALLEL_GRIPPER)
    finger_joints: tuple[str, ...]
    finger_offset_m: float  # gap contributed per finger at joint = 0 (pad face to TCP plane)
    max_opening_m: float  # the widest gap it opens to
    # The palm (the gripper body behind the fingers) seen along the approach: its length along
    # the fingers' closing axis, its width across, and how far behind the TCP it starts.
    palm_size_m: tuple[float, float] = (0.0, 0.0)
    palm_offset_m: float = 0.0
    # Fingers driven by one motor through a linkage move together and centre what they close
    # on; the sim stands for the linkage by a spring and damper on the fingers' asymmetry
    # (joint forces: N/m, N s/m). None: the fingers move independently.
    finger_coupling: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not self.finger_joints:
            raise ValueError(f"gripper {self.name!r} has no finger joints")
        if self.max_opening_m <= 0:
            raise ValueError(f"gripper {self.name!r}: max_opening_m must be > 0")
        if self.finger_coupling is not None and len(self.finger_joints) != 2:
            raise ValueError(f"gripper {self.name!r}: finger coupling needs two fingers")

    @property
    def joints(self) -> tuple[str, ...]:
        return self.finger_joints

    def opening(self, q: dict[str, float]) -> float:
        """Gap between the finger pads (m)."""
        return sum(q[n] + self.finger_offset_m for n in self.finger_joints)

    @property
    def empty_closed_m(self) -> float:
        """The gap of the fingers closed on nothing."""
        return max(0.0, len(self.finger_joints) * self.finger_offset_m)

    def finger_targets(self, opening_m: float) -> dict[str, float]:
        per = max(0.0, opening_m / len(self.finger_joints) - self.finger_offset_m)
        return {n: per for n in self.finger_joints}


@dataclass(kw_only=True, frozen=True)
class SuctionCup(EndEffector):
    """A vacuum cup (no sim implementation yet)."""

    kind: EffectorKind = field(init=False, default=EffectorKind.SUCTION_CUP)
    pad_diameter_m: float
    max_vacuum_kpa: float  # the pump's vacuum below ambient
    hold_vacuum_kpa: float  # a seal holds at this vacuum or more

    def __post_init__(self) -> None:
        if self.pad_diameter_m <= 0:
            raise ValueError(f"suction cup {self.name!r}: pad_diameter_m must be > 0")
        if not (0 < self.hold_vacuum_kpa <= self.max_vacuum_kpa):
            raise ValueError(
                f"suction cup {self.name!r}: need 0 < hold_vacuum_kpa <= max_vacuum_kpa"
            )


@dataclass(kw_only=True, frozen=True)
class RobotDescription:
    name: str  # as scene files name it (``robot.model``)
    urdf: UrdfSource
    root_link: str
    tcp_link: str  # the arm's TCP: what pose goals move
    base_joints: tuple[str, str, str]  # planar base: x, y, yaw
    torso_joint: str
    arm_joints: tuple[str, ...]  # what IK moves (the torso is set per task, not solved)
    head_joints: tuple[str, str]  # pan, tilt
    head_camera_link: str
    effectors: tuple[EndEffector, ...]
    sensors: tuple[SensorMount, ...] = ()
    # Links of the mobile base: they must not touch the floor (the base moves by its joints).
    base_links: tuple[str, ...] = ()
    drives: dict[JointGroup, Drive] = field(default_factory=dict)  # (effectors: their own)
    # Every joint's position at load time (the arm out of the head camera's view).
    stow_pose: dict[str, float] = field(default_factory=dict)
    ready_pose: dict[str, float] = field(default_factory=dict)  # IK's preferred posture
    # Semi-static path template out of the tucked (stowed) posture: joint-space waypoints
    # checked in the sim to clear the base and torso (no contacts on the way).
    untuck_path: tuple[dict[str, float], ...] = ()
    # The folded posture beside the body; the arm is in it when each of these joints is
    # within ``tucked_tol_rad`` of it (a hand held up beside the base with a wide shoulder pan
    # is not: the untuck template from there swung a held object 65 deg).
    tucked_pose: dict[str, float] = field(default_factory=dict)
    tucked_tol_rad: float = 0.3

    def __post_init__(self) -> None:
        names = [e.name for e in self.effectors]
        if not names or len(set(names)) != len(names):
            raise ValueError(f"{self.name}: effectors need distinct names, got {names}")
        missing = {g for g in JointGroup if g is not JointGroup.EFFECTOR} - set(self.drives)
        if missing or any(e.joints and e.drive is None for e in self.effectors):
            raise ValueError(f"{self.name}: a drive for every joint group is needed")

    # --- joints ---------------------------------------------------------------------------
    @property
    def effector_joints(self) -> tuple[str, ...]:
        return tuple(n for e in self.effectors for n in e.joints)

    def group(self, joint: str) -> JointGroup:
        if joint in self.base_joints:
            return JointGroup.BASE
        if joint == self.torso_joint:
            return JointGroup.TORSO
        if joint in self.arm_joints:
            return JointGroup.ARM
        if joint in self.head_joints:
            return JointGroup.HEAD
        if joint in self.effector_joints:
            return JointGroup.EFFECTOR
        raise KeyError(f"{self.name} has no joint {joint!r} in its description")

    def drive(self, joint: str) -> Drive:
        group = self.group(joint)
        if group is JointGroup.EFFECTOR:
            drive = next(e.drive for e in self.effectors if joint in e.joints)
            assert drive is not None  # (checked at construction)
            return drive
        return self.drives[group]

    # --- effectors ------------------------------------------------------------------------
    def effector(self, name: str | None = None) -> EndEffector:
        """The effector called ``name`` (None: the robot's first)."""
        if name is None:
            return self.effectors[0]
        for e in self.effectors:
            if e.name == name:
                return e
        raise KeyError(
            f"{self.name} has no effector {name!r} (has {[e.name for e in self.effectors]})"
        )

    @property
    def gripper(self) -> ParallelGripper:
        """The robot's (first) parallel gripper."""
        for e in self.effectors:
            if isinstance(e, ParallelGripper):
                return e
        raise AttributeError(f"{self.name} has no parallel gripper")

    # --- geometry and postures ------------------------------------------------------------
    def urdf_path(self) -> str:
        return self.urdf.resolve()

    def base_to_world(self, q: dict[str, float]) -> np.ndarray:
        """The base's pose (4x4) in the world from its planar joints in ``q``."""
        x, y, yaw = (q.get(n, 0.0) for n in self.base_joints)
        t = np.eye(4)
        c, s = math.cos(yaw), math.sin(yaw)
        t[:2, :2] = [[c, -s], [s, c]]
        t[:2, 3] = x, y
        return t

    def is_tucked(self, q: dict[str, float]) -> bool:
        return bool(self.tucked_pose) and all(
            abs(q.get(n, 0.0) - v) <= self.tucked_tol_rad for n, v in self.tucked_pose.items()
        )
