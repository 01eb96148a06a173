"""Packing: where on the tray to put an object (tidy-up paper III.E), by FFT non-overlap."""

from services.packing.algorithm import (
    FootprintKernels,
    Placement,
    TrayTransform,
    WorldPose,
    build_kernels,
    detect_symmetry,
    draw_plan,
    fit_tray_transform,
    plan_placement,
    tray_to_world,
    world_to_tray,
)
from services.packing.config import (
    Corner,
    GripperSpec,
    PackingConfig,
    ScoringRule,
    SearchMode,
    Symmetry,
)

__all__ = [
    "Corner",
    "FootprintKernels",
    "GripperSpec",
    "PackingConfig",
    "Placement",
    "ScoringRule",
    "SearchMode",
    "Symmetry",
    "TrayTransform",
    "WorldPose",
    "build_kernels",
    "detect_symmetry",
    "draw_plan",
    "fit_tray_transform",
    "plan_placement",
    "tray_to_world",
    "world_to_tray",
]
