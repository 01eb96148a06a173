"""Render one SAPIEN camera to an RGB-D frame (uint8 RGB, float32 depth in metres, K, pose).

Depth comes from the position buffer (camera-space points): depth = -z of the OpenGL camera
frame, 0 where nothing was hit. ``camera_to_world`` is given in the OpenCV convention (x right,
y down, z forward), which is what perception back-projects with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sapien

from services.common.geometry import look_at, matrix_to_quat_wxyz, rpy_to_matrix
from services.world.spec import CameraSpec
from services.sim.world import World


@dataclass(kw_only=True)
class RGBD:
    rgb: np.ndarray  # uint8 [H, W, 3]
    depth_m: np.ndarray  # float32 [H, W]
    intrinsics: np.ndarray  # float64 [3, 3]
    camera_to_world: np.ndarray  # float64 [4, 4], OpenCV frame


class CameraDriver:
    def __init__(self, world: World, spec: CameraSpec):
        self.spec = spec
        self._scene = world.scene
        fovy = np.deg2rad(spec.fovy_deg)
        local = sapien.Pose(
            p=spec.pose.xyz_m, q=matrix_to_quat_wxyz(rpy_to_matrix(np.deg2rad(spec.pose.rpy_deg)))
        )
        if spec.link is not None:
            if world.robot is None:
                raise ValueError(
                    f"camera {spec.name!r} is mounted on a robot link but there is no robot"
                )
            links = world.robot.links
            if spec.link not in links:
                raise ValueError(f"camera {spec.name!r}: robot has no link {spec.link!r}")
            self._cam = world.scene.add_mounted_camera(
                spec.name,
                links[spec.link].entity,
                local,
                spec.width,
                spec.height,
                fovy,
                spec.near_m,
                spec.far_m,
            )
        else:
            self._cam = world.scene.add_camera(
                spec.name, spec.width, spec.height, fovy, spec.near_m, spec.far_m
            )
            if spec.look_at_m is not None:
                eye = np.asarray(spec.pose.xyz_m, float)
                local = sapien.Pose(
                    p=eye, q=matrix_to_quat_wxyz(look_at(eye, np.asarray(spec.look_at_m)))
                )
            self._cam.entity.set_pose(local)

    def capture(self) -> RGBD:
        """Render now. The caller must have stepped physics; this updates the render state."""
        self._scene.update_render()
        self._cam.take_picture()
        color = self._cam.get_picture("Color")
        position = self._cam.get_picture("Position")
        rgb = (np.clip(color[..., :3], 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
        depth = (-position[..., 2]).astype(np.float32)
        depth[(position[..., 3] >= 1.0) | (depth > self.spec.far_m)] = 0.0
        ext = self._cam.get_extrinsic_matrix()  # world -> OpenCV camera, 3x4
        world_to_cam = np.vstack([ext, [0, 0, 0, 1]]).astype(np.float64)
        return RGBD(
            rgb=rgb,
            depth_m=depth,
            intrinsics=np.asarray(self._cam.get_intrinsic_matrix(), np.float64),
            camera_to_world=np.linalg.inv(world_to_cam),
        )
