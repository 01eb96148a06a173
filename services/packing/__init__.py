"""Packing: where on the tray to put an object (tidy-up paper III.E), by FFT non-overlap."""

from services.packing.config import (
    Corner,
    GripperSpec,
    PackingConfig,
    ScoringRule,
    SearchMode,
    Symmetry,
)
from services.packing.drawing import draw_plan
from services.packing.kernels import FootprintKernels, build_kernels, detect_symmetry
from services.packing.planner import Placement, plan_placement
from services.packing.tray_frame import (
    TrayTransform,
    WorldPose,
    fit_tray_transform,
    tray_to_world,
    world_to_tray,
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
