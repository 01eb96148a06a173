"""The perception service: RGB-D frames from the bus in, objects and tray state out.

Queryables (answered in Zenoh's callback thread; each asks the camera service for a frame
rendered now, so it never works from a stale image):

- ``perception/objects``: ObjectsRequest -> ObjectsReply (objects in view, with Fig. 4 masks)
- ``perception/tray``: TrayRequest -> TrayReply (corners and the dynamic tray mask)
- ``perception/markers``: MarkersRequest -> MarkersReply (products by their ArUco markers,
  over a window of the camera's frames: services/perception/markers.py)
- ``perception/container``: ContainerRequest -> ContainerReply (the items in a container from
  its fixed RGB-D camera, in the layout's columns: services/perception/container_columns.py)
"""

from __future__ import annotations

import time

import numpy as np

from services.bus import keys
from services.bus.codec import NDArray
from services.bus.messages import CaptureRequest, RGBDFrame
from services.bus.rpc import RpcError, call
from services.bus.service import Service
from services.perception.config import MaskConfig, TrayConfig
from services.perception.container import NoContainerInView
from services.perception.container_columns import locate_items, to_reply
from services.perception.markers import (
    estimate_products,
    expected_rotation,
    markers_of,
    sightings_in_frame,
)
from services.perception.masks import object_mask
from services.perception.messages import (
    ContainerReply,
    ContainerRequest,
    LocatedProduct,
    MarkersReply,
    MarkersRequest,
    ObjectsReply,
    ObjectsRequest,
    PerceivedObject,
    TrayReply,
    TrayRequest,
)
from services.perception.objects import NothingInView, detect_objects
from services.perception.tray import TrayNotFound, perceive_tray
from services.world.trays import load_trays


class Frame:
    """An RGBDFrame's arrays under the names perception reads (RGBDLike)."""

    def __init__(self, msg: RGBDFrame):
        self.rgb = msg.rgb.numpy()
        self.depth_m = msg.depth_m.numpy()
        self.intrinsics = msg.intrinsics.numpy()
        self.camera_to_world = msg.camera_to_world.numpy()
        self.stamp_s = msg.header.stamp_s


class PerceptionService(Service):
    def __init__(self, *, capture_timeout_s: float = 30.0, **kwargs) -> None:
        super().__init__("perception", **kwargs)
        self.capture_timeout_s = capture_timeout_s
        self._last_ms = 0.0
        self._requests = 0

    def on_start(self) -> None:
        self.serve(keys.perception("objects", self.robot), ObjectsRequest, self.objects)
        self.serve(keys.perception("tray", self.robot), TrayRequest, self.tray)
        self.serve(keys.perception("markers", self.robot), MarkersRequest, self.markers)
        self.serve(keys.perception("container", self.robot), ContainerRequest, self.container)

    def health_info(self) -> dict[str, str | int | float | bool]:
        return {"requests": self._requests, "last_ms": round(self._last_ms, 1)}

    def _frame(self, camera: str) -> Frame:
        msg = call(
            self.session,
            keys.camera_capture(camera, self.robot),
            CaptureRequest(),
            RGBDFrame,
            timeout_s=self.capture_timeout_s,
        )
        return Frame(msg)

    def objects(self, req: ObjectsRequest) -> ObjectsReply:
        frame = self._frame(req.camera)
        t0 = time.perf_counter()
        try:
            det = detect_objects(frame, roi=req.roi)
        except NothingInView as exc:
            raise RpcError("not_found", str(exc)) from None
        cfg = MaskConfig(mm_per_px=req.mm_per_px)
        objects = []
        for o in det.objects:
            top = object_mask(o.points_world, cfg)
            objects.append(
                PerceivedObject(
                    image_mask=NDArray.of(o.image_mask),
                    box_px=tuple(int(v) for v in o.box_px),
                    points_world=NDArray.of(o.points_world.astype(np.float32)),
                    centroid_m=tuple(float(v) for v in o.centroid_m),
                    height_m=float(o.height_m),
                    top_mask=NDArray.of(top.mask),
                    top_mask_origin_xy_m=tuple(float(v) for v in top.origin_xy_m),
                )
            )
        self._done(t0)
        return ObjectsReply(
            stamp_s=frame.stamp_s,
            support_normal=tuple(float(v) for v in det.support.normal),
            support_offset_m=float(det.support.offset_m),
            objects=objects,
            mm_per_px=req.mm_per_px,
            rgb=NDArray.of(frame.rgb),
        )

    def tray(self, req: TrayRequest) -> TrayReply:
        sizes = load_trays()
        if req.tray not in sizes:
            raise RpcError(
                "bad_request", f"no tray size {req.tray!r}; known: {', '.join(sorted(sizes))}"
            )
        frame = self._frame(req.camera)
        t0 = time.perf_counter()
        try:
            state = perceive_tray(
                frame, sizes[req.tray], config=TrayConfig(mask=MaskConfig(mm_per_px=req.mm_per_px))
            )
        except TrayNotFound as exc:
            raise RpcError("not_found", f"tray not found: {exc}") from None
        self._done(t0)
        return TrayReply(
            stamp_s=frame.stamp_s,
            corners_world_m=NDArray.of(np.asarray(state.tray.corners_world_m, np.float64)),
            free_mask=NDArray.of(state.free.mask),
            mm_per_px=req.mm_per_px,
            free_fraction=state.free_fraction,
            height_mm=NDArray.of(state.height_mm),
        )

    def markers(self, req: MarkersRequest) -> MarkersReply:
        wanted = markers_of(req.products)
        expected = None if req.facing_xy is None else expected_rotation(req.facing_xy)
        sightings, stamps, ms, unknown = [], [], [], 0
        while len(stamps) < req.max_frames and (
            not stamps or stamps[-1] - stamps[0] < req.window_s
        ):
            frame = self._frame(req.camera)
            t0 = time.perf_counter()
            seen = sightings_in_frame(
                frame.rgb,
                frame.intrinsics,
                frame.camera_to_world,
                frame.stamp_s,
                wanted,
                roi_px=req.roi_px,
                expected=expected,
            )
            ms.append((time.perf_counter() - t0) * 1e3)
            sightings += seen.sightings
            unknown += len(seen.unknown)
            stamps.append(frame.stamp_s)
        t0 = time.perf_counter()
        found, failed = estimate_products(sightings)
        self._done(t0)
        types = {p.name: p.type for p in req.products}
        located = []
        for est in found:
            e = est.marker_estimate
            located.append(
                LocatedProduct(
                    name=est.product,
                    type=types[est.product],
                    product_to_world=NDArray.of(est.product_to_world),
                    dictionary=est.marker.dictionary,
                    marker_id=est.marker.marker_id,
                    sightings=est.sightings,
                    kept=int(e.kept.sum()),
                    frames=est.frames,
                    position_std_mm=e.position_std_m * 1e3,
                    angle_std_deg=e.angle_std_deg,
                )
            )
        seen_names = {s.marker.product for s in sightings}
        missing = {p.name: "no marker of it seen" for p in req.products if p.name not in seen_names}
        return MarkersReply(
            stamp_s=stamps[-1],
            frames=len(stamps),
            window_s=stamps[-1] - stamps[0],
            products=located,
            missing={**missing, **failed},
            unknown_detections=unknown,
            detect_ms=float(np.median(ms)),
        )

    def container(self, req: ContainerRequest) -> ContainerReply:
        frame = self._frame(req.camera)
        if req.camera_to_world is not None:
            frame.camera_to_world = req.camera_to_world.numpy().astype(float)
        t0 = time.perf_counter()
        try:
            result = locate_items(frame, req.layout)
        except NoContainerInView as exc:
            raise RpcError("not_found", str(exc)) from None
        self._done(t0)
        return to_reply(result, frame.stamp_s, self._last_ms)

    def _done(self, t0: float) -> None:
        self._requests += 1
        self._last_ms = (time.perf_counter() - t0) * 1e3
