"""Requests and replies of the perception service (``keys.perception("objects"|"tray")``)."""

from __future__ import annotations

import msgspec

from services.bus.codec import Message, NDArray, register


@register
class ObjectsRequest(Message):
    camera: str = "head"  # the perception service asks this camera for a fresh frame
    mm_per_px: float = 1.0
    # Look only here: world x, y and radius (m); the support is the plane there.
    roi: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.roi is not None and not self.roi[2] > 0:
            raise ValueError(f"roi radius must be > 0, got {self.roi[2]}")


class PerceivedObject(msgspec.Struct, kw_only=True):
    image_mask: NDArray  # bool [H, W] in the frame it was seen in
    box_px: tuple[int, int, int, int]  # column_min, row_min, column_max, row_max
    points_world: NDArray  # float32 [N, 3]
    centroid_m: tuple[float, float, float]
    height_m: float
    top_mask: NDArray  # bool [h, w] Fig. 4 top-down mask (column = +x, row = -y)
    top_mask_origin_xy_m: tuple[float, float]  # world x, y of the top mask's pixel (0, 0)


@register
class ObjectsReply(Message):
    stamp_s: float  # sim time of the frame
    support_normal: tuple[float, float, float]
    support_offset_m: float
    objects: list[PerceivedObject]
    mm_per_px: float
    rgb: NDArray | None = None  # uint8 [H, W, 3]: the picture the image masks were cut from


@register
class TrayRequest(Message):
    tray: str = "tray_37x29"  # a size in layouts/trays.yaml
    camera: str = "head"
    mm_per_px: float = 1.0


@register
class TrayReply(Message):
    stamp_s: float
    corners_world_m: NDArray  # float64 [4, 3]: TL, TR, BL, BR inner corners on the tray floor
    free_mask: NDArray  # bool [H, W] tray frame, True = free (the dynamic tray mask)
    mm_per_px: float
    free_fraction: float
    height_mm: NDArray | None = None  # float32 [H, W]: how high each occupied cell reaches
