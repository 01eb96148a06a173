"""The tidy-up flow (the tidy-up paper's Fig. 3) as a state machine over bus calls.

Per object: SEARCH (overview, detect, identify) -> APPROACH (drive to it, look again) ->
VERIFY (posture: geometry + CLIP) -> ADJUST (when not default: grasp, turn the base face
down, stand it on the storage table, look again, verify again) -> GRASP (top grasp from
depth + mask, retries) -> TRANSPORT (to the storage table) -> TRAY (markerless corners, live
tray mask) -> PACK (non-overlapping convolution) -> PLACE (from above, straight down,
release, retreat) -> CHECK (re-observe the tray, compare with the plan; beyond the tolerance
REPLACE: pick it up and put it back where planned, then CHECK again) -> next. Every bus
call has a timeout, and each step has one (``step_timeout_s``, or its entry in
``step_timeouts_s``): at the deadline the step's current bus call or wait stops, the arm is
held where it is, and the object is given up (set aside when it is in the hand). Each
step's start and end is an event (:class:`TaskEvent`) given to ``emit`` (the service
publishes them on the bus, the run record writes them as JSON lines).

``system`` selects the paper's comparison:

- ``proposed``: all of the above;
- ``previous``: no posture check or adjustment, and packing against the tray mask it keeps
  itself (all free at the start, then the footprints it planned stamped in) instead of the
  live tray state, with each object's mask as first seen;
- ``fixed-point``: no posture check, no packing: every object goes to the tray's centre.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from services.arm.kinematics import Chain, IKConfig, solve_ik
from services.arm.messages import ArmReply
from services.bus.codec import NDArray
from services.packing.algorithm import fit_tray_transform, tray_to_world
from services.packing.messages import PackRequest
from services.perception.messages import ObjectsReply, PerceivedObject, TrayReply
from services.perception.pointcloud import Plane
from services.posture.geometric import GeometricVerifier, identify
from services.posture.messages import BaseFaceRequest, PostureRequest
from services.world.spec import ObjectModel
from services.skills.client import RobotClient
from services.task.errors import StepFailed, StepTimeout
from services.tidyup.grasp import (
    GraspConfig,
    GraspError,
    Tip,
    TopGrasp,
    plan_adjustment,
    plan_tip,
    plan_top_grasp,
    stamp_footprint,
    top_down_pose,
)
from services.tidyup.placement_check import PlacementOffset, placement_offset
from services.tidyup.site import SiteMap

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


def _line(start, goal, yaw_rad: float, step_m: float = 0.03) -> list[np.ndarray]:
    """Poses pointing down (yaw ``yaw_rad``) along the straight line from ``start`` (not
    included) to ``goal``, at most ``step_m`` apart."""
    a, b = np.asarray(start, float), np.asarray(goal, float)
    n = max(2, math.ceil(np.linalg.norm(b - a) / step_m))
    return [top_down_pose(a + f * (b - a), yaw_rad) for f in np.linspace(0.0, 1.0, n + 1)[1:]]


def _yaw(tcp: np.ndarray) -> float:
    """The world heading of a TCP pose's closing axis (its y column)."""
    return math.atan2(tcp[1, 1], tcp[0, 1])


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
class TaskEvent:
    object_index: int
    step: Step
    phase: str  # "start" | "done" | "failed" | "info"
    sim_time_s: float
    wall_time_s: float
    detail: str = ""
    data: dict = field(default_factory=dict)


@dataclass(kw_only=True)
class ObjectOutcome:
    index: int
    object_type: str = "?"
    placed: bool = False
    skipped_reason: str = ""
    adjusted: bool = False
    replaced: bool = False  # the check found it off the plan and it was picked and put again
    sim_s: float = 0.0
    wall_s: float = 0.0
    step_sim_s: dict[str, float] = field(default_factory=dict)
    planned_xy_yaw: tuple[float, float, float] | None = None  # world
    observed_error_mm: float | None = None


def nearest(objects: list[PerceivedObject], xy) -> PerceivedObject:
    """The perceived object whose centroid is nearest ``xy`` (world x, y)."""
    return min(objects, key=lambda o: float(np.linalg.norm(np.array(o.centroid_m[:2]) - xy)))


def distance_xy(obj: PerceivedObject, xy) -> float:
    return float(np.linalg.norm(np.array(obj.centroid_m[:2]) - xy))


class TidyupRun:
    """One tidy-up run: the robot's side only (bus calls), no simulator access."""

    def __init__(
        self,
        robot: RobotClient,
        site: SiteMap,
        catalog: dict[str, ObjectModel],
        config: TidyupConfig | None = None,
        *,
        emit: Callable[[TaskEvent], None] = lambda e: None,
        images: Callable[[str, np.ndarray], None] = lambda name, img: None,
        after_object: Callable[[ObjectOutcome], None] = lambda o: None,
    ) -> None:
        self.robot = robot
        self.site = site
        self.catalog = catalog
        self.config = config or TidyupConfig()
        self.emit = emit
        self.images = images
        self.after_object = after_object
        self.geometric = GeometricVerifier()
        self.outcomes: list[ObjectOutcome] = []
        self._wall0 = time.perf_counter()
        self._remembered_free: np.ndarray | None = None  # the previous system's tray state
        self._failed_at: list[np.ndarray] = []  # objects given up (not tried again)
        self._before_free: np.ndarray | None = None  # the tray mask before this placement
        self._last_tray: TrayReply | None = None  # the latest tray view
        self._held_grasp: TopGrasp | None = None  # the grasp of the object being placed
        self._regrasped = False  # a re-place picked the object up
        self._seen: ObjectsReply | None = None  # perception's last reply
        self._planned_footprint: np.ndarray | None = None  # tray mask cells of the last plan
        self._held_tcp_height: float | None = None
        self._left_at: list[np.ndarray] = []  # table spots where an object was left standing
        m = robot.model
        self._arm_chain = Chain.from_urdf(
            m.urdf_path(), m.root_link, m.tcp_link, list(m.arm_joints)
        )

    # --- events --------------------------------------------------------------------------
    def _event(self, index: int, step: Step, phase: str, detail: str = "", **data) -> None:
        self.emit(
            TaskEvent(
                object_index=index,
                step=step,
                phase=phase,
                sim_time_s=self.robot.sim_time_s(),
                wall_time_s=time.perf_counter() - self._wall0,
                detail=detail,
                data=data,
            )
        )

    # --- the run -------------------------------------------------------------------------
    def run(self) -> list[ObjectOutcome]:
        self.robot.fresh_state()  # (the sim may just have been reset)
        index = 0
        while self.config.max_objects is None or index < self.config.max_objects:
            outcome = ObjectOutcome(index=index)
            t_sim, t_wall = self.robot.sim_time_s(), time.perf_counter()
            try:
                more = self._one_object(outcome)
            except StepFailed as exc:
                outcome.skipped_reason = exc.reason
                more = True
            outcome.sim_s = self.robot.sim_time_s() - t_sim
            outcome.wall_s = time.perf_counter() - t_wall
            if not more:
                break
            self.outcomes.append(outcome)
            self.after_object(outcome)
            if self.robot.abort_check():
                break  # a lost service: the run stops here, the record says why
            index += 1
        return self.outcomes

    def _timed(self, outcome: ObjectOutcome, step: Step, fn, *args, **kwargs):
        """Run one step under its timeout (wall time): every bus call and wait of the robot
        client stops at the deadline; the arm is then held where it is."""
        t0 = self.robot.sim_time_s()
        limit = self.config.step_timeouts_s.get(step.value, self.config.step_timeout_s)
        self.robot.deadline = (time.monotonic() + limit, f"{step.value} timed out ({limit:g} s)")
        self._event(outcome.index, step, "start")
        try:
            result = fn(*args, **kwargs)
        except StepFailed as exc:
            self.robot.deadline = None
            if isinstance(exc, StepTimeout):
                self.robot.stop_arm(force=True)
            self._event(outcome.index, step, "failed", exc.reason)
            outcome.step_sim_s[step.value] = self.robot.sim_time_s() - t0
            raise
        finally:
            self.robot.deadline = None
        dt = self.robot.sim_time_s() - t0
        outcome.step_sim_s[step.value] = outcome.step_sim_s.get(step.value, 0.0) + dt
        self._event(outcome.index, step, "done", f"{dt:.1f} s sim")
        return result

    def _one_object(self, outcome: ObjectOutcome) -> bool:
        target_xy = self._timed(outcome, Step.SEARCH, self.search, outcome)
        if target_xy is None:
            return False
        try:
            self._handle(outcome, target_xy)
        except StepFailed:
            # Give this object up (it is not tried again); if it is in the hand, set it down
            # (on the table beside the tray when the robot is there) and go on.
            self._failed_at.append(np.asarray(target_xy))
            if not self.robot.abort_check():
                self._set_aside()
            self._retreat_arm()
            raise
        return True

    def _handle(self, outcome: ObjectOutcome, target_xy: np.ndarray) -> None:
        obj, support = self._timed(outcome, Step.APPROACH, self.approach, outcome, target_xy)
        try:
            grasp, obj = self._verify_and_grasp(outcome, obj, support)
        except Toppled as exc:  # (the grasp step's failure says why)
            self._event(outcome.index, Step.ADJUST, "info", "knocked over: adjusting it")
            grasp, obj = self._verify_and_grasp(outcome, exc.obj, support, checked=True)
        if outcome.adjusted and self._at_storage():
            self._left_at.pop()  # picked up from the spot it was turned on
        self._held_grasp = grasp
        self._timed(outcome, Step.TRANSPORT, self.transport, grasp)
        tray = self._timed(outcome, Step.TRAY, self.tray_state, outcome)
        pose = self._timed(outcome, Step.PACK, self.pack, outcome, obj, grasp, tray)
        try:
            self._timed(outcome, Step.PLACE, self.place, grasp, pose, tray)
        except Blocked as exc:
            margin = self.config.blocked_margin_mm
            self._event(
                outcome.index, Step.PLACE, "info", f"{exc.reason}: planning with {margin:g} mm"
            )
            self._carry_pose(grasp)
            tray = self._timed(outcome, Step.TRAY, self.tray_state, outcome, tag="again")
            pose = self._timed(
                outcome, Step.PACK, self.pack, outcome, obj, grasp, tray, margin_mm=margin
            )
            self._timed(outcome, Step.PLACE, self.place, grasp, pose, tray)
        outcome.placed = True
        if self.config.system is System.PROPOSED:
            self._close_the_loop(outcome, grasp)

    def _close_the_loop(self, outcome: ObjectOutcome, grasp: TopGrasp) -> None:
        """CHECK; when the object is seen beyond the tolerance and still near its plan,
        REPLACE it once and CHECK again. A check that cannot look is only reported (the
        object is placed); a re-place that fails with the object in the hand sets it aside."""
        try:
            seen = self._timed(outcome, Step.CHECK, self.check, outcome)
        except StepFailed:
            return
        if seen is None or seen.error_mm <= self.config.check_tolerance_mm:
            return
        if seen.moved_coverage < self.config.replace_min_coverage:
            return  # not its footprint, moved (fallen, hidden): nothing to pick up there
        try:
            self._timed(outcome, Step.REPLACE, self.replace, outcome, grasp, seen)
        except StepFailed as exc:
            # Picked, not put back: set aside. Not picked (the way down to it stopped), the
            # fingers are not closed to find out: they would take it from where it stands
            # (closed there on a can placed 33 mm off, they carried it off the tray and
            # knocked three objects over on the way).
            if self._regrasped and self.robot.gripper(0.0, duration_s=0.3).holding:
                outcome.placed = False
                outcome.skipped_reason = f"re-place: {exc.reason}"
                self._set_aside()
            self._retreat_arm()
            return
        try:
            self._timed(outcome, Step.CHECK, self.check, outcome)
        except StepFailed:
            pass

    # --- steps ---------------------------------------------------------------------------
    def search(self, outcome: ObjectOutcome) -> np.ndarray | None:
        """Overview of the search area; the nearest object not given up is next."""
        self._stow_for_driving()
        self.robot.drive(*self.site.overview_pose)
        cx, cy = self.site.search_center_xy_m
        self.robot.look_at([cx, cy, 0.0])
        reply = self._objects(self.config.mm_per_px)
        base = np.array(self.site.overview_pose[:2])
        candidates = [
            o
            for o in reply.objects
            if self._in_search_area(o.centroid_m)
            and all(np.linalg.norm(np.array(o.centroid_m[:2]) - f) > 0.05 for f in self._failed_at)
        ]
        self._event(
            outcome.index,
            Step.SEARCH,
            "info",
            f"{len(reply.objects)} objects seen, {len(candidates)} to tidy",
        )
        if not candidates:
            return None
        return np.array(nearest(candidates, base).centroid_m[:2])

    def _objects(self, mm_per_px: float, roi=None) -> ObjectsReply:
        """Perception's objects in the head camera's view (kept: the posture check shows
        CLIP the picture an object's mask was cut from)."""
        self._seen = self.robot.objects(mm_per_px, roi=roi)
        return self._seen

    def _view(self, name: str) -> None:
        if self.config.record_views:
            self.images(name, self.robot.snapshot())

    def _in_search_area(self, centroid) -> bool:
        (cx, cy), (sx, sy) = self.site.search_center_xy_m, self.site.search_size_m
        return abs(centroid[0] - cx) <= sx / 2 + 0.1 and abs(centroid[1] - cy) <= sy / 2 + 0.1

    def approach(
        self, outcome: ObjectOutcome, target_xy: np.ndarray
    ) -> tuple[PerceivedObject, Plane]:
        """Drive so the object is ``reach_m`` ahead, look at it, perceive it again close up."""
        x, y = target_xy
        self.robot.drive(x - self.config.reach_m, y, 0.0)
        self.robot.look_at([x, y, 0.05])
        reply = self._objects(self.config.mm_per_px)
        if not reply.objects:
            raise StepFailed("nothing seen at the object's place")
        obj = nearest(reply.objects, target_xy)
        if distance_xy(obj, target_xy) > 0.1:
            raise StepFailed("the object is not where the overview saw it")
        support = Plane(normal=np.array(reply.support_normal), offset_m=reply.support_offset_m)
        ident = identify(self.geometric, obj.points_world.numpy(), support, self.catalog)
        outcome.object_type = ident.object_type
        self._event(
            outcome.index,
            Step.APPROACH,
            "info",
            f"identified as {ident.object_type} ({ident.sigmas:.1f} sigma; next "
            f"{ident.runner_up} {ident.runner_up_sigmas:.1f})",
        )
        self.images(f"obj{outcome.index}_mask", obj.top_mask.numpy())
        self._view(f"obj{outcome.index}_view")
        return obj, support

    def verify(self, outcome: ObjectOutcome, obj: PerceivedObject, support: Plane) -> bool:
        """The posture service's verdict on the object as just seen: its cloud for the
        geometric verifier, and for CLIP the picture its mask was cut from (perception's
        reply carries it) with the mask."""
        seen = self._seen
        if seen is not None and seen.rgb is not None and any(o is obj for o in seen.objects):
            rgb = seen.rgb.numpy()
        else:  # (not from the last look: a picture now; the robot has not moved since)
            rgb = self.robot.snapshot()
        mask = obj.image_mask.numpy()
        frame = rgb.shape[:2] == mask.shape  # (another resolution: the cloud alone)
        reply = self.robot.posture(
            PostureRequest(
                object_type=outcome.object_type,
                points_world=obj.points_world,
                support_normal=tuple(float(v) for v in support.normal),
                support_offset_m=float(support.offset_m),
                rgb=NDArray.of(rgb) if frame else None,
                mask=NDArray.of(mask.astype(bool)) if frame else None,
            )
        )
        scores = "; ".join(  # (an unavailable one without its how-to-fix)
            f"{v.verifier}: {v.detail if v.p_default is not None else v.detail.split(';')[0]}"
            for v in reply.verifiers
        )
        self._event(
            outcome.index, Step.VERIFY, "info", f"{reply.decision.value}: {reply.reason} ({scores})"
        )
        return reply.decision.value == "default"

    def adjust(
        self, outcome: ObjectOutcome, obj: PerceivedObject, support: Plane
    ) -> tuple[PerceivedObject, Plane]:
        """The paper's Fig. 6: base-face estimation, a grasp across the object (its middle:
        :func:`plan_adjustment`), a turn of the wrist that points the base face down, set
        down, look again, verify.

        The Fetch cannot hold its gripper level near the floor (no collision-free IK for a
        horizontal TCP below about 0.23 m: the forearm meets the base), so the turned object
        is set down on the storage table beside the tray, where the head camera looks at it
        again; the flow then grasps it from there like any upright object, with the mask of
        its default posture from that re-observation.

        An object the fingers cannot close across where it lies (a cracker box on its wide
        face: 160 mm, the gripper opens 140) is pushed over its base face's edge instead
        (:class:`Tip`, :meth:`_tip_over`) and, seen standing, picked from the floor."""
        cfg = self.config
        points = obj.points_world.numpy().astype(float)
        n = self._base_normal(outcome, obj)
        # Too wide to grasp across where it lies (a box on its wide face): pushed over its
        # base face's edge instead; when it does not end standing, on as below.
        if (tip := plan_tip(points, support, n, cfg.grasp)) is not None:
            obj, support, standing = self._tip_over(outcome, tip)
            if standing:
                return obj, support
            points = obj.points_world.numpy().astype(float)
            n = self._base_normal(outcome, obj)
        try:
            plan = plan_adjustment(points, support, n, cfg.grasp)
        except GraspError as exc:
            raise StepFailed(f"cannot adjust: {exc}") from None
        # The grasp may lie off the lying object's centre (a bottle's cap is skipped): the base
        # drives so the grasp point is reach_m ahead, as for a pick.
        gx, gy = plan.grasp.position_m[:2]
        self.robot.drive(gx - cfg.reach_m, gy, 0.0)
        ok, why = self._pick(plan.grasp)
        if not ok:
            self.robot.gripper(cfg.grasp.max_opening_m)
            raise StepFailed(f"adjustment grasp: {why}")
        # The turn in the hand while the base turns and drives to the storage table (3.7 s
        # less).
        turned = self.transport(plan.grasp, while_driving=lambda: self._turn(plan))
        centre, reach = self._set_down_turned(outcome, plan, points, turned)
        again, support = self._look_again(
            outcome,
            [centre[0], centre[1], self.site.tray_top_z_m],
            reach,
            within_m=0.08,
            missing="the object is not where it was set down",
        )
        table_h = float(support.height_m(np.array([centre[0], centre[1], 0.0])))
        if abs(table_h + self.site.tray_top_z_m) > 0.03:  # the plane passes ~table_z above 0
            raise StepFailed(f"the table was not found as the support (plane {table_h:.2f} m)")
        if not self.verify(outcome, again, support):
            raise StepFailed("still not in its default posture after the adjustment")
        return again, support

    def _look_again(
        self, outcome: ObjectOutcome, at_xyz, reach_m: float, *, within_m: float, missing: str
    ) -> tuple[PerceivedObject, Plane]:
        """After an adjustment: look at ``at_xyz``, perceive within ``reach_m`` of it, and
        return the object seen nearest (within ``within_m``, else ``missing`` is the failure)
        with its support; its mask and the view go into the record."""
        x, y = float(at_xyz[0]), float(at_xyz[1])
        self.robot.look_at(at_xyz)
        reply = self._objects(self.config.mm_per_px, roi=(x, y, float(reach_m)))
        again = nearest(reply.objects, (x, y)) if reply.objects else None
        if again is None or distance_xy(again, (x, y)) >= within_m:
            self._view(f"obj{outcome.index}_view_adjusted")  # (what it saw, for the record)
            raise StepFailed(missing)
        self.images(f"obj{outcome.index}_mask_adjusted", again.top_mask.numpy())
        self._view(f"obj{outcome.index}_view_adjusted")
        support = Plane(normal=np.array(reply.support_normal), offset_m=reply.support_offset_m)
        return again, support

    def _base_normal(self, outcome: ObjectOutcome, obj: PerceivedObject) -> np.ndarray:
        face = self.robot.base_face(
            BaseFaceRequest(points=obj.points_world, object_type=outcome.object_type)
        )
        n = np.array(face.normal, float)
        self._event(
            outcome.index,
            Step.ADJUST,
            "info",
            f"base face normal ({n[0]:.2f}, {n[1]:.2f}, {n[2]:.2f})",
        )
        return n

    def _tip_over(self, outcome: ObjectOutcome, tip: Tip) -> tuple[PerceivedObject, Plane, bool]:
        """Push the object over its base face's edge (:class:`Tip`) with the closed fingers,
        from behind the far face, facing the push; look at where it should stand and verify.
        Returns the object as seen then, its support and whether it is in its default posture
        (a push that fails, or leaves nothing seen there, gives the object up)."""
        cfg = self.config
        g = cfg.grasp
        px, py = tip.push_xy
        self._event(
            outcome.index,
            Step.ADJUST,
            "info",
            f"{tip.length_m * 1000:.0f} x {tip.height_m * 1000:.0f} mm lying, too wide to grasp "
            f"across: pushing it over its base edge",
        )
        # The base behind the object, facing the push, the arc's middle reach_m ahead; it
        # drives there around the object.
        mid = tip.tcp_m(tip.contact_m(math.radians(0.5 * tip.end_deg)), g)
        centre = tip.pivot_m[:2] - 0.5 * tip.length_m * tip.push_xy
        self._stow_for_driving()
        self._drive_around(
            centre, mid[0] - cfg.reach_m * px, mid[1] - cfg.reach_m * py, math.atan2(py, px)
        )
        torso = cfg.approach_torso_m
        self.robot.gripper(0.0)
        # Over a spot 4 cm behind the face, then one motion: down there, to the face, the
        # arc; solved from the arc's end back (one arm configuration all along; as three
        # motions, the 4 cm to the face once had no IK solution without a 2.4 rad jump). The
        # fingers are alike turned half a turn: that is the other configuration to try.
        start = tip.tcp_m(tip.contact_m(0.0, inset_m=-0.04), g)
        touch = tip.tcp_m(tip.contact_m(0.0, inset_m=0.0), g)
        last = ""
        for yaw in (tip.yaw_rad, tip.yaw_rad + math.pi):
            hover = start + [0, 0, 0.12]
            r = self.robot.move_tcp(top_down_pose(hover, yaw), duration_s=3.0, torso_m=torso)
            if not r.ok and not (0 < r.position_error_m < 0.03):
                last = f"over the object: {r.reason}"
                continue
            down = [hover + f * (start - hover) for f in (0.25, 0.5, 0.75, 1.0)]
            poses = [top_down_pose(p, yaw) for p in (*down, 0.5 * (start + touch), touch)]
            r = self.robot.move_path(
                [*poses, *tip.arc(g, yaw)], duration_s=6.0, torso_m=torso, branch_from_end=True
            )
            if r.ok or r.reason.startswith("stopped"):
                break
            last = r.reason
        else:
            raise StepFailed(f"push: {last}")
        # Away from the face the push ended on (on top of the object, standing), then up;
        # stopped on the way (against the object), straight up from there.
        pose, _ = self._hand()
        away = tip.tcp_m(tip.away_xyz(0.04), g) if r.ok else pose[:3, 3]
        self._translate(pose, [away, away + [0, 0, 0.12]], 2.0, torso)
        # Back where a pick is made from (reach_m behind it, facing +x), looking at it.
        self._stow_for_driving()
        cx, cy = tip.standing_xy
        self._drive_around(tip.standing_xy, cx - cfg.reach_m, cy, 0.0)
        again, support = self._look_again(
            outcome,
            [cx, cy, 0.05],
            0.2,
            within_m=0.12,
            missing="pushed over: the object is not where it should stand",
        )
        standing = self.verify(outcome, again, support)
        return again, support, standing

    def _drive_around(self, around_xy, x_m: float, y_m: float, yaw_rad: float) -> None:
        """Drive the base to (x, y, yaw) around the point ``around_xy`` (an object on the
        floor): along the circle about it no nearer than either end, in chords of at most
        45 deg (they pass 0.92 of that radius from it), facing it, then to the goal."""
        bx, by, _ = self.robot.base_pose()
        c = np.asarray(around_xy, float)
        a0, a1 = math.atan2(by - c[1], bx - c[0]), math.atan2(y_m - c[1], x_m - c[0])
        radius = max(math.hypot(bx - c[0], by - c[1]), math.hypot(x_m - c[0], y_m - c[1]))
        turn = math.remainder(a1 - a0, 2 * math.pi)
        steps = math.ceil(abs(turn) / math.radians(45.0))
        for k in range(1, steps):
            a = a0 + turn * k / steps
            self.robot.drive(c[0] + radius * math.cos(a), c[1] + radius * math.sin(a), a + math.pi)
        self.robot.drive(x_m, y_m, yaw_rad)

    def _stood(self, plan, points: np.ndarray, spot: np.ndarray) -> tuple[np.ndarray, float]:
        """Where the object set down turned on ``spot`` should stand: its ``points`` seen
        lying, moved as the hand moved them; their centre (x, y) and how far out they reach
        from it (plus 5 cm)."""
        turned = plan.turned_pose(self.robot.base_pose()[2], at_xy=spot, support_z_m=0.0)
        stood = plan.turned_points(points, turned)[:, :2]
        centre = 0.5 * (stood.min(axis=0) + stood.max(axis=0))
        return centre, float(np.linalg.norm(stood - centre, axis=1).max()) + 0.05

    def _turn(self, plan) -> ArmReply:
        """The turn of the held object base face down, in place: the TCP stays put (beside the
        base, clear of the table), the object swings down below it. (As one joint-space move
        with the way over the spot, 3 s less, seeds 3 and 4 lost the object at the set-down in
        two runs: the hand stopped 21-23 mm above the table, or the object ended on the
        floor.)"""
        q = self.robot.joints()  # (one reading: the base may be driving)
        yaw = q[self.robot.model.base_joints[2]]
        here = self._tcp(q)[0][:3, 3]
        turned = plan.turned_pose(
            yaw, at_xy=here[:2], support_z_m=here[2] - plan.drop_m - plan.set_down_clearance_m
        )
        # In the base's frame: the base may be driving (:meth:`transport`).
        to_base = np.linalg.inv(self.robot.model.base_to_world(q))
        return self.robot.move_tcp(
            to_base @ turned,
            duration_s=3.0,
            torso_m=self.config.carry_torso_m,
            relative_to_base=True,
        )

    def _set_down_turned(
        self, outcome: ObjectOutcome, plan, points: np.ndarray, turned: ArmReply
    ) -> tuple[np.ndarray, float]:
        """After the turn (:meth:`_turn`, its reply ``turned``), carry the held object over a
        spot on the table beside the tray, lower it, let go; the hand ends high beside the
        shoulder (``LOOK_ASIDE_M``), out of the head camera's view of it, the head turning on
        the way to where the object should stand (:meth:`_stood`, returned)."""
        cfg = self.config
        _, _, yaw = self.robot.base_pose()
        table = self.site.tray_top_z_m
        r = turned
        if not r.ok and not (0 < r.position_error_m < 0.03):
            # Stopped short in free space (35 mm, touching nothing: seen once) with the object
            # still held: the next move starts from where the hand is.
            held = r.reason.startswith("stopped") and self.robot.holding()
            if not held:
                raise StepFailed(f"turning the object: {r.reason}")
        last = ""
        # The left of the tray first: the carry pose is on the left, and a joint-space move
        # from a spot on the right to it swept the object picked there through the robot
        # (trials where it was chosen by the tray's tall objects ended with objects thrown).
        for side in (1.0, -1.0):
            spot = self._table_spot(side)
            below = -(plan.set_down_clearance_m + 0.012)
            down = plan.turned_pose(yaw, at_xy=spot, support_z_m=table + below)
            # The carry torso where the arm reaches the table with it (no torso move there and
            # back: 4.5 s), else the lower one (a short object held level at the table).
            torso = next(
                (t for t in (cfg.carry_torso_m, SET_DOWN_TORSO_M) if self._reachable(down, t)),
                SET_DOWN_TORSO_M,
            )
            # 2. Over the spot with the object's base as high above the table as when carried
            # over the tray (a lower sweep there knocked a tall object off it), else 8 cm.
            for lift in (cfg.carry_clearance_m, 0.08):
                above = plan.turned_pose(yaw, at_xy=spot, support_z_m=table + lift)
                high_torso = cfg.carry_torso_m if lift > 0.08 else torso
                r = self.robot.move_tcp(above, duration_s=3.0, torso_m=high_torso)
                if r.ok or 0 < r.position_error_m < 0.03:
                    break
            else:
                last = r.reason
                continue
            # 3. Straight down as one motion (the torso lowers first) until the object stands
            # on the table: the last pose is 12 mm below contact, so the arm stops against it
            # and presses its base flat before the fingers open (let go from the clearance
            # above, a chips can landed on its rim and rocked over; pressed 4 mm, one tilted
            # 7 deg in the fingers rocked over).
            heights = np.linspace(lift, below, max(2, math.ceil(lift / 0.03)) + 1)[1:]
            self._path(
                [plan.turned_pose(yaw, at_xy=spot, support_z_m=table + h) for h in heights],
                duration_s=max(1.5, lift / cfg.place_speed_m_s),
                torso_m=torso,
                fallback_s=1.5,
                branch_from_end=True,
            )
            down[:3, 3] = self._hand()[0][:3, 3]  # where it stopped
            contact_z = plan.turned_pose(yaw, at_xy=spot, support_z_m=table)[2, 3]
            if down[2, 3] - contact_z > cfg.touch_down_tolerance_m:  # (no IK lower, say)
                raise StepFailed(
                    "setting the turned object down: the hand stopped "
                    f"{(down[2, 3] - contact_z) * 1000:.0f} mm above the table; not let go"
                )
            self.robot.gripper(cfg.grasp.max_opening_m, duration_s=0.6)
            # The open fingers straddle the object's middle: back out along the approach axis,
            # level, until they are clear of it (going up past its upper half first, they
            # rocked a stood-up chips can off the table), then up well above it; from there
            # one move aside, out of the head camera's view of the object (LOOK_ASIDE_M, on its
            # side of the base; where the arm does not reach that, the other side), the hand
            # pointing down on arrival (the arm service turns it evenly, the TCP height
            # changing evenly: it stays high; a turn to pointing down over the object, then
            # two moves aside, took 11 s and half the time fell back to joint-space swings
            # 12 cm above the object).
            top = table + plan.grasp.length_m
            back = down[:3, 3] - 0.15 * down[:3, 0]
            high = max(down[2, 3], top) + 0.12
            self._translate(down, [back, [back[0], back[1], high]], 3.0, torso)
            centre, reach = self._stood(plan, points, spot)
            self.robot.look_at([*centre, table], wait=False)
            forward, left = CARRY_OFFSET_M
            for fwd_m, left_m in (LOOK_ASIDE_M, (forward, -left)):
                aside = [*self._beside_base(fwd_m, side * left_m), max(high, self._above_tray_z())]
                r = self.robot.move_tcp(
                    top_down_pose(aside, _yaw(down)), duration_s=2.0, torso_m=cfg.carry_torso_m
                )
                if r.ok or 0 < r.position_error_m < 0.03 or r.reason.startswith("stopped"):
                    break
            self._left_at.append(spot)
            self._event(outcome.index, Step.ADJUST, "info", f"set down turned, side {side:+.0f}")
            return centre, reach
        raise StepFailed(f"setting the turned object down: {last}")

    def _translate(self, pose: np.ndarray, points, duration_s: float, torso_m: float) -> ArmReply:
        """The TCP from where it is in straight lines through ``points`` in turn, as one
        motion, keeping ``pose``'s orientation."""
        start = self._hand()[0][:3, 3]
        poses = []
        for xyz in points:
            goal = np.asarray(xyz, float)
            n = max(2, math.ceil(np.linalg.norm(goal - start) / 0.03))
            for f in np.linspace(0.0, 1.0, n + 1)[1:]:
                p = pose.copy()
                p[:3, 3] = start + f * (goal - start)
                poses.append(p)
            start = goal
        return self._path(poses, duration_s=duration_s, torso_m=torso_m)

    def _path(
        self,
        poses: list[np.ndarray],
        *,
        duration_s: float,
        torso_m: float | None,
        fallback: list[np.ndarray] | None = None,
        fallback_s: float | None = None,
        branch_from_end: bool = False,
    ) -> ArmReply:
        """One motion through ``poses``; when it has no IK solution or no path without a
        joint jump (not when the arm stopped against something), joint-space moves through
        ``fallback`` instead (default: the last pose; [] for none, the reply says why),
        taking ``fallback_s`` (default ``duration_s``) together."""
        r = self.robot.move_path(
            poses, duration_s=duration_s, torso_m=torso_m, branch_from_end=branch_from_end
        )
        if r.ok or r.reason.startswith("stopped"):
            return r
        targets = [poses[-1]] if fallback is None else fallback
        for pose in targets:
            r = self.robot.move_tcp(
                pose, duration_s=(fallback_s or duration_s) / len(targets), torso_m=torso_m
            )
        return r

    def _verify_and_grasp(
        self, outcome: ObjectOutcome, obj: PerceivedObject, support: Plane, checked: bool = False
    ) -> tuple[TopGrasp, PerceivedObject]:
        """VERIFY (the proposed system; ``checked``: known not default), ADJUST when it is
        not in its default posture, GRASP: the grasp and the object as last seen."""
        if self.config.system is System.PROPOSED:
            if checked or not self._timed(outcome, Step.VERIFY, self.verify, outcome, obj, support):
                obj, support = self._timed(outcome, Step.ADJUST, self.adjust, outcome, obj, support)
                outcome.adjusted = True
        return self._timed(outcome, Step.GRASP, self.grasp, outcome, obj, support)

    def grasp(
        self, outcome: ObjectOutcome, obj: PerceivedObject, support: Plane
    ) -> tuple[TopGrasp, PerceivedObject]:
        """Plan a grasp from the object's points, pick, retry from a fresh look; returns the
        grasp and the object as last seen (its mask is the one to pack). In the proposed
        system a fresh look verifies the posture again: out of its default posture, the
        object is given to ADJUST (:class:`Toppled`), or given up when it was adjusted."""
        cfg = self.config
        last = ""
        for attempt in range(cfg.grasp_attempts):
            if attempt:  # look again: the object may have moved under the failed grasp
                cx, cy, cz = obj.centroid_m
                self._stow_for_driving()  # the lifted hand hung between the camera and it
                self.robot.look_at([cx, cy, cz])
                reply = self._objects(cfg.mm_per_px, roi=(cx, cy, 0.15))
                if not reply.objects:
                    raise StepFailed(f"object lost after a failed grasp ({last})")
                obj = nearest(reply.objects, (cx, cy))
                if cfg.system is System.PROPOSED and not self.verify(outcome, obj, support):
                    if outcome.adjusted:  # (once is what the flow allows)
                        raise StepFailed("knocked over by a failed grasp after its adjustment")
                    raise Toppled(obj)
            try:
                g = plan_top_grasp(obj.points_world.numpy(), support, cfg.grasp)
            except GraspError as exc:
                raise StepFailed(f"no grasp: {exc}") from None
            ok, last = self._pick(g, in_turn=attempt > 0)
            self._event(
                outcome.index,
                Step.GRASP,
                "info",
                f"attempt {attempt + 1}: {'holding' if ok else last}",
                width_mm=round(g.width_m * 1000, 1),
                yaw_deg=round(math.degrees(g.yaw_rad), 1),
            )
            if ok:
                self._held_tcp_height = g.tcp_height_m
                return g, obj
            self.robot.gripper(cfg.grasp.max_opening_m)
            self._lift_to(g.position_m, 0.15, None)
        raise StepFailed(f"grasp failed {cfg.grasp_attempts} times: {last}")

    def _pick(self, g: TopGrasp, lift_m: float = 0.12, in_turn: bool = False) -> tuple[bool, str]:
        """Pre-grasp, down, close, lift; whether it holds the object, else why not.
        ``in_turn``: on the storage table, the moves there one by one, from the torso used
        off it (as one motion, the way over and down met the top of a soup can 53 mm above
        the grasp in one trial of a 20-seed run, and again on the retry)."""
        self.robot.gripper(g.opening_m)
        above = g.position_m + [0, 0, 0.12]
        at_storage = self._at_storage()
        # (From the carry pose on the storage table: at the carry torso, no torso move down
        # and back up, 1.5 s each.)
        torso = self._pick_torso(g, above, carry_first=at_storage and not in_turn)
        # Over the object high enough that the joint-space move there cannot dip into it (a
        # 25 cm can is in the way of a sweep from the stowed hand), then straight down.
        hover = g.position_m + [0, 0, self.config.pick_hover_m]
        r, down = None, False  # (down: the motion went on down to the grasp)
        if at_storage:
            hover = self._table_hover(g, hover, above, torso)
            r, down = self._over_table_object(g, hover, torso, one_motion=not in_turn)
            if down and not r.ok:
                return False, f"descend: {r.reason}"
        if r is None or not r.ok:  # (the search area: one joint-space move from the stow)
            r = self.robot.move_tcp(g.tcp_to_world(hover), duration_s=3.0, torso_m=torso)
        if not r.ok and "no IK" in r.reason:
            r = self.robot.move_tcp(g.tcp_to_world(above), duration_s=3.0, torso_m=torso)
        # Stopped a little short in free space is fine: the way down starts where the hand is.
        if not r.ok and not (0 < r.position_error_m < 0.03):
            return False, f"pre-grasp: {r.reason}"
        if not down:
            r = self._straight(
                g.position_m, g.yaw_rad, duration_s=2.0, torso_m=torso, fallback_moves=1
            )
            if not r.ok:
                return False, f"descend: {r.reason}"
        closed = self.robot.gripper(0.0)
        if not closed.holding:
            return False, f"fingers closed empty ({closed.opening_m * 1000:.0f} mm)"
        self._lift_to(g.position_m, lift_m, torso)
        if not self.robot.holding():
            return False, "the object slipped out while lifting"
        return True, ""

    def _pick_torso(self, g: TopGrasp, above: np.ndarray, carry_first: bool) -> float:
        """The floor needs the torso down; a table top may need it up: the first torso from
        which both ``above`` the grasp and the grasp pose have an IK solution (checked here
        with the same kinematics, before the arm moves); ``carry_first``: the carry torso
        first."""
        torsos = (self.config.approach_torso_m, 0.2, 0.38)
        if carry_first:
            torsos = (self.config.carry_torso_m, *torsos)
        return next(
            (
                t
                for t in torsos
                if self._reachable(g.tcp_to_world(above), t)
                and self._reachable(g.tcp_to_world(), t)
            ),
            torsos[0],
        )

    def _table_hover(
        self, g: TopGrasp, hover: np.ndarray, above: np.ndarray, torso: float
    ) -> np.ndarray:
        """``hover`` as the pre-grasp over an object on the storage table (beside the tray,
        after an adjustment): raised above everything on the tray (the way there and over is
        in straight lines at that height: a joint-space move knocked a standing chips can off
        it), but no higher than the arm reaches over the spot, down to ``above`` (the far spot
        is out of reach that high: the straight line failed there, and the joint-space move
        made instead swept the fingers through the tray and threw a cracker box off it)."""
        hover = hover.copy()
        hover[2] = max(hover[2], self._above_tray_z())
        while hover[2] > above[2] and not self._reachable(g.tcp_to_world(hover), torso):
            hover[2] -= 0.02
        return hover

    def _over_table_object(
        self, g: TopGrasp, hover: np.ndarray, torso: float, one_motion: bool
    ) -> tuple[ArmReply, bool]:
        """From the hand's pose (high beside the base) over an object on the storage table to
        ``hover``, by the carry point on the object's side, the hand turned to the grasp's
        yaw: the way over and down is then the way back to the carry pose reversed, on one arm
        configuration (from the other side of the base the way over began with a change of
        configuration, the one at the grasp had no straight way to the carry pose, and the
        joint-space move made instead threw 5 of 100 objects). ``one_motion``: on down to the
        grasp in the same motion. The last reply, and whether the motion went on down (its
        reply says whether it got there)."""
        q = self.robot.joints()
        tcp, hand_yaw = self._hand()
        z = tcp[2, 3] + torso - q[self.robot.model.torso_joint]  # (after the torso move)
        forward, left = CARRY_OFFSET_M
        via = np.array([*self._beside_base(forward, self._side_of(g.position_m) * left), hover[2]])
        # Up (or down) first where the hand or the hover is lower than above the tray: the way
        # over (the hand's height changing evenly) could pass through what stands there below
        # that height.
        clear = self._above_tray_z() - 0.01
        if abs(z - hover[2]) > 0.01 and min(z, hover[2]) < clear:
            r = self._straight(
                [tcp[0, 3], tcp[1, 3], hover[2]],
                hand_yaw,
                duration_s=1.5,
                torso_m=torso,
                from_free_space=True,
                fallback_moves=1,
            )
            if not r.ok:
                return r, False
        # To the carry point (one move, keeping the hand pointing down where the arm service
        # finds a way: the straight line from the other side had no path without a jump, and
        # finding that out took 10 s), then over and down in straight lines: one motion,
        # solved from the grasp back where it has no path forward, so that the configuration
        # that reaches the grasp is kept all along and any change of it is made on the way to
        # the carry point (as separate motions, the way down from the carry torso once had a
        # 2.6 rad jump, and a change of configuration at the carry point took 2.4 s more).
        poses = [top_down_pose(via, g.yaw_rad)]
        poses += _line(via, hover, g.yaw_rad) + _line(hover, g.position_m, g.yaw_rad)
        if one_motion:
            r = self.robot.move_path(poses, duration_s=5.0, torso_m=torso, branch_from_end=True)
            if r.ok or r.reason.startswith("stopped"):
                return r, True
        # (No path as one motion, or in turn:) the carry point, then over, stopping at each.
        r = self.robot.move_tcp(poses[0], duration_s=2.0, torso_m=torso)
        if r.ok:
            r = self._straight(
                hover, g.yaw_rad, duration_s=3.0, torso_m=torso, from_free_space=True
            )
        return r, False

    def _lift_to(self, xyz: np.ndarray, dz: float, torso: float | None) -> None:
        _, yaw = self._hand()
        self._straight(np.asarray(xyz) + [0, 0, dz], yaw, duration_s=1.5, torso_m=torso)

    def _straight(
        self,
        xyz,
        yaw_rad: float,
        *,
        duration_s: float,
        torso_m: float | None,
        step_m: float = 0.03,
        step_rad: float = 0.15,
        from_free_space: bool = False,
        fallback_moves: int = 0,
    ) -> ArmReply:
        """The TCP from where it is along a straight line to ``xyz``, pointing down, its yaw
        turned evenly on the way (the short way round): one motion through poses ``step_m``
        apart (a single joint-space move would swing the hand, and what it holds, on a curve).
        A torso change comes first (the arm service lifts it alone, moving the hand straight
        up or down), so the line starts where the hand is after it.

        When the line has no IK solution or no path without a joint jump (not when the arm
        stopped against something), ``fallback_moves`` joint-space moves through points
        evenly along it are made instead (0: none, the reply says why)."""
        q = self.robot.joints()
        if torso_m is not None:
            q[self.robot.model.torso_joint] = torso_m
        tcp, _ = self._tcp(q)
        hand_yaw = _yaw(tcp)
        start, goal = tcp[:3, 3], np.asarray(xyz, float)
        turn = math.remainder(yaw_rad - hand_yaw, 2 * math.pi)
        n = max(1, math.ceil(max(np.linalg.norm(goal - start) / step_m, abs(turn) / step_rad)))

        def along(count: int) -> list[np.ndarray]:
            return [
                top_down_pose(start + f * (goal - start), hand_yaw + f * turn)
                for f in np.linspace(0.0, 1.0, count + 1)[1:]
            ]

        return self._path(
            along(n),
            duration_s=float(duration_s),
            torso_m=torso_m,
            fallback=along(fallback_moves) if fallback_moves else [],
            branch_from_end=from_free_space,
        )

    def _reachable(self, tcp_to_world: np.ndarray, torso_m: float) -> bool:
        """Whether IK reaches the pose with the torso at ``torso_m``, the base where it is."""
        q = self.robot.joints()
        q[self.robot.model.torso_joint] = torso_m
        rest = self.robot.model.ready_pose
        return solve_ik(self._arm_chain, tcp_to_world, q, rest=rest, config=IKConfig()).ok

    def _tcp(self, q: dict[str, float]):
        return self._arm_chain.fk(q)

    def _hand(self) -> tuple[np.ndarray, float]:
        """The TCP pose now (URDF FK of the joint state) and its yaw (closing-axis heading)."""
        tcp, _ = self._tcp(self.robot.joints())
        return tcp, _yaw(tcp)

    def _beside_base(self, forward_m: float, left_m: float) -> np.ndarray:
        """A point given in the base frame (ahead, to the left), in world x, y."""
        x, y, yaw = self.robot.base_pose()
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([x + forward_m * c - left_m * s, y + forward_m * s + left_m * c])

    def _side_of(self, xyz) -> float:
        """+1 for a point to the left of the base (or straight ahead), -1 to the right."""
        x, y, yaw = self.robot.base_pose()
        left = -(xyz[0] - x) * math.sin(yaw) + (xyz[1] - y) * math.cos(yaw)
        return 1.0 if left >= 0 else -1.0

    def _table_spot(self, side: float) -> np.ndarray:
        """Where to stand an object on the storage table, on the left (``side`` +1) or right
        (-1) of the base: the first of ``SET_DOWN_SPOTS_M`` no object was left near, else the
        one farthest from them."""
        spots = [self._beside_base(fwd, side * left) for fwd, left in SET_DOWN_SPOTS_M]

        def room(spot: np.ndarray) -> float:
            return min((float(np.linalg.norm(spot - p)) for p in self._left_at), default=math.inf)

        free = [s for s in spots if room(s) >= SPOT_CLEARANCE_M]
        return free[0] if free else max(spots, key=room)

    def _at_storage(self) -> bool:
        x, y, _ = self.robot.base_pose()
        sx, sy, _ = self.site.storage_pose
        return math.hypot(x - sx, y - sy) < 0.05

    def _set_aside(self) -> None:
        """A held object that cannot be placed goes down on the table beside the tray."""
        try:
            held = self.robot.gripper(0.0, duration_s=0.3)
            if not held.holding or not self._at_storage():
                return
            tcp, hand_yaw = self._hand()
            spot = self._table_spot(1.0)
            # The TCP sits as far above the object's bottom as when it was picked up.
            drop = self._held_tcp_height or 0.05
            z = self.site.tray_top_z_m + drop + 0.01
            # Up, over and down in straight lines: a joint-space move from above the tray
            # would sweep the held object through what is already on it.
            high = max(tcp[2, 3], z + 0.25)
            torso = self.config.carry_torso_m
            for target in ([tcp[0, 3], tcp[1, 3], high], [*spot, high], [*spot, z]):
                self._straight(
                    target,
                    hand_yaw,
                    duration_s=2.0,
                    torso_m=torso,
                    from_free_space=True,
                    fallback_moves=1,
                )
            self._left_at.append(spot)
        except StepFailed:
            pass

    def _retreat_arm(self) -> None:
        try:
            self.robot.gripper(self.config.grasp.max_opening_m)
            q = self.robot.joints()
            tcp, _ = self._tcp(q)
            self._lift_to(tcp[:3, 3], 0.15, None)
        except StepFailed:
            pass

    def _stow_for_driving(self) -> None:
        """The empty hand up and beside the base (out of the head camera's view) before the
        base drives; the stowed arm stays as it is."""
        if self.robot.model.is_tucked(self.robot.joints()) or self._hand_is_aside():
            return
        self._hand_aside()

    def _hand_is_aside(self) -> bool:
        """The hand high beside the base where ``_hand_aside`` and the carry pose put it."""
        tcp, _ = self._hand()
        forward, left = CARRY_OFFSET_M
        near = min(
            float(np.linalg.norm(tcp[:2, 3] - self._beside_base(forward, side * left)))
            for side in (1.0, -1.0)
        )
        return near < 0.05 and tcp[2, 3] >= self._above_tray_z() - 0.02

    def _carry_pose(self, g: TopGrasp, first_side: float = 1.0) -> None:
        """Hand high and to the left of the base (``first_side`` -1: the right first), where
        the head camera's view of the tray stays clear; it stays over that point of the base
        while the base drives and turns."""
        cfg = self.config
        carry_z = self._carry_z(g)
        forward, left = CARRY_OFFSET_M
        tcp, hand_yaw = self._hand()
        above = tcp[:3, 3] + [0, 0, max(0.0, carry_z - tcp[2, 3])]

        def reached(target) -> tuple[bool, ArmReply]:
            # A straight line from the arm's configuration, the hand pointing down (a
            # joint-space move from a pick on the storage table swung the hand 70 cm round
            # behind the base and threw the mustard bottle it held); a joint-space move where
            # the line has no path. (Solved from its end, the line began with a 4 rad
            # change of configuration, which threw a mustard bottle too.)
            r = self._straight(target, hand_yaw, duration_s=2.5, torso_m=cfg.carry_torso_m)
            if not r.ok and not r.reason.startswith("stopped"):
                r = self.robot.move_tcp(
                    top_down_pose(target, hand_yaw), duration_s=2.5, torso_m=cfg.carry_torso_m
                )
            return r.ok or 0 < r.position_error_m < 0.03, r  # (a sag near full reach is fine)

        ok, r = reached(above)
        if not ok:
            raise StepFailed(f"carry pose: {r.reason}")
        for side in (first_side, -first_side):  # the other side if the arm meets something
            ok, r = reached([*self._beside_base(forward, side * left), carry_z])
            if ok:
                return
            reached(above)
        raise StepFailed(f"carry pose: {r.reason}")

    def _hand_aside(self, side: float = 1.0) -> None:
        """The empty hand out of the head camera's view of the table: high, to the left
        (``side`` +1) or right (-1) of the base."""
        tcp, hand_yaw = self._hand()
        forward, left = CARRY_OFFSET_M
        # Up off whatever the hand is near, to above everything on the tray; no higher when it
        # is there already (each call took it 10 cm higher, the arm into the camera's view).
        above = self._above_tray_z()
        z = tcp[2, 3] if tcp[2, 3] >= above else max(tcp[2, 3] + 0.1, above)
        # Up, then over in a straight line, above everything on the tray.
        for target in ([tcp[0, 3], tcp[1, 3], z], [*self._beside_base(forward, side * left), z]):
            self._straight(
                target,
                hand_yaw,
                duration_s=2.0,
                torso_m=self.config.carry_torso_m,
                from_free_space=True,
                fallback_moves=1,
            )

    def _above_tray_z(self) -> float:
        """A TCP height from which the hanging fingers clear the tallest object the tray
        holds (the carry clearance, 28 cm over the table, plus 5 cm)."""
        return self.site.tray_top_z_m + self.config.carry_clearance_m + 0.05

    def transport(
        self, g: TopGrasp, while_driving: Callable[[], ArmReply] | None = None
    ) -> ArmReply | None:
        """Lift straight up (small steps keep the arm's configuration: no sweep through the
        other objects), back the base out of the search area, bring the hand to the carry
        pose, then turn and drive to the storage pose, running ``while_driving`` (an arm move
        relative to the base) beside the turn and drive; its reply is returned. Picked from the
        storage table, the hand only goes to the carry pose."""
        result = None
        if self._at_storage():  # picked from the storage table (after adjusting)
            if self._left_at or not self._table_to_carry(g):
                side = self._side_of(self._hand()[0][:3, 3])
                self._lift_to_carry_z(g)
                self._carry_pose(g, first_side=side)  # back the way the hand came
            if while_driving is not None:
                result = while_driving()
        else:
            self._lift_to_carry_z(g)
            x, y, yaw = self.robot.base_pose()
            sx, sy, syaw = self.site.storage_pose
            ox, _, _ = self.site.overview_pose
            self.robot.drive(ox, y, yaw, speed_m_s=0.3)
            self._carry_pose(g)
            # (The sim host runs an arm trajectory beside the base's; the arm service solves
            # it for the base pose at its start, relative to which the carry pose is held.)
            with ThreadPoolExecutor(max_workers=1) as pool:
                beside = pool.submit(while_driving) if while_driving is not None else None
                self.robot.drive(ox, y, syaw, speed_m_s=0.3)
                self.robot.drive(sx, sy, syaw, speed_m_s=0.3)
                result = beside.result() if beside is not None else None
        if not self.robot.holding():
            raise StepFailed("the object fell while carrying it")
        return result

    def _table_to_carry(self, g: TopGrasp) -> bool:
        """From over the spot on the storage table (nothing else standing there) level to
        the carry point on its side (outside the tray), then up there, as one motion; whether
        the hand got there. (Straight up first, the arm does not reach the carry height over
        the far spot, and the way round took 9 s.) Up to 6 cm lower where the arm has no path
        that high there (a tall object: the configuration held at the spot meets its
        limits)."""
        cfg = self.config
        tcp, hand_yaw = self._hand()
        forward, left = CARRY_OFFSET_M
        q = self.robot.joints()
        start = tcp[:3, 3] + [0, 0, cfg.carry_torso_m - q[self.robot.model.torso_joint]]
        level = [*self._beside_base(forward, self._side_of(start) * left), start[2]]
        for dz in (0.0, 0.02, 0.04, 0.06):
            up = [*level[:2], max(start[2], self._carry_z(g) - dz)]
            poses = _line(start, level, hand_yaw) + _line(level, up, hand_yaw)
            r = self._path(poses, duration_s=3.5, torso_m=cfg.carry_torso_m, fallback=[])
            if r.ok or r.reason.startswith("stopped"):
                break
        return r.ok or 0 < r.position_error_m < 0.03

    def _lift_to_carry_z(self, g: TopGrasp) -> None:
        """Straight up to the carry height (the torso to the carry torso first)."""
        cfg = self.config
        tcp, hand_yaw = self._hand()
        top = [tcp[0, 3], tcp[1, 3], self._carry_z(g)]
        # When the straight line up has no path without a joint jump (the torso rises first
        # and the hand starts low), two joint-space moves up instead.
        r = self._straight(
            top, hand_yaw, duration_s=2.5, torso_m=cfg.carry_torso_m, fallback_moves=2
        )
        if not r.ok and r.reason.startswith("no IK"):
            # Out of reach that high (a tall object picked far ahead, on the storage table):
            # as high as the arm reaches there, the carry pose is nearer.
            for z in np.arange(top[2] - 0.02, tcp[2, 3] + 0.1, -0.02):
                r = self._straight(
                    [*top[:2], z], hand_yaw, duration_s=2.5, torso_m=cfg.carry_torso_m
                )
                if r.ok or r.reason.startswith("stopped"):  # (else no motion was made)
                    break
        if not r.ok:
            raise StepFailed(f"lifting: {r.reason}")

    def _carry_z(self, g: TopGrasp) -> float:
        return self.site.tray_top_z_m + 0.05 + self.config.carry_clearance_m + g.tcp_height_m

    def tray_state(self, outcome: ObjectOutcome, tag: str = "before") -> TrayReply:
        tx, ty = self.site.tray_center_xy_m
        self.robot.look_at([tx, ty, self.site.tray_top_z_m])
        reply = self.robot.tray(self.site.tray, self.config.mm_per_px)
        self._last_tray = reply
        if tag != "after":  # the last look before a placement
            self._before_free = reply.free_mask.numpy()
        self.images(f"obj{outcome.index}_tray_mask_{tag}", reply.free_mask.numpy())
        self._view(f"obj{outcome.index}_tray_view_{tag}")
        return reply

    def pack(
        self,
        outcome: ObjectOutcome,
        obj: PerceivedObject,
        g: TopGrasp,
        tray: TrayReply,
        margin_mm: float | None = None,
    ) -> tuple[float, float, float, float]:
        """World (x, y, z_floor, tcp_yaw) for the TCP at placement; ``margin_mm`` to other
        objects and walls instead of the packer's own."""
        self._planned_footprint = None
        mm = self.config.mm_per_px
        corners = tray.corners_world_m.numpy()
        floor_z = float(corners[:, 2].mean())
        if self.config.system is System.FIXED_POINT:
            centre = corners[:, :2].mean(axis=0)
            return float(centre[0]), float(centre[1]), floor_z, g.yaw_rad
        free = tray.free_mask.numpy()
        heights = tray.height_mm  # the live tray's: the palm keeps off taller objects
        if self.config.system is System.PREVIOUS:
            if self._remembered_free is None:
                self._remembered_free = np.ones_like(free)
            free, heights = self._remembered_free, None
        ox, oy = obj.top_mask_origin_xy_m
        grasp_px = (
            float((g.position_m[0] - ox) * 1000 / mm),
            float((oy - g.position_m[1]) * 1000 / mm),
        )
        m = self.robot.model
        # The palm's lower face above the tray floor when the object touches down (place()).
        palm_floor_mm = 1000 * (g.tcp_height_m + self.config.place_drop_m + m.palm_offset_m)
        reply = self.robot.pack(
            PackRequest(
                free_mask=NDArray.of(free),
                object_mask=obj.top_mask,
                mm_per_px=mm,
                grasp_px=grasp_px,
                grasp_axis_rad=float(-g.yaw_rad),
                gripper_opening_mm=float(self._release_opening(g) * 1000),
                palm_mm=(m.palm_size_m[0] * 1000, m.palm_size_m[1] * 1000),
                palm_floor_height_mm=palm_floor_mm,
                height_mm=heights,
                tray_corners_world_m=tray.corners_world_m,
                margin_mm=margin_mm,
            )
        )
        if not reply.feasible:
            raise StepFailed(f"no feasible placement: {reply.reason}")
        assert reply.world_x_m is not None and reply.world_yaw_rad is not None
        # Not wrapped: the held object turns with the TCP frame, a half turn included.
        tcp_yaw = g.yaw_rad + reply.world_yaw_rad
        outcome.planned_xy_yaw = (reply.world_x_m, reply.world_y_m, reply.world_yaw_rad)
        self._event(
            outcome.index,
            Step.PACK,
            "info",
            f"tray x {reply.x_mm:.0f} mm, y {reply.y_mm:.0f} mm, yaw "
            f"{math.degrees(reply.yaw_rad):.0f} deg ({reply.plan_ms:.0f} ms)",
        )
        self._planned_footprint = stamp_footprint(
            free.shape,
            obj.top_mask.numpy(),
            grasp_px,
            reply.x_mm / mm - 0.5,
            reply.y_mm / mm - 0.5,
            reply.yaw_rad,
        )
        if self.config.system is System.PREVIOUS:
            self._remembered_free = free & ~self._planned_footprint
        return reply.world_x_m, reply.world_y_m, floor_z, tcp_yaw

    def _release_opening(self, g: TopGrasp) -> float:
        """How wide the fingers open to let go on the tray (the packer keeps this clear):
        1 cm more each side than when grasping, so no finger drags the object up."""
        return min(self.config.grasp.max_opening_m, g.opening_m + 0.02)

    def place(self, g: TopGrasp, pose, tray: TrayReply) -> None:
        """From high above the spot (clear of everything on the tray) straight down to just
        above contact, open only as wide as the packer's finger clearance, straight up.

        For a spot in the far part of the tray the base first drives up to the table (the
        Fetch cannot reach the far row near the tray floor from the storage pose: IK over the
        tray grid, torso 0.3 m) and comes back after. The hand keeps pointing down all the
        way over (a joint-space move would tilt it and what it holds). When the way down is
        blocked higher than ``touch_down_tolerance_m`` above the plan (the hand met
        something), the object is not let go in the air: the hand goes back up and the step
        fails with the height (:class:`Blocked`: the flow plans once more with a wider margin)."""
        x, y, _, _ = pose
        self._base_forward(self._closer_for(np.array([x, y])))
        try:
            self._place_here(g, pose)
        finally:
            self._base_forward(0.0)

    def _closer_for(self, xy: np.ndarray) -> float:
        """How much closer to the table the base stands to place at ``xy``: the spot's
        distance beyond ``far_spot_m`` past the tray's centre, at most ``base_forward_max_m``."""
        _, _, yaw = self.site.storage_pose
        ahead = float(
            np.dot(xy - np.array(self.site.tray_center_xy_m), [math.cos(yaw), math.sin(yaw)])
        )
        return float(np.clip(ahead - self.config.far_spot_m, 0.0, self.config.base_forward_max_m))

    def _base_forward(self, forward_m: float) -> None:
        """The base to the storage pose moved ``forward_m`` ahead (0: the storage pose)."""
        sx, sy, yaw = self.site.storage_pose
        bx, by, _ = self.robot.base_pose()
        target = (sx + forward_m * math.cos(yaw), sy + forward_m * math.sin(yaw))
        if math.hypot(bx - target[0], by - target[1]) > 0.005:
            self.robot.drive(target[0], target[1], yaw, speed_m_s=0.2)

    def _place_here(self, g: TopGrasp, pose) -> None:
        cfg = self.config
        x, y, floor_z, tcp_yaw = pose
        z = floor_z + g.tcp_height_m + cfg.place_drop_m
        high = self._carry_z(g)
        torso = cfg.carry_torso_m
        r = self._straight(
            [x, y, high], tcp_yaw, duration_s=3.0, torso_m=torso, from_free_space=True
        )
        if not r.ok and not (0 < r.position_error_m < 0.03):  # no straight line, or blocked
            above = top_down_pose([x, y, high], tcp_yaw)
            r = self.robot.move_tcp(above, duration_s=3.0, torso_m=torso)
        if not r.ok and not (0 < r.position_error_m < 0.03):
            raise StepFailed(f"above the placement: {r.reason}")
        down = max(1.0, (high - z) / cfg.place_speed_m_s)
        r = self._straight([x, y, z], tcp_yaw, duration_s=down, torso_m=torso, from_free_space=True)
        if not r.ok and not r.reason.startswith("stopped"):  # no IK, or no path without a jump
            raise StepFailed(f"the way down: {r.reason}")
        if not r.ok:
            left = self._hand()[0][2, 3] - z
            if left > cfg.touch_down_tolerance_m:  # (up before the base moves, as below)
                self._straight(
                    [x, y, high], tcp_yaw, duration_s=down, torso_m=torso, fallback_moves=3
                )
                raise Blocked(
                    f"blocked {left * 100:.0f} cm above the placement (the hand met "
                    f"something: {r.reason}); not let go"
                )
        self.robot.gripper(self._release_opening(g), duration_s=0.8)
        # Up off the object before the base moves: where the straight line has no path
        # without a joint jump near its top, joint-space moves through points along it (the
        # base backed away from a far spot with the fingers still around a standing cracker
        # box, and pulled it over).
        self._straight([x, y, high], tcp_yaw, duration_s=down, torso_m=torso, fallback_moves=3)

    def check(self, outcome: ObjectOutcome) -> PlacementOffset | None:
        """Close the loop: look at the tray again and measure where the object went against
        the plan (:func:`placement_offset`: newly taken cells near the planned footprint)."""
        before, planned = self._before_free, self._planned_footprint
        assert self._held_grasp is not None
        self._carry_pose(self._held_grasp)
        after = self.tray_state(outcome, tag="after")
        if before is None or planned is None:
            return None
        seen = placement_offset(before, after.free_mask.numpy(), planned, self.config.mm_per_px)
        if seen is None:
            self._event(outcome.index, Step.CHECK, "info", "no new occupied cells seen")
            return None
        err = seen.error_mm
        outcome.observed_error_mm = err
        verdict = "within" if err <= self.config.check_tolerance_mm else "beyond"
        self._event(
            outcome.index,
            Step.CHECK,
            "info",
            f"seen {err:.0f} mm from the plan ({verdict} {self.config.check_tolerance_mm:g} mm;"
            f" {seen.coverage:.0%} of the planned footprint seen taken,"
            f" {seen.moved_coverage:.0%} of it moved by the offset)",
        )
        return seen

    def replace(self, outcome: ObjectOutcome, placed: TopGrasp, seen: PlacementOffset) -> None:
        """Pick the object up where the check saw it and put it down moved by the error.

        The object is found again in the last tray view (its points more than 2 cm above the
        tray floor, so the rim stays out), grasped from above like any upright object, lifted
        straight up and placed with the same straight-down path. It is not done when the
        object no longer stands as it was placed (its top is not where the grasp expects)."""
        cfg = self.config
        tray = self._last_tray
        assert tray is not None
        corners = tray.corners_world_m.numpy()
        floor_z = float(corners[:, 2].mean())
        h, w = tray.free_mask.shape
        transform = fit_tray_transform(
            corners, width_mm=w * cfg.mm_per_px, depth_mm=h * cfg.mm_per_px
        )
        at = tray_to_world(transform, seen.seen_x_mm, seen.seen_y_mm, 0.0)
        back = transform.matrix @ np.array([-seen.dx_mm, -seen.dy_mm])  # world m, seen -> plan
        floor = Plane(normal=np.array([0.0, 0.0, 1.0]), offset_m=-floor_z)
        self._event(
            outcome.index,
            Step.REPLACE,
            "info",
            f"moving it {np.hypot(*back) * 1000:.0f} mm back to the plan",
        )
        near = (at.x_m, at.y_m)
        self._regrasped = False
        # The base drives closer for a far spot before the grasp: the object is near its plan.
        self._base_forward(self._closer_for(np.array(near) + back))
        try:
            self._replace_grasp_and_place(outcome, near, back, floor, placed)
        finally:
            self._base_forward(0.0)
        outcome.replaced = True

    def _replace_grasp_and_place(
        self,
        outcome: ObjectOutcome,
        near: tuple[float, float],
        back: np.ndarray,
        floor: Plane,
        placed: TopGrasp,
    ) -> None:
        """Grasp the object seen near ``near`` (tried again, after a fresh look, when the
        fingers close empty), lift it straight up and put it down moved by ``back`` (m)."""
        cfg, torso = self.config, self.config.carry_torso_m
        last = ""
        for attempt in range(cfg.grasp_attempts):
            g = self._replace_grasp(near, floor, placed)
            high = self._carry_z(g)
            down = max(1.0, (high - g.position_m[2]) / cfg.place_speed_m_s)
            above = [g.position_m[0], g.position_m[1], high]
            self.robot.gripper(g.opening_m)
            r = self._straight(
                above, g.yaw_rad, duration_s=2.5, torso_m=torso, from_free_space=True
            )
            if r.ok:
                r = self._straight(g.position_m, g.yaw_rad, duration_s=down, torso_m=torso)
            if not r.ok:  # (back up as it is, the fingers open, the object where it stands)
                self._straight(above, g.yaw_rad, duration_s=down, torso_m=torso)
                raise StepFailed(f"down to the object: {r.reason}")
            closed = self.robot.gripper(0.0)
            if closed.holding:
                self._regrasped = True
                break
            # Open, up, and look again: a finger may have pushed it on the way down.
            last = f"the fingers closed empty ({closed.opening_m * 1000:.0f} mm)"
            self._event(outcome.index, Step.REPLACE, "info", f"attempt {attempt + 1}: {last}")
            self.robot.gripper(g.opening_m)
            self._straight(above, g.yaw_rad, duration_s=down, torso_m=torso)
            self._carry_pose(g)  # out of the head camera's view of the tray
            near = (g.position_m[0], g.position_m[1])
        else:
            raise StepFailed(f"grasp failed {cfg.grasp_attempts} times: {last}")
        self._held_tcp_height, self._held_grasp = g.tcp_height_m, g
        self._straight(above, g.yaw_rad, duration_s=down, torso_m=torso)
        x, y = g.position_m[:2] + back
        target = (x, y, -floor.offset_m, g.yaw_rad)
        self._place_here(g, target)

    def _replace_grasp(self, near_xy, floor: Plane, placed: TopGrasp) -> TopGrasp:
        """A top grasp of the object on the tray nearest ``near_xy`` in a fresh view: its
        points more than 2 cm above the tray floor (the rim stays out); refused when its top
        is not where the placed object's was (it no longer stands as it was placed)."""
        reply = self._objects(self.config.mm_per_px, roi=(near_xy[0], near_xy[1], 0.08))
        if not reply.objects:
            raise StepFailed("the placed object is not seen again")
        pts = nearest(reply.objects, near_xy).points_world.numpy().astype(float)
        try:
            g = plan_top_grasp(pts[pts[:, 2] > -floor.offset_m + 0.02], floor, self.config.grasp)
        except GraspError as exc:
            raise StepFailed(f"no grasp: {exc}") from None
        if abs(g.tcp_height_m - placed.tcp_height_m) > 0.03:
            raise StepFailed("the object no longer stands as it was placed")
        return g
