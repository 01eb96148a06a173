"""Display positions: where each item of a shelf layout stands, in its board's frame, the
shelf's and the world's.

A slot's position is the item's frame origin as it stands upright on its board (its catalog
parts' lowest point on the board's top), so a placement puts the item's frame there at
``world_yaw_deg``. The shelf's and world positions are with the board at rest (pushed in);
``slide_m`` gives them with the board pulled out that far (a sliding shelf's boards move
along the shelf's -y, :func:`services.world.shelf.slide_out_direction`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from services.world.shelf import SHELF_SIDE_M
from services.world.shelf_layouts import (
    ShelfLayout,
    product_footprint,
    row_positions,
    shelf_furniture,
)
from services.world.spec import Furniture, Scene


@dataclass(frozen=True)
class Slot:
    row: int  # the layout's row
    index: int  # the item's place in its row, 0: the reference item
    tier: int
    type: str
    board_xyz_m: tuple[float, float, float]  # in the board's frame (its centre)
    shelf_xyz_m: tuple[float, float, float]  # in the shelf's frame (on the floor)
    world_xyz_m: tuple[float, float, float]
    yaw_deg: float  # on the board
    world_yaw_deg: float

    def to_dict(self) -> dict:
        return asdict(self)


def board_origin_m(shelf: Furniture, tier: int, slide_m: float = 0.0) -> tuple[float, ...]:
    """The centre of tier ``tier``'s board in the shelf's frame, pulled ``slide_m`` out."""
    return (0.0, -SHELF_SIDE_M / 2 - slide_m, shelf.tiers_m[tier] - shelf.board_thickness_m / 2)


def shelf_to_world(shelf: Furniture, x: float, y: float) -> tuple[float, float]:
    yaw = math.radians(shelf.pose.yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    return shelf.pose.x_m + c * x - s * y, shelf.pose.y_m + s * x + c * y


def _wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def display_positions(layout: ShelfLayout, scene: Scene, slide_m: float = 0.0) -> list[Slot]:
    """Every item's slot, row by row, each row from its reference item on."""
    shelf = shelf_furniture(scene, layout.shelf)
    slots = []
    for i, row in enumerate(layout.rows):
        fp = product_footprint(row.type)
        ox, oy, oz = board_origin_m(shelf, row.tier, slide_m)
        bz = shelf.board_thickness_m / 2 - fp.z_m[0]  # on the board's top
        for k, (bx, by) in enumerate(row_positions(row)):
            sx, sy, sz = ox + bx, oy + by, oz + bz
            wx, wy = shelf_to_world(shelf, sx, sy)
            slots.append(
                Slot(
                    row=i,
                    index=k,
                    tier=row.tier,
                    type=row.type,
                    board_xyz_m=(float(bx), float(by), bz),
                    shelf_xyz_m=(float(sx), float(sy), sz),
                    world_xyz_m=(float(wx), float(wy), sz),
                    yaw_deg=row.yaw_deg,
                    world_yaw_deg=_wrap_deg(row.yaw_deg + shelf.pose.yaw_deg),
                )
            )
    return slots
