"""The tidy-up's configuration, its steps, and the two contexts its step functions share: the
run's (:class:`Tidy`: the robot, the map, what the run has learnt so far) and the object's
(:class:`Item`: what one object's steps hand each other)."""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from services.bus import keys
from services.packing.messages import PackReply, PackRequest
from services.perception.messages import ObjectsReply, PerceivedObject, TrayReply
from services.posture.geometric import GeometricVerifier
from services.posture.messages import BaseFaceReply, BaseFaceRequest, PostureReply, PostureRequest
from services.skills.client import RobotClient
from services.skills.motions import Motions
from services.task.errors import StepFailed
from services.task.runner import ItemOutcome, StepRunner
from services.tidyup.grasp import GraspConfig, TopGrasp
from services.tidyup.site import SiteMap
from services.world.spec import ObjectModel

CARRY_OFFSET_M = (0.3, 0.45)  # hand position in the base frame while carrying (fwd, left)
# Where an object is stood on the storage table (turned, or set aside), from the storage pose
# (fwd, +-left): beside the tray, whose outer half-width is ~0.2 m on a 0.8 m table. The first
# spot no object was left on, at least SPOT_CLEARANCE_M away, is used (a second object set
# down on the first knocked it over, and the look after the turn saw the wrong one).
SET_DOWN_SPOTS_M = ((0.68, 0.3), (0.52, 0.3))
SPOT_CLEARANCE_M = 0.15
SET_DOWN_TORSO_M = 0.15  # where the carry torso does not reach the table with the hand level
# The empty hand while the head camera looks at an object set down on a spot (fwd, left on the
# spot's side, from the storage pose): high, behind and beside the shoulder, outside the view
# (at the carry point the arm hid part of a stood-up cracker box; on the far side of the base,
# the way back over the spot to pick it up took 7.6 s, from here 5.3 s).
LOOK_ASIDE_M = (-0.05, 0.5)


class System(enum.StrEnum):
    PROPOSED = "proposed"
    PREVIOUS = "previous"
    FIXED_POINT = "fixed-point"


class Step(enum.StrEnum):
    SEARCH = "search"
    APPROACH = "approach"
    VERIFY = "verify"
    ADJUST = "adjust"
    GRASP = "grasp"
    TRANSPORT = "transport"
    TRAY = "tray"
    PACK = "pack"
    PLACE = "place"
    CHECK = "check"
    REPLACE = "replace"


class Blocked(StepFailed):
    """The way down to a placement was blocked above it; the object is still in the hand."""


class Toppled(StepFailed):
    """Seen again after a failed grasp, the object is out of its default posture (the hand
    knocked it over); ``obj`` is what was seen."""

    def __init__(self, obj: PerceivedObject) -> None:
        super().__init__("a failed grasp knocked it out of its default posture")
        self.obj = obj


@dataclass(kw_only=True)
class TidyupConfig:
    system: System = System.PROPOSED
    max_objects: int | None = None
    grasp: GraspConfig = field(default_factory=GraspConfig)
    grasp_attempts: int = 2
    mm_per_px: float = 2.0
    reach_m: float = 0.62  # object distance in front of the base for a pick
    approach_torso_m: float = 0.0
    pick_hover_m: float = 0.22  # above the grasp point before going straight down to it
    carry_torso_m: float = 0.3
    # Object bottom above the table while carrying and over the tray: clears the tallest
    # object already there (the chips can, 25 cm).
    carry_clearance_m: float = 0.28
    place_drop_m: float = 0.006  # release this far above the planned contact
    place_speed_m_s: float = 0.12  # mean speed of the hand on the way down to the tray
    touch_down_tolerance_m: float = 0.02  # blocked lower than this above the plan: let go
    # Blocked higher: the hand met a neighbour (its placement error and this one's close the
    # packer's 5 mm gap): the tray is looked at again and the plan made with this margin, once.
    blocked_margin_mm: float = 20.0
    # Spots more than far_spot_m beyond the tray's centre: the base drives that much closer to
    # the table (the Fetch's front is then 2 cm from the table's edge at most).
    far_spot_m: float = 0.03
    base_forward_max_m: float = 0.07
    # Placement error seen by the check that makes the robot pick the object up and put it
    # where it was planned (the measurement is good to about 10 mm: see placement_check.py),
    # when at least this fraction of the planned footprint, moved by the seen offset, is seen
    # taken (a fallen object that passes is refused by the re-grasp's height check).
    check_tolerance_mm: float = 25.0
    replace_min_coverage: float = 0.25
    step_timeout_s: float = 600.0  # wall time per step before the run gives the object up
    step_timeouts_s: dict[str, float] = field(default_factory=dict)  # per step name, overrides
    record_views: bool = True  # camera pictures for the run record (one render each)


@dataclass(kw_only=True)
class ObjectOutcome(ItemOutcome):
    object_type: str = "?"
    placed: bool = False
    adjusted: bool = False
    replaced: bool = False  # the check found it off the plan and it was picked and put again
    planned_xy_yaw: tuple[float, float, float] | None = None  # world
    observed_error_mm: float | None = None


@dataclass(kw_only=True)
class Item:
    """What one object's steps hand each other."""

    outcome: ObjectOutcome
    seen: ObjectsReply | None = None  # perception's last reply (its picture goes to CLIP)
    grasp: TopGrasp | None = None  # the grasp of the object being placed
    held_tcp_height: float | None = None  # the TCP above the held object's bottom
    last_tray: TrayReply | None = None  # the latest tray view
    before_free: np.ndarray | None = None  # the tray mask before this placement
    planned_footprint: np.ndarray | None = None  # tray mask cells of the last plan
    regrasped: bool = False  # a re-place picked the object up

    @property
    def index(self) -> int:
        return self.outcome.index


def nearest(objects: list[PerceivedObject], xy) -> PerceivedObject:
    """The perceived object whose centroid is nearest ``xy`` (world x, y)."""
    return min(objects, key=lambda o: float(np.linalg.norm(np.array(o.centroid_m[:2]) - xy)))


def distance_xy(obj: PerceivedObject, xy) -> float:
    return float(np.linalg.norm(np.array(obj.centroid_m[:2]) - xy))


@dataclass(kw_only=True)
class Tidy:
    """The run's context: the robot (bus calls only), its motions, the map, the catalog, the
    configuration, and what the run has learnt so far."""

    robot: RobotClient
    motion: Motions
    site: SiteMap
    catalog: dict[str, ObjectModel]
    config: TidyupConfig
    steps: StepRunner
    images: Callable[[str, np.ndarray], None] = lambda name, img: None
    geometric: GeometricVerifier = field(default_factory=GeometricVerifier)
    remembered_free: np.ndarray | None = None  # the previous system's tray state
    failed_at: list[np.ndarray] = field(default_factory=list)  # given up (not tried again)
    left_at: list[np.ndarray] = field(default_factory=list)  # table spots with an object left

    def event(self, index: int, step: Step, phase: str, detail: str = "", **data) -> None:
        self.steps.event(index, step, phase, detail, **data)

    # --- bus calls of this task ----------------------------------------------------------
    def objects(self, item: Item, mm_per_px: float, roi=None) -> ObjectsReply:
        """Perception's objects in the head camera's view (kept in ``item``: the posture
        check shows CLIP the picture an object's mask was cut from)."""
        item.seen = self.robot.objects(mm_per_px, roi=roi)
        return item.seen

    def view(self, name: str) -> None:
        if self.config.record_views:
            self.images(name, self.robot.snapshot())

    def posture(self, req: PostureRequest) -> PostureReply:
        key = keys.perception("posture", self.robot.robot)
        return self.robot.call("posture", key, req, PostureReply, 300.0)

    def base_face(self, req: BaseFaceRequest) -> BaseFaceReply:
        key = keys.perception("base_face", self.robot.robot)
        return self.robot.call("posture", key, req, BaseFaceReply, 60.0)

    def pack(self, req: PackRequest) -> PackReply:
        return self.robot.call("packing", keys.packing_plan(self.robot.robot), req, PackReply, 60.0)

    # --- the map -------------------------------------------------------------------------
    def in_search_area(self, centroid) -> bool:
        (cx, cy), (sx, sy) = self.site.search_center_xy_m, self.site.search_size_m
        return abs(centroid[0] - cx) <= sx / 2 + 0.1 and abs(centroid[1] - cy) <= sy / 2 + 0.1

    def at_storage(self) -> bool:
        x, y, _ = self.robot.base_pose()
        sx, sy, _ = self.site.storage_pose
        return math.hypot(x - sx, y - sy) < 0.05

    def table_spot(self, side: float) -> np.ndarray:
        """Where to stand an object on the storage table, on the left (``side`` +1) or right
        (-1) of the base: the first of ``SET_DOWN_SPOTS_M`` no object was left near, else the
        one farthest from them."""
        spots = [self.motion.beside_base(fwd, side * left) for fwd, left in SET_DOWN_SPOTS_M]

        def room(spot: np.ndarray) -> float:
            return min((float(np.linalg.norm(spot - p)) for p in self.left_at), default=math.inf)

        free = [s for s in spots if room(s) >= SPOT_CLEARANCE_M]
        return free[0] if free else max(spots, key=room)

    def above_tray_z(self) -> float:
        """A TCP height from which the hanging fingers clear the tallest object the tray
        holds (the carry clearance, 28 cm over the table, plus 5 cm)."""
        return self.site.tray_top_z_m + self.config.carry_clearance_m + 0.05

    def carry_z(self, g: TopGrasp) -> float:
        return self.site.tray_top_z_m + 0.05 + self.config.carry_clearance_m + g.tcp_height_m
