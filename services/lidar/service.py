"""LiDAR service: one per configured 2D LiDAR, in the sim host's process (it raycasts the scene).

A :class:`~services.bus.sensor.SensorService` named ``lidar-<name>``: publishes
:class:`LidarScan` on ``keys.lidar_scan`` at the configured rate in sim time, from
:meth:`tick` on the sim thread.
"""

from __future__ import annotations

from services.bus import keys
from services.bus.codec import NDArray
from services.bus.messages import Header, LidarScan
from services.bus.sensor import SensorService
from services.lidar.driver import LidarDriver


class LidarService(SensorService[LidarDriver]):
    kind = "lidar"

    def health_info(self) -> dict[str, str | int | float | bool]:
        s = self.driver.spec
        return {
            "lidar": s.name,
            "rays": len(self.driver.angles),
            "rate_hz": s.rate_hz,
            "scans": self._seq,
            "scan_ms": round(self._read_ms, 1),
        }

    def data_key(self) -> str:
        return keys.lidar_scan(self.driver.spec.name, self.robot)

    def reading(self, stamp_s: float) -> LidarScan:
        ranges, pose = self._read(self.driver.scan)
        s = self.driver.spec
        return LidarScan(
            header=Header(stamp_s=stamp_s, seq=self._seq, frame_id=f"lidar/{s.name}"),
            lidar=s.name,
            angle_min_rad=float(self.driver.angles[0]),
            angle_increment_rad=float(self.driver.angles[1] - self.driver.angles[0]),
            range_min_m=s.range_min_m,
            range_max_m=s.range_max_m,
            ranges_m=NDArray.of(ranges),
            lidar_to_world=NDArray.of(pose),
        )
