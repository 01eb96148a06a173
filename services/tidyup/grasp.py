"""Grasp pose estimation from an object's point cloud (depth + mask), for a parallel gripper.

Method (a top grasp, which the Fetch reaches for everything in the tidy-up set):

1. Heights above the support plane; the top is the 98th percentile (robust to stray points).
2. The object's footprint is the points' XY; its principal axes come from the minimum-area
   rectangle of the XY convex hull (OpenCV). The fingers close along the **short** side, so
   the grasp width is the footprint's short extent: an upright can across its diameter, an
   upright box across its thickness, a lying can or bottle across its diameter (the short
   side of a lying cylinder's footprint).
3. The TCP goes to the footprint rectangle's centre, ``depth`` below the top (half the height
   at most, and no lower than ``min_tcp_height_m`` above the support so the fingertips stay
   off it), with the approach axis pointing down.
4. It is refused, with the reason, when the width plus clearance exceeds the opening.

Posture adjustments: :func:`plan_adjustment` (a grasp across a lying object, turned base face
down: the paper's Fig. 6) and, for an object too wide for that, :func:`plan_tip` (a push over
its base face's edge with the closed fingers).

The gripper frame: x = approach (pointing down for a top grasp), y = the fingers' closing
axis, z = x × y. ``yaw_rad`` is the world heading of the closing axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from services.perception.pointcloud import Plane
from services.skills.motions import top_down_pose


class GraspError(ValueError):
    """No feasible grasp for this object (the message says why)."""


@dataclass(kw_only=True, frozen=True)
class GraspConfig:
    max_opening_m: float = 0.14
    clearance_m: float = 0.02  # opening beyond the width before closing
    # Fetch: the finger pads reach 31 mm either side of the TCP along the approach; the palm
    # starts 32 mm behind it. 20 mm below the top keeps the palm 12 mm off the object (at
    # 28 mm, 4 mm: an object shifting in the fingers met the palm, and the squeezed contact
    # threw it metres away).
    depth_m: float = 0.020  # TCP below the object's top
    min_tcp_height_m: float = 0.025  # TCP above the support (fingertips off the floor/tray)
    min_points: int = 30
    # The closed fingers as a pusher: their front faces 13 mm either side of the TCP across
    # the closing axis, their ends 31 mm beyond it along the approach.
    finger_half_width_m: float = 0.013
    finger_tip_m: float = 0.031


@dataclass(kw_only=True, frozen=True)
class TopGrasp:
    position_m: np.ndarray  # TCP in the world
    yaw_rad: float  # world heading of the fingers' closing axis
    width_m: float  # object extent between the fingers
    length_m: float  # footprint extent along the fingers (the other side)
    height_m: float  # object top above the support
    tcp_height_m: float  # TCP above the support (= above the object's bottom)
    opening_m: float  # finger gap to open to before descending

    def tcp_to_world(self, position_m: np.ndarray | None = None, yaw_rad: float | None = None):
        """The TCP pose (4x4): approach down, closing axis at ``yaw_rad``."""
        return top_down_pose(
            self.position_m if position_m is None else position_m,
            self.yaw_rad if yaw_rad is None else yaw_rad,
        )


def wrap_half_turn(angle: float) -> float:
    """An angle in [-pi/2, pi/2): a parallel gripper is the same turned by a half turn."""
    return (angle + math.pi / 2) % math.pi - math.pi / 2


def plan_top_grasp(
    points_world: np.ndarray, support: Plane, config: GraspConfig | None = None
) -> TopGrasp:
    cfg = config or GraspConfig()
    pts = np.asarray(points_world, float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < cfg.min_points:
        raise GraspError(f"need at least {cfg.min_points} points [N, 3], got {pts.shape}")
    if abs(float(support.normal[2])) < 0.95:
        raise GraspError("the support plane is not horizontal: no top grasp")
    heights = support.height_m(pts)
    top = float(np.percentile(heights, 98))
    if top <= 0.005:
        raise GraspError(f"object is {top * 1000:.0f} mm tall: nothing to grasp")
    (cx, cy), (w, h), angle_deg = cv2.minAreaRect(pts[:, :2].astype(np.float32))
    # OpenCV: side w lies along angle_deg; the fingers close along the short side.
    axis = math.radians(angle_deg) if w <= h else math.radians(angle_deg) + math.pi / 2
    width, length = (w, h) if w <= h else (h, w)
    if width + cfg.clearance_m > cfg.max_opening_m:
        raise GraspError(
            f"object is {width * 1000:.0f} mm across its narrowest side; the gripper opens "
            f"{cfg.max_opening_m * 1000:.0f} mm (with {cfg.clearance_m * 1000:.0f} mm clearance)"
        )
    tcp_h = max(top - min(cfg.depth_m, top / 2), cfg.min_tcp_height_m)
    support_z = -support.offset_m / float(support.normal[2])  # plane height under (0, 0)
    base_xy = np.array([cx, cy])
    z_under = support_z - float(support.normal[:2] @ base_xy) / float(support.normal[2])
    return TopGrasp(
        position_m=np.array([cx, cy, z_under + tcp_h]),
        yaw_rad=wrap_half_turn(axis),
        width_m=float(width),
        length_m=float(length),
        height_m=top,
        tcp_height_m=tcp_h,
        opening_m=min(cfg.max_opening_m, float(width) + cfg.clearance_m),
    )


@dataclass(kw_only=True, frozen=True)
class Adjustment:
    """A posture adjustment (the tidy-up paper's Fig. 6) for an object whose base face points
    sideways: a top grasp across the object (at the middle of its full-width part; the paper
    grasps the end away from the base face), a quarter turn about the fingers' closing axis
    that points the base face down, and a set-down where it lay."""

    grasp: TopGrasp
    base_normal_xy: np.ndarray  # horizontal unit vector of the base face's outward normal
    drop_m: float  # TCP to the base face, along the normal (the TCP height after the turn)
    center_xy: np.ndarray  # where to set it down: its footprint centre
    lift_m: float  # lift before turning, so the swinging base end clears the floor
    set_down_clearance_m: float = 0.008

    def turned_pose(
        self,
        heading_rad: float,
        at_xy: np.ndarray | None = None,
        support_z_m: float | None = None,
    ) -> np.ndarray:
        """The TCP pose after the turn, approach axis along ``heading_rad`` (the robot's), with
        the object standing at ``at_xy`` on a support at ``support_z_m`` (default: where it
        lay)."""
        g = self.grasp.tcp_to_world()
        n = np.array([*self.base_normal_xy, 0.0])
        down = np.array([0.0, 0.0, -1.0])
        axis = np.cross(n, down)
        axis /= np.linalg.norm(axis)
        q1 = _axis_angle(axis, math.pi / 2)  # n -> down
        approach = q1 @ g[:3, 0]
        psi = heading_rad - math.atan2(approach[1], approach[0])
        q = _axis_angle(np.array([0.0, 0.0, 1.0]), psi) @ q1
        t = np.eye(4)
        t[:3, :3] = q @ g[:3, :3]
        xy = self.center_xy if at_xy is None else np.asarray(at_xy, float)
        z = self.support_z_m if support_z_m is None else support_z_m
        t[:3, 3] = [*xy, z + self.drop_m + self.set_down_clearance_m]
        return t

    @property
    def support_z_m(self) -> float:
        return float(self.grasp.position_m[2] - self.grasp.tcp_height_m)

    def turned_points(self, points_world: np.ndarray, turned_pose: np.ndarray) -> np.ndarray:
        """Where the points of the object seen lying go when the hand holding it by
        ``grasp`` is at ``turned_pose``: where to look for it after the set-down. Its centre
        there is not the TCP's point: the grasp is at one end, and the lying object's height
        turns into a horizontal offset (62 mm for a stood-up cracker box, whose far end a look
        13 cm around the TCP's point cut off, so its mask came out 148 mm long, not 160)."""
        motion = turned_pose @ np.linalg.inv(self.grasp.tcp_to_world())
        pts = np.asarray(points_world, float)
        return pts @ motion[:3, :3].T + motion[:3, 3]


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def _is_sideways(n: np.ndarray) -> bool:
    return bool(np.linalg.norm(n[:2]) >= 0.7 * np.linalg.norm(n))


@dataclass(frozen=True)
class _Lying:
    """A lying object's points along its base face's (horizontal) normal and across it, and
    their robust extents: 1st-99th percentile along, 2nd-98th across."""

    n_xy: np.ndarray
    perp: np.ndarray
    along: np.ndarray
    across: np.ndarray
    lo: float
    hi: float
    a_lo: float
    a_hi: float

    @classmethod
    def of(cls, pts: np.ndarray, n: np.ndarray) -> _Lying:
        n_xy = n[:2] / np.linalg.norm(n[:2])
        perp = np.array([-n_xy[1], n_xy[0]])
        along, across = pts[:, :2] @ n_xy, pts[:, :2] @ perp
        return cls(
            n_xy=n_xy,
            perp=perp,
            along=along,
            across=across,
            lo=float(np.percentile(along, 1)),
            hi=float(np.percentile(along, 99)),
            a_lo=float(np.percentile(across, 2)),
            a_hi=float(np.percentile(across, 98)),
        )


def plan_adjustment(
    points_world: np.ndarray,
    support: Plane,
    base_normal: np.ndarray,
    config: GraspConfig | None = None,
    end_margin_m: float = 0.025,
    min_drop_m: float = 0.06,
) -> Adjustment:
    cfg = config or GraspConfig()
    pts = np.asarray(points_world, float)
    n = np.asarray(base_normal, float)
    if not _is_sideways(n):
        raise GraspError("the base face already points up or down: turn about z is not needed")
    ly = _Lying.of(pts, n)
    n_xy, perp, along, across = ly.n_xy, ly.perp, ly.along, ly.across
    lo, hi, a_lo, a_hi = ly.lo, ly.hi, ly.a_lo, ly.a_hi
    width = a_hi - a_lo
    if width + cfg.clearance_m > cfg.max_opening_m:
        raise GraspError(f"object is {width * 1000:.0f} mm across: wider than the gripper opens")
    length = hi - lo
    # Near the end away from the base face, but on the object's full width: a bottle's cap
    # (narrow) is skipped, the fingers close on its body.
    start = lo
    for b in np.arange(lo, hi, 0.01):
        sel = (along >= b) & (along < b + 0.01)
        if sel.sum() >= 5 and np.ptp(across[sel]) >= 0.8 * width:
            start = float(b)
            break
    # At the middle of that full-width part, not at its end as in the paper's Fig. 6: two
    # finger pads hold little torque about the closing axis, and a grip at the end of a
    # chips can let it pivot 15 deg in the fingers during the quarter turn (it fell when let
    # go). The TCP stays at least ``min_drop_m`` above the base face, so the palm, level with
    # the TCP after the turn, clears the support.
    grip_along = max(start + end_margin_m, 0.5 * (start + hi))
    grip_along = min(grip_along, max(hi - min_drop_m, start + end_margin_m))
    xy = grip_along * n_xy + 0.5 * (a_lo + a_hi) * perp
    heights = support.height_m(pts)
    top = float(np.percentile(heights, 98))
    tcp_h = max(top - min(cfg.depth_m, top / 2), cfg.min_tcp_height_m)
    support_z = float((-support.offset_m - support.normal[:2] @ xy) / support.normal[2])
    # Not wrapped: of the two closing-axis headings (the same grasp for a parallel gripper),
    # the one along n x down, about which the quarter turn points the base face down, leaves
    # the gripper's z axis pointing down after the turn rather than up.
    closing_yaw = math.atan2(perp[1], perp[0])
    grasp = TopGrasp(
        position_m=np.array([xy[0], xy[1], support_z + tcp_h]),
        yaw_rad=closing_yaw,
        width_m=width,
        length_m=length,
        height_m=top,
        tcp_height_m=tcp_h,
        opening_m=min(cfg.max_opening_m, width + cfg.clearance_m),
    )
    drop = hi - grip_along
    centre = 0.5 * (lo + hi) * n_xy + 0.5 * (a_lo + a_hi) * perp
    return Adjustment(
        grasp=grasp,
        base_normal_xy=n_xy,
        drop_m=drop,
        center_xy=centre,
        lift_m=drop + 0.05,
    )


@dataclass(kw_only=True, frozen=True)
class Tip:
    """A non-prehensile posture adjustment for an object too wide to grasp across where it
    lies (a cracker box on its wide face, 160 mm across for a 140 mm gripper): the closed
    fingers, pointing down, press on the face away from the base face and push it up and over
    the base face's bottom edge, which stays on the support as the pivot (the push follows the
    arc the pressed point takes about that edge), until the object stands on its base face.

    Friction at the fingers is what lifts it: pushed level at its top edge, a box 160 mm long
    and 60 mm high starts tipping at a push of 1.33 m g but slides at 1.25 m g on the floor
    (friction 1.5 against 1.0); the fingers moving up along the face add a lift that makes it
    tip (a kinematic finger on this arc stood the cracker box up in a bare physics check)."""

    pivot_m: np.ndarray  # the base face's bottom edge, at its middle, on the support
    push_xy: np.ndarray  # horizontal unit vector: the push (the base face's outward normal)
    length_m: float  # along the push: the side that ends up vertical
    height_m: float  # as it lies
    yaw_rad: float  # closing axis heading (across the push: the fingers' fronts push)
    contact_height_m: float
    # How far inside the face the pushed point is aimed, reached over the first ramp_deg:
    # the arm's drives press with what that costs them, and the fingers' friction with the
    # press is what lifts (aimed 6 mm in, the fingers slid up the face of a box that stayed
    # down in 2 of 7 pushes).
    inset_m: float = 0.015
    ramp_deg: float = 10.0
    end_deg: float = 88.0  # the turn at which the push stops (90: standing)

    def contact_m(self, theta_rad: float, inset_m: float | None = None) -> np.ndarray:
        """The point of the face ``inset_m`` inside it (default: the push's), with the
        object turned ``theta_rad`` about the pivot; a negative inset lies out of the face."""
        x = -self.length_m + (self.inset_m if inset_m is None else inset_m)
        z = self.contact_height_m
        c, s = math.cos(theta_rad), math.sin(theta_rad)
        u, w = x * c + z * s, -x * s + z * c
        return self.pivot_m + np.array([*(u * self.push_xy), w])

    def tcp_m(self, contact_m: np.ndarray, config: GraspConfig) -> np.ndarray:
        """The TCP that puts the fingers' front bottom edge on ``contact_m``."""
        return contact_m + np.array(
            [*(-config.finger_half_width_m * self.push_xy), config.finger_tip_m]
        )

    def arc(
        self, config: GraspConfig, yaw_rad: float | None = None, step_deg: float = 4.0
    ) -> list[np.ndarray]:
        """TCP poses (4x4) of the push, from the fingers touching the face of the object
        lying to ``end_deg``; the closing axis at ``yaw_rad`` (default the plan's, across the
        push: turned half a turn, the same for the fingers)."""
        n = max(2, math.ceil(self.end_deg / step_deg))
        return [
            top_down_pose(
                self.tcp_m(
                    self.contact_m(math.radians(a), self.inset_m * min(1.0, a / self.ramp_deg)),
                    config,
                ),
                self.yaw_rad if yaw_rad is None else yaw_rad,
            )
            for a in np.linspace(0.0, self.end_deg, n + 1)[1:]
        ]

    def away_xyz(self, distance_m: float) -> np.ndarray:
        """Out of the face the push ended on, along its normal, by ``distance_m``."""
        t = math.radians(self.end_deg)
        normal = np.array([*(-math.cos(t) * self.push_xy), math.sin(t)])
        return self.contact_m(t) + distance_m * normal

    @property
    def standing_xy(self) -> np.ndarray:
        """Where the object's footprint centre should be once it stands on its base face."""
        return self.pivot_m[:2] - 0.5 * self.height_m * self.push_xy


def plan_tip(
    points_world: np.ndarray,
    support: Plane,
    base_normal: np.ndarray,
    config: GraspConfig | None = None,
    contact_height_m: float = 0.025,
) -> Tip | None:
    """A :class:`Tip` for an object lying with its base face sideways that the fingers cannot
    close across (perpendicular to the base face's normal), lower than it is long along that
    normal; None when a grasp across it fits (:func:`plan_adjustment`) or it is not lying."""
    cfg = config or GraspConfig()
    pts = np.asarray(points_world, float)
    n = np.asarray(base_normal, float)
    if len(pts) < cfg.min_points or not _is_sideways(n):
        return None
    ly = _Lying.of(pts, n)
    height = float(np.percentile(support.height_m(pts), 98))
    length = ly.hi - ly.lo
    if (ly.a_hi - ly.a_lo) + cfg.clearance_m <= cfg.max_opening_m or height >= 0.8 * length:
        return None
    n_xy = ly.n_xy
    xy = ly.hi * n_xy + 0.5 * (ly.a_lo + ly.a_hi) * ly.perp
    z = float((-support.offset_m - support.normal[:2] @ xy) / support.normal[2])
    return Tip(
        pivot_m=np.array([xy[0], xy[1], z]),
        push_xy=n_xy,
        length_m=length,
        height_m=height,
        yaw_rad=wrap_half_turn(math.atan2(ly.perp[1], ly.perp[0])),
        contact_height_m=min(contact_height_m, 0.5 * height),
    )


def stamp_footprint(
    shape: tuple[int, int],
    object_mask: np.ndarray,
    ref_px: tuple[float, float],
    x_px: float,
    y_px: float,
    yaw_rad: float,
) -> np.ndarray:
    """The object mask turned by ``yaw_rad`` (+x towards +y, as the packer turns it) about its
    reference point ``ref_px`` and moved so that point lands on (x_px, y_px), in ``shape``."""
    m = cv2.getRotationMatrix2D((float(ref_px[0]), float(ref_px[1])), -math.degrees(yaw_rad), 1.0)
    m[:, 2] += [x_px - ref_px[0], y_px - ref_px[1]]
    out = cv2.warpAffine(
        object_mask.astype(np.uint8), m, (shape[1], shape[0]), flags=cv2.INTER_NEAREST
    )
    return out.astype(bool)
