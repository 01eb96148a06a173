"""What a robot is, as data: joint groups, URDF, links, postures, drives, end effectors.

One description per robot (``services/robots/fetch.py``, ``services/robots/ur5e.py``), read
by the sim host (which loads it into SAPIEN: services/sim/robot.py) and by the bus-only
services (the arm service's IK chain, the robot client). No simulator here: this package
must stay importable without SAPIEN.
"""

from __future__ import annotations

import enum
import hashlib
import importlib.resources
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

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


def cache_dir() -> Path:
    """Where generated robot models are written: ``$XDG_CACHE_HOME/stowbot/robots`` (by
    default ``~/.cache/stowbot/robots``)."""
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(root) / "stowbot" / "robots"


@dataclass(kw_only=True, frozen=True)
class GeneratedUrdf:
    """A URDF composed from installed packages' models at first use (``build`` returns its
    text; meshes are referenced where their package installed them, never copied) and
    written to :func:`cache_dir` under a name carrying a hash of the text, so a changed
    generator or upstream model gives a new file and never a stale one."""

    name: str
    build: Callable[[], str]

    def resolve(self) -> str:
        text = self.build()
        digest = hashlib.sha256(text.encode()).hexdigest()[:12]
        path = cache_dir() / f"{self.name}-{digest}.urdf"
        if not path.is_file():
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(text)
            tmp.replace(path)  # (atomic: another process may be writing the same file)
        return str(path)


@dataclass(kw_only=True, frozen=True)
class AnalyticIK:
    """A closed-form IK for the arm (``ur_analytic_ik``'s solver ``solver``, e.g. ``ur5e``):
    it solves the flange's pose in the arm's mount frame, the frames its maker's kinematics
    use (a UR's ``base`` and ``tool0``)."""

    solver: str
    mount_link: str
    flange_link: str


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

    @property
    def frame_link(self) -> str | None:
        """The link whose frame a pose goal for this effector moves (None: it has none)."""
        return None


@dataclass(kw_only=True, frozen=True)
class ParallelGripper(EndEffector):
    kind: EffectorKind = field(init=False, default=EffectorKind.PARALLEL_GRIPPER)
    # Its TCP: a link between the finger pads (x along the approach, y the closing axis).
    tcp_link: str | None = None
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
    # Links whose collision shapes get a pad material of this friction (static and dynamic)
    # at load time (empty: the URDF loader's default material).
    pad_links: tuple[str, ...] = ()
    pad_friction: float = 1.0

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

    @property
    def frame_link(self) -> str | None:
        return self.tcp_link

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
    """A vacuum cup: its pad (a link whose origin is the pad face's centre, x along the pad's
    outward normal: where the suction physics seals) and the tool output that switches its
    vacuum (the robot's digital output, as a UR's tool I/O drives an ejector)."""

    kind: EffectorKind = field(init=False, default=EffectorKind.SUCTION_CUP)
    pad_diameter_m: float
    max_vacuum_kpa: float  # the pump's vacuum below ambient
    hold_vacuum_kpa: float  # a seal holds at this vacuum or more
    pad_link: str | None = None  # (None: not on a robot yet)
    tool_output: int = 0

    def __post_init__(self) -> None:
        if self.pad_diameter_m <= 0:
            raise ValueError(f"suction cup {self.name!r}: pad_diameter_m must be > 0")
        if not (0 < self.hold_vacuum_kpa <= self.max_vacuum_kpa):
            raise ValueError(
                f"suction cup {self.name!r}: need 0 < hold_vacuum_kpa <= max_vacuum_kpa"
            )

    @property
    def frame_link(self) -> str | None:
        return self.pad_link


@dataclass(kw_only=True, frozen=True)
class RobotDescription:
    name: str  # as scene files name it (``robot.model``)
    urdf: UrdfSource | GeneratedUrdf
    root_link: str
    tcp_link: str  # the arm's TCP: what pose goals move
    base_joints: tuple[str, str, str]  # planar base: x, y, yaw
    arm_joints: tuple[str, ...]  # what IK moves (the torso is set per task, not solved)
    effectors: tuple[EndEffector, ...]
    torso_joint: str | None = None  # (None: the arm sits on the base at a fixed height)
    head_joints: tuple[str, ...] = ()  # pan, tilt (none: no head)
    head_camera_link: str | None = None
    # The arm's closed-form IK (None: damped least squares on the URDF chain).
    analytic_ik: AnalyticIK | None = None
    sensors: tuple[SensorMount, ...] = ()
    # Links of the mobile base: they must not touch the floor (the base moves by its joints).
    base_links: tuple[str, ...] = ()
    # Sets of links bolted together whose collision shapes overlap there (an arm's base sunk
    # into the body it stands on): the links of a set never collide with one another.
    touching_links: tuple[tuple[str, ...], ...] = ()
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
        groups = {JointGroup.BASE, JointGroup.ARM}
        groups |= {JointGroup.TORSO} if self.torso_joint else set()
        groups |= {JointGroup.HEAD} if self.head_joints else set()
        missing = groups - set(self.drives)
        if missing or any(e.joints and e.drive is None for e in self.effectors):
            raise ValueError(f"{self.name}: a drive for every joint group is needed")

    # --- joints ---------------------------------------------------------------------------
    @property
    def effector_joints(self) -> tuple[str, ...]:
        return tuple(n for e in self.effectors for n in e.joints)

    def group(self, joint: str) -> JointGroup:
        if joint in self.base_joints:
            return JointGroup.BASE
        if self.torso_joint is not None and joint == self.torso_joint:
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

    def frame_link(self, effector: str) -> str:
        """The link a pose goal given in ``effector``'s frame moves (a gripper's TCP, a
        suction cup's pad); a KeyError says the robot has no such effector, or no frame
        for it."""
        link = self.effector(effector).frame_link
        if link is None:
            raise KeyError(f"{self.name}'s effector {effector!r} has no frame link")
        return link

    @property
    def suction_cup(self) -> SuctionCup:
        """The robot's (first) suction cup."""
        for e in self.effectors:
            if isinstance(e, SuctionCup):
                return e
        raise AttributeError(f"{self.name} has no suction cup")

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
