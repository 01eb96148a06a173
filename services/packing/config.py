"""Packing configuration: resolution, rotations, margin, gripper, scoring and search mode.

Defaults follow the tidy-up paper (37 x 29 cm tray, 5 deg rotation step) and DESIGN.md (HSR
gripper opening ~135 mm, <= 50 ms per placement at 1 mm/px on 2 cores).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum


class ScoringRule(StrEnum):
    """How a feasible placement is ranked (higher score is better); see ``packing.search``."""

    BOTTOM_LEFT = "bottom-left"
    MOST_CONTACT = "most-contact"


class Corner(StrEnum):
    """The tray corner that placements are packed towards (tray-frame names)."""

    TOP_LEFT = "top-left"
    TOP_RIGHT = "top-right"
    BOTTOM_LEFT = "bottom-left"
    BOTTOM_RIGHT = "bottom-right"


class SearchMode(StrEnum):
    """``coarse-to-fine`` is the fast default; ``exact`` searches all rotations at full res."""

    COARSE_TO_FINE = "coarse-to-fine"
    EXACT = "exact"


class Symmetry(StrEnum):
    """Rotational symmetry of a footprint about its reference point."""

    NONE = "none"
    HALF_TURN = "half-turn"
    CIRCULAR = "circular"


@dataclass(kw_only=True, frozen=True)
class GripperSpec:
    """A parallel gripper seen from above while it releases the object.

    The fingers close along the grasp axis. While opening to ``opening_mm`` they sweep a band
    ``opening_mm + 2 * finger_thickness_mm`` long (along the axis) and ``finger_width_mm`` wide,
    centred on the grasp point; that band is the clearance region that must not land on other
    objects. The default opening is the tidy-up paper's HSR (~135 mm).

    The palm above the fingers is a ``palm_length_mm`` (along the axis) x ``palm_width_mm``
    rectangle, also centred on the grasp point. It comes down to just above the held object, so
    it only has to miss objects *taller than its lower face* (the planner's ``high`` cells);
    ``None`` leaves it out.
    """

    opening_mm: float = 135.0
    finger_width_mm: float = 20.0
    finger_thickness_mm: float = 10.0
    palm_length_mm: float | None = None
    palm_width_mm: float | None = None

    def __post_init__(self) -> None:
        for name in (
            "opening_mm",
            "finger_width_mm",
            "finger_thickness_mm",
            "palm_length_mm",
            "palm_width_mm",
        ):
            value = getattr(self, name)
            if value is None and name.startswith("palm"):
                continue
            if not (math.isfinite(value) and 0 < value <= 1000):
                raise ValueError(f"gripper {name} must be in (0, 1000] mm, got {value}")
        if (self.palm_length_mm is None) != (self.palm_width_mm is None):
            raise ValueError("give both palm_length_mm and palm_width_mm, or neither")

    @property
    def has_palm(self) -> bool:
        return self.palm_length_mm is not None


@dataclass(kw_only=True, frozen=True)
class PackingConfig:
    """Planner settings. Lengths in mm, angles in degrees; pixel sizes follow from ``mm_per_px``."""

    mm_per_px: float = 1.0
    rotation_step_deg: float = 5.0
    margin_mm: float = 5.0
    # The object's margin to the tray's walls (at least ``margin_mm``): an edge let down on the
    # 15 mm rim tips a tall object over, and the placement errors seen on the tray (4-10 mm;
    # the tray's corners, the grasp, a 2 deg tilt in the fingers) close a 5 mm gap.
    wall_margin_mm: float = 12.0
    # The palm's margin to taller objects: it is big and rigid, and both its own placement's
    # error and the neighbour's (each a few mm) close the gap.
    palm_margin_mm: float = 15.0
    # The object's margin to tall objects (reaching ``tall_object_mm`` above the tray floor or
    # more), at least ``margin_mm``: a chips can or a bottle tips over when the object let down
    # beside it touches it, and the placement errors the check sees (median 4-11 mm per object
    # type) close a 5 mm gap.
    tall_margin_mm: float = 12.0
    tall_object_mm: float = 150.0
    scoring: ScoringRule = ScoringRule.BOTTOM_LEFT
    anchor: Corner = Corner.TOP_LEFT
    # Bottom-left cost = depth extent + width_weight * width extent (both from the anchor corner).
    width_weight: float = 0.25
    # Most-contact: fraction of a ring this wide, just outside the margin, on walls or objects.
    contact_ring_mm: float = 3.0
    search: SearchMode = SearchMode.COARSE_TO_FINE
    coarse_mm_per_px: float = 4.0
    # Coarse-to-fine searches at most this many rotations again at full resolution.
    refine_rotations: int = 6
    # IoU of a footprint with its rotated copy above which it counts as symmetric. It only prunes
    # the search; every returned placement is checked with the true rotated footprint.
    symmetry_iou: float = 0.95
    fft_workers: int = 2

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mm_per_px) and self.mm_per_px > 0):
            raise ValueError(f"mm_per_px must be > 0, got {self.mm_per_px}")
        if not (0 < self.rotation_step_deg <= 360):
            raise ValueError(f"rotation_step_deg must be in (0, 360], got {self.rotation_step_deg}")
        turns = 360.0 / self.rotation_step_deg
        if abs(turns - round(turns)) > 1e-6:
            raise ValueError(
                f"rotation_step_deg must divide 360 evenly, got {self.rotation_step_deg}"
            )
        if not (0 <= self.margin_mm <= 100):
            raise ValueError(f"margin_mm must be in [0, 100], got {self.margin_mm}")
        if not (self.margin_mm <= self.wall_margin_mm <= 100):
            raise ValueError(
                f"wall_margin_mm must be in [margin_mm, 100], got {self.wall_margin_mm}"
            )
        if not (0 <= self.tall_margin_mm <= 100):
            raise ValueError(f"tall_margin_mm must be in [0, 100], got {self.tall_margin_mm}")
        if not (self.tall_object_mm > 0):
            raise ValueError(f"tall_object_mm must be > 0, got {self.tall_object_mm}")
        if not (0 <= self.palm_margin_mm <= 100):
            raise ValueError(f"palm_margin_mm must be in [0, 100], got {self.palm_margin_mm}")
        if not (0 <= self.width_weight <= 10):
            raise ValueError(f"width_weight must be in [0, 10], got {self.width_weight}")
        if not (0 < self.contact_ring_mm <= 50):
            raise ValueError(f"contact_ring_mm must be in (0, 50], got {self.contact_ring_mm}")
        if not (math.isfinite(self.coarse_mm_per_px) and self.coarse_mm_per_px > 0):
            raise ValueError(f"coarse_mm_per_px must be > 0, got {self.coarse_mm_per_px}")
        if self.refine_rotations < 1:
            raise ValueError(f"refine_rotations must be >= 1, got {self.refine_rotations}")
        if not (0.5 <= self.symmetry_iou <= 1.0):
            raise ValueError(f"symmetry_iou must be in [0.5, 1], got {self.symmetry_iou}")
        if self.fft_workers < 1:
            raise ValueError(f"fft_workers must be >= 1, got {self.fft_workers}")
        for enum_type, name in (
            (ScoringRule, "scoring"),
            (Corner, "anchor"),
            (SearchMode, "search"),
        ):
            # Accept the enum's string value; an unknown one raises a ValueError naming it.
            object.__setattr__(self, name, enum_type(getattr(self, name)))

    @property
    def rotation_count(self) -> int:
        """Rotations over a full turn (72 at the default 5 deg)."""
        return round(360.0 / self.rotation_step_deg)

    @property
    def margin_px(self) -> int:
        return math.ceil(self.margin_mm / self.mm_per_px - 1e-9)

    @property
    def wall_margin_px(self) -> int:
        return math.ceil(self.wall_margin_mm / self.mm_per_px - 1e-9)

    @property
    def palm_margin_px(self) -> int:
        return math.ceil(self.palm_margin_mm / self.mm_per_px - 1e-9)

    @property
    def coarse_factor(self) -> int:
        """Fine pixels per coarse pixel (1 means the coarse level is skipped)."""
        return max(1, round(self.coarse_mm_per_px / self.mm_per_px))
