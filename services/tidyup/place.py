"""TRAY (markerless tray corners, the live tray mask), PACK (non-overlapping convolution by the
packing service), PLACE (straight down from above, release, up), CHECK (the tray seen again
against the plan) and REPLACE (picked up and put back where planned)."""

from __future__ import annotations

import math

import numpy as np

from services.bus.codec import NDArray
from services.packing import fit_tray_transform, tray_to_world
from services.packing.messages import PackRequest
from services.perception.messages import PerceivedObject, TrayReply
from services.perception.pointcloud import Plane
from services.skills.motions import top_down_pose
from services.task.errors import StepFailed
from services.tidyup import carry
from services.tidyup.context import Blocked, Item, Step, System, Tidy, nearest
from services.tidyup.grasp import GraspError, TopGrasp, plan_top_grasp, stamp_footprint
from services.tidyup.placement_check import PlacementOffset, placement_offset


def tray_state(t: Tidy, item: Item, tag: str = "before") -> TrayReply:
    tx, ty = t.site.tray_center_xy_m
    t.robot.look_at([tx, ty, t.site.tray_top_z_m])
    reply = t.robot.tray(t.site.tray, t.config.mm_per_px)
    item.last_tray = reply
    if tag != "after":  # the last look before a placement
        item.before_free = reply.free_mask.numpy()
    t.images(f"obj{item.index}_tray_mask_{tag}", reply.free_mask.numpy())
    t.view(f"obj{item.index}_tray_view_{tag}")
    return reply


def pack(
    t: Tidy,
    item: Item,
    obj: PerceivedObject,
    g: TopGrasp,
    tray: TrayReply,
    margin_mm: float | None = None,
) -> tuple[float, float, float, float]:
    """World (x, y, z_floor, tcp_yaw) for the TCP at placement; ``margin_mm`` to other
    objects and walls instead of the packer's own."""
    item.planned_footprint = None
    mm = t.config.mm_per_px
    corners = tray.corners_world_m.numpy()
    floor_z = float(corners[:, 2].mean())
    if t.config.system is System.FIXED_POINT:
        centre = corners[:, :2].mean(axis=0)
        return float(centre[0]), float(centre[1]), floor_z, g.yaw_rad
    free = tray.free_mask.numpy()
    heights = tray.height_mm  # the live tray's: the palm keeps off taller objects
    if t.config.system is System.PREVIOUS:
        if t.remembered_free is None:
            t.remembered_free = np.ones_like(free)
        free, heights = t.remembered_free, None
    ox, oy = obj.top_mask_origin_xy_m
    grasp_px = (
        float((g.position_m[0] - ox) * 1000 / mm),
        float((oy - g.position_m[1]) * 1000 / mm),
    )
    m = t.robot.model.gripper
    # The palm's lower face above the tray floor when the object touches down (place()).
    palm_floor_mm = 1000 * (g.tcp_height_m + t.config.place_drop_m + m.palm_offset_m)
    reply = t.pack(
        PackRequest(
            free_mask=NDArray.of(free),
            object_mask=obj.top_mask,
            mm_per_px=mm,
            grasp_px=grasp_px,
            grasp_axis_rad=float(-g.yaw_rad),
            gripper_opening_mm=float(_release_opening(t, g) * 1000),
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
    item.outcome.planned_xy_yaw = (reply.world_x_m, reply.world_y_m, reply.world_yaw_rad)
    t.event(
        item.index,
        Step.PACK,
        "info",
        f"tray x {reply.x_mm:.0f} mm, y {reply.y_mm:.0f} mm, yaw "
        f"{math.degrees(reply.yaw_rad):.0f} deg ({reply.plan_ms:.0f} ms)",
    )
    item.planned_footprint = stamp_footprint(
        free.shape,
        obj.top_mask.numpy(),
        grasp_px,
        reply.x_mm / mm - 0.5,
        reply.y_mm / mm - 0.5,
        reply.yaw_rad,
    )
    if t.config.system is System.PREVIOUS:
        t.remembered_free = free & ~item.planned_footprint
    return reply.world_x_m, reply.world_y_m, floor_z, tcp_yaw


def _release_opening(t: Tidy, g: TopGrasp) -> float:
    """How wide the fingers open to let go on the tray (the packer keeps this clear):
    1 cm more each side than when grasping, so no finger drags the object up."""
    return min(t.config.grasp.max_opening_m, g.opening_m + 0.02)


def place(t: Tidy, g: TopGrasp, pose, tray: TrayReply) -> None:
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
    _base_forward(t, _closer_for(t, np.array([x, y])))
    try:
        _place_here(t, g, pose)
    finally:
        _base_forward(t, 0.0)


def _closer_for(t: Tidy, xy: np.ndarray) -> float:
    """How much closer to the table the base stands to place at ``xy``: the spot's
    distance beyond ``far_spot_m`` past the tray's centre, at most ``base_forward_max_m``."""
    _, _, yaw = t.site.storage_pose
    ahead = float(np.dot(xy - np.array(t.site.tray_center_xy_m), [math.cos(yaw), math.sin(yaw)]))
    return float(np.clip(ahead - t.config.far_spot_m, 0.0, t.config.base_forward_max_m))


def _base_forward(t: Tidy, forward_m: float) -> None:
    """The base to the storage pose moved ``forward_m`` ahead (0: the storage pose)."""
    sx, sy, yaw = t.site.storage_pose
    bx, by, _ = t.robot.base_pose()
    target = (sx + forward_m * math.cos(yaw), sy + forward_m * math.sin(yaw))
    if math.hypot(bx - target[0], by - target[1]) > 0.005:
        t.robot.drive(target[0], target[1], yaw, speed_m_s=0.2)


def _place_here(t: Tidy, g: TopGrasp, pose) -> None:
    cfg = t.config
    x, y, floor_z, tcp_yaw = pose
    z = floor_z + g.tcp_height_m + cfg.place_drop_m
    high = t.carry_z(g)
    torso = cfg.carry_torso_m
    r = t.motion.straight(
        [x, y, high], tcp_yaw, duration_s=3.0, torso_m=torso, from_free_space=True
    )
    if not r.ok and not (0 < r.position_error_m < 0.03):  # no straight line, or blocked
        above = top_down_pose([x, y, high], tcp_yaw)
        r = t.robot.move_tcp(above, duration_s=3.0, torso_m=torso)
    if not r.ok and not (0 < r.position_error_m < 0.03):
        raise StepFailed(f"above the placement: {r.reason}")
    down = max(1.0, (high - z) / cfg.place_speed_m_s)
    r = t.motion.straight([x, y, z], tcp_yaw, duration_s=down, torso_m=torso, from_free_space=True)
    if not r.ok and not r.reason.startswith("stopped"):  # no IK, or no path without a jump
        raise StepFailed(f"the way down: {r.reason}")
    if not r.ok:
        left = t.motion.hand()[0][2, 3] - z
        if left > cfg.touch_down_tolerance_m:  # (up before the base moves, as below)
            t.motion.straight(
                [x, y, high], tcp_yaw, duration_s=down, torso_m=torso, fallback_moves=3
            )
            raise Blocked(
                f"blocked {left * 100:.0f} cm above the placement (the hand met "
                f"something: {r.reason}); not let go"
            )
    t.robot.gripper(_release_opening(t, g), duration_s=0.8)
    # Up off the object before the base moves: where the straight line has no path
    # without a joint jump near its top, joint-space moves through points along it (the
    # base backed away from a far spot with the fingers still around a standing cracker
    # box, and pulled it over).
    t.motion.straight([x, y, high], tcp_yaw, duration_s=down, torso_m=torso, fallback_moves=3)


def check(t: Tidy, item: Item) -> PlacementOffset | None:
    """Close the loop: look at the tray again and measure where the object went against
    the plan (:func:`placement_offset`: newly taken cells near the planned footprint)."""
    before, planned = item.before_free, item.planned_footprint
    assert item.grasp is not None
    carry.carry_pose(t, item.grasp)
    after = tray_state(t, item, tag="after")
    if before is None or planned is None:
        return None
    seen = placement_offset(before, after.free_mask.numpy(), planned, t.config.mm_per_px)
    if seen is None:
        t.event(item.index, Step.CHECK, "info", "no new occupied cells seen")
        return None
    err = seen.error_mm
    item.outcome.observed_error_mm = err
    verdict = "within" if err <= t.config.check_tolerance_mm else "beyond"
    t.event(
        item.index,
        Step.CHECK,
        "info",
        f"seen {err:.0f} mm from the plan ({verdict} {t.config.check_tolerance_mm:g} mm;"
        f" {seen.coverage:.0%} of the planned footprint seen taken,"
        f" {seen.moved_coverage:.0%} of it moved by the offset)",
    )
    return seen


def replace(t: Tidy, item: Item, placed: TopGrasp, seen: PlacementOffset) -> None:
    """Pick the object up where the check saw it and put it down moved by the error.

    The object is found again in the last tray view (its points more than 2 cm above the
    tray floor, so the rim stays out), grasped from above like any upright object, lifted
    straight up and placed with the same straight-down path. It is not done when the
    object no longer stands as it was placed (its top is not where the grasp expects)."""
    cfg = t.config
    tray = item.last_tray
    assert tray is not None
    corners = tray.corners_world_m.numpy()
    floor_z = float(corners[:, 2].mean())
    h, w = tray.free_mask.shape
    transform = fit_tray_transform(corners, width_mm=w * cfg.mm_per_px, depth_mm=h * cfg.mm_per_px)
    at = tray_to_world(transform, seen.seen_x_mm, seen.seen_y_mm, 0.0)
    back = transform.matrix @ np.array([-seen.dx_mm, -seen.dy_mm])  # world m, seen -> plan
    floor = Plane(normal=np.array([0.0, 0.0, 1.0]), offset_m=-floor_z)
    t.event(
        item.index,
        Step.REPLACE,
        "info",
        f"moving it {np.hypot(*back) * 1000:.0f} mm back to the plan",
    )
    near = (at.x_m, at.y_m)
    item.regrasped = False
    # The base drives closer for a far spot before the grasp: the object is near its plan.
    _base_forward(t, _closer_for(t, np.array(near) + back))
    try:
        _replace_grasp_and_place(t, item, near, back, floor, placed)
    finally:
        _base_forward(t, 0.0)
    item.outcome.replaced = True


def _replace_grasp_and_place(
    t: Tidy,
    item: Item,
    near: tuple[float, float],
    back: np.ndarray,
    floor: Plane,
    placed: TopGrasp,
) -> None:
    """Grasp the object seen near ``near`` (tried again, after a fresh look, when the
    fingers close empty), lift it straight up and put it down moved by ``back`` (m)."""
    cfg, torso = t.config, t.config.carry_torso_m
    last = ""
    for attempt in range(cfg.grasp_attempts):
        g = _replace_grasp(t, item, near, floor, placed)
        high = t.carry_z(g)
        down = max(1.0, (high - g.position_m[2]) / cfg.place_speed_m_s)
        above = [g.position_m[0], g.position_m[1], high]
        t.robot.gripper(g.opening_m)
        r = t.motion.straight(above, g.yaw_rad, duration_s=2.5, torso_m=torso, from_free_space=True)
        if r.ok:
            r = t.motion.straight(g.position_m, g.yaw_rad, duration_s=down, torso_m=torso)
        if not r.ok:  # (back up as it is, the fingers open, the object where it stands)
            t.motion.straight(above, g.yaw_rad, duration_s=down, torso_m=torso)
            raise StepFailed(f"down to the object: {r.reason}")
        closed = t.robot.gripper(0.0)
        if closed.effector.holding:
            item.regrasped = True
            break
        # Open, up, and look again: a finger may have pushed it on the way down.
        last = f"the fingers closed empty ({closed.effector.opening_m * 1000:.0f} mm)"
        t.event(item.index, Step.REPLACE, "info", f"attempt {attempt + 1}: {last}")
        t.robot.gripper(g.opening_m)
        t.motion.straight(above, g.yaw_rad, duration_s=down, torso_m=torso)
        carry.carry_pose(t, g)  # out of the head camera's view of the tray
        near = (g.position_m[0], g.position_m[1])
    else:
        raise StepFailed(f"grasp failed {cfg.grasp_attempts} times: {last}")
    item.held_tcp_height, item.grasp = g.tcp_height_m, g
    t.motion.straight(above, g.yaw_rad, duration_s=down, torso_m=torso)
    x, y = g.position_m[:2] + back
    target = (x, y, -floor.offset_m, g.yaw_rad)
    _place_here(t, g, target)


def _replace_grasp(t: Tidy, item: Item, near_xy, floor: Plane, placed: TopGrasp) -> TopGrasp:
    """A top grasp of the object on the tray nearest ``near_xy`` in a fresh view: its
    points more than 2 cm above the tray floor (the rim stays out); refused when its top
    is not where the placed object's was (it no longer stands as it was placed)."""
    reply = t.objects(item, t.config.mm_per_px, roi=(near_xy[0], near_xy[1], 0.08))
    if not reply.objects:
        raise StepFailed("the placed object is not seen again")
    pts = nearest(reply.objects, near_xy).points_world.numpy().astype(float)
    try:
        g = plan_top_grasp(pts[pts[:, 2] > -floor.offset_m + 0.02], floor, t.config.grasp)
    except GraspError as exc:
        raise StepFailed(f"no grasp: {exc}") from None
    if abs(g.tcp_height_m - placed.tcp_height_m) > 0.03:
        raise StepFailed("the object no longer stands as it was placed")
    return g
