"""Requests and replies of the arm-control service (``keys.arm_skill(...)``)."""

from __future__ import annotations

import enum

import msgspec

from services.bus.codec import Message, NDArray, check_finite, check_transforms, register
from services.robots.description import EffectorKind

MAX_FRAME_CHARS = 64


def _check_frame(frame: str | None) -> None:
    if frame is not None and not (
        isinstance(frame, str) and 0 < len(frame) <= MAX_FRAME_CHARS and frame.isprintable()
    ):
        raise ValueError(
            f"frame must be an effector's name (1 to {MAX_FRAME_CHARS} printable characters)"
            f" or None, got {frame!r}"
        )


@register
class PoseGoal(Message):
    """Move the arm's TCP (the description's ``tcp_link``) to a world pose, as one
    joint-space segment; with ``frame``, the named end effector's frame instead (its name in
    the robot description: ``gripper`` its TCP, ``suction`` its pad: the pad face's centre,
    x its outward normal)."""

    tcp_to_world: NDArray  # float64 [4, 4]
    duration_s: float = 2.0
    torso_m: float | None = None  # fix the torso lift here for the solve (None: keep it)
    relative_to_base: bool = False  # the pose in the base's frame: see PathGoal
    frame: str | None = None  # an effector whose frame the pose is of (None: the TCP)

    def __post_init__(self) -> None:
        if self.tcp_to_world.shape != (4, 4) or self.tcp_to_world.dtype != "float64":
            raise ValueError("tcp_to_world must be float64 [4, 4]")
        check_transforms("tcp_to_world", self.tcp_to_world.numpy())
        if not (0.0 < self.duration_s <= 30.0):
            raise ValueError(f"duration_s must be in (0, 30], got {self.duration_s}")
        check_finite("torso_m", self.torso_m)
        _check_frame(self.frame)


# The longest path goal: 15 m of the 3 cm steps the motions use (the tidy-up's longest, the
# push over a box's edge, is under 100 poses).
MAX_PATH_POSES = 500


@register
class PathGoal(Message):
    """Move the TCP (or ``frame``'s: see PoseGoal) through world poses in order, as one
    motion: IK per pose (each seeded with the one before), one joint trajectory through all
    of them, at rest only at the end. Short steps between the poses keep the TCP near the
    straight line between them."""

    tcp_to_world: NDArray  # float64 [K, 4, 4]
    duration_s: float = 2.0
    torso_m: float | None = None
    # When the path cannot be followed from the arm's configuration now, solve it from its
    # end backwards: the arm may then change configuration on the way to the first pose (for
    # paths that start in free space, e.g. high above a tray).
    branch_from_end: bool = False
    # The poses given in the base's frame (as it stands when the goal arrives, where they are
    # solved); reaching them is checked in the base's frame at the end, so the base may drive
    # meanwhile (the hand then moves with it).
    relative_to_base: bool = False
    frame: str | None = None  # an effector whose frame the poses are of (None: the TCP)

    def __post_init__(self) -> None:
        shape = tuple(self.tcp_to_world.shape)
        if (
            len(shape) != 3
            or shape[1:] != (4, 4)
            or shape[0] < 1
            or self.tcp_to_world.dtype != "float64"
        ):
            raise ValueError(f"tcp_to_world must be float64 [K >= 1, 4, 4], got {list(shape)}")
        if shape[0] > MAX_PATH_POSES:
            raise ValueError(f"a path has at most {MAX_PATH_POSES} poses, got {shape[0]}")
        check_transforms("tcp_to_world", self.tcp_to_world.numpy())
        if not (0.0 < self.duration_s <= 60.0):
            raise ValueError(f"duration_s must be in (0, 60], got {self.duration_s}")
        check_finite("torso_m", self.torso_m)
        _check_frame(self.frame)


class EffectorAction(enum.Enum):
    GRIP = "grip"  # gripper: close to ``opening_m`` (0: on what is between); suction: on
    RELEASE = "release"  # gripper: open to ``opening_m`` (None: its widest); suction: off


@register
class EffectorCommand(Message):
    """Grip or release with one of the robot's end effectors (by its description's name)."""

    effector: str
    action: EffectorAction
    opening_m: float | None = None  # gripper: the finger gap to reach (see EffectorAction)
    duration_s: float = 0.8

    def __post_init__(self) -> None:
        if not isinstance(self.effector, str) or not self.effector:
            raise ValueError(f"effector must be a name, got {self.effector!r}")
        if not isinstance(self.action, EffectorAction):
            try:
                self.action = EffectorAction(self.action)
            except ValueError:
                known = [a.value for a in EffectorAction]
                raise ValueError(f"action must be one of {known}, got {self.action!r}") from None
        if self.opening_m is not None:
            if not (0.0 <= self.opening_m <= 0.3):
                raise ValueError(f"opening_m must be in [0, 0.3], got {self.opening_m}")
            if self.action is EffectorAction.RELEASE and self.opening_m == 0.0:
                raise ValueError("a release opens: opening_m must be > 0 (or None: widest)")
        if not (0.0 < self.duration_s <= 30.0):
            raise ValueError(f"duration_s must be in (0, 30], got {self.duration_s}")


class EffectorState(msgspec.Struct, kw_only=True):
    """An end effector as it is: whether it holds something, and its kind's own reading."""

    name: str
    kind: EffectorKind
    holding: bool = False  # gripper: the fingers stopped on something; suction: a seal
    opening_m: float | None = None  # gripper: the gap between the finger pads
    vacuum_kpa: float | None = None  # suction: the vacuum below ambient
    vacuum_on: bool | None = None  # suction: its tool output (the valve) as the sim reports


@register
class ArmReply(Message):
    ok: bool
    reason: str = ""
    position_error_m: float = 0.0  # TCP error after the move (from joint states and the URDF)
    effector: EffectorState | None = None  # the effector in use, after the move


@register
class ScriptRequest(Message):
    """A URScript program for the arm (``arm/script``; the subset of ``services.arm.urscript``)."""

    text: str
    filename: str = "program.script"

    def __post_init__(self) -> None:
        if len(self.text) > 100_000:
            raise ValueError(f"a program is at most 100000 characters, got {len(self.text)}")


@register
class ScriptReply(Message):
    """What a program did: ``ok``, or the error (``file:line:column: message``) it stopped at;
    its statements and motions, where the TCP ended (p[x, y, z, rx, ry, rz] in the arm's base
    frame), the tool outputs it left, its textmsg lines and the sim time it took."""

    ok: bool
    error: str = ""
    line: int = 0
    column: int = 0
    statements: int = 0
    motions: int = 0
    motions_done: int = 0
    final_tcp_pose: list[float] = []
    tool_outputs: dict[str, bool] = {}
    messages: list[str] = []
    sim_s: float = 0.0
