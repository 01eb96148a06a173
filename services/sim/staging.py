"""Staging the robot in a built world for a picture: where the base stands, where the head looks.

Perception never moves the robot: the CLI, the benchmarks and the tests that render one frame
ask the sim to teleport the base to a viewpoint (the search area, a tray, one object) and aim
the head camera, then hand only the rendered frame to ``services.perception``.

SAPIEN loads slowly: this module imports the sim when a function needs it, so the CLI can
import it at start-up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import msgspec
import numpy as np

if TYPE_CHECKING:
    from services.camera.driver import RGBD, CameraDriver
    from services.sim.world import World
    from services.world.spec import CameraSpec, ObjectPlacement, Scene

TRAY_STANDOFF_M = 0.7  # base centre to tray centre when looking at the tray
# Base centre to search-area centre: home_tidyup's start pose, from where the head camera sees
# the whole 0.55 x 0.9 m area.
SEARCH_STANDOFF_M = 1.15
SETTLE_S = 0.5  # physics time for dropped objects to come to rest


def set_robot_joints(world: World, values: dict[str, float]) -> None:
    """Teleport joints (base, head...) and make the drives hold the new positions."""
    robot = world.robot
    q = robot.qpos().copy()
    for name, v in values.items():
        q[robot.index(name)] = v
    robot.articulation.set_qpos(q)
    robot.articulation.set_qvel(np.zeros_like(q))
    robot.targets[:] = q


def aim_head(world: World, target_m: np.ndarray, camera_link: str | None = None) -> None:
    """Pan and tilt the head so the camera's optical axis passes through ``target_m`` (by
    default the robot's head camera)."""
    robot = world.robot
    camera_link = camera_link or robot.description.head_camera_link
    pan_joint, tilt_joint = robot.description.head_joints
    model = robot.articulation.create_pinocchio_model()
    link = [lk.name for lk in robot.articulation.get_links()].index(camera_link)
    pan, tilt = robot.index(pan_joint), robot.index(tilt_joint)
    q = robot.qpos().copy()
    for _ in range(5):  # the camera sits off the pan/tilt axes: a few fixed-point steps
        model.compute_forward_kinematics(q)
        pose = model.get_link_pose(link).to_transformation_matrix()
        forward, to_target = pose[:3, 0], np.asarray(target_m, float) - pose[:3, 3]
        to_target /= np.linalg.norm(to_target)
        azimuth = math.atan2(to_target[1], to_target[0]) - math.atan2(forward[1], forward[0])
        q[pan] += (azimuth + math.pi) % (2 * math.pi) - math.pi
        q[tilt] += math.asin(np.clip(forward[2], -1, 1)) - math.asin(np.clip(to_target[2], -1, 1))
    set_robot_joints(world, {pan_joint: q[pan], tilt_joint: q[tilt]})


def look_at_search_area(world: World, standoff_m: float = SEARCH_STANDOFF_M) -> None:
    """Put the base ``standoff_m`` before the search area on its -x side, facing +x (as
    home_tidyup starts the robot), and aim the head at the area's centre."""
    area = world.spec.search_area
    if area is None:
        raise ValueError(f"scene {world.spec.name!r} has no search area")
    cx, cy = area.center_m
    base = world.robot.description.base_joints
    set_robot_joints(world, dict(zip(base, (cx - standoff_m, cy, 0.0), strict=True)))
    aim_head(world, np.array([cx, cy, 0.0]))


def look_at_tray(world: World, name: str, standoff_m: float = TRAY_STANDOFF_M) -> None:
    """Put the base ``standoff_m`` from the tray, on the side of its table facing the robot,
    facing it, and aim the head at the tray's centre."""
    tray = world.furniture[name]
    centre = np.asarray(tray.center_m, float)
    base = np.array(world.robot.base_pose()[:2])
    c, s = math.cos(tray.yaw_rad), math.sin(tray.yaw_rad)
    sides = np.array([[c, s], [-s, c], [-c, -s], [s, -c]])
    side = sides[int(np.argmax(sides @ (base - centre)))]
    x, y = centre + standoff_m * side
    yaw = math.atan2(-side[1], -side[0])
    base_joints = world.robot.description.base_joints
    set_robot_joints(world, dict(zip(base_joints, (x, y, yaw), strict=True)))
    aim_head(world, np.array([centre[0], centre[1], tray.top_z_m]))


def head_camera(spec: Scene, width: int | None) -> CameraSpec:
    """The scene's head camera; ``width`` overrides its width (keeping the aspect)."""
    from services import robots

    link = robots.by_name(spec.robot.model).head_camera_link
    cams = [c for c in spec.robot.cameras if c.link == link]
    if not cams:
        raise ValueError(f"scene {spec.name!r} has no camera on {link}")
    cam = cams[0]
    if width is not None:
        cam = msgspec.structs.replace(
            cam, width=width, height=max(16, round(width * cam.height / cam.width))
        )
    return cam


@dataclass(kw_only=True)
class Views:
    """A built world and its head camera (one camera per world: SAPIEN cannot remove one)."""

    world: World
    camera: CameraDriver

    def capture_objects(self) -> RGBD:
        look_at_search_area(self.world)
        return self._capture()

    def capture_tray(self, name: str) -> RGBD:
        look_at_tray(self.world, name)
        return self._capture()

    def _capture(self) -> RGBD:
        from services.sim.world import settle

        settle(self.world, 0.1)  # let the head drives hold the new pose
        return self.camera.capture()


def build_views(spec: Scene, seed: int | None, width: int | None) -> Views:
    """Build ``spec`` (layout ``seed``), let it settle, and put a head camera on it."""
    from services.camera.driver import CameraDriver
    from services.sim.world import build_world, settle

    world = build_world(spec, seed)
    settle(world, SETTLE_S)
    return Views(world=world, camera=CameraDriver(world, head_camera(spec, width)))


def render_object(
    spec: Scene,
    placement: ObjectPlacement,
    seed: int,
    width: int | None,
    standoff_m: float,
    settle_s: float,
) -> tuple[World, RGBD]:
    """Build ``spec`` with only the object ``placement``, let it settle for ``settle_s``, put
    the base ``standoff_m`` before it on its -x side and look at it with the head camera."""
    from services.camera.driver import CameraDriver
    from services.sim.world import build_world, settle

    scene = msgspec.structs.replace(spec, objects=[placement], non_default_count=0)
    world = build_world(scene, seed)
    settle(world, settle_s)
    assert placement.pose is not None
    x, y = placement.pose.x_m, placement.pose.y_m
    base_joints = world.robot.description.base_joints
    set_robot_joints(world, dict(zip(base_joints, (x - standoff_m, y, 0.0), strict=True)))
    aim_head(world, np.array([x, y, 0.05]))
    settle(world, 0.1)
    return world, CameraDriver(world, head_camera(scene, width)).capture()
