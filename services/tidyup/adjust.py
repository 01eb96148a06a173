"""ADJUST (the tidy-up paper's Fig. 6): base-face estimation, a grasp across the lying object,
the turn that points its base face down, set down on the storage table, look, verify; or, too
wide to grasp where it lies, a push over its base face's edge."""

from __future__ import annotations

import math

import numpy as np

from services.arm.messages import ArmReply
from services.perception.messages import PerceivedObject
from services.perception.pointcloud import Plane
from services.posture.messages import BaseFaceRequest
from services.skills.motions import top_down_pose, yaw_of
from services.task.errors import StepFailed
from services.tidyup import carry, perceive, pick
from services.tidyup.context import (
    CARRY_OFFSET_M,
    LOOK_ASIDE_M,
    SET_DOWN_TORSO_M,
    Item,
    Step,
    Tidy,
)
from services.tidyup.grasp import GraspError, Tip, plan_adjustment, plan_tip


def adjust(
    t: Tidy, item: Item, obj: PerceivedObject, support: Plane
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
    cfg = t.config
    points = obj.points_world.numpy().astype(float)
    n = _base_normal(t, item, obj)
    # Too wide to grasp across where it lies (a box on its wide face): pushed over its
    # base face's edge instead; when it does not end standing, on as below.
    if (tip := plan_tip(points, support, n, cfg.grasp)) is not None:
        obj, support, standing = _tip_over(t, item, tip)
        if standing:
            return obj, support
        points = obj.points_world.numpy().astype(float)
        n = _base_normal(t, item, obj)
    try:
        plan = plan_adjustment(points, support, n, cfg.grasp)
    except GraspError as exc:
        raise StepFailed(f"cannot adjust: {exc}") from None
    # The grasp may lie off the lying object's centre (a bottle's cap is skipped): the base
    # drives so the grasp point is reach_m ahead, as for a pick.
    gx, gy = plan.grasp.position_m[:2]
    t.robot.drive(gx - cfg.reach_m, gy, 0.0)
    ok, why = pick.pick(t, plan.grasp)
    if not ok:
        t.robot.gripper(cfg.grasp.max_opening_m)
        raise StepFailed(f"adjustment grasp: {why}")
    # The turn in the hand while the base turns and drives to the storage table (3.7 s
    # less).
    turned = carry.transport(t, plan.grasp, while_driving=lambda: _turn(t, plan))
    centre, reach = _set_down_turned(t, item, plan, points, turned)
    again, support = perceive.look_again(
        t,
        item,
        [centre[0], centre[1], t.site.tray_top_z_m],
        reach,
        within_m=0.08,
        missing="the object is not where it was set down",
    )
    table_h = float(support.height_m(np.array([centre[0], centre[1], 0.0])))
    if abs(table_h + t.site.tray_top_z_m) > 0.03:  # the plane passes ~table_z above 0
        raise StepFailed(f"the table was not found as the support (plane {table_h:.2f} m)")
    if not perceive.verify(t, item, again, support):
        raise StepFailed("still not in its default posture after the adjustment")
    return again, support


def _base_normal(t: Tidy, item: Item, obj: PerceivedObject) -> np.ndarray:
    face = t.base_face(
        BaseFaceRequest(points=obj.points_world, object_type=item.outcome.object_type)
    )
    n = np.array(face.normal, float)
    t.event(
        item.index,
        Step.ADJUST,
        "info",
        f"base face normal ({n[0]:.2f}, {n[1]:.2f}, {n[2]:.2f})",
    )
    return n


def _tip_over(t: Tidy, item: Item, tip: Tip) -> tuple[PerceivedObject, Plane, bool]:
    """Push the object over its base face's edge (:class:`Tip`) with the closed fingers,
    from behind the far face, facing the push; look at where it should stand and verify.
    Returns the object as seen then, its support and whether it is in its default posture
    (a push that fails, or leaves nothing seen there, gives the object up)."""
    cfg = t.config
    g = cfg.grasp
    px, py = tip.push_xy
    t.event(
        item.index,
        Step.ADJUST,
        "info",
        f"{tip.length_m * 1000:.0f} x {tip.height_m * 1000:.0f} mm lying, too wide to grasp "
        f"across: pushing it over its base edge",
    )
    # The base behind the object, facing the push, the arc's middle reach_m ahead; it
    # drives there around the object.
    mid = tip.tcp_m(tip.contact_m(math.radians(0.5 * tip.end_deg)), g)
    centre = tip.pivot_m[:2] - 0.5 * tip.length_m * tip.push_xy
    carry.stow_for_driving(t)
    t.motion.drive_around(
        centre, mid[0] - cfg.reach_m * px, mid[1] - cfg.reach_m * py, math.atan2(py, px)
    )
    torso = cfg.approach_torso_m
    t.robot.gripper(0.0)
    # Over a spot 4 cm behind the face, then one motion: down there, to the face, the
    # arc; solved from the arc's end back (one arm configuration all along; as three
    # motions, the 4 cm to the face once had no IK solution without a 2.4 rad jump). The
    # fingers are alike turned half a turn: that is the other configuration to try.
    start = tip.tcp_m(tip.contact_m(0.0, inset_m=-0.04), g)
    touch = tip.tcp_m(tip.contact_m(0.0, inset_m=0.0), g)
    last = ""
    for yaw in (tip.yaw_rad, tip.yaw_rad + math.pi):
        hover = start + [0, 0, 0.12]
        r = t.robot.move_tcp(top_down_pose(hover, yaw), duration_s=3.0, torso_m=torso)
        if not r.ok and not (0 < r.position_error_m < 0.03):
            last = f"over the object: {r.reason}"
            continue
        down = [hover + f * (start - hover) for f in (0.25, 0.5, 0.75, 1.0)]
        poses = [top_down_pose(p, yaw) for p in (*down, 0.5 * (start + touch), touch)]
        r = t.robot.move_path(
            [*poses, *tip.arc(g, yaw)], duration_s=6.0, torso_m=torso, branch_from_end=True
        )
        if r.ok or r.reason.startswith("stopped"):
            break
        last = r.reason
    else:
        raise StepFailed(f"push: {last}")
    # Away from the face the push ended on (on top of the object, standing), then up;
    # stopped on the way (against the object), straight up from there.
    pose, _ = t.motion.hand()
    away = tip.tcp_m(tip.away_xyz(0.04), g) if r.ok else pose[:3, 3]
    t.motion.translate(pose, [away, away + [0, 0, 0.12]], 2.0, torso)
    # Back where a pick is made from (reach_m behind it, facing +x), looking at it.
    carry.stow_for_driving(t)
    cx, cy = tip.standing_xy
    t.motion.drive_around(tip.standing_xy, cx - cfg.reach_m, cy, 0.0)
    again, support = perceive.look_again(
        t,
        item,
        [cx, cy, 0.05],
        0.2,
        within_m=0.12,
        missing="pushed over: the object is not where it should stand",
    )
    standing = perceive.verify(t, item, again, support)
    return again, support, standing


def _stood(t: Tidy, plan, points: np.ndarray, spot: np.ndarray) -> tuple[np.ndarray, float]:
    """Where the object set down turned on ``spot`` should stand: its ``points`` seen
    lying, moved as the hand moved them; their centre (x, y) and how far out they reach
    from it (plus 5 cm)."""
    turned = plan.turned_pose(t.robot.base_pose()[2], at_xy=spot, support_z_m=0.0)
    stood = plan.turned_points(points, turned)[:, :2]
    centre = 0.5 * (stood.min(axis=0) + stood.max(axis=0))
    return centre, float(np.linalg.norm(stood - centre, axis=1).max()) + 0.05


def _turn(t: Tidy, plan) -> ArmReply:
    """The turn of the held object base face down, in place: the TCP stays put (beside the
    base, clear of the table), the object swings down below it. (As one joint-space move
    with the way over the spot, 3 s less, seeds 3 and 4 lost the object at the set-down in
    two runs: the hand stopped 21-23 mm above the table, or the object ended on the
    floor.)"""
    q = t.robot.joints()  # (one reading: the base may be driving)
    yaw = q[t.robot.model.base_joints[2]]
    here = t.motion.tcp(q)[0][:3, 3]
    turned = plan.turned_pose(
        yaw, at_xy=here[:2], support_z_m=here[2] - plan.drop_m - plan.set_down_clearance_m
    )
    # In the base's frame: the base may be driving (:meth:`transport`).
    to_base = np.linalg.inv(t.robot.model.base_to_world(q))
    return t.robot.move_tcp(
        to_base @ turned,
        duration_s=3.0,
        torso_m=t.config.carry_torso_m,
        relative_to_base=True,
    )


def _set_down_turned(
    t: Tidy, item: Item, plan, points: np.ndarray, turned: ArmReply
) -> tuple[np.ndarray, float]:
    """After the turn (:meth:`_turn`, its reply ``turned``), carry the held object over a
    spot on the table beside the tray, lower it, let go; the hand ends high beside the
    shoulder (``LOOK_ASIDE_M``), out of the head camera's view of it, the head turning on
    the way to where the object should stand (:meth:`_stood`, returned)."""
    cfg = t.config
    _, _, yaw = t.robot.base_pose()
    table = t.site.tray_top_z_m
    r = turned
    if not r.ok and not (0 < r.position_error_m < 0.03):
        # Stopped short in free space (35 mm, touching nothing: seen once) with the object
        # still held: the next move starts from where the hand is.
        held = r.reason.startswith("stopped") and t.robot.holding()
        if not held:
            raise StepFailed(f"turning the object: {r.reason}")
    last = ""
    # The left of the tray first: the carry pose is on the left, and a joint-space move
    # from a spot on the right to it swept the object picked there through the robot
    # (trials where it was chosen by the tray's tall objects ended with objects thrown).
    for side in (1.0, -1.0):
        spot = t.table_spot(side)
        below = -(plan.set_down_clearance_m + 0.012)
        down = plan.turned_pose(yaw, at_xy=spot, support_z_m=table + below)
        # The carry torso where the arm reaches the table with it (no torso move there and
        # back: 4.5 s), else the lower one (a short object held level at the table).
        torso = next(
            (z for z in (cfg.carry_torso_m, SET_DOWN_TORSO_M) if t.motion.reachable(down, z)),
            SET_DOWN_TORSO_M,
        )
        # 2. Over the spot with the object's base as high above the table as when carried
        # over the tray (a lower sweep there knocked a tall object off it), else 8 cm.
        for lift in (cfg.carry_clearance_m, 0.08):
            above = plan.turned_pose(yaw, at_xy=spot, support_z_m=table + lift)
            high_torso = cfg.carry_torso_m if lift > 0.08 else torso
            r = t.robot.move_tcp(above, duration_s=3.0, torso_m=high_torso)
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
        t.motion.path(
            [plan.turned_pose(yaw, at_xy=spot, support_z_m=table + h) for h in heights],
            duration_s=max(1.5, lift / cfg.place_speed_m_s),
            torso_m=torso,
            fallback_s=1.5,
            branch_from_end=True,
        )
        down[:3, 3] = t.motion.hand()[0][:3, 3]  # where it stopped
        contact_z = plan.turned_pose(yaw, at_xy=spot, support_z_m=table)[2, 3]
        if down[2, 3] - contact_z > cfg.touch_down_tolerance_m:  # (no IK lower, say)
            raise StepFailed(
                "setting the turned object down: the hand stopped "
                f"{(down[2, 3] - contact_z) * 1000:.0f} mm above the table; not let go"
            )
        t.robot.gripper(cfg.grasp.max_opening_m, duration_s=0.6)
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
        t.motion.translate(down, [back, [back[0], back[1], high]], 3.0, torso)
        centre, reach = _stood(t, plan, points, spot)
        t.robot.look_at([*centre, table], wait=False)
        forward, left = CARRY_OFFSET_M
        for fwd_m, left_m in (LOOK_ASIDE_M, (forward, -left)):
            aside = [*t.motion.beside_base(fwd_m, side * left_m), max(high, t.above_tray_z())]
            r = t.robot.move_tcp(
                top_down_pose(aside, yaw_of(down)), duration_s=2.0, torso_m=cfg.carry_torso_m
            )
            if r.ok or 0 < r.position_error_m < 0.03 or r.reason.startswith("stopped"):
                break
        t.left_at.append(spot)
        t.event(item.index, Step.ADJUST, "info", f"set down turned, side {side:+.0f}")
        return centre, reach
    raise StepFailed(f"setting the turned object down: {last}")
