"""A sliding shelf's geometry from its scene spec: where a board's handle is and which way the
boards slide. Configuration, no simulator: the sim host builds the boards from it
(services/sim/fixtures.py) and a task reads where to take hold of a board from it, as a robot
reads a store's map.

Frames: a shelf's frame is its pose on the floor (x along the boards, its front at -y); a
board's frame is its centre, at rest ``(0, -SHELF_SIDE_M / 2, tier - thickness / 2)`` in
the shelf's, and the boards slide out along the shelf's -y.
"""

from __future__ import annotations

import math

import numpy as np

from services.world.spec import Furniture

SHELF_SIDE_M = 0.02  # a shelf's side and back panels
BOARD_GAP_M = 0.003  # a sliding board's clearance to the side and back panels


def board_half_m(f: Furniture) -> tuple[float, float]:
    """A sliding board's half width (along the shelf) and half depth."""
    w, d, _ = f.size_m
    return w / 2 - SHELF_SIDE_M - BOARD_GAP_M, d / 2 - SHELF_SIDE_M / 2 - BOARD_GAP_M


def handle_center_m(f: Furniture) -> np.ndarray:
    """The middle of a sliding board's handle bar, in the board's frame: a bar of square
    section ``bar_m`` along the front edge, its far side ``standoff_m`` before it."""
    handle = f.sliding.handle
    _, hy = board_half_m(f)
    return np.array([0.0, -hy - handle.standoff_m + handle.bar_m / 2, 0.0])


def _sliding_shelf(f: Furniture, tier: int) -> None:
    if f.sliding is None:
        raise ValueError(f"{f.name!r} has no sliding boards")
    if f.support is not None:
        raise ValueError(f"{f.name!r} stands on {f.support!r}: a sliding shelf stands on the floor")
    if not 0 <= tier < len(f.tiers_m):
        raise ValueError(f"{f.name!r} has tiers 0 to {len(f.tiers_m) - 1}, not {tier}")


def slide_out_direction(f: Furniture) -> np.ndarray:
    """The world direction (a unit 3-vector, horizontal) a board of ``f`` slides out along."""
    yaw = math.radians(f.pose.yaw_deg)
    return np.array([math.sin(yaw), -math.cos(yaw), 0.0])  # the shelf's -y


def handle_in_world(f: Furniture, tier: int, slide_m: float = 0.0) -> np.ndarray:
    """Where the middle of tier ``tier``'s handle bar is in the world with its board pulled
    ``slide_m`` out."""
    _sliding_shelf(f, tier)
    board = np.array([0.0, -SHELF_SIDE_M / 2, f.tiers_m[tier] - f.board_thickness_m / 2])
    local = board + handle_center_m(f)
    yaw = math.radians(f.pose.yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    x, y = f.pose.x_m + c * local[0] - s * local[1], f.pose.y_m + s * local[0] + c * local[1]
    return np.array([x, y, local[2]]) + slide_m * slide_out_direction(f)
