"""Shelf layouts (``layouts/shelves.yaml``): the store paper's static display planning.

A layout is for one scene's shelf and holds rows. A row is ``count`` items of one product type
on one tier's board, standing upright (their default posture) at ``yaw_deg``: the first item's
centre is at ``reference_m`` and each next one ``spacing_m`` further along the board's
``along`` axis (+x: to the right seen from the front; +y: towards the back).

Coordinates are in the board's frame (:mod:`services.world.shelf`): its centre, x along the
board, y its depth with the front edge at -y; an item's footprint is the rectangle round its
catalog parts seen from above. On load (and before every save) each row is checked against
the scene: the tier exists, the type is a catalog product, every item's footprint lies on the
board and under the board above, and no two items overlap. A problem reads
``file:line: field '...': problem``.

The file in use is the one ``$STOWBOT_LAYOUTS`` names, else the current folder's
``layouts/shelves.yaml``, else the shipped one (:mod:`services.common.operator_files`).
"""

from __future__ import annotations

import enum
import functools
import math
import re
from dataclasses import dataclass
from pathlib import Path

import msgspec
import numpy as np

from services.common.operator_files import for_editing, in_use
from services.common.yamlio import (
    ConfigError,
    FieldProblem,
    atomic_write_text,
    convert_typed,
    load_typed,
    parse_with_lines,
    yaml_number,
)
from services.world.catalog import ObjectModel, load_catalog
from services.world.geometry import part_points
from services.world.shelf import board_half_m
from services.world.spec import Furniture, FurnitureKind, Scene, load_scene

LAYOUTS_PATH = Path(__file__).resolve().parents[2] / "layouts" / "shelves.yaml"
LAYOUTS_ENV = "STOWBOT_LAYOUTS"
LAYOUTS_RELATIVE = "layouts/shelves.yaml"
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
MAX_ROWS = 32
MAX_COUNT = 100
OVERLAP_TOL_M = 1e-6  # footprints touching (a gap of 0) are allowed
HEADER = (
    "# Shelf layouts (static display planning): per layout, the scene's shelf it is for and its\n"
    "# rows. A row: `count` items of product `type` standing on tier `tier`'s board at\n"
    "# `yaw_deg`, the first one's centre at `reference_m` [x, y] (the board's frame: its centre,\n"
    "# x along it, y its depth, front edge at -y), each next `spacing_m` further along `along`\n"
    "# (x or y). Edit with `stowbot layout add|edit|remove`.\n"
)


class Along(enum.Enum):
    X = "x"  # along the board, to the right seen from the front
    Y = "y"  # into its depth, towards the back


def _finite(name: str, *values: float) -> None:
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
        raise FieldProblem((name,), f"{name} must be finite numbers, got {list(values)}")


class Row(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    tier: int  # 0: the lowest board
    type: str  # a catalog product
    count: int
    reference_m: tuple[float, float]  # the first item's centre on the board (x, y)
    spacing_m: float  # centre to centre
    along: Along = Along.Y
    yaw_deg: float = 0.0  # the items' yaw on the board (0: their +x along the board's)

    def __post_init__(self) -> None:
        if self.tier < 0:
            raise FieldProblem(("tier",), f"tier must be 0 or more, got {self.tier}")
        if not self.type:
            raise FieldProblem(("type",), "type: a row needs a product type")
        if not 1 <= self.count <= MAX_COUNT:
            raise FieldProblem(("count",), f"count must be 1 to {MAX_COUNT}, got {self.count}")
        _finite("reference_m", *self.reference_m)
        _finite("spacing_m", self.spacing_m)
        if not 0 < self.spacing_m <= 2.0:
            raise FieldProblem(
                ("spacing_m",), f"spacing_m must be within (0, 2] m, got {self.spacing_m}"
            )
        _finite("yaw_deg", self.yaw_deg)
        if not -180 <= self.yaw_deg <= 180:
            raise FieldProblem(
                ("yaw_deg",), f"yaw_deg must be within [-180, 180], got {self.yaw_deg}"
            )


class ShelfLayout(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    scene: str  # the scene (scenes/<scene>.yaml) whose shelf it is for
    shelf: str = "shelf"  # the shelf's furniture name in that scene
    rows: list[Row]

    def __post_init__(self) -> None:
        if not 1 <= len(self.rows) <= MAX_ROWS:
            raise FieldProblem(("rows",), f"rows: give 1 to {MAX_ROWS} rows, got {len(self.rows)}")

    @property
    def item_count(self) -> int:
        return sum(r.count for r in self.rows)


class ShelvesFile(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    layouts: dict[str, ShelfLayout]


@dataclass(frozen=True)
class Footprint:
    """An upright item's rectangle seen from above, in its own frame, and its height."""

    x_m: tuple[float, float]  # min, max
    y_m: tuple[float, float]
    z_m: tuple[float, float]  # its origin is -z_m[0] above the board it stands on

    @property
    def height_m(self) -> float:
        return self.z_m[1] - self.z_m[0]

    def corners(self, x: float, y: float, yaw_deg: float) -> np.ndarray:
        """The rectangle's corners [4, 2] (counter-clockwise) with its origin at (x, y)."""
        (x0, x1), (y0, y1) = self.x_m, self.y_m
        local = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
        return local @ np.array([[c, s], [-s, c]]) + [x, y]


def footprint(model: ObjectModel) -> Footprint:
    pts = np.concatenate([part_points(p) for p in model.parts])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return Footprint(*((float(lo[k]), float(hi[k])) for k in range(3)))


@functools.cache
def _catalog_footprints() -> dict[str, Footprint]:
    return {name: footprint(m) for name, m in load_catalog().objects.items()}


def product_footprint(type_: str) -> Footprint:
    fps = _catalog_footprints()
    if type_ not in fps:
        raise KeyError(type_)
    return fps[type_]


def row_positions(row: Row) -> np.ndarray:
    """The row's item centres on its board [count, 2]: the reference point, then a step of
    ``spacing_m`` along ``along`` per item."""
    step = np.array([1.0, 0.0] if row.along is Along.X else [0.0, 1.0]) * row.spacing_m
    return np.asarray(row.reference_m, float) + np.arange(row.count)[:, None] * step


def _overlap_m(a: np.ndarray, b: np.ndarray) -> float:
    """How far two convex polygons overlap (the least penetration over their edge normals;
    0 or less: apart or touching)."""
    depth = math.inf
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for n in np.c_[edges[:, 1], -edges[:, 0]] / np.hypot(*edges.T)[:, None]:
            pa, pb = a @ n, b @ n
            depth = min(depth, min(pa.max(), pb.max()) - max(pa.min(), pb.min()))
    return depth


def shelf_furniture(scene: Scene, name: str) -> Furniture:
    shelves = [f for f in scene.furniture if f.kind is FurnitureKind.SHELF]
    for f in shelves:
        if f.name == name:
            return f
    known = ", ".join(f.name for f in shelves) or "none"
    raise ValueError(f"scene {scene.name!r} has no shelf {name!r}; shelves: {known}")


def check_layout(layout: ShelfLayout, scene: Scene) -> None:
    """Raise FieldProblem (a path inside the layout) if the rows do not fit the scene's shelf."""
    try:
        shelf = shelf_furniture(scene, layout.shelf)
    except ValueError as exc:
        raise FieldProblem(("shelf",), str(exc)) from None
    hx, hy = board_half_m(shelf)
    tiers = shelf.tiers_m
    placed: list[tuple[int, int, int, np.ndarray]] = []  # row, item, tier, corners
    for i, row in enumerate(layout.rows):
        if row.tier >= len(tiers):
            raise FieldProblem(
                ("rows", i, "tier"),
                f"tier {row.tier}: shelf {shelf.name!r} has tiers 0 to {len(tiers) - 1}",
            )
        try:
            fp = product_footprint(row.type)
        except KeyError:
            raise FieldProblem(
                ("rows", i, "type"),
                f"unknown product type {row.type!r}; known: "
                + ", ".join(sorted(_catalog_footprints())),
            ) from None
        if row.tier + 1 < len(tiers):
            room = tiers[row.tier + 1] - shelf.board_thickness_m - tiers[row.tier]
            if fp.height_m > room:
                raise FieldProblem(
                    ("rows", i, "tier"),
                    f"a {row.type} stands {fp.height_m * 1000:.0f} mm tall: tier {row.tier} has "
                    f"{room * 1000:.0f} mm under the board above",
                )
        for k, (x, y) in enumerate(row_positions(row)):
            corners = fp.corners(x, y, row.yaw_deg)
            past = max(
                corners[:, 0].max() - hx,
                -hx - corners[:, 0].min(),
                corners[:, 1].max() - hy,
                -hy - corners[:, 1].min(),
            )
            if past > OVERLAP_TOL_M:
                field = "reference_m" if k == 0 else "count"
                raise FieldProblem(
                    ("rows", i, field),
                    f"row {i}'s item {k + 1} at ({x:.3f}, {y:.3f}) m reaches {past * 1000:.1f} mm "
                    f"off the board (x within +-{hx:.3f} m, y within +-{hy:.3f} m)",
                )
            for j, m, tier, other in placed:
                if tier == row.tier and (d := _overlap_m(corners, other)) > OVERLAP_TOL_M:
                    same = j == i
                    where = f"its item {m + 1}" if same else f"row {j}'s item {m + 1}"
                    raise FieldProblem(
                        ("rows", i, "spacing_m" if same else "reference_m"),
                        f"row {i}'s item {k + 1} at ({x:.3f}, {y:.3f}) m overlaps {where} by "
                        f"{d * 1000:.1f} mm ({row.type} is {(fp.x_m[1] - fp.x_m[0]) * 1000:.0f} x "
                        f"{(fp.y_m[1] - fp.y_m[0]) * 1000:.0f} mm)",
                    )
            placed.append((i, k, row.tier, corners))


def check_file(layouts: dict[str, ShelfLayout]) -> None:
    """Check every layout against its scene (FieldProblem paths from the file's root)."""
    for name, layout in layouts.items():
        if not NAME_PATTERN.match(name):
            raise FieldProblem(("layouts", name), f"layout name {name!r}: {NAME_RULE}")
        try:
            scene = load_scene(layout.scene)
        except ConfigError as exc:
            raise FieldProblem(
                ("layouts", name, "scene"), f"scene {layout.scene!r}: {exc}"
            ) from None
        try:
            check_layout(layout, scene)
        except FieldProblem as exc:
            raise FieldProblem(("layouts", name, *exc.path), str(exc)) from None


NAME_RULE = "start with a letter or digit and hold only letters, digits, '_', '-' and '.'"


def dotted(path: tuple) -> str:
    """``('layouts', 'a', 'rows', 2, 'count')`` -> ``layouts.a.rows[2].count``."""
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")


def layouts_path() -> Path:
    """The layouts file in use: ``$STOWBOT_LAYOUTS``, else ``./layouts/shelves.yaml``, else the
    shipped one."""
    return in_use(LAYOUTS_ENV, LAYOUTS_RELATIVE, LAYOUTS_PATH)


def layouts_to_edit(path: Path) -> tuple[Path, bool]:
    return for_editing(path, LAYOUTS_RELATIVE, LAYOUTS_PATH)


def load_layouts(path: Path | None = None) -> dict[str, ShelfLayout]:
    """Read and check a layouts file; ConfigError names file, line and field."""
    return load_typed(path or layouts_path(), ShelvesFile, lambda f: check_file(f.layouts)).layouts


def dump_layouts(layouts: dict[str, ShelfLayout]) -> str:
    """The YAML text of a layouts file: one block per layout, a row on a line of its own."""
    lines = [HEADER.rstrip("\n"), "layouts:"]
    for name, layout in layouts.items():
        lines += [
            f"  {name}:",
            f"    scene: {layout.scene}",
            f"    shelf: {layout.shelf}",
            "    rows:",
        ]
        for r in layout.rows:
            x, y = (yaml_number(v) for v in r.reference_m)
            lines.append(
                f"      - {{tier: {r.tier}, type: {r.type}, count: {r.count}, "
                f"reference_m: [{x}, {y}], spacing_m: {yaml_number(r.spacing_m)}, "
                f"along: {r.along.value}, yaw_deg: {yaml_number(r.yaw_deg)}}}"
            )
    return "\n".join(lines) + "\n"


def save_layouts(layouts: dict[str, ShelfLayout], path: Path | None = None) -> Path:
    """Check ``layouts`` and write them atomically; the old file stays if anything is wrong
    (ValueError naming the layout's field)."""
    path = path or layouts_path()
    text = dump_layouts(layouts)
    data, lines = parse_with_lines(text, str(path))
    try:
        back = convert_typed(data, ShelvesFile, str(path), lines).layouts
    except ConfigError as exc:
        raise ValueError(f"{exc.field}: {exc.problem}" if exc.field else exc.problem) from None
    if back != layouts:
        raise ValueError("the layouts file text does not read back to the same layouts")
    try:
        check_file(back)
    except FieldProblem as exc:
        raise ValueError(f"{dotted(exc.path)}: {exc}") from None
    atomic_write_text(path, text)
    return path
