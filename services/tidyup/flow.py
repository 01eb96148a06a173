"""The tidy-up flow (the tidy-up paper's Fig. 3): one object after another, each a script of
steps over bus calls.

Per object: SEARCH (overview, detect, identify) -> APPROACH (drive to it, look again) ->
VERIFY (posture: geometry + CLIP) -> ADJUST (when not default: grasp, turn the base face
down, stand it on the storage table, look again, verify again) -> GRASP (top grasp from
depth + mask, retries) -> TRANSPORT (to the storage table) -> TRAY (markerless corners, live
tray mask) -> PACK (non-overlapping convolution) -> PLACE (from above, straight down,
release, retreat) -> CHECK (re-observe the tray, compare with the plan; beyond the tolerance
REPLACE: pick it up and put it back where planned, then CHECK again) -> next.

The steps are plain functions of the run's context and the object's (:mod:`context`), in
:mod:`perceive`, :mod:`adjust`, :mod:`pick`, :mod:`carry` and :mod:`place`; the shared step
runner (:class:`~services.task.runner.StepRunner`) times each under its deadline
(``step_timeout_s``, or its entry in ``step_timeouts_s``): at the deadline the step's current
bus call or wait stops, the arm is held where it is, and the object is given up (set aside
when it is in the hand). Each step's start and end is an event given to ``emit``.

``system`` selects the paper's comparison:

- ``proposed``: all of the above;
- ``previous``: no posture check or adjustment, and packing against the tray mask it keeps
  itself (all free at the start, then the footprints it planned stamped in) instead of the
  live tray state, with each object's mask as first seen;
- ``fixed-point``: no posture check, no packing: every object goes to the tray's centre.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from services.perception.messages import PerceivedObject
from services.perception.pointcloud import Plane
from services.skills.client import RobotClient
from services.skills.motions import Motions
from services.task.errors import StepFailed
from services.task.runner import StepRunner, TaskEvent
from services.tidyup import adjust, carry, perceive, pick, place
from services.tidyup.context import (
    Blocked,
    Item,
    ObjectOutcome,
    Step,
    System,
    Tidy,
    TidyupConfig,
    Toppled,
)
from services.tidyup.grasp import TopGrasp
from services.tidyup.site import SiteMap
from services.world.spec import ObjectModel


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
        self.config = config or TidyupConfig()
        self.after_object = after_object
        self.steps = StepRunner(
            robot=robot,
            step_timeout_s=self.config.step_timeout_s,
            step_timeouts_s=self.config.step_timeouts_s,
            emit=emit,
        )
        self.t = Tidy(
            robot=robot,
            motion=Motions(robot),
            site=site,
            catalog=catalog,
            config=self.config,
            steps=self.steps,
            images=images,
        )

    def run(self) -> list[ObjectOutcome]:
        self.t.robot.fresh_state()  # (the sim may just have been reset)
        return self.steps.run_items(
            lambda index: ObjectOutcome(index=index),
            lambda outcome: self._one_object(Item(outcome=outcome)),
            max_items=self.config.max_objects,
            after_item=self.after_object,
        )

    def _timed(self, item: Item, step: Step, fn, *args, **kwargs):
        return self.steps.timed(item.outcome, step, fn, *args, **kwargs)

    def _one_object(self, item: Item) -> bool:
        t = self.t
        target_xy = self._timed(item, Step.SEARCH, perceive.search, t, item)
        if target_xy is None:
            return False
        try:
            self._handle(item, target_xy)
        except StepFailed:
            # Give this object up (it is not tried again); if it is in the hand, set it down
            # (on the table beside the tray when the robot is there) and go on.
            t.failed_at.append(np.asarray(target_xy))
            if not t.robot.abort_check():
                carry.set_aside(t, item)
            carry.retreat_arm(t)
            raise
        return True

    def _handle(self, item: Item, target_xy: np.ndarray) -> None:
        t, outcome = self.t, item.outcome
        obj, support = self._timed(item, Step.APPROACH, perceive.approach, t, item, target_xy)
        try:
            grasp, obj = self._verify_and_grasp(item, obj, support)
        except Toppled as exc:  # (the grasp step's failure says why)
            t.event(item.index, Step.ADJUST, "info", "knocked over: adjusting it")
            grasp, obj = self._verify_and_grasp(item, exc.obj, support, checked=True)
        if outcome.adjusted and t.at_storage():
            t.left_at.pop()  # picked up from the spot it was turned on
        item.grasp = grasp
        self._timed(item, Step.TRANSPORT, carry.transport, t, grasp)
        tray = self._timed(item, Step.TRAY, place.tray_state, t, item)
        pose = self._timed(item, Step.PACK, place.pack, t, item, obj, grasp, tray)
        try:
            self._timed(item, Step.PLACE, place.place, t, grasp, pose, tray)
        except Blocked as exc:
            margin = self.config.blocked_margin_mm
            t.event(item.index, Step.PLACE, "info", f"{exc.reason}: planning with {margin:g} mm")
            carry.carry_pose(t, grasp)
            tray = self._timed(item, Step.TRAY, place.tray_state, t, item, tag="again")
            pose = self._timed(
                item, Step.PACK, place.pack, t, item, obj, grasp, tray, margin_mm=margin
            )
            self._timed(item, Step.PLACE, place.place, t, grasp, pose, tray)
        outcome.placed = True
        if self.config.system is System.PROPOSED:
            self._close_the_loop(item, grasp)

    def _close_the_loop(self, item: Item, grasp: TopGrasp) -> None:
        """CHECK; when the object is seen beyond the tolerance and still near its plan,
        REPLACE it once and CHECK again. A check that cannot look is only reported (the
        object is placed); a re-place that fails with the object in the hand sets it aside."""
        t, outcome = self.t, item.outcome
        try:
            seen = self._timed(item, Step.CHECK, place.check, t, item)
        except StepFailed:
            return
        if seen is None or seen.error_mm <= self.config.check_tolerance_mm:
            return
        if seen.moved_coverage < self.config.replace_min_coverage:
            return  # not its footprint, moved (fallen, hidden): nothing to pick up there
        try:
            self._timed(item, Step.REPLACE, place.replace, t, item, grasp, seen)
        except StepFailed as exc:
            # Picked, not put back: set aside. Not picked (the way down to it stopped), the
            # fingers are not closed to find out: they would take it from where it stands
            # (closed there on a can placed 33 mm off, they carried it off the tray and
            # knocked three objects over on the way).
            if item.regrasped and t.robot.gripper(0.0, duration_s=0.3).effector.holding:
                outcome.placed = False
                outcome.skipped_reason = f"re-place: {exc.reason}"
                carry.set_aside(t, item)
            carry.retreat_arm(t)
            return
        try:
            self._timed(item, Step.CHECK, place.check, t, item)
        except StepFailed:
            pass

    def _verify_and_grasp(
        self, item: Item, obj: PerceivedObject, support: Plane, checked: bool = False
    ) -> tuple[TopGrasp, PerceivedObject]:
        """VERIFY (the proposed system; ``checked``: known not default), ADJUST when it is
        not in its default posture, GRASP: the grasp and the object as last seen."""
        t = self.t
        if self.config.system is System.PROPOSED:
            if checked or not self._timed(
                item, Step.VERIFY, perceive.verify, t, item, obj, support
            ):
                obj, support = self._timed(item, Step.ADJUST, adjust.adjust, t, item, obj, support)
                item.outcome.adjusted = True
        return self._timed(item, Step.GRASP, pick.grasp, t, item, obj, support)
