"""The calibration target and where the calibration happens, from configuration only (the
scene file, the catalog): nothing here reads the simulator.

The target is the catalog's ``calibration_bar``: a bar the gripper holds by one end, a plate
across its middle with a 4x4 ArUco marker on top. It waits on the table under the fixed
camera's container, beside the container, its near end out over the table's edge (so the
fingers reach below the bar and the palm stays clear of the container's wall). The robot
stands before the table's side that faces its start, holds the bar top-down with the bar
pointing away from the arm, and shows the marker to the camera over the container.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from services.calibration.rigid import CalibrationError
from services.common.geometry import rot_y, rot_z
from services.world.spec import (
    CameraSpec,
    Furniture,
    FurnitureKind,
    ObjectModel,
    Scene,
    Shape,
    load_catalog,
    scene_path,
)

TARGET_TYPE = "calibration_bar"
TARGET_NAME = "calibration_bar"
GRIP_FROM_END_M = 0.020  # the grip's centre from the bar's near end
OVERHANG_M = 0.060  # the near end beyond the table's edge
BASE_CLEARANCE_M = 0.08  # the robot's chassis front to the table's edge
CHASSIS_HALF_LENGTH_M = 0.30  # (services/robots/compose.py CHASSIS)
MARKER_PROUD_M = 0.0005  # a marker quad stands off its face (services/sim/world.py)


@dataclass(frozen=True, kw_only=True)
class TargetDesign:
    """The bar's geometry in its own frame (x along the bar, z up, origin at its centre)."""

    length_m: float
    height_m: float
    marker_side_m: float
    marker_dictionary: str
    marker_z_m: float  # the marker's centre above the bar's centre

    @classmethod
    def from_catalog(cls, model: ObjectModel | None = None) -> TargetDesign:
        model = model or load_catalog().objects.get(TARGET_TYPE)
        if model is None:
            raise CalibrationError(f"the catalog has no {TARGET_TYPE!r} (scenes/catalog.yaml)")
        bar = model.parts[0]
        if bar.shape is not Shape.BOX or not model.markers:
            raise CalibrationError(f"{TARGET_TYPE}: a box bar with a marker on top is needed")
        top = max(p.xyz_m[2] + p.size_m[2] / 2 for p in model.parts if p.size_m is not None)
        marker = model.markers[0]
        return cls(
            length_m=bar.size_m[0],
            height_m=bar.size_m[2],
            marker_side_m=marker.side_m,
            marker_dictionary=marker.dictionary,
            marker_z_m=top + MARKER_PROUD_M,
        )

    @property
    def grip_to_marker_m(self) -> float:
        """Along the bar, from the grip's centre to the marker's centre."""
        return self.length_m / 2 - GRIP_FROM_END_M

    def marker_in_tcp(self) -> np.ndarray:
        """The marker's centre in the TCP frame (x the approach, down; y the closing axis; z
        = x cross y, back along the bar) with the TCP on the bar's centre line at the grip:
        the design's offset (where the grasp really left the bar, the calibration finds)."""
        return np.array([-self.marker_z_m, 0.0, -self.grip_to_marker_m])


def top_down_tcp(bar_yaw_rad: float) -> np.ndarray:
    """The TCP's rotation holding the bar from above with the bar pointing along
    ``bar_yaw_rad`` (world): x down, z back along the bar, y = z cross x."""
    along = np.array([math.cos(bar_yaw_rad), math.sin(bar_yaw_rad), 0.0])
    x = np.array([0.0, 0.0, -1.0])
    z = -along
    return np.stack([x, np.cross(z, x), z], axis=1)


@dataclass(frozen=True, kw_only=True)
class Site:
    """Where a fixed camera's calibration happens (world frame, from the scene file)."""

    camera: CameraSpec
    container: Furniture
    container_center_xy_m: np.ndarray
    container_yaw_rad: float
    container_top_z_m: float  # the walls' top
    table_top_z_m: float
    base_pose: tuple[float, float, float]  # where the robot stands (x, y, yaw)
    target_placement: dict  # the scene object (support frame) for the bar
    grip_xy_m: np.ndarray  # the grip's centre where the bar waits (nominal)
    grip_z_m: float  # the TCP's height gripping it: the bar's centre line
    bar_yaw_rad: float  # where the bar points as it waits (world)


def fixed_camera(scene: Scene, camera: str) -> CameraSpec:
    fixed = {c.name: c for c in scene.cameras}
    if camera in fixed:
        return fixed[camera]
    on_robot = [c.name for c in scene.robot.cameras]
    if camera in on_robot:
        raise CalibrationError(
            f"camera {camera!r} rides on the robot; calibrate a fixed camera "
            f"(this scene's: {', '.join(fixed) or 'none'})"
        )
    raise CalibrationError(
        f"no camera {camera!r} in scene {scene.name!r} (fixed cameras: "
        f"{', '.join(fixed) or 'none'}; on the robot: {', '.join(on_robot) or 'none'})"
    )


def _frame(f: Furniture, parent: dict[str, Furniture]) -> tuple[np.ndarray, float, float]:
    """A furniture's centre, yaw and base height in the world (as the sim places them)."""
    centre, yaw, base_z = np.array([f.pose.x_m, f.pose.y_m]), math.radians(f.pose.yaw_deg), 0.0
    if f.support is not None:
        below = parent[f.support]
        c, y, z = _frame(below, parent)
        centre = c + rot_z(y)[:2, :2] @ centre
        yaw += y
        base_z = z + below.size_m[2]
    return centre, yaw, base_z


def calibration_site(scene: Scene, camera: str) -> Site:
    """The container under ``camera`` (the one nearest its optical axis), the table it
    stands on, where the bar waits on that table and where the robot stands."""
    cam = fixed_camera(scene, camera)
    by_name = {f.name: f for f in scene.furniture}
    looks_at = np.asarray(cam.look_at_m or cam.pose.xyz_m, float)[:2]
    containers = [f for f in scene.furniture if f.kind is FurnitureKind.CONTAINER]
    if not containers:
        raise CalibrationError(f"scene {scene.name!r} has no container for {camera!r} to watch")
    frames = {f.name: _frame(f, by_name) for f in containers}
    box = min(containers, key=lambda f: np.linalg.norm(frames[f.name][0] - looks_at))
    c_xy, c_yaw, c_base = frames[box.name]
    table = by_name.get(box.support or "")
    if table is None or table.kind is not FurnitureKind.TABLE:
        raise CalibrationError(f"container {box.name!r} must stand on a table (support:)")
    t_xy, t_yaw, _ = _frame(table, by_name)
    tw, td, th = table.size_m
    # The table's side facing the robot's start, in the table's frame (-y or +y, -x or +x).
    start = np.array([scene.robot.base.x_m, scene.robot.base.y_m])
    local = rot_z(-t_yaw)[:2, :2] @ (start - t_xy)
    axis = 0 if abs(local[0]) / tw > abs(local[1]) / td else 1
    side = math.copysign(1.0, local[axis])
    half = (tw / 2, td / 2)
    stand = np.zeros(2)
    stand[axis] = side * (half[axis] + BASE_CLEARANCE_M + CHASSIS_HALF_LENGTH_M)
    base_xy = t_xy + rot_z(t_yaw)[:2, :2] @ stand
    toward = np.zeros(2)
    toward[axis] = -side  # from the stand across the table (the table's frame)
    away_local = math.atan2(toward[1], toward[0])
    # The bar along that axis, pointing away from the robot, in the strip between the
    # container and the table's edge on the table frame's negative other axis; its near
    # end out over the table's edge.
    other = 1 - axis
    container_local = rot_z(-t_yaw)[:2, :2] @ (c_xy - t_xy)
    c_half = np.array(box.size_m[:2]) / 2
    if abs(math.sin(c_yaw - t_yaw)) > 0.5:
        c_half = c_half[::-1]
    strip_inner = container_local[other] - c_half[other]
    strip_outer = -half[other]
    design = TargetDesign.from_catalog()
    if strip_inner - strip_outer < 0.075:
        raise CalibrationError(
            f"table {table.name!r} has no 75 mm strip beside {box.name!r} for the bar"
        )
    bar_local = np.zeros(2)
    bar_local[other] = (strip_inner + strip_outer) / 2
    near_end = side * (half[axis] + OVERHANG_M)
    bar_local[axis] = near_end - side * design.length_m / 2
    grip_local = bar_local.copy()
    grip_local[axis] = near_end - side * GRIP_FROM_END_M
    placement = {
        "type": TARGET_TYPE,
        "name": TARGET_NAME,
        "support": table.name,
        "pose": {
            "x_m": round(float(bar_local[0]), 4),
            "y_m": round(float(bar_local[1]), 4),
            "yaw_deg": round(math.degrees(away_local), 3),
        },
        "posture": "default",
    }
    return Site(
        camera=cam,
        container=box,
        container_center_xy_m=c_xy,
        container_yaw_rad=c_yaw,
        container_top_z_m=c_base + box.size_m[2],
        table_top_z_m=th,
        base_pose=(float(base_xy[0]), float(base_xy[1]), float(t_yaw + away_local)),
        target_placement=placement,
        grip_xy_m=t_xy + rot_z(t_yaw)[:2, :2] @ grip_local,
        grip_z_m=th + design.height_m / 2,
        bar_yaw_rad=t_yaw + away_local,
    )


def scene_with_target(scene_name_or_path: str, site: Site) -> str:
    """The scene file's text with the bar added as its last object (the other objects, their
    jitter and their marker ids stay as they are)."""
    data = yaml.safe_load(Path(scene_path(scene_name_or_path)).read_text(encoding="utf-8"))
    if any(o.get("type") == TARGET_TYPE for o in data.get("objects", [])):
        return yaml.safe_dump(data, sort_keys=False)
    data.setdefault("objects", []).append(site.target_placement)
    return yaml.safe_dump(data, sort_keys=False)


def show_poses(
    n: int,
    site: Site,
    *,
    arm_xy_m: np.ndarray,
    heights_m: tuple[float, float] = (0.62, 0.78),
    reach_xy_m: tuple[float, float] = (0.13, 0.08),
    yaw_deg: float = 60.0,
    tilt_deg: float = 0.0,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` marker goals over the container (position, bar rotation), spread by a Halton
    sequence: the marker within ``reach_xy_m`` of the container's centre (its own axes) at
    ``heights_m``, the bar turned by up to ``yaw_deg`` from pointing away from the arm and
    tilted by up to ``tilt_deg`` about the closing axis and about itself (the turns let the
    marker's offset on the tool be found), in the order of the turn. Returns (marker xyz,
    TCP rotation) pairs."""
    if n < 1:
        raise CalibrationError(f"need at least one pose, got {n}")
    out = []
    c, s = math.cos(site.container_yaw_rad), math.sin(site.container_yaw_rad)
    for i in range(n):
        u = [_halton(i + 1, b) * 2 - 1 for b in (2, 3, 5, 7, 11, 13)]
        lx, ly = u[0] * reach_xy_m[0], u[1] * reach_xy_m[1]
        xy = site.container_center_xy_m + np.array([c * lx - s * ly, s * lx + c * ly])
        z = heights_m[0] + (u[2] + 1) / 2 * (heights_m[1] - heights_m[0])
        away = math.atan2(xy[1] - arm_xy_m[1], xy[0] - arm_xy_m[0])
        r = top_down_tcp(away + math.radians(yaw_deg * u[3]))
        # Tilts in the TCP's own axes: about the closing axis (y) and along the bar (z).
        # (Of the designs measured, this one's first poses tilt mostly one way; designs
        # that tilt every way at every pose count put the camera 2-3 times farther off:
        # the bar turns a little in the fingers, differently as the load changes.)
        r = r @ rot_y(math.radians(tilt_deg * u[4])) @ rot_z(math.radians(tilt_deg * u[5]))
        out.append((u[3], np.array([xy[0], xy[1], z]), r))
    # In the order of the bar's turn: the wrist turns one way, a little at each pose.
    return [(p, r) for _, p, r in sorted(out, key=lambda o: o[0])]


def _halton(i: int, base: int) -> float:
    f, r = 1.0, 0.0
    while i > 0:
        f /= base
        r += f * (i % base)
        i //= base
    return r
