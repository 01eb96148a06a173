"""The stock task's CHECK step: after a placement the wrist camera looks at what was just put on
the shelf, and the robot decides from the pixels whether each item stands where the layout
puts it, upright.

The view: a rice ball's label (its front, the marker face) looks out of the board, and a row is
filled from the back, so the item just placed is the row's front one and nothing hides its
label. The camera stands ``distance_m`` before and above it (``elevation_deg`` above the
horizontal), looking at the label; the wrist camera looks along the approach, so the TCP's pose
follows from the camera's through the hand's fixed camera mount (:func:`tcp_to_camera`). The
markers query (store paper II.C.2: the frames of a window, DBSCAN, the 2 sigma filter) locates
the products of the type from their printed markers; each slot is then matched with the
nearest one located (:func:`check_slots`); where one looks off, a second look over a longer
window decides. Items of a group behind the front one are hidden by it and are not checked
(``seen`` False, ``ok`` None).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from services.arm.kinematics import Chain
from services.perception.messages import LocatedProduct
from services.robots.description import RobotDescription
from services.world.display import Slot

CAMERA_LINK = "wrist_camera_optical_link"  # OpenCV axes: z forward, x right, y down
# A view the arm stops short of by this much still takes the items in (the frames carry the
# camera's pose as it is): the view of a row's deepest slot stopped 14 mm short each time.
VIEW_SLACK_M = 0.03


@dataclass(frozen=True, kw_only=True)
class CheckConfig:
    distance_m: float = 0.50  # the camera to the item's label
    elevation_deg: float = 45.0  # the view's above the horizontal
    aim_up_m: float = 0.05  # the aim above the slot's point (the item's frame, at its bottom)
    # The markers query's window of the camera's frames (paper: 3 s, for a product's pose to
    # grasp it): to tell on a slot from off it, four frames (a 1440 x 1080 wrist frame takes
    # ~1.5 s to render on 2 cores).
    window_s: float = 0.5
    max_frames: int = 4
    # Where a slot looks off, a second, longer look before it is said to be (four frames let
    # a small marker's flipped pose through now and then: a ball on its slot seen 52 deg
    # tilted, 12 mm off).
    confirm_window_s: float = 2.0
    confirm_max_frames: int = 12
    tolerance_m: float = 0.010  # an item this near its slot, horizontally, is on it
    max_tilt_deg: float = 10.0  # and upright within this


@dataclass(frozen=True, kw_only=True)
class SlotCheck:
    row: int
    index: int
    seen: bool  # the slot was in view (the group's front item)
    ok: bool | None  # None: not seen
    item: str | None = None  # the product located nearest (within 50 mm)
    distance_mm: float | None = None  # from the slot, horizontally (None: none located)
    tilt_deg: float | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def tcp_to_camera(model: RobotDescription) -> np.ndarray:
    """The wrist camera's optical frame in the TCP's (4 x 4; fixed: the hand's mount)."""
    joints = [*model.base_joints, *model.arm_joints]
    cam = Chain.from_urdf(model.urdf_path(), model.root_link, CAMERA_LINK, joints)
    tcp = Chain.from_urdf(model.urdf_path(), model.root_link, model.tcp_link, joints)
    q = dict(model.stow_pose)
    return np.linalg.inv(tcp.fk(q)[0]) @ cam.fk(q)[0]


def camera_view(
    target: np.ndarray, facing_xy: np.ndarray, cfg: CheckConfig, roll_deg: float = 0.0
) -> np.ndarray:
    """The camera's pose (OpenCV axes, world) ``cfg.distance_m`` from ``target`` along the
    horizontal ``facing_xy`` and up by ``cfg.elevation_deg``, looking at it; the image's down
    the world's down as far as it can be, then turned by ``roll_deg`` about the view."""
    f = np.array([facing_xy[0], facing_xy[1], 0.0], float)
    n = np.linalg.norm(f)
    if n < 1e-9:
        raise ValueError("facing_xy must be a horizontal direction, not zero")
    f /= n
    e = math.radians(cfg.elevation_deg)
    up = np.array([0.0, 0.0, 1.0])
    centre = np.asarray(target, float) + cfg.distance_m * (math.cos(e) * f + math.sin(e) * up)
    z = (np.asarray(target, float) - centre) / cfg.distance_m
    y = -up - z * float(-up @ z)
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    r = math.radians(roll_deg)
    roll = np.array([[math.cos(r), -math.sin(r), 0.0], [math.sin(r), math.cos(r), 0.0], [0, 0, 1]])
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, y, z]) @ roll
    pose[:3, 3] = centre
    return pose


def view_target(slots: list[Slot], cfg: CheckConfig) -> np.ndarray:
    """The point to look at: above the group's front slot (the lowest index: nearest the
    board's front, where the row's items' labels look)."""
    front = min(slots, key=lambda s: s.index)
    return np.asarray(front.world_xyz_m, float) + np.array([0.0, 0.0, cfg.aim_up_m])


def _tilt_deg(product_to_world: np.ndarray) -> float:
    return math.degrees(math.acos(float(np.clip(product_to_world[2, 2], -1.0, 1.0))))


def check_slots(
    located: list[LocatedProduct], slots: list[Slot], cfg: CheckConfig
) -> list[SlotCheck]:
    """Each of ``slots`` (one group, consecutive in a row) against the products located: the
    front one must have a product of its type within ``tolerance_m``, upright; the others are
    hidden behind it."""
    front = min(slots, key=lambda s: s.index)
    out = []
    for s in sorted(slots, key=lambda s: s.index):
        if s is not front:
            out.append(SlotCheck(row=s.row, index=s.index, seen=False, ok=None))
            continue
        target = np.asarray(s.world_xyz_m[:2], float)
        poses = [p.product_to_world.numpy() for p in located if p.type == s.type]
        names = [p.name for p in located if p.type == s.type]
        dists = [float(np.linalg.norm(t[:2, 3] - target)) for t in poses]
        if not dists:
            out.append(SlotCheck(row=s.row, index=s.index, seen=True, ok=False))
            continue
        i = int(np.argmin(dists))
        d, tilt = dists[i], _tilt_deg(poses[i])
        out.append(
            SlotCheck(
                row=s.row,
                index=s.index,
                seen=True,
                ok=d <= cfg.tolerance_m and tilt <= cfg.max_tilt_deg,
                item=names[i] if d <= 0.05 else None,
                distance_mm=d * 1e3,
                tilt_deg=tilt,
            )
        )
    return out
