"""Camera service: one per configured camera, in the sim host's process (it must read the scene).

It has its own name (``camera-<name>``), liveliness token and health. Frames are published on
``keys.camera_rgbd`` at the configured rate in sim time; ``keys.camera_capture`` answers a
request with a frame rendered now. Both run on the sim thread via :meth:`tick`.
"""

from __future__ import annotations

import time

import zenoh

from services.bus import keys
from services.bus.codec import NDArray
from services.bus.messages import CaptureRequest, Header, RGBDFrame
from services.bus.rpc import QueuedServer
from services.bus.service import Service
from services.camera.driver import RGBD, CameraDriver


def frame_message(
    name: str, rgbd: RGBD, stamp_s: float, seq: int, near_m: float, far_m: float
) -> RGBDFrame:
    return RGBDFrame(
        header=Header(stamp_s=stamp_s, seq=seq, frame_id=f"camera/{name}"),
        camera=name,
        rgb=NDArray.of(rgbd.rgb),
        depth_m=NDArray.of(rgbd.depth_m),
        intrinsics=NDArray.of(rgbd.intrinsics),
        camera_to_world=NDArray.of(rgbd.camera_to_world),
        near_m=near_m,
        far_m=far_m,
    )


class CameraService(Service):
    def __init__(self, driver: CameraDriver, *, robot: str, session: zenoh.Session):
        super().__init__(f"camera-{driver.spec.name}", robot=robot, session=session)
        self.driver = driver
        self._next_s = 0.0
        self._seq = 0
        self._render_ms = 0.0
        self._now_s = 0.0
        self._capture: QueuedServer | None = None

    def on_start(self) -> None:
        key = keys.camera_capture(self.driver.spec.name, self.robot)
        self._capture = self.serve_queued(
            key, CaptureRequest, lambda _req: self._frame(self._now_s)
        )

    def health_info(self) -> dict[str, str | int | float | bool]:
        s = self.driver.spec
        return {
            "camera": s.name,
            "resolution": f"{s.width}x{s.height}",
            "rate_hz": s.rate_hz,
            "frames": self._seq,
            "render_ms": round(self._render_ms, 1),
        }

    def _frame(self, stamp_s: float) -> RGBDFrame:
        t0 = time.perf_counter()
        rgbd = self.driver.capture()
        self._render_ms = (time.perf_counter() - t0) * 1e3
        self._seq += 1
        s = self.driver.spec
        return frame_message(s.name, rgbd, stamp_s, self._seq, s.near_m, s.far_m)

    def reset_schedule(self) -> None:
        self._next_s = 0.0

    def tick(self, sim_time_s: float) -> None:
        """Called by the sim host after each physics step, on the sim thread."""
        self._now_s = sim_time_s
        if self._capture is not None:
            self._capture.poll()
        rate = self.driver.spec.rate_hz
        if rate > 0 and sim_time_s + 1e-9 >= self._next_s:
            self._next_s = sim_time_s + 1.0 / rate
            self.publish(
                keys.camera_rgbd(self.driver.spec.name, self.robot), self._frame(sim_time_s)
            )
