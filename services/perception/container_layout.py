"""The container's layout as perception is told it: where the container is, its columns.

The store paper's rice balls stand in columns by type; each column's baseline (its centre line)
comes from a prior calibration, and the detected items are clustered to the nearest one
(II.B.2). Here a column is a line along the container's x axis, at ``baseline_m`` on its y
axis (the container's frame: its inner floor's centre, x along its length); items in a column
are ordered from its -x end. The container's pose and inner size come from the store's map;
the columns and the overturned thresholds from ``layouts/containers.yaml`` (one entry per
scene), validated on load with file:line:field errors.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import msgspec
import numpy as np

from services.common.yamlio import load_typed
from services.world.spec import FurnitureKind, Scene

CONTAINERS_PATH = Path(__file__).resolve().parents[2] / "layouts" / "containers.yaml"
MAX_COLUMNS = 16


def _finite(name: str, *values: float) -> None:
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
        raise ValueError(f"{name} must be finite numbers, got {list(values)}")


class ContainerGeometry(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """The container's inner floor in the world: centre, yaw, inner length (x) and width (y)."""

    centre_xy_m: tuple[float, float]
    yaw_deg: float = 0.0
    inner_size_m: tuple[float, float]

    def __post_init__(self) -> None:
        _finite("centre_xy_m", *self.centre_xy_m)
        _finite("yaw_deg", self.yaw_deg)
        _finite("inner_size_m", *self.inner_size_m)
        if not all(0.02 <= s <= 3.0 for s in self.inner_size_m):
            raise ValueError(f"inner_size_m must be within [0.02, 3] m, got {self.inner_size_m}")

    def axes(self) -> np.ndarray:
        """2 x 2: the container's x and y axes (rows) in world x, y."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        return np.array([[c, s], [-s, c]])

    def to_local(self, xy: np.ndarray) -> np.ndarray:
        """World x, y [..., 2] -> the container's (along, across) [..., 2]."""
        return (np.asarray(xy, float) - np.asarray(self.centre_xy_m)) @ self.axes().T

    def to_world(self, local: np.ndarray) -> np.ndarray:
        return np.asarray(local, float) @ self.axes() + np.asarray(self.centre_xy_m)


class ContainerColumn(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    type: str  # the product type the column holds
    baseline_m: float  # its centre line's y in the container's frame


class ColumnsEntry(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """One container's columns and the thresholds past which an item is left out."""

    columns: list[ContainerColumn]
    # An item's extent along the columns (the gripper's closing axis) or top-view area past
    # these is overturned or lying, and left out (the paper's area and width thresholds).
    max_width_m: float
    max_area_m2: float
    # Narrower than this along the columns, a region is no product: the container's rim or a
    # wall's face where the camera's pose puts them a few mm inside (a calibrated pose is
    # off by a few tenths of a degree: 2-8 mm at the rim, 1 m away).
    min_width_m: float = 0.0
    # How the crate is packed: the items' labels (their fronts, the -y face that goes to the
    # customer) look towards this end of the container's x.
    labels_toward: Literal["+x", "-x"] = "+x"

    def __post_init__(self) -> None:
        if not (1 <= len(self.columns) <= MAX_COLUMNS):
            raise ValueError(f"columns: give 1 to {MAX_COLUMNS} columns, got {len(self.columns)}")
        baselines = [c.baseline_m for c in self.columns]
        _finite("columns' baseline_m", *baselines)
        if len(set(baselines)) != len(baselines):
            raise ValueError("columns: two columns share a baseline")
        if any(not c.type for c in self.columns):
            raise ValueError("columns: a column needs a product type")
        _finite("max_width_m", self.max_width_m)
        _finite("max_area_m2", self.max_area_m2)
        if not (0.005 <= self.max_width_m <= 1.0):
            raise ValueError(f"max_width_m must be within [0.005, 1] m, got {self.max_width_m}")
        _finite("min_width_m", self.min_width_m)
        if not (0.0 <= self.min_width_m < self.max_width_m):
            raise ValueError(f"min_width_m must be within [0, max_width_m), got {self.min_width_m}")
        if not (1e-5 <= self.max_area_m2 <= 1.0):
            raise ValueError(f"max_area_m2 must be within [1e-5, 1] m^2, got {self.max_area_m2}")


class ContainerLayout(ColumnsEntry, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """What a container query is told: the container and its columns."""

    container: ContainerGeometry

    def __post_init__(self) -> None:
        super().__post_init__()
        half = self.container.inner_size_m[1] / 2
        for c in self.columns:
            if abs(c.baseline_m) > half:
                raise ValueError(
                    f"column {c.type!r}: baseline_m {c.baseline_m} lies outside the container "
                    f"(its inner half-width is {half:g} m)"
                )


class ContainerEntry(ColumnsEntry, kw_only=True, frozen=True, forbid_unknown_fields=True):
    furniture: str = "container"  # the scene's container it describes


class ContainersFile(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    containers: dict[str, ContainerEntry]  # scene name -> its container's columns


def load_containers(path: Path | None = None) -> dict[str, ContainerEntry]:
    return load_typed(path or CONTAINERS_PATH, ContainersFile).containers


def container_geometry(spec: Scene, name: str) -> ContainerGeometry:
    """The scene's container ``name`` from its map: resting on its support, as the sim places
    it (the support's centre and yaw, then the container's own pose in the support's frame)."""
    by_name = {f.name: f for f in spec.furniture}
    if name not in by_name or by_name[name].kind is not FurnitureKind.CONTAINER:
        known = [f.name for f in spec.furniture if f.kind is FurnitureKind.CONTAINER]
        raise ValueError(f"scene {spec.name!r} has no container {name!r}; containers: {known}")
    f = by_name[name]
    chain = [f]
    while chain[-1].support is not None:
        chain.append(by_name[chain[-1].support])
    centre, yaw = np.zeros(2), 0.0
    for link in reversed(chain):
        c, s = math.cos(yaw), math.sin(yaw)
        centre = centre + np.array([[c, -s], [s, c]]) @ [link.pose.x_m, link.pose.y_m]
        yaw += math.radians(link.pose.yaw_deg)
    length, width = f.size_m[0] - 2 * f.wall_m, f.size_m[1] - 2 * f.wall_m
    return ContainerGeometry(
        centre_xy_m=(float(centre[0]), float(centre[1])),
        yaw_deg=math.degrees(yaw),
        inner_size_m=(float(length), float(width)),
    )


def container_layout(spec: Scene, path: Path | None = None) -> ContainerLayout:
    """The scene's container layout: its map's container with the file's columns."""
    entries = load_containers(path)
    if spec.name not in entries:
        raise ValueError(
            f"{path or CONTAINERS_PATH}: no container layout for scene {spec.name!r}; "
            f"layouts: {', '.join(sorted(entries)) or 'none'}"
        )
    entry = entries[spec.name]
    return ContainerLayout(
        container=container_geometry(spec, entry.furniture),
        columns=list(entry.columns),
        max_width_m=entry.max_width_m,
        max_area_m2=entry.max_area_m2,
        min_width_m=entry.min_width_m,
        labels_toward=entry.labels_toward,
    )
