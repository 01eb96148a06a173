"""Tray sizes (``layouts/trays.yaml``): read by the sim host, perception and packing."""

from __future__ import annotations

from pathlib import Path

import msgspec

from services.common.yamlio import load_typed

TRAYS_PATH = Path(__file__).resolve().parents[2] / "layouts" / "trays.yaml"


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
            if not (lo <= v <= hi):
                raise ValueError(f"{name} must be between {lo} and {hi} mm, got {v}")


class TrayFile(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    trays: dict[str, TraySize]


def load_trays(path: Path = TRAYS_PATH) -> dict[str, TraySize]:
    return load_typed(path, TrayFile).trays
