"""The stock task's flow (store paper Fig. 2): rice balls from the container onto the shelf by
the layout, up to three of a type at a time, over bus calls only.

Before the transports the robot stands before the shelf and pulls out the boards the layout
uses, then drives to the container. A request "n of type T" is one trial: transports until n
are displayed (or ``failures_per_request`` of them failed). Per transport: PLAN (the container
camera's detection through the calibrated camera pose, the greedy grasp plan 3 -> 2 -> 1,
retried on fresh detections K times) -> GRASP (a URScript program from the pick template: over
the group, down, close, up, to the waypoint; the fingers must hold something) -> CARRY (the
base to the row's display pose) -> DISPLAY (the place template: over the slots, down, let go
by a few mm, up, to the waypoint) -> CHECK (the wrist camera looks at the slots just filled and
the items' markers say whether each stands on its slot, upright: :mod:`services.stock.check`)
-> RETURN (back to the container). At the end the boards are
pushed back. Each step is timed by the shared runner and is an event. A failed transport opens
the hand, lifts it and goes back to the container; where its grasp failed is not tried again.

Slots are filled row by row of the type, each row from the back towards the front, a group of
n in n consecutive free slots of one row.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from services.arm.messages import ScriptReply, ScriptRequest
from services.arm.service import make_solver
from services.bus import keys
from services.bus.codec import NDArray
from services.calibration.target import top_down_tcp
from services.perception.messages import (
    ContainerReply,
    ContainerRequest,
    MarkersRequest,
)
from services.skills.board import pull_board, push_board
from services.skills.client import RobotClient
from services.stock import check as ck
from services.stock import transport as tp
from services.stock.grasp_plan import GraspPlan, plan_transport
from services.stock.site import StockSite, slid
from services.task.errors import StepFailed
from services.task.runner import ItemOutcome, StepRunner, TaskEvent
from services.world.display import Slot
from services.world.shelf import handle_in_world, slide_out_direction


@dataclass(kw_only=True)
class StockConfig:
    camera: str = "container_top"
    area: str = "container"  # the calibration's area for the container
    pull_m: float = 0.35  # how far a board is pulled out to display on it
    plan_attempts: int = 3  # K: plans of one transport before it is given up
    plan_timeout_s: float = 60.0
    step_timeout_s: float = 300.0
    # A request (n of a type) gives up after this many failed transports: 1 for the paper's
    # trials (a failed grasp fails its trial); more to stock a whole layout.
    failures_per_request: int = 1
    # The base's top speed with items in the hand (they hang from their top 25 mm; braking
    # swings them about the closing axis, and they are set down where they then stand).
    carry_speed_m_s: float = 0.15
    transport: tp.TransportConfig = field(default_factory=tp.TransportConfig)
    check: ck.CheckConfig = field(default_factory=ck.CheckConfig)


@dataclass(kw_only=True)
class TransportOutcome(ItemOutcome):
    request: int = 0  # the trial (request) it is part of
    type: str = ""
    want: int = 0  # how many the trial still wanted
    n: int = 0  # how many were grasped together
    items: list[int] = field(default_factory=list)  # the detection's indices
    slots: list[tuple[int, int]] = field(default_factory=list)  # (row, index)
    displayed: bool = False  # the robot's view: placed and let go
    dropped: list[str] = field(default_factory=list)  # why larger grasps were not taken
    plan_attempts: int = 0
    corrected_mm: float = 0.0
    clamped: bool = False
    arm_sim_s: float = 0.0  # from the arm's first move to the placement
    arm_at_s: float = 0.0  # sim time of the arm's first move
    placed_at_s: float = 0.0  # and of the placement done
    checks: list[dict] = field(default_factory=list)  # the robot's look: ck.SlotCheck's
    check_ok: bool | None = None  # every slot in view on its place, upright (None: no look)
    check_note: str = ""  # why there was no look
    looks: int = 0  # markers queries the check made (a second where the first saw one off)


@dataclass(frozen=True, kw_only=True)
class Request:
    type: str
    n: int


BASE_AT_M, BASE_AT_RAD = 5e-4, 1e-3  # the base at its goal
BASE_STILL_M, BASE_STILL_S = 2e-4, 0.2  # or still: less than this (m, rad) in this sim time
BASE_SETTLE_S = 10.0  # (wall) then it goes on from where it stands


class StockRun:
    def __init__(
        self,
        robot: RobotClient,
        site: StockSite,
        requests: list[Request],
        config: StockConfig | None = None,
        *,
        emit: Callable[[TaskEvent], None] = lambda e: None,
        images: Callable[[str, np.ndarray], None] = lambda name, img: None,
        after_transport: Callable[[TransportOutcome], None] = lambda o: None,
    ) -> None:
        self.robot, self.site, self.requests = robot, site, requests
        self.config = config or StockConfig()
        self.images, self.after = images, after_transport
        self.steps = StepRunner(robot=robot, step_timeout_s=self.config.step_timeout_s, emit=emit)
        self.model = robot.model
        self.frame = tp.ArmFrame(self.model)
        self.camera_in_tcp = ck.tcp_to_camera(self.model)
        self.solver = make_solver(self.model, None)  # type: ignore[arg-type]
        self.limits = tp.grasp_limits(site.container, self.model)
        self.filled: set[tuple[int, int]] = set()
        self.pulled: dict[int, float] = {}  # how far each board was pulled out (the hand's)
        self.slots = list(site.slots)  # moved to where the hand left each board
        self.failed_at: list[np.ndarray] = []  # where grasps failed (world x, y)
        self.waypoint: list[float] = []

    # --- setup and finish -------------------------------------------------------------------
    def _tiers(self) -> list[int]:
        return sorted({s.tier for s in self.site.slots})

    def prepare(self) -> None:
        """Before the shelf, pull out the boards the layout uses; then to the work pose."""
        self._drive(self.site.shelf_pose)
        out = slide_out_direction(self.site.shelf)
        for tier in self._tiers():
            got = pull_board(
                self.robot, handle_in_world(self.site.shelf, tier), out, self.config.pull_m
            )
            if not got.ok:
                raise StepFailed(f"pulling tier {tier}'s board out: {got.reason}")
            self.pulled[tier] = got.moved_m
        self.slots = [
            s
            if s.tier not in self.pulled
            else slid(s, out, self.pulled[s.tier] - self.config.pull_m)
            for s in self.site.slots
        ]
        self._stow()  # (driving with the hand at the handle pushed the board back in)
        self._drive(self.site.container_pose)
        self.waypoint = self._waypoint()
        self._script(tp.render_waypoint(self.waypoint), "to the waypoint")

    def finish(self) -> None:
        """Back before the shelf, push the boards in."""
        self._stow()
        self._drive(self.site.shelf_pose)
        out = slide_out_direction(self.site.shelf)
        for tier in self._tiers():
            pulled = self.pulled.get(tier, self.config.pull_m)
            got = push_board(
                self.robot, handle_in_world(self.site.shelf, tier, pulled), out, pulled
            )
            if not got.ok:
                raise StepFailed(f"pushing tier {tier}'s board back: {got.reason}")

    def _drive(self, pose: tuple[float, float, float], speed_m_s: float = 0.5) -> None:
        """The base to ``pose``, and still there: the drive's goal counts as reached within
        1 cm, and a URScript program's poses are in the arm's base frame, so a placement
        planned from a base still creeping lands off its slot by as much. It waits until the
        base is within ``BASE_AT_M`` of the goal, or moves less than ``BASE_STILL_M`` over
        ``BASE_STILL_S`` of sim time (held short, by a contact); by sim time, not the wall's:
        while the sim renders a frame it does not step, and a base that had not moved over
        0.1 s of the wall's was taken for still 1 cm short (its items landed 6-11 mm off)."""
        self.robot.drive(*pose, speed_m_s=speed_m_s)
        goal = np.asarray(pose, float)

        def read() -> tuple[float, np.ndarray]:
            s = self.robot.state()
            q = dict(zip(s.names, s.positions, strict=True))
            return s.header.stamp_s, np.array([q[n] for n in self.model.base_joints])

        t0, before = read()
        deadline = time.monotonic() + BASE_SETTLE_S
        while time.monotonic() < deadline:
            time.sleep(0.05)
            t, now = read()
            off = now - goal
            off[2] = (off[2] + math.pi) % (2 * math.pi) - math.pi
            if math.hypot(off[0], off[1]) < BASE_AT_M and abs(off[2]) < BASE_AT_RAD:
                return
            if t - t0 >= BASE_STILL_S:
                if np.abs(now - before).max() < BASE_STILL_M:
                    return
                t0, before = t, now

    def _stow(self) -> None:
        """The arm folded over the body (to drive)."""
        self.robot.set_joints({n: self.model.stow_pose[n] for n in self.model.arm_joints}, 3.0)

    def _waypoint(self) -> list[float]:
        """The carry pose's joints: the hand pointing down at ``waypoint_m`` of the base."""
        q = self.robot.joints()
        x, y, yaw = self.robot.base_pose()
        fwd, left, up = self.config.transport.waypoint_m
        c, s = math.cos(yaw), math.sin(yaw)
        tcp = np.eye(4)
        tcp[:3, :3] = top_down_tcp(yaw)
        tcp[:3, 3] = [x + fwd * c - left * s, y + fwd * s + left * c, up]
        got = self.solver.solve(tcp, q)
        if not got.ok:
            raise StepFailed(f"the waypoint {self.config.transport.waypoint_m}: {got.reason}")
        return [got.q[n] for n in self.model.arm_joints]

    def _reachable(self, tcp: np.ndarray) -> bool:
        return self.solver.solve(tcp, self.robot.joints()).ok

    # --- the run ----------------------------------------------------------------------------
    def run(self) -> list[TransportOutcome]:
        self.robot.fresh_state()
        setup = ItemOutcome(index=-1)
        self.steps.timed(setup, "prepare", self.prepare)
        outcomes: list[TransportOutcome] = []
        index = 0
        for r, req in enumerate(self.requests):
            left, failures = req.n, 0
            while left > 0 and failures < self.config.failures_per_request:
                o = TransportOutcome(index=index, request=r, type=req.type, want=left)
                index += 1
                t0, t_wall = self.robot.sim_time_s(), time.perf_counter()
                try:
                    self._transport(o)
                except StepFailed as exc:
                    o.skipped_reason = exc.reason
                    self._recover()
                o.sim_s = self.robot.sim_time_s() - t0
                o.wall_s = time.perf_counter() - t_wall
                outcomes.append(o)
                self.after(o)
                if self.robot.abort_check():
                    return outcomes
                if o.displayed:
                    left -= o.n
                else:
                    failures += 1
        self.steps.timed(setup, "finish", self.finish)
        return outcomes

    def _recover(self) -> None:
        """After a failed transport: open the hand and go back up to the waypoint."""
        if self.robot.abort_check():
            return
        try:
            self.robot.gripper(self.model.gripper.max_opening_m)
            q = self.robot.joints()
            tcp, _ = self.solver.chain.fk(q)
            up = tcp.copy()
            up[2, 3] += 0.1
            self.robot.move_tcp(up, duration_s=1.5)
            self._script(tp.render_waypoint(self.waypoint), "to the waypoint")
            self._drive(self.site.container_pose)
        except StepFailed:
            pass

    def _free_slots(self, type_: str, n: int) -> list[Slot] | None:
        """n consecutive free slots of one row of the type, the deepest first."""
        rows: dict[int, list[Slot]] = {}
        for s in self.slots:
            if s.type == type_:
                rows.setdefault(s.row, []).append(s)
        for row in sorted(rows):
            free = [
                s
                for s in sorted(rows[row], key=lambda s: -s.index)
                if (s.row, s.index) not in self.filled
            ]
            if len(free) >= n:
                return sorted(free[:n], key=lambda s: s.index)
        return None

    def detect(self) -> ContainerReply:
        req = ContainerRequest(
            layout=self.site.container,
            camera=self.config.camera,
            camera_to_world=NDArray.of(self.site.calibration.camera_to_world.matrix),
        )
        return self.robot.container(req)

    def _transport(self, o: TransportOutcome) -> None:
        cfg = self.config
        space = max(
            (len(v) for v in [self._free_slots(o.type, k) or [] for k in (1, 2, 3)]), default=0
        )
        if not space:
            raise StepFailed(f"no free slot for {o.type} on the shelf")
        want = min(o.want, 3, space)
        replies: list[ContainerReply] = []

        def detect() -> ContainerReply:
            replies.append(self.detect())
            return replies[-1]

        def plan() -> tuple[GraspPlan, tp.Grasp]:
            got = plan_transport(
                detect,
                o.type,
                want,
                self.limits,
                attempts=cfg.plan_attempts,
                timeout_s=cfg.plan_timeout_s,
                avoid=tuple(self.failed_at),
            )
            o.plan_attempts = got.attempts
            if got.plan is None:
                raise StepFailed(f"planning gave up: {got.gave_up}")
            reply = replies[-1]
            tallest = max((it.height_m for c in reply.columns for it in c.items), default=0.0)
            grasp = tp.grasp_pose(
                got.plan,
                self.site.container,
                reply.floor_height_m,
                tallest,
                self.site.calibration,
                cfg.transport,
                cfg.area,
            )
            if not self._reachable(grasp.tcp):
                raise StepFailed("the grasp is out of the arm's reach")
            return got.plan, grasp

        plan_, grasp = self.steps.timed(o, "plan", plan)
        o.n, o.items, o.dropped = plan_.n, list(plan_.items), list(plan_.dropped)
        o.corrected_mm, o.clamped = grasp.corrected_m * 1000, grasp.clamped
        slots = self._free_slots(o.type, plan_.n)
        if slots is None:
            raise StepFailed(f"no {plan_.n} free slots in a row for {o.type}")
        self.images(f"container_{o.index}", container_picture(replies[-1], plan_))
        t_arm = self.robot.sim_time_s()

        place = tp.place_pose(slots, grasp, cfg.transport)

        def grasp_step() -> None:
            q = self.robot.joints()
            text = tp.pick_program(
                self.frame.to_base(grasp.tcp, q),
                self.frame.to_base(tp.carry_pose(grasp, place, cfg.transport), q),
                grasp.opening_m,
                self.waypoint,
                cfg.transport,
            )
            self._script(text, "the pick")
            if not self.robot.holding():
                raise StepFailed("the fingers hold nothing after the pick")

        try:
            self.steps.timed(o, "grasp", grasp_step)
        except StepFailed:
            self.failed_at.append(np.asarray(plan_.centroid_m[:2]))
            raise
        self.steps.timed(
            o, "carry", self._drive, self.site.display_poses[slots[0].row], cfg.carry_speed_m_s
        )

        def display_step() -> None:
            q = self.robot.joints()
            tcp = place  # (world: the base stands where the carry left it)
            release = min(self.model.gripper.max_opening_m, plan_.width_m + cfg.transport.release_m)
            self._script(
                tp.place_program(
                    self.frame.to_base(tcp, q),
                    tp.high_m(tcp, cfg.transport),
                    release,
                    self.waypoint,
                    cfg.transport,
                ),
                "the placing",
            )

        self.steps.timed(o, "display", display_step)
        o.slots = [(s.row, s.index) for s in slots]
        self.filled.update(o.slots)
        o.displayed = True
        o.arm_at_s, o.placed_at_s = t_arm, self.robot.sim_time_s()
        o.arm_sim_s = o.placed_at_s - t_arm
        try:
            self.steps.timed(o, "check", self._check, o, slots)
        except StepFailed as exc:  # the items are on the shelf: recorded, and on with the run
            o.check_note = exc.reason
            self._script(tp.render_waypoint(self.waypoint), "to the waypoint")
        self.steps.timed(o, "return", self._drive, self.site.container_pose)

    def _check(self, o: TransportOutcome, slots: list[Slot]) -> None:
        """CHECK (:mod:`services.stock.check`): the wrist camera before and above the slots,
        the markers query, each slot in view against the products located; back to the
        waypoint. Where the first look finds an item off its slot, a second, longer one
        decides; what it says is recorded (the item is not taken again)."""
        cfg = self.config.check
        products = self.site.products.get(o.type)
        if not products:
            raise StepFailed(f"the product table has no {o.type} to look for")
        facing = slide_out_direction(self.site.shelf)[:2]
        target = ck.view_target(slots, cfg)
        q = self.robot.joints()
        for roll in (0.0, 90.0, 180.0, 270.0):  # the first turn about the view the arm reaches
            tcp = ck.camera_view(target, facing, cfg, roll) @ np.linalg.inv(self.camera_in_tcp)
            if self.solver.solve(tcp, q).ok:
                break
        else:
            raise StepFailed("no view of the slots within the arm's reach")
        moved = self.robot.move_tcp(tcp, duration_s=2.5)
        if not moved.ok and moved.position_error_m > ck.VIEW_SLACK_M:
            raise StepFailed(f"to the view of the slots: {moved.reason}")
        checks: list[ck.SlotCheck] = []
        for window_s, frames in (
            (cfg.window_s, cfg.max_frames),
            (cfg.confirm_window_s, cfg.confirm_max_frames),
        ):
            reply = self.robot.markers(
                MarkersRequest(
                    products=products,
                    camera="wrist",
                    window_s=window_s,
                    max_frames=frames,
                    facing_xy=(float(facing[0]), float(facing[1])),
                )
            )
            checks = ck.check_slots(reply.products, slots, cfg)
            o.looks += 1
            if all(c.ok for c in checks if c.seen):
                break  # on their slots: no second look
        o.checks = [c.to_dict() for c in checks]
        o.check_ok = all(c.ok for c in checks if c.seen)
        self._script(tp.render_waypoint(self.waypoint), "to the waypoint")

    def _script(self, text: str, what: str) -> ScriptReply:
        reply = self.robot.call(
            "arm",
            keys.arm_skill("script", self.robot.robot),
            ScriptRequest(text=text, filename="stock.script"),
            ScriptReply,
            240.0,
        )
        if not reply.ok:
            raise StepFailed(f"{what}: {reply.error}")
        return reply


def container_picture(reply: ContainerReply, plan: GraspPlan) -> np.ndarray:
    """The detection's regions: the planned group red, the rest of the type orange, other
    items grey."""
    labels = reply.labels.numpy()
    img = np.full((*labels.shape, 3), 255, np.uint8)
    img[labels > 0] = (170, 170, 170)
    for col in reply.columns:
        for it in col.items:
            if col.type == plan.type:
                img[labels == it.index] = (240, 160, 60)
    for i in plan.items:
        img[labels == i] = (220, 40, 40)
    return img
