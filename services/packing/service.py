"""The packing service: a queryable on ``keys.packing_plan`` that plans one placement.

Thin wrapper: decode the masks, run :func:`plan_placement`, and when the request carries the
tray's detected corners, convert the tray-frame pose to the world through them. The world
yaw is the turn the held object makes; when half a turn about the grasp point maps its
footprint onto itself, the smaller of the two turns (within a quarter turn).
"""

from __future__ import annotations

import math
import time

import numpy as np

from services.bus import keys
from services.bus.service import Service
from services.packing.config import GripperSpec, PackingConfig
from services.packing.kernels import dilate_disc, half_turn_symmetric
from services.packing.messages import PackReply, PackRequest
from services.packing.planner import plan_placement
from services.packing.tray_frame import fit_tray_transform, tray_to_world


def plan(request: PackRequest, config: PackingConfig) -> PackReply:
    overrides: dict[str, float] = {"mm_per_px": request.mm_per_px}
    if request.margin_mm is not None:
        overrides["margin_mm"] = request.margin_mm
        overrides["wall_margin_mm"] = max(config.wall_margin_mm, request.margin_mm)
    cfg = PackingConfig(**{**config.__dict__, **overrides})
    free = request.free_mask.numpy()
    if request.height_mm is not None:
        free = free & ~near_tall_cells(request.height_mm.numpy(), cfg)
    gripper = None
    if request.gripper_opening_mm is not None:
        palm = request.palm_mm or (None, None)
        gripper = GripperSpec(
            opening_mm=request.gripper_opening_mm, palm_length_mm=palm[0], palm_width_mm=palm[1]
        )
    t0 = time.perf_counter()
    p = plan_placement(
        free,
        request.object_mask.numpy(),
        grasp_px=request.grasp_px,
        grasp_axis_rad=request.grasp_axis_rad,
        gripper=gripper,
        high_mask=high_cells(request, cfg),
        config=cfg,
    )
    ms = (time.perf_counter() - t0) * 1e3
    if not p.feasible:
        return PackReply(
            feasible=False, reason=p.reason, rotations_searched=p.rotations_searched, plan_ms=ms
        )
    reply = PackReply(
        feasible=True,
        x_mm=p.x_mm,
        y_mm=p.y_mm,
        yaw_rad=p.yaw_rad,
        score=p.score,
        rotations_searched=p.rotations_searched,
        plan_ms=ms,
    )
    if request.tray_corners_world_m is not None:
        h, w = free.shape
        transform = fit_tray_transform(
            np.asarray(request.tray_corners_world_m.numpy()),
            width_mm=w * request.mm_per_px,
            depth_mm=h * request.mm_per_px,
        )
        pose = tray_to_world(transform, p.x_mm, p.y_mm, p.yaw_rad)
        reply.world_x_m, reply.world_y_m = pose.x_m, pose.y_m
        reply.world_z_m, reply.world_yaw_rad = pose.z_m, pose.yaw_rad
        if request.grasp_px is not None and half_turn_symmetric(
            request.object_mask.numpy(), request.grasp_px, iou_threshold=cfg.symmetry_iou
        ):
            reply.world_yaw_rad = math.remainder(pose.yaw_rad, math.pi)  # the smaller turn
    return reply


def near_tall_cells(height_mm: np.ndarray, config: PackingConfig) -> np.ndarray:
    """Cells within ``tall_margin_mm - margin_mm`` of a tall object's: taken as well, so the
    object (kept ``margin_mm`` from taken cells) keeps the tall margin from it."""
    tall = (height_mm >= config.tall_object_mm).astype(np.uint8)
    extra = math.ceil((config.tall_margin_mm - config.margin_mm) / config.mm_per_px - 1e-9)
    return dilate_disc(tall, extra).astype(bool)


def high_cells(request: PackRequest, config: PackingConfig) -> np.ndarray | None:
    """Cells the palm must miss: objects reaching above its lower face, less the margin."""
    if request.height_mm is None or request.palm_floor_height_mm is None:
        return None
    return request.height_mm.numpy() > request.palm_floor_height_mm - config.margin_mm


class PackingService(Service):
    def __init__(self, config: PackingConfig | None = None, **kwargs) -> None:
        super().__init__("packing", **kwargs)
        self.config = config or PackingConfig()
        self._plans = 0
        self._last_ms = 0.0

    def on_start(self) -> None:
        self.serve(keys.packing_plan(self.robot), PackRequest, self._handle)

    def _handle(self, request: PackRequest) -> PackReply:
        reply = plan(request, self.config)
        self._plans += 1
        self._last_ms = reply.plan_ms
        return reply

    def health_info(self) -> dict[str, str | int | float | bool]:
        return {
            "plans": self._plans,
            "last_plan_ms": round(self._last_ms, 1),
            "rotation_step_deg": self.config.rotation_step_deg,
            "margin_mm": self.config.margin_mm,
        }
