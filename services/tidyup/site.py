"""What the robot knows of the home before it starts: the map, not the objects.

The search area and the storage table (with the tray's size name and rough place on it) come
from the scene file, as a map of a real home would; where the objects are and where exactly
the tray lies are perceived.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.common.geometry import rot_z
from services.world.spec import FurnitureKind, Scene

SEARCH_STANDOFF_M = 1.15  # base centre to search-area centre for the overview
TRAY_STANDOFF_M = 0.68  # base centre to tray centre when placing


@dataclass(kw_only=True, frozen=True)
class SiteMap:
    search_center_xy_m: tuple[float, float]
    search_size_m: tuple[float, float]
    tray: str  # size name in layouts/trays.yaml
    tray_center_xy_m: tuple[float, float]  # rough (the map's), refined by perception
    tray_top_z_m: float  # the table's top (the tray's floor is a little above)
    storage_pose: tuple[float, float, float]  # base x, y, yaw to place from

    @property
    def overview_pose(self) -> tuple[float, float, float]:
        cx, cy = self.search_center_xy_m
        return (cx - SEARCH_STANDOFF_M, cy, 0.0)


def site_map(spec: Scene) -> SiteMap:
    if spec.search_area is None:
        raise ValueError(f"scene {spec.name!r} has no search area")
    trays = [f for f in spec.furniture if f.kind is FurnitureKind.TRAY]
    if not trays:
        raise ValueError(f"scene {spec.name!r} has no tray")
    tray = trays[0]
    by_name = {f.name: f for f in spec.furniture}
    center = np.array([tray.pose.x_m, tray.pose.y_m])
    top_z, yaw = 0.0, math.radians(tray.pose.yaw_deg)
    if tray.support is not None:
        table = by_name[tray.support]
        t_yaw = math.radians(table.pose.yaw_deg)
        center = np.array([table.pose.x_m, table.pose.y_m]) + rot_z(t_yaw)[:2, :2] @ center
        top_z = float(table.size_m[2]) if table.size_m else 0.0
        yaw += t_yaw
    # Stand on the side of the table that faces the search area's start, facing the tray.
    start = np.array(spec.search_area.center_m) - np.array([SEARCH_STANDOFF_M, 0.0])
    c, s = math.cos(yaw), math.sin(yaw)
    sides = np.array([[c, s], [-s, c], [-c, -s], [s, -c]])
    side = sides[int(np.argmax(sides @ (start - center)))]
    x, y = center + TRAY_STANDOFF_M * side
    assert tray.tray is not None
    return SiteMap(
        search_center_xy_m=tuple(spec.search_area.center_m),
        search_size_m=tuple(spec.search_area.size_m),
        tray=tray.tray,
        tray_center_xy_m=(float(center[0]), float(center[1])),
        tray_top_z_m=top_z,
        storage_pose=(float(x), float(y), math.atan2(-side[1], -side[0])),
    )
