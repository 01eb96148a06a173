"""Typed schema of scene files (``scenes/*.yaml``) and the object catalog (``scenes/catalog.yaml``).

Every Struct checks its own values in ``__post_init__``; :func:`load_scene` turns any problem
into a :class:`~services.common.yamlio.ConfigError` that names file, line and field.
"""

from __future__ import annotations

import enum
import math
from datetime import datetime
from pathlib import Path

import msgspec

from services.common.yamlio import ConfigError, FieldProblem, load_typed
from services.robots import ROBOTS
from services.world.camera_noise import CameraNoise

# The catalog's types are part of the scene schema: imported from here by most of the code.
from services.world.catalog import (  # noqa: F401
    CATALOG_PATH,
    MARKER_AREA_LIMIT_M2,
    NON_DEFAULT,
    QUIET_ZONE,
    SCENES_DIR,
    Axis,
    Catalog,
    MarkerSpec,
    ObjectModel,
    Part,
    Posture,
    Shape,
    Vec3,
    _positive,
    _within,
    dictionary_size,
    load_catalog,
)


# --- scenes -----------------------------------------------------------------------------
class Pose2D(msgspec.Struct, kw_only=True, forbid_unknown_fields=True, frozen=True):
    x_m: float = 0.0
    y_m: float = 0.0
    yaw_deg: float = 0.0


class Pose3D(msgspec.Struct, kw_only=True, forbid_unknown_fields=True, frozen=True):
    xyz_m: Vec3 = (0.0, 0.0, 0.0)
    rpy_deg: Vec3 = (0.0, 0.0, 0.0)


class CameraSpec(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    name: str
    link: str | None = None  # robot link it is mounted on; None = fixed in the world
    pose: Pose3D = Pose3D()  # relative to the link, or in the world when fixed
    look_at_m: Vec3 | None = None  # fixed cameras: point the optical axis at this world point
    width: int = 640
    height: int = 480
    fovy_deg: float = 45.0
    near_m: float = 0.05
    far_m: float = 10.0
    rate_hz: float = 5.0  # 0 = only on request (capture queryable)
    noise: CameraNoise | None = None  # None: frames exactly as rendered
    # Samples per pixel along each axis, averaged: a sensor's pixel integrates the light over
    # its area, a rasteriser samples its centre (edges then fall on pixel boundaries, which
    # biases sub-pixel measurements such as marker corners). Costs supersample^2 the pixels.
    supersample: int = 1

    def __post_init__(self) -> None:
        _within("width", self.width, 16, 4096)
        _within("height", self.height, 16, 4096)
        _within("supersample", self.supersample, 1, 4)
        _within("width x supersample", self.width * self.supersample, 16, 8192)
        _within("height x supersample", self.height * self.supersample, 16, 8192)
        _within("fovy_deg", self.fovy_deg, 1.0, 170.0)
        _within("rate_hz", self.rate_hz, 0.0, 60.0)
        if not (0 < self.near_m < self.far_m):
            raise ValueError("need 0 < near_m < far_m")


class LidarSpec(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    name: str
    link: str | None = None  # robot link it is mounted on; None = fixed in the world
    pose: Pose3D = Pose3D()  # scan plane = the sensor's x-y plane
    fov_deg: float = 270.0
    resolution_deg: float = 0.5
    range_min_m: float = 0.05
    range_max_m: float = 10.0
    rate_hz: float = 10.0
    noise_std_m: float = 0.01

    def __post_init__(self) -> None:
        _within("fov_deg", self.fov_deg, 1.0, 360.0)
        _within("resolution_deg", self.resolution_deg, 0.05, 10.0)
        _within("rate_hz", self.rate_hz, 0.1, 50.0)
        _within("noise_std_m", self.noise_std_m, 0.0, 0.5)
        if not (0 <= self.range_min_m < self.range_max_m <= 100):
            raise ValueError("need 0 <= range_min_m < range_max_m <= 100")


class RobotSpec(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    model: str = "fetch"
    base: Pose2D = Pose2D()
    gripper_opening_m: float = 0.14  # widened at load time to hold the coffee can (Ø102 mm)
    cameras: list[CameraSpec] = []
    lidars: list[LidarSpec] = []

    def __post_init__(self) -> None:
        if self.model not in ROBOTS:
            raise ValueError(
                f"robot model {self.model!r} is not supported (supported: {', '.join(ROBOTS)})"
            )
        _within("gripper_opening_m", self.gripper_opening_m, 0.02, 0.3)


class FurnitureKind(enum.Enum):
    TABLE = "table"
    SHELF = "shelf"
    CONTAINER = "container"
    TRAY = "tray"
    BIN = "bin"  # an open box standing on the floor that products are dropped into


def _field_within(name: str, v: float, lo: float, hi: float) -> None:
    """As :func:`_within`, located at the field ``name`` (its own line in the file)."""
    if not (lo <= v <= hi):
        raise FieldProblem((name,), f"{name} must be within [{lo}, {hi}], got {v}")


class HandleSpec(msgspec.Struct, kw_only=True, forbid_unknown_fields=True, frozen=True):
    """A bar along a sliding board's front edge, held off it on two posts: a gripper closes on
    the bar, or hooks behind it, to pull the board out and push it back."""

    width_m: float = 0.20  # the bar's length along the edge
    standoff_m: float = 0.035  # from the board's front edge to the bar's far side
    bar_m: float = 0.012  # the bar's square section

    def __post_init__(self) -> None:
        _field_within("width_m", self.width_m, 0.03, 2.0)
        _field_within("bar_m", self.bar_m, 0.004, 0.04)
        _field_within("standoff_m", self.standoff_m, self.bar_m + 0.01, 0.15)


class SlidingSpec(msgspec.Struct, kw_only=True, forbid_unknown_fields=True, frozen=True):
    """A shelf's boards slide out towards the front (-y of the shelf), each on its own
    prismatic joint, from 0 (in) to ``slide_m``. The joint's friction (Coulomb: a coefficient
    of the load the slide carries) holds a board where it is left; its damping (a drive of
    zero stiffness: no spring back) stops it within millimetres once let go."""

    slide_m: float = 0.25
    friction: float = 0.3  # PhysX articulation joint friction coefficient
    damping_n_s_m: float = 20.0
    board_mass_kg: float = 2.0
    handle: HandleSpec = HandleSpec()

    def __post_init__(self) -> None:
        _field_within("slide_m", self.slide_m, 0.02, 1.0)
        _field_within("friction", self.friction, 0.0, 2.0)
        _field_within("damping_n_s_m", self.damping_n_s_m, 0.0, 1000.0)
        _field_within("board_mass_kg", self.board_mass_kg, 0.1, 50.0)


class Furniture(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    kind: FurnitureKind
    name: str
    pose: Pose2D = Pose2D()
    size_m: Vec3 | None = None  # outer extents (table, shelf, container)
    tiers_m: list[float] = []  # shelf: heights of the boards' top surfaces
    board_thickness_m: float = 0.02
    wall_m: float = 0.01  # container / tray wall thickness
    tray: str | None = None  # tray: a name from layouts/trays.yaml
    support: str | None = None  # the furniture it rests on (a tray or container on a table)
    sliding: SlidingSpec | None = None  # shelf: boards that slide out (None: fixed boards)
    color: tuple[float, ...] = (0.6, 0.45, 0.3)

    def __post_init__(self) -> None:
        if self.kind is FurnitureKind.TRAY:
            if self.tray is None:
                raise ValueError("a tray needs `tray:` naming a size in layouts/trays.yaml")
        elif self.size_m is None:
            raise ValueError(f"a {self.kind.value} needs size_m: [width, depth, height]")
        else:
            _positive("size_m", *self.size_m)
        if self.kind is FurnitureKind.SHELF:
            if len(self.tiers_m) < 2:
                raise ValueError("a shelf needs at least two tiers (tiers_m)")
            if sorted(self.tiers_m) != list(self.tiers_m):
                raise ValueError("tiers_m must be increasing")
        if self.sliding is not None:
            if self.kind is not FurnitureKind.SHELF:
                raise FieldProblem(("sliding",), "sliding: only a shelf has sliding boards")
            depth = self.size_m[1]
            if self.sliding.slide_m > 0.9 * depth:
                raise FieldProblem(
                    ("sliding", "slide_m"),
                    f"slide_m {self.sliding.slide_m} m: a board slides out at most 90% of the "
                    f"shelf's depth ({0.9 * depth:.3f} m) so that it stays on its slide",
                )
            if self.sliding.handle.width_m > self.size_m[0] - 0.06:
                raise FieldProblem(
                    ("sliding", "handle", "width_m"),
                    f"handle width_m {self.sliding.handle.width_m} m is wider than the board",
                )


def _iso_time(name: str, text: str | None) -> datetime | None:
    if text is None:
        return None
    try:
        return datetime.fromisoformat(text)
    except ValueError:
        raise FieldProblem(
            (name,), f"{name} must be an ISO date or date and time (2026-12-18T09:00), got {text!r}"
        ) from None


class ObjectPlacement(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    type: str
    name: str | None = None
    pose: Pose2D | None = None  # None: a seeded random spot in the search area
    support: str | None = None  # a furniture name (table, tray, shelf tier "shelf:1", container)
    posture: Posture | None = None  # None: seeded, from the scene's posture mix
    expiry: str | None = None  # a product's expiry: ISO date or date and time

    def __post_init__(self) -> None:
        _iso_time("expiry", self.expiry)

    @property
    def expiry_time(self) -> datetime | None:
        return _iso_time("expiry", self.expiry)


class PlacementJitter(msgspec.Struct, kw_only=True, forbid_unknown_fields=True, frozen=True):
    """Seeded variations of the objects given a pose: each is moved by up to ``xy_m`` along x
    and y of its support's frame and turned by up to ``yaw_deg``, drawn from the scene's seed
    (a stream of its own: the rest of the layout is as it is without)."""

    xy_m: float = 0.0
    yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        _field_within("xy_m", self.xy_m, 0.0, 0.1)
        _field_within("yaw_deg", self.yaw_deg, 0.0, 45.0)


class SearchArea(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    center_m: tuple[float, float]
    size_m: tuple[float, float]
    min_separation_m: float = 0.12

    def __post_init__(self) -> None:
        _positive("size_m", *self.size_m)


class Scene(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    name: str
    description: str = ""
    seed: int = 0
    physics_hz: float = 500.0
    floor_color: tuple[float, ...] = (0.82, 0.80, 0.76)
    robot: RobotSpec = msgspec.field(default_factory=RobotSpec)
    cameras: list[CameraSpec] = []  # fixed cameras
    lidars: list[LidarSpec] = []  # fixed LiDARs
    furniture: list[Furniture] = []
    search_area: SearchArea | None = None
    non_default_count: int = 0  # how many randomly-postured objects are non-default
    jitter: PlacementJitter | None = None  # seeded offsets of the posed objects
    # The store's date and time when a run starts: a product whose expiry is before it is due
    # for disposal (store scenes; ISO date or date and time).
    clock: str | None = None
    objects: list[ObjectPlacement] = []

    @property
    def clock_time(self) -> datetime | None:
        return _iso_time("clock", self.clock)

    def drivable_bounds_m(self, margin_m: float = 2.0) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) the base may be sent to: the box around the robot's
        start, the search area and the furniture standing on the floor, ``margin_m`` wider."""
        base = self.robot.base
        xs, ys = [base.x_m], [base.y_m]
        if self.search_area is not None:
            (cx, cy), (sx, sy) = self.search_area.center_m, self.search_area.size_m
            xs += [cx - sx / 2, cx + sx / 2]
            ys += [cy - sy / 2, cy + sy / 2]
        for f in self.furniture:
            if f.support is None:
                r = 0.5 * math.hypot(*f.size_m[:2]) if f.size_m else 0.0
                xs += [f.pose.x_m - r, f.pose.x_m + r]
                ys += [f.pose.y_m - r, f.pose.y_m + r]
        return min(xs) - margin_m, min(ys) - margin_m, max(xs) + margin_m, max(ys) + margin_m

    def __post_init__(self) -> None:
        _within("physics_hz", self.physics_hz, 240.0, 5000.0)
        names = [f.name for f in self.furniture]
        if len(set(names)) != len(names):
            raise ValueError(f"furniture names must be unique: {names}")
        sensors = [c.name for c in [*self.cameras, *self.robot.cameras]]
        if len(set(sensors)) != len(sensors):
            raise ValueError(f"camera names must be unique: {sensors}")
        if any(o.pose is None and o.support is None for o in self.objects) and not self.search_area:
            raise ValueError("objects without a pose need a search_area")
        if not (0 <= self.non_default_count <= len(self.objects)):
            raise ValueError("non_default_count must be between 0 and the number of objects")
        _iso_time("clock", self.clock)
        times = [o.expiry_time for o in self.objects if o.expiry is not None]
        if times and len({t.tzinfo is None for t in times + [self.clock_time or times[0]]}) > 1:
            raise FieldProblem(("clock",), "clock and expiries: all with a time zone or none")


def scene_path(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") and p.exists():
        return p
    candidate = SCENES_DIR / f"{name_or_path}.yaml"
    if candidate.exists():
        return candidate
    raise ConfigError(
        candidate, None, None, f"no scene named {name_or_path!r} (see `stowbot scene list`)"
    )


def list_scenes() -> list[Path]:
    return sorted(p for p in SCENES_DIR.glob("*.yaml") if p.name != "catalog.yaml")


def load_scene(name_or_path: str) -> Scene:
    """Load and validate a scene, including its object types against the catalog."""
    path = scene_path(name_or_path)
    known = load_catalog().objects

    def check(scene: Scene) -> None:
        printed: dict[str, int] = {}
        for i, obj in enumerate(scene.objects):
            if obj.type not in known:
                raise FieldProblem(
                    ("objects", i, "type"),
                    f"unknown object type {obj.type!r}; known: {', '.join(sorted(known))}",
                )
            for marker in known[obj.type].markers:
                printed[marker.dictionary] = printed.get(marker.dictionary, 0) + 1
                if printed[marker.dictionary] > dictionary_size(marker.dictionary):
                    raise FieldProblem(
                        ("objects", i, "type"),
                        f"the scene's products print more markers of {marker.dictionary} "
                        f"than it has ids ({dictionary_size(marker.dictionary)})",
                    )

    return load_typed(path, Scene, check)
