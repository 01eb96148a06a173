"""What the stock flow knows of the store: the map's shelf and container, the calibration, the
layout's slots and the store's product table (:class:`StockSite`, built by :func:`stock_site`
from the scene file; no simulator), and where the base stands to work each of them."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from services.calibration.file import CalibrationFile
from services.perception.container_layout import ContainerLayout
from services.perception.messages import ProductMarkers
from services.world.display import Slot
from services.world.shelf import slide_out_direction
from services.world.spec import Furniture


@dataclass(kw_only=True)
class StockSite:
    """What the flow knows of the store (the map and the calibration, no simulator)."""

    # Base poses (x, y, yaw rad): where the arm takes from the container, where it displays
    # on each row of the pulled-out boards, and where it pulls and pushes them (farther back:
    # the handle comes 0.35 m towards the robot).
    container_pose: tuple[float, float, float]
    display_poses: dict[int, tuple[float, float, float]]  # by the layout's row
    shelf_pose: tuple[float, float, float]
    shelf: Furniture
    container: ContainerLayout
    container_name: str  # the scene's furniture it is
    calibration: CalibrationFile
    slots: list[Slot]  # the layout's, with the boards pulled out by StockConfig.pull_m
    # The store's product table (which markers are printed on which item), by type: what the
    # check looks for (no positions: those come from the pixels).
    products: dict[str, list[ProductMarkers]] = field(default_factory=dict)


# The base's centre this far before the shelf's centre to work its boards (from 0.95 m, a
# 0.35 m pull brought the handle so near the arm's base that IK found no path).
SHELF_STANDOFF_M = 1.1
# To display on a row, the base stands beside the shelf's front, its side to the shelf and
# facing along it (shelf frame: DISPLAY_BACK_M before its centre, DISPLAY_ALONG_M from the
# row's line towards the shelf's -x): the arm reaches the row's slots out to its right
# between 0.3 and 0.55 m. From one place for all rows the far rows were 0.6-0.7 m off and
# placements stopped short; facing the shelf from 0.75 m, the elbow rose into the board above.
# It stands on the side of the rows still empty (rows fill from -x; the base faces the full
# ones): from the other side, reaching back to a row's front slot, the arm's links swept the
# front ball of the row before 20-30 mm aside (5 of 24 in a whole layout).
DISPLAY_BACK_M = 0.70
DISPLAY_ALONG_M = -0.10
# The base before the container's long side, facing it: from here the arm reaches its far
# corner at 0.78 m (a grasp there stopped short 20 mm above the balls, three times; the
# planner then takes from the column's other end). Nearer, turning in, the chassis stuck on a
# leg of the side table.
CONTAINER_STANDOFF_M = 0.63


def shelf_pose(
    shelf: Furniture, standoff_m: float = SHELF_STANDOFF_M
) -> tuple[float, float, float]:
    """Where the base stands before the shelf's middle, facing it."""
    out = slide_out_direction(shelf)
    x, y = shelf.pose.x_m + standoff_m * out[0], shelf.pose.y_m + standoff_m * out[1]
    return (float(x), float(y), float(math.atan2(-out[1], -out[0])))


def display_pose(shelf: Furniture, row_x_m: float) -> tuple[float, float, float]:
    """Where the base stands to display on a row whose items' centre line is at ``row_x_m``
    (the board's and the shelf's x), facing along the shelf's -x."""
    from services.world.display import shelf_to_world

    x, y = shelf_to_world(shelf, row_x_m - DISPLAY_ALONG_M, -DISPLAY_BACK_M)
    return (float(x), float(y), float(math.radians(shelf.pose.yaw_deg) + math.pi))


def container_pose(
    container: ContainerLayout, standoff_m: float = CONTAINER_STANDOFF_M
) -> tuple[float, float, float]:
    """Where the base stands before the container's long side (its -y), facing it."""
    g = container.container
    x, y = g.to_world(np.array([0.0, -standoff_m]))
    return (float(x), float(y), float(math.radians(g.yaw_deg) + math.pi / 2))


def slid(slot: Slot, out: np.ndarray, by_m: float) -> Slot:
    """``slot`` with its board ``by_m`` farther out (along ``out``, world)."""
    world = np.add(slot.world_xyz_m, by_m * out)
    shelf = np.add(slot.shelf_xyz_m, (0.0, -by_m, 0.0))  # a board slides out along the shelf's -y
    return replace(slot, world_xyz_m=tuple(map(float, world)), shelf_xyz_m=tuple(map(float, shelf)))


def stock_site(
    scene, layout, container: ContainerLayout, calibration: CalibrationFile, pull_m: float
) -> StockSite:
    """The flow's map: the scene file's shelf, the container layout, the calibration, the
    base poses before them and the layout's slots with the boards out by ``pull_m``."""
    from services.perception.container_layout import load_containers
    from services.world.catalog import load_catalog
    from services.world.display import display_positions
    from services.world.products import product_table
    from services.world.shelf_layouts import shelf_furniture

    shelf = shelf_furniture(scene, layout.shelf)
    slots = display_positions(layout, scene, slide_m=pull_m)
    products: dict[str, list[ProductMarkers]] = {}
    for p in product_table(scene, load_catalog().objects).products:
        if p.markers:
            products.setdefault(p.type, []).append(ProductMarkers.of(p))
    return StockSite(
        container_pose=container_pose(container),
        display_poses={
            i: display_pose(shelf, float(np.mean([s.board_xyz_m[0] for s in slots if s.row == i])))
            for i in range(len(layout.rows))
        },
        shelf_pose=shelf_pose(shelf),
        shelf=shelf,
        container=container,
        container_name=load_containers()[scene.name].furniture,
        calibration=calibration,
        slots=slots,
        products=products,
    )
