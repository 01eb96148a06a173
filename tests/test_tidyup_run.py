"""The tidy-up flow end to end on the bus, in a real SAPIEN scene with physics.

Services run in this process on one Zenoh session (the sim host on its own thread, as fast as
it goes); the flow sees them only through the bus, and the evaluator scores from the sim
host's ground-truth queryable.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import running_sim

from services.arm.service import ArmService
from services.bus import keys
from services.bus.messages import SimTruth, TruthRequest
from services.bus.rpc import call
from services.bus.service import Service
from services.evaluator.tidyup import score
from services.packing.messages import PackReply, PackRequest
from services.packing.service import PackingService
from services.perception.service import PerceptionService
from services.posture.service import PostureService
from services.tidyup.context import Step, TidyupConfig
from services.tidyup.service import TidyupService
from services.tidyup.site import site_map
from services.world.spec import SCENES_DIR, load_catalog, load_scene
from services.world.trays import load_trays

pytestmark = [pytest.mark.render, pytest.mark.slow]


def _scene(tmp_path, objects: list[str], extra: str = ""):
    """The default scene at a small resolution with ``objects`` upright in the search area
    (and ``extra`` object lines in the scene's YAML)."""
    text = (SCENES_DIR / "home_tidyup.yaml").read_text()
    text = text.replace("width: 640", "width: 320").replace("height: 480", "height: 240")
    text = text.replace("rate_hz: 2", "rate_hz: 0").replace("non_default_count: 2", "")
    head, _ = text.split("objects:\n")
    text = (
        head
        + "non_default_count: 0\nobjects:\n"
        + "".join(f"  - {{type: {t}}}\n" for t in objects)
        + extra
    )
    path = tmp_path / "tidy.yaml"
    path.write_text(text)
    return path


class Stack:
    def __init__(self, scene_path, *, packing: bool = True, arm=ArmService, posture=PostureService):
        """``arm`` and ``posture``: the service classes to start (None: none)."""
        self._sim = running_sim(scene_path)
        self.host, self.session = self._sim.__enter__()
        self.services = [PerceptionService(session=self.session).start()]
        for cls in (arm, posture):
            if cls is not None:
                self.services.append(cls(session=self.session).start())
        if packing:
            self.services.append(PackingService(session=self.session).start())
        self.tidyup = TidyupService(session=self.session).start()
        self.spec = load_scene(str(scene_path))
        catalog = load_catalog().objects
        self.catalog = {o.type: catalog[o.type] for o in self.spec.objects}
        self.events = []

    def run(self, **config):
        self.tidyup.wait_for_services(60)
        return self.tidyup.run(
            "test",
            site_map(self.spec),
            self.catalog,
            TidyupConfig(record_views=False, **config),
            on_event=self.events.append,
        )

    def run_one(self, **config):
        """The run's one outcome; more or fewer fail with what the run did (the steps that
        failed or said something), so a rare failure can be read from the log."""
        outcomes = self.run(**config)
        if len(outcomes) != 1:
            said = [
                f"{e.item_index} {e.step} {e.phase}: {e.detail}"
                for e in self.events
                if e.phase in ("failed", "info")
            ]
            pytest.fail(f"{len(outcomes)} outcomes, one expected: {outcomes}\n" + "\n".join(said))
        return outcomes[0]

    def truth(self) -> SimTruth:
        return call(self.session, keys.SIM_TRUTH, TruthRequest(), SimTruth, timeout_s=60)

    def close(self):
        self.tidyup.stop()
        for s in self.services:
            s.stop()
        self._sim.__exit__(None, None, None)


def test_an_upright_can_goes_onto_the_tray(tmp_path) -> None:
    stack = Stack(_scene(tmp_path, ["tomato_soup_can"]))
    try:
        outcome = stack.run_one()
        assert outcome.placed, outcome
        assert outcome.object_type == "tomato_soup_can"
        scores = score(stack.truth(), stack.catalog, load_trays())
        (can,) = scores.values()
        assert can.success, can  # on the tray, upright, overlapping nothing
        done = {e.step for e in stack.events if e.phase == "done"}
        assert {Step.SEARCH, Step.APPROACH, Step.VERIFY, Step.GRASP, Step.TRANSPORT} <= done
        assert {Step.TRAY, Step.PACK, Step.PLACE, Step.CHECK} <= done
        assert outcome.observed_error_mm is not None and outcome.observed_error_mm < 30
        # CLIP was given the camera's picture and the object's mask (it may lack weights).
        (verdict,) = [e.detail for e in stack.events if e.step == Step.VERIFY and e.phase == "info"]
        assert "clip: " in verdict and "carries no image" not in verdict, verdict
    finally:
        stack.close()


def test_a_lying_can_is_stood_up_then_placed(tmp_path) -> None:
    """The paper's Fig. 6 in the physics scene: a coffee can lying on the floor is called
    non-default, grasped across, turned base face down, stood on the storage table, seen
    again and verified default, then grasped from above and placed on the tray."""
    lying = "  - {type: coffee_can, posture: lying}\n"
    stack = Stack(_scene(tmp_path, [], extra=lying))
    try:
        outcome = stack.run_one()
        infos = [e.detail for e in stack.events if e.phase == "info"]
        assert outcome.adjusted and outcome.placed, (outcome, infos)
        verdicts = [e.detail.split(":")[0] for e in stack.events if e.step == Step.VERIFY]
        assert [v for v in verdicts if v in ("default", "non_default")] == [
            "non_default",
            "default",
        ], verdicts
        assert any(d.startswith("set down turned") for d in infos), infos
        (can,) = score(stack.truth(), stack.catalog, load_trays()).values()
        assert can.success, can  # on the tray, upright (or upside down: a can), alone
    finally:
        stack.close()


def test_a_box_too_wide_to_grasp_where_it_lies_is_pushed_up_onto_its_base_then_placed(
    tmp_path,
) -> None:
    """A cracker box on its wide face, 160 mm across for the 140 mm gripper, its base face
    looking back at where the robot comes from: the robot drives round it, pushes it over its
    base face's edge with the closed fingers, sees it standing (verified default), picks it
    from there and places it on the tray."""
    lying = "  - {type: cracker_box, posture: lying, pose: {x_m: 1.15, y_m: 0.0, yaw_deg: 90}}\n"
    stack = Stack(_scene(tmp_path, [], extra=lying))
    try:
        outcome = stack.run_one()
        infos = [e.detail for e in stack.events if e.phase == "info"]
        assert outcome.adjusted and outcome.placed, (outcome, infos)
        assert any("pushing it over its base edge" in d for d in infos), infos
        assert not any(d.startswith("set down turned") for d in infos), infos
        verdicts = [e.detail.split(":")[0] for e in stack.events if e.step == Step.VERIFY]
        assert [v for v in verdicts if v in ("default", "non_default")] == [
            "non_default",
            "default",
        ], verdicts
        (box,) = score(stack.truth(), stack.catalog, load_trays()).values()
        assert box.success, box  # on the tray, standing on an end, alone
    finally:
        stack.close()


def test_an_object_knocked_over_by_a_failed_grasp_is_adjusted_then_placed(tmp_path) -> None:
    """A fresh look after a failed grasp verifies the posture again: out of its default posture
    the object goes to the adjustment, and what is packed is the mask seen last. The knock is
    played by a verifier that first calls a lying coffee can default and an arm whose first
    close of the fingers leaves them open."""
    import msgspec

    from services.arm.messages import ArmReply, EffectorState
    from services.posture.messages import Decision
    from services.robots.description import EffectorKind

    class FooledOnce(PostureService):
        calls = 0

        def verify(self, request):
            reply = super().verify(request)
            FooledOnce.calls += 1
            if FooledOnce.calls > 1:
                return reply
            return msgspec.structs.replace(reply, decision=Decision.DEFAULT, reason="fooled")

    class MissesOnce(ArmService):
        missed = False

        def command_effector(self, cmd):
            if cmd.opening_m > 0.0 or MissesOnce.missed:
                return super().command_effector(cmd)
            MissesOnce.missed = True
            kind = EffectorKind.PARALLEL_GRIPPER
            open_ = EffectorState(name=cmd.effector, kind=kind, opening_m=0.14)
            return ArmReply(ok=True, effector=open_)

    lying = "  - {type: coffee_can, posture: lying}\n"
    stack = Stack(_scene(tmp_path, [], extra=lying), arm=MissesOnce, posture=FooledOnce)
    try:
        outcome = stack.run_one()
        said = [(e.step, e.phase, e.detail) for e in stack.events if e.detail]
        assert MissesOnce.missed and outcome.adjusted and outcome.placed, (outcome, said)
        knocked = ("grasp", "failed", "a failed grasp knocked it out of its default posture")
        assert knocked in said and ("adjust", "info", "knocked over: adjusting it") in said, said
        (can,) = score(stack.truth(), stack.catalog, load_trays()).values()
        assert can.success, can
    finally:
        stack.close()


def test_an_object_too_wide_to_grasp_is_skipped_with_the_reason(tmp_path) -> None:
    stack = Stack(_scene(tmp_path, ["bowl"]))
    try:
        outcome = stack.run_one()
        assert not outcome.placed
        assert "no grasp" in outcome.skipped_reason and "across" in outcome.skipped_reason
    finally:
        stack.close()


def test_no_feasible_placement_leaves_the_object_and_the_run_goes_on(tmp_path) -> None:
    stack = Stack(_scene(tmp_path, ["tomato_soup_can", "coffee_can"]), packing=False)
    asked = []

    class FullTray(Service):
        """A packing service that finds no room, whatever it is asked."""

        def on_start(self) -> None:
            self.serve(keys.packing_plan(), PackRequest, self.plan)

        def plan(self, req: PackRequest) -> PackReply:
            asked.append(req)
            return PackReply(feasible=False, reason="the tray is full")

    packing = FullTray("packing", session=stack.session).start()
    try:
        outcomes = stack.run()
        reasons = [(o.object_type, o.skipped_reason) for o in outcomes]
        assert len(outcomes) == 2 and len(asked) == 2, reasons  # both tried: the run went on
        for o in outcomes:
            assert not o.placed and "no feasible placement: the tray is full" in o.skipped_reason
        truth = stack.truth()
        scores = score(truth, stack.catalog, load_trays())
        assert not any(s.on_tray for s in scores.values()), (scores, truth)
        # Each set aside on a spot of its own, standing on the storage table (the second one
        # set down on the first knocked it over, once onto the tray).
        (a, b) = (np.array(o.position_m) for o in truth.objects)
        assert np.linalg.norm(a[:2] - b[:2]) > 0.1 and abs(a[2] - b[2]) < 0.2, truth
        assert all(np.asarray(o.rotation)[2, 2] > 0.95 for o in truth.objects), truth
    finally:
        packing.stop()
        stack.close()


def test_a_failed_grasp_is_retried_then_the_object_is_skipped(tmp_path) -> None:
    from services.arm.messages import ArmReply, EffectorCommand, EffectorState, PathGoal, PoseGoal
    from services.bus.messages import Ack
    from services.robots.description import EffectorKind

    closes = []

    class SlipperyArm(Service):
        """Moves report success, the fingers never hold anything."""

        def on_start(self) -> None:
            self.serve(keys.arm_skill("move_pose"), PoseGoal, lambda g: ArmReply(ok=True))
            self.serve(keys.arm_skill("move_path"), PathGoal, lambda g: ArmReply(ok=True))
            self.serve(keys.arm_skill("effector"), EffectorCommand, self.effector)
            self.serve(keys.arm_skill("stop"), Ack, lambda a: ArmReply(ok=True))

        def effector(self, cmd: EffectorCommand) -> ArmReply:
            if cmd.opening_m == 0.0:
                closes.append(cmd)
            kind = EffectorKind.PARALLEL_GRIPPER
            state = EffectorState(name=cmd.effector, kind=kind, opening_m=cmd.opening_m)
            return ArmReply(ok=True, effector=state)

    stack = Stack(_scene(tmp_path, ["tomato_soup_can"]), arm=None)
    arm = SlipperyArm("arm", session=stack.session).start()
    try:
        outcome = stack.run_one(grasp_attempts=2)
        assert not outcome.placed
        assert outcome.skipped_reason.startswith("grasp failed 2 times: fingers closed empty")
        grasp_infos = [e for e in stack.events if e.step == Step.GRASP and e.phase == "info"]
        assert [e.detail.split(":")[0] for e in grasp_infos] == ["attempt 1", "attempt 2"]
        assert len(closes) >= 2
    finally:
        arm.stop()
        stack.close()


def test_a_step_past_its_timeout_is_cut_off_and_the_arm_held(tmp_path) -> None:
    """The grasp gets 1 s of wall time: the move in progress is cut off at the deadline (not
    when it returns), the arm holds where it is, and the object is given up with the reason."""
    stack = Stack(_scene(tmp_path, ["tomato_soup_can"]))
    try:
        outcome = stack.run_one(step_timeouts_s={"grasp": 1.0})
        assert not outcome.placed
        assert outcome.skipped_reason == "grasp timed out (1 s)"
        grasp = {e.phase: e for e in stack.events if e.step == Step.GRASP}
        assert grasp["failed"].wall_time_s - grasp["start"].wall_time_s < 2.5
        assert "done" not in grasp
    finally:
        stack.close()


def test_an_object_off_its_plan_is_picked_up_and_put_back(tmp_path) -> None:
    """The packer's world pose is 4 cm off its tray plan (as a bad tray-to-world fit would
    be): the check sees the can beyond the tolerance, the robot picks it up from the tray and
    puts it down moved back, and the second check finds it where the plan said."""
    from services.packing.config import PackingConfig
    from services.packing.service import plan

    stack = Stack(_scene(tmp_path, ["tomato_soup_can"]), packing=False)

    class OffPacker(Service):
        def on_start(self) -> None:
            self.serve(keys.packing_plan(), PackRequest, self.plan)

        def plan(self, req: PackRequest) -> PackReply:
            reply = plan(req, PackingConfig())
            reply.world_x_m -= 0.04
            return reply

    packing = OffPacker("packing", session=stack.session).start()
    try:
        outcome = stack.run_one()
        why = [e.detail for e in stack.events if e.step in (Step.CHECK, Step.REPLACE) and e.detail]
        assert outcome.placed and outcome.replaced, (outcome, why)
        seen = [
            float(e.detail.split(" mm")[0].split()[-1])
            for e in stack.events
            if e.step == Step.CHECK and e.phase == "info" and e.detail.startswith("seen")
        ]
        tolerance = TidyupConfig().check_tolerance_mm
        assert len(seen) == 2 and seen[0] > tolerance and seen[1] < 15, seen
        (can,) = score(stack.truth(), stack.catalog, load_trays()).values()
        assert can.success, can
    finally:
        packing.stop()
        stack.close()


def test_a_placement_blocked_on_the_way_down_is_planned_again_with_a_wider_margin(
    tmp_path,
) -> None:
    """A coffee can stands on the tray; the first plan puts the held soup can on top of it
    (as a placement error of both would, a few mm at a time): the hand is stopped above the
    plan, does not let go, and the flow looks at the tray again and plans with the wider
    margin; the can ends on the tray beside the coffee can, which still stands."""
    from services.packing import fit_tray_transform, tray_to_world
    from services.packing.config import PackingConfig
    from services.packing.service import plan

    on_tray = (
        "  - {type: coffee_can, name: tray_can, support: tray, posture: default,"
        " pose: {x_m: 0.0, y_m: 0.0, yaw_deg: 0}}\n"
    )
    stack = Stack(_scene(tmp_path, ["tomato_soup_can"], extra=on_tray), packing=False)
    margins = []

    class OntoTheCan(Service):
        """Plans as the packer does, but its first world pose is the centre of what the tray
        mask shows taken (the coffee can)."""

        def on_start(self) -> None:
            self.serve(keys.packing_plan(), PackRequest, self.plan)

        def plan(self, req: PackRequest) -> PackReply:
            margins.append(req.margin_mm)
            reply = plan(req, PackingConfig())
            if len(margins) == 1 and reply.feasible:
                free = req.free_mask.numpy()
                rows, cols = np.nonzero(~free[5:-5, 5:-5])  # not the rim
                h, w = free.shape
                t = fit_tray_transform(
                    req.tray_corners_world_m.numpy(),
                    width_mm=w * req.mm_per_px,
                    depth_mm=h * req.mm_per_px,
                )
                x, y = (cols.mean() + 5.5) * req.mm_per_px, (rows.mean() + 5.5) * req.mm_per_px
                on = tray_to_world(t, x, y, 0.0)
                reply.world_x_m, reply.world_y_m = on.x_m, on.y_m
            return reply

    packing = OntoTheCan("packing", session=stack.session).start()
    try:
        outcome = stack.run_one()
        infos = [e.detail for e in stack.events if e.step == Step.PLACE and e.phase == "info"]
        assert outcome.placed, (outcome, infos)
        assert margins == [None, TidyupConfig().blocked_margin_mm], margins
        assert len(infos) == 1 and infos[0].startswith("blocked"), infos
        assert "planning with 20 mm" in infos[0], infos
        scores = score(stack.truth(), stack.catalog, load_trays())
        assert all(s.success for s in scores.values()), scores  # both on the tray, upright
    finally:
        packing.stop()
        stack.close()
