"""Render one SAPIEN camera to an RGB-D frame (uint8 RGB, float32 depth in metres, K, pose).

Depth comes from the position buffer (camera-space points): depth = -z of the OpenGL camera
frame, 0 where nothing was hit. ``camera_to_world`` is given in the OpenCV convention (x right,
y down, z forward), which is what perception back-projects with.
"""

from __future__ import annotations

import zlib
from collections import deque
from dataclasses import dataclass

import numpy as np
import sapien

from services.camera.noise import image_motion_px, noisy_depth, noisy_rgb
from services.common.geometry import look_at, matrix_to_quat_wxyz, rpy_to_matrix
from services.sim.world import World
from services.world.spec import CameraSpec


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
        self._noise = spec.noise
        self._rng = np.random.default_rng([world.seed % 2**64, zlib.crc32(spec.name.encode())])
        # The camera's latest poses (stamp_s, camera_to_world) at two distinct times: the
        # motion blur of a frame comes from the pose change since the one before its stamp.
        self._poses: deque[tuple[float, np.ndarray]] = deque(maxlen=2)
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
                spec.width * spec.supersample,
                spec.height * spec.supersample,
                fovy,
                spec.near_m,
                spec.far_m,
            )
        else:
            self._cam = world.scene.add_camera(
                spec.name,
                spec.width * spec.supersample,
                spec.height * spec.supersample,
                fovy,
                spec.near_m,
                spec.far_m,
            )
            if spec.look_at_m is not None:
                eye = np.asarray(spec.pose.xyz_m, float)
                local = sapien.Pose(
                    p=eye, q=matrix_to_quat_wxyz(look_at(eye, np.asarray(spec.look_at_m)))
                )
            self._cam.entity.set_pose(local)

    @property
    def blurs(self) -> bool:
        """Whether frames get motion blur (then the pose is worth noting at every step)."""
        return self._noise is not None and self._noise.exposure_s > 0

    def _camera_to_world(self) -> np.ndarray:
        ext = self._cam.get_extrinsic_matrix()  # world -> OpenCV camera, 3x4; needs no render
        return np.linalg.inv(np.vstack([ext, [0, 0, 0, 1]]).astype(np.float64))

    def note_pose(self, stamp_s: float) -> None:
        """Remember where the camera is at ``stamp_s`` (no rendering). The sim host's camera
        service calls it after every physics step, so that a frame's blur comes from the
        camera's motion over the last step, not since the previous frame (seconds ago for a
        camera that renders on request, and the arm may have stopped since)."""
        self._remember(stamp_s, self._camera_to_world())

    def _remember(self, stamp_s: float, camera_to_world: np.ndarray) -> None:
        if self._poses and self._poses[-1][0] == stamp_s:
            self._poses.pop()
        self._poses.append((stamp_s, camera_to_world))

    def _blur_px(
        self, stamp_s: float | None, camera_to_world: np.ndarray, depth_m: np.ndarray
    ) -> np.ndarray | None:
        """The image motion during this frame's exposure (du, dv px), or None when unknown (no
        stamp, no earlier pose): the image centre's motion since the latest earlier pose
        (:func:`~services.camera.noise.image_motion_px` at the frame's median depth), scaled
        from that interval to the exposure time."""
        if stamp_s is None or not self.blurs:
            return None
        earlier = [(t, pose) for t, pose in self._poses if t < stamp_s]
        if not earlier:
            return None
        t_prev, prev = earlier[-1]
        sample = depth_m[::4, ::4]  # every 16th pixel says where most of the scene is
        valid = sample[sample > 0]
        median = float(np.median(valid)) if valid.size else None
        moved = image_motion_px(prev, camera_to_world, self._intrinsics(), median)
        return moved * (self._noise.exposure_s / (stamp_s - t_prev))

    def _intrinsics(self) -> np.ndarray:
        """K in OpenCV's pixel convention (a pixel's centre at integer coordinates). SAPIEN's
        matrix puts the principal point at (W/2, H/2) in the convention where pixel i spans
        [i, i + 1] (a vertical edge through the optical axis falls between columns W/2 - 1
        and W/2): half a pixel off for OpenCV, which biased marker poses by millimetres."""
        k = np.asarray(self._cam.get_intrinsic_matrix(), np.float64).copy()
        k[:2] /= self.spec.supersample  # of the rendered (supersampled) image, per pixel
        k[0, 2] -= 0.5
        k[1, 2] -= 0.5
        return k

    def entity_ids(self) -> np.ndarray:
        """The latest picture's entity per pixel (uint32 [H, W]: each actor's ``per_scene_id``,
        0 where nothing was hit), as the renderer drew it. Ground truth, for the evaluator
        alone: robot-side perception never sees it (it only travels on the bus as pixels)."""
        ids = self._cam.get_picture("Segmentation")[..., 1]
        s = self.spec.supersample
        return np.ascontiguousarray(ids[s // 2 :: s, s // 2 :: s]).astype(np.uint32)

    def capture(self, stamp_s: float | None = None) -> RGBD:
        """Render now (at sim time ``stamp_s``, which motion blur needs; None: a still frame).
        The caller must have stepped physics; this updates the render state."""
        self._scene.update_render()
        self._cam.take_picture()
        color = self._cam.get_picture("Color")[..., :3]
        position = self._cam.get_picture("Position")
        s = self.spec.supersample
        if s > 1:  # each pixel the mean of its s x s samples; depth its centre sample's
            h, w = self.spec.height, self.spec.width
            color = color.reshape(h, s, w, s, 3).mean(axis=(1, 3))
            position = position[s // 2 :: s, s // 2 :: s]
        rgb = (np.clip(color, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
        depth = (-position[..., 2]).astype(np.float32)
        depth[(position[..., 3] >= 1.0) | (depth > self.spec.far_m)] = 0.0
        camera_to_world = self._camera_to_world()
        if self._noise is not None:
            if self._noise.touches_rgb:
                blur = self._blur_px(stamp_s, camera_to_world, depth)
                rgb = noisy_rgb(rgb, self._noise, self._rng, blur)
            if self._noise.touches_depth:
                depth = noisy_depth(depth, self._noise, self._rng)
        if stamp_s is not None and self.blurs:
            self._remember(stamp_s, camera_to_world)
        return RGBD(
            rgb=rgb,
            depth_m=depth,
            intrinsics=self._intrinsics(),
            camera_to_world=camera_to_world,
        )
