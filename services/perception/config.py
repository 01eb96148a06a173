"""Perception parameters, each checked at construction; the defaults say where they come from.

Measured on rendered frames of ``home_tidyup`` (640x480 head camera, objects 1.1-1.7 m away,
the tray 0.8-1.0 m away): floor depth residual 0.24 mm std (max 3 mm); object point spacing
2-9 mm (3 cm on faces seen edge-on); rendered tray hue 212-214 deg (its trays.yaml colour:
220 deg) at saturation 0.51 (trays.yaml: 0.80); floor and table saturation < 0.3 or hue 30 deg.
"""

from __future__ import annotations

from dataclasses import dataclass, field


def _positive(**values: float) -> None:
    for name, v in values.items():
        if not v > 0:
            raise ValueError(f"{name} must be positive, got {v}")


@dataclass(kw_only=True)
class PlaneFitConfig:
    """RANSAC plane fit. 200 triples miss a plane holding 50% of the points with probability
    (1 - 0.5**3)**200 ~ 3e-12; the floor holds > 80% of a search-area frame."""

    inlier_tolerance_m: float = 0.005  # > the 3 mm worst floor residual, < the 10 mm bowl foot
    iterations: int = 200
    score_points: int = 5000  # random subset the hypotheses are scored on
    seed: int = 0

    def __post_init__(self) -> None:
        _positive(inlier_tolerance_m=self.inlier_tolerance_m)
        if self.iterations < 1 or self.score_points < 3:
            raise ValueError("need iterations >= 1 and score_points >= 3")


@dataclass(kw_only=True)
class DetectionConfig:
    """Objects in the search area: points above the support plane, clustered by DBSCAN."""

    plane: PlaneFitConfig = field(default_factory=PlaneFitConfig)
    min_height_m: float = 0.005  # a point this far above the support plane is an object's
    # Half the 8 cm minimum gap between footprints in home_tidyup's search area. A face seen
    # at a grazing angle has samples ~3 cm apart (measured at 640x480); 2 cm split such a
    # face off as an object of its own.
    cluster_eps_m: float = 0.04
    cluster_min_samples: int = 8
    voxel_m: float = 0.005  # DBSCAN runs on occupied voxels of this size (bounded memory)
    # Drop specks: the smallest catalog object (tomato soup can) gives ~150 points at 320x240.
    min_object_points: int = 40
    # Touching objects make one cluster (closer than ``cluster_eps_m``; a lying bottle rolled
    # against a box): a cluster whose pixels fall into two colours at least this far apart in
    # CIELAB chroma (a*, b*; shading changes lightness, much less chroma) is split in two,
    # each part at least ``colour_split_min_fraction`` of it. 0 turns the split off (do so,
    # or plug in a learned segmenter, for objects printed in several colours: the catalog's
    # are one colour each).
    colour_split_ab: float = 30.0
    colour_split_min_fraction: float = 0.1

    def __post_init__(self) -> None:
        _positive(
            min_height_m=self.min_height_m, cluster_eps_m=self.cluster_eps_m, voxel_m=self.voxel_m
        )
        if self.colour_split_ab < 0 or not (0 < self.colour_split_min_fraction < 0.5):
            raise ValueError(
                "colour_split_ab must be >= 0 and colour_split_min_fraction in (0, 0.5)"
            )
        if self.cluster_min_samples < 1 or self.min_object_points < 1:
            raise ValueError("cluster_min_samples and min_object_points must be >= 1")


@dataclass(kw_only=True)
class MaskConfig:
    """Top-down masks (the tidy-up paper's Fig. 4): dots at ``mm_per_px``, closed and filled."""

    mm_per_px: float = 1.0  # the packing planner's grid (DESIGN: 37 x 29 cm tray at 1 mm/px)
    # Closing kernel diameter in dot spacings: 2 bridges one missing row of samples.
    closing_spacings: float = 2.0
    margin_px: int = 4  # empty border around an object mask

    def __post_init__(self) -> None:
        _positive(mm_per_px=self.mm_per_px, closing_spacings=self.closing_spacings)
        if self.mm_per_px > 50:
            raise ValueError(f"mm_per_px must be at most 50, got {self.mm_per_px}")
        if self.margin_px < 0:
            raise ValueError("margin_px must be >= 0")


@dataclass(kw_only=True)
class TraySegmentationConfig:
    """Classical tray segmentation: hue near the tray's colour, saturated, with a depth return,
    largest connected region."""

    hue_tolerance_deg: float = 15.0  # rendered hue sits 6-8 deg off the trays.yaml colour
    min_saturation: float = 0.3  # rendered tray 0.51; floor and table-in-shadow < 0.3
    min_pixels: int = 200  # fewer tray pixels than this: no tray in view

    def __post_init__(self) -> None:
        _positive(hue_tolerance_deg=self.hue_tolerance_deg)
        if not (0 <= self.min_saturation < 1):
            raise ValueError(f"min_saturation must be in [0, 1), got {self.min_saturation}")


@dataclass(kw_only=True)
class TrayConfig:
    """Tray localisation and the dynamic tray mask."""

    segmentation: TraySegmentationConfig = field(default_factory=TraySegmentationConfig)
    plane: PlaneFitConfig = field(default_factory=PlaneFitConfig)
    mask: MaskConfig = field(default_factory=MaskConfig)
    prompt: str = "tray"  # for a text-prompted segmenter (the paper gives NanoSAM a prompt)
    # The tray's outer rectangle may exceed its inner (usable) size by two walls of at most this.
    max_wall_mm: float = 30.0
    # Points within this of the inner rim, no higher than the rim, are the tray's own walls.
    # Matches the 5 mm corner-accuracy target.
    wall_clearance_mm: float = 5.0
    occupied_min_height_m: float = 0.005  # as DetectionConfig.min_height_m
    height_tolerance_m: float = 0.005  # slack on the rim height band (as the plane tolerance)
    # Outline fit: edge points farther than this from the rectangle weigh less (soft L1); two
    # pixel footprints at 640x480 and 0.9 m.
    edge_tolerance_m: float = 0.003
    # Height map: a point's height counts for the cells this close (a box's front face and its
    # top fall in different cells; a few point spacings at 640x480 and 1 m).
    height_spread_mm: float = 10.0

    def __post_init__(self) -> None:
        _positive(
            max_wall_mm=self.max_wall_mm,
            height_spread_mm=self.height_spread_mm,
            occupied_min_height_m=self.occupied_min_height_m,
            height_tolerance_m=self.height_tolerance_m,
            edge_tolerance_m=self.edge_tolerance_m,
        )
        if self.wall_clearance_mm < 0:
            raise ValueError("wall_clearance_mm must be >= 0")
