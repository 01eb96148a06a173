"""Tray sizes (``layouts/trays.yaml``): read by the sim host, perception and packing.

The file in use is the one the ``STOWBOT_TRAYS`` environment variable names, else the
current folder's ``layouts/trays.yaml`` when it has one, else the shipped one
(:mod:`services.common.operator_files`). :func:`save_trays` validates every entry, checks
that the text it is about to write reads back to the same trays, and only then replaces the
file atomically.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import msgspec

from services.common.operator_files import for_editing, in_use
from services.common.yamlio import (
    atomic_write_text,
    convert_typed,
    load_typed,
    parse_with_lines,
    yaml_number,
)
from services.world.spec import FurnitureKind, Scene

TRAYS_PATH = Path(__file__).resolve().parents[2] / "layouts" / "trays.yaml"
TRAYS_ENV = "STOWBOT_TRAYS"
TRAYS_RELATIVE = "layouts/trays.yaml"  # in an operator's project folder
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
HEADER = "# Tray sizes (inner usable area). Edit with `stowbot tray add|edit|remove`.\n"


def _check_range(name: str, v: float, lo: float, hi: float) -> None:
    if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{name} must be a number between {lo:g} and {hi:g} mm, got {v}")


class TraySize(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    width_mm: float  # inner usable extent along the tray's x axis
    depth_mm: float  # inner usable extent along the tray's y axis
    rim_height_mm: float = 15.0
    color: tuple[float, float, float] = (0.15, 0.35, 0.75)

    def __post_init__(self) -> None:
        for name, v, lo, hi in (
            ("width_mm", self.width_mm, 50, 2000),
            ("depth_mm", self.depth_mm, 50, 2000),
            ("rim_height_mm", self.rim_height_mm, 0, 200),
        ):
            _check_range(name, v, lo, hi)
        if not all(math.isfinite(c) and 0 <= c <= 1 for c in self.color):
            raise ValueError(f"color must be 3 numbers in [0, 1], got {list(self.color)}")


class TrayFile(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    trays: dict[str, TraySize]


def trays_path() -> Path:
    """The trays file in use: ``$STOWBOT_TRAYS``, else ``./layouts/trays.yaml``, else the
    shipped one."""
    return in_use(TRAYS_ENV, TRAYS_RELATIVE, TRAYS_PATH)


def trays_to_edit(path: Path) -> tuple[Path, bool]:
    """Where an edit of the trays file ``path`` is written (the current folder's copy of the
    shipped one, made first when needed: True)."""
    return for_editing(path, TRAYS_RELATIVE, TRAYS_PATH)


def load_trays(path: Path | None = None) -> dict[str, TraySize]:
    return load_typed(path or trays_path(), TrayFile).trays


def check_tray_name(name: str) -> None:
    if not NAME_PATTERN.match(name):
        raise ValueError(
            f"tray name {name!r} must start with a letter or digit and hold only letters, "
            "digits, '_', '-' and '.'"
        )


def tray_name(spec: Scene, name: str | None) -> str:
    """``name`` if the scene has such a tray; by default the scene's first tray."""
    trays = [f.name for f in spec.furniture if f.kind is FurnitureKind.TRAY]
    if not trays:
        raise ValueError(f"scene {spec.name!r} has no tray")
    if name is None:
        return trays[0]
    if name not in trays:
        raise ValueError(f"scene {spec.name!r} has no tray {name!r}; trays: {', '.join(trays)}")
    return name


def tray_size(spec: Scene, name: str, sizes: dict[str, TraySize]) -> TraySize:
    """The known size of the scene's tray ``name`` (the robot knows which tray it fills)."""
    kind = next(f.tray for f in spec.furniture if f.name == name)
    if kind not in sizes:
        raise ValueError(f"tray {name!r} is a {kind!r}, which the trays file does not define")
    return sizes[kind]


def dump_trays(trays: dict[str, TraySize]) -> str:
    """The YAML text of a trays file (header comment, one block per tray, in ``trays`` order)."""
    lines = [HEADER.rstrip("\n"), "trays:"]
    for name, t in trays.items():
        lines += [
            f"  {name}:",
            f"    width_mm: {yaml_number(t.width_mm)}",
            f"    depth_mm: {yaml_number(t.depth_mm)}",
            f"    rim_height_mm: {yaml_number(t.rim_height_mm)}",
            f"    color: [{', '.join(yaml_number(c) for c in t.color)}]",
        ]
    return "\n".join(lines) + "\n"


def save_trays(trays: dict[str, TraySize], path: Path | None = None) -> Path:
    """Validate ``trays`` and write them atomically; the old file stays if anything is wrong."""
    path = path or trays_path()
    for name, size in trays.items():
        check_tray_name(name)
        msgspec.convert(msgspec.to_builtins(size), TraySize)  # re-runs the checks
    text = dump_trays(trays)
    data, lines = parse_with_lines(text, str(path))
    if convert_typed(data, TrayFile, str(path), lines).trays != trays:
        raise ValueError("the trays file text does not read back to the same trays")
    atomic_write_text(path, text)
    return path
