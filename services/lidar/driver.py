"""A 2D LiDAR by raycasting the physics scene in the sensor's x-y plane.

Rays that hit the robot carrying the sensor are continued past it (a real sensor is mounted
where its own robot does not block it). Range noise is Gaussian with a seeded generator.
"""

from __future__ import annotations

import numpy as np
import sapien

from services.common.geometry import matrix_to_quat_wxyz, quat_wxyz_to_matrix, rpy_to_matrix
from services.world.spec import LidarSpec
from services.sim.world import World

_MARCH_STEP_M = 0.01


def scan_angles(spec: LidarSpec) -> np.ndarray:
    n = int(round(spec.fov_deg / spec.resolution_deg)) + (0 if spec.fov_deg >= 360 else 1)
    start = -np.deg2rad(spec.fov_deg) / 2
    return start + np.arange(n) * np.deg2rad(spec.resolution_deg)


class LidarDriver:
    def __init__(self, world: World, spec: LidarSpec, seed: int):
        self.spec = spec
        self._physx = world.scene.physx_system
        self._angles = scan_angles(spec)
        self._dirs_local = np.stack(
            [np.cos(self._angles), np.sin(self._angles), np.zeros_like(self._angles)], 1
        )
        self._rng = np.random.default_rng(seed)
        self._local = sapien.Pose(
            p=spec.pose.xyz_m, q=matrix_to_quat_wxyz(rpy_to_matrix(np.deg2rad(spec.pose.rpy_deg)))
        )
        self._mount = None
        # Where each ray leaves the robot's own body; measured on the first scan (the sensor is
        # rigidly mounted, so the base stays where it is relative to the rays).
        self._exit_m: np.ndarray | None = None
        self._ignore_entities: set = set()
        if spec.link is not None:
            if world.robot is None or spec.link not in world.robot.links:
                raise ValueError(f"lidar {spec.name!r}: robot has no link {spec.link!r}")
            self._mount = world.robot.links[spec.link]
            self._ignore_entities = {link.entity for link in world.robot.articulation.get_links()}

    def _march_out(self, origin: np.ndarray, d: np.ndarray) -> float:
        """Distance along a ray at which it leaves the robot's own body (0 if fixed)."""
        travelled = 0.0
        while travelled < 1.0:
            hit = self._physx.raycast(origin + d * travelled, d, _MARCH_STEP_M)
            if hit is None or hit.component.entity not in self._ignore_entities:
                return travelled
            travelled += hit.distance + _MARCH_STEP_M
        return travelled

    @property
    def angles(self) -> np.ndarray:
        return self._angles

    def pose(self) -> np.ndarray:
        pose = self._local if self._mount is None else self._mount.entity_pose * self._local
        t = np.eye(4)
        t[:3, :3] = quat_wxyz_to_matrix(pose.q)
        t[:3, 3] = pose.p
        return t

    def scan(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (ranges float32 [N] with inf for no return, sensor_to_world 4x4)."""
        t = self.pose()
        origin = t[:3, 3]
        dirs = self._dirs_local @ t[:3, :3].T
        ranges = np.full(len(dirs), np.inf, np.float32)
        rmax = self.spec.range_max_m
        if self._exit_m is None:
            self._exit_m = np.array([self._march_out(origin, d) for d in dirs])
        for i, d in enumerate(dirs):
            travelled = float(self._exit_m[i])
            while travelled < rmax:
                hit = self._physx.raycast(origin + d * travelled, d, rmax - travelled)
                if hit is None:
                    break
                if hit.component.entity in self._ignore_entities:  # e.g. the arm in the plane
                    travelled += hit.distance + _MARCH_STEP_M
                    continue
                r = travelled + hit.distance
                if r >= self.spec.range_min_m:
                    ranges[i] = r
                break
        finite = np.isfinite(ranges)
        if self.spec.noise_std_m > 0:
            ranges[finite] += self._rng.normal(
                0.0, self.spec.noise_std_m, int(finite.sum())
            ).astype(np.float32)
        return ranges, t
