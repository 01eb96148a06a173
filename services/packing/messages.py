"""Request and reply of the packing service (``keys.packing_plan``)."""

from __future__ import annotations

from services.bus.codec import Message, NDArray, register


@register
class PackRequest(Message):
    free_mask: NDArray  # bool [H, W] top view of the tray, True = free, at mm_per_px
    object_mask: NDArray  # bool [h, w] the object's footprint in its default posture
    mm_per_px: float = 1.0
    grasp_px: tuple[float, float] | None = None  # grasp point in object-mask pixels (x, y)
    grasp_axis_rad: float = 0.0  # direction the fingers close along, in mask coordinates
    gripper_opening_mm: float | None = None  # None: no finger clearance region
    # The palm (length along the closing axis, width across) and how high its lower face is
    # above the tray floor when the object touches down; with ``height_mm`` it must miss the
    # cells whose objects reach above that.
    palm_mm: tuple[float, float] | None = None
    palm_floor_height_mm: float | None = None
    height_mm: NDArray | None = None  # float32 [H, W]: how high what is on each cell reaches
    tray_corners_world_m: NDArray | None = None  # float64 [4, 3] TL, TR, BL, BR (for a world pose)
    # The object's margin to other objects and walls for this plan (None: the service's). A
    # placement blocked on the way down is planned again with a wider one.
    margin_mm: float | None = None

    def __post_init__(self) -> None:
        for name, m in (("free_mask", self.free_mask), ("object_mask", self.object_mask)):
            if m.dtype != "bool" or len(m.shape) != 2:
                raise ValueError(f"{name} must be bool [H, W], got {m.dtype}{list(m.shape)}")
        if not (0 < self.mm_per_px <= 20):
            raise ValueError(f"mm_per_px must be in (0, 20], got {self.mm_per_px}")
        if self.height_mm is not None and tuple(self.height_mm.shape) != tuple(
            self.free_mask.shape
        ):
            raise ValueError("height_mm must have the free mask's shape")
        if self.margin_mm is not None and not (0 <= self.margin_mm <= 100):
            raise ValueError(f"margin_mm must be in [0, 100], got {self.margin_mm}")
        c = self.tray_corners_world_m
        if c is not None and (c.shape != (4, 3) or c.dtype != "float64"):
            raise ValueError("tray_corners_world_m must be float64 [4, 3] (TL, TR, BL, BR)")


@register
class PackReply(Message):
    feasible: bool
    reason: str = ""  # why not, when infeasible
    x_mm: float = 0.0  # tray frame: origin at the top-left inner corner, x along the width
    y_mm: float = 0.0
    yaw_rad: float = 0.0  # rotation applied to the object mask
    score: float = 0.0
    rotations_searched: int = 0
    world_x_m: float | None = None  # set when the request gave the tray's corners
    world_y_m: float | None = None
    world_z_m: float | None = None
    world_yaw_rad: float | None = None  # the held object's world turn (see service.py)
    plan_ms: float = 0.0
