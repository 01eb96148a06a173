"""LiDAR service: one per configured 2D LiDAR, in the sim host's process (it raycasts the scene).

Publishes :class:`LidarScan` on ``keys.lidar_scan`` at the configured rate in sim time, from
:meth:`tick` on the sim thread. Own name (``lidar-<name>``), liveliness token and health.
"""

from __future__ import annotations

import time

import zenoh

from services.bus import keys
from services.bus.codec import NDArray
from services.bus.messages import Header, LidarScan
from services.bus.service import Service
from services.lidar.driver import LidarDriver


class LidarService(Service):
    def __init__(self, driver: LidarDriver, *, robot: str, session: zenoh.Session):
        super().__init__(f"lidar-{driver.spec.name}", robot=robot, session=session)
        self.driver = driver
        self._next_s = 0.0
        self._seq = 0
        self._scan_ms = 0.0

    def health_info(self) -> dict[str, str | int | float | bool]:
        s = self.driver.spec
        return {
            "lidar": s.name,
            "rays": len(self.driver.angles),
            "rate_hz": s.rate_hz,
            "scans": self._seq,
            "scan_ms": round(self._scan_ms, 1),
        }

    def reset_schedule(self) -> None:
        self._next_s = 0.0

    def tick(self, sim_time_s: float) -> None:
        if sim_time_s + 1e-9 < self._next_s:
            return
        self._next_s = sim_time_s + 1.0 / self.driver.spec.rate_hz
        t0 = time.perf_counter()
        ranges, pose = self.driver.scan()
        self._scan_ms = (time.perf_counter() - t0) * 1e3
        self._seq += 1
        s = self.driver.spec
        self.publish(
            keys.lidar_scan(s.name, self.robot),
            LidarScan(
                header=Header(stamp_s=sim_time_s, seq=self._seq, frame_id=f"lidar/{s.name}"),
                lidar=s.name,
                angle_min_rad=float(self.driver.angles[0]),
                angle_increment_rad=float(self.driver.angles[1] - self.driver.angles[0]),
                range_min_m=s.range_min_m,
                range_max_m=s.range_max_m,
                ranges_m=NDArray.of(ranges),
                lidar_to_world=NDArray.of(pose),
            ),
        )
