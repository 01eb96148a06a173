"""GRASP: a top grasp planned from the object's points, the pick (pre-grasp, down, close,
lift), retries after a fresh look; the pick from the storage table after an adjustment."""

from __future__ import annotations

import math

import numpy as np

from services.arm.messages import ArmReply
from services.perception.messages import PerceivedObject
from services.perception.pointcloud import Plane
from services.skills.motions import line, top_down_pose
from services.task.errors import StepFailed
from services.tidyup import carry, perceive
from services.tidyup.context import CARRY_OFFSET_M, Item, Step, System, Tidy, Toppled, nearest
from services.tidyup.grasp import GraspError, TopGrasp, plan_top_grasp


def grasp(
    t: Tidy, item: Item, obj: PerceivedObject, support: Plane
) -> tuple[TopGrasp, PerceivedObject]:
    """Plan a grasp from the object's points, pick, retry from a fresh look; returns the
    grasp and the object as last seen (its mask is the one to pack). In the proposed
    system a fresh look verifies the posture again: out of its default posture, the
    object is given to ADJUST (:class:`Toppled`), or given up when it was adjusted."""
    cfg = t.config
    last = ""
    for attempt in range(cfg.grasp_attempts):
        if attempt:  # look again: the object may have moved under the failed grasp
            cx, cy, cz = obj.centroid_m
            carry.stow_for_driving(t)  # the lifted hand hung between the camera and it
            t.robot.look_at([cx, cy, cz])
            reply = t.objects(item, cfg.mm_per_px, roi=(cx, cy, 0.15))
            if not reply.objects:
                raise StepFailed(f"object lost after a failed grasp ({last})")
            obj = nearest(reply.objects, (cx, cy))
            if cfg.system is System.PROPOSED and not perceive.verify(t, item, obj, support):
                if item.outcome.adjusted:  # (once is what the flow allows)
                    raise StepFailed("knocked over by a failed grasp after its adjustment")
                raise Toppled(obj)
        try:
            g = plan_top_grasp(obj.points_world.numpy(), support, cfg.grasp)
        except GraspError as exc:
            raise StepFailed(f"no grasp: {exc}") from None
        ok, last = pick(t, g, in_turn=attempt > 0)
        t.event(
            item.index,
            Step.GRASP,
            "info",
            f"attempt {attempt + 1}: {'holding' if ok else last}",
            width_mm=round(g.width_m * 1000, 1),
            yaw_deg=round(math.degrees(g.yaw_rad), 1),
        )
        if ok:
            item.held_tcp_height = g.tcp_height_m
            return g, obj
        t.robot.gripper(cfg.grasp.max_opening_m)
        t.motion.lift_to(g.position_m, 0.15, None)
    raise StepFailed(f"grasp failed {cfg.grasp_attempts} times: {last}")


def pick(t: Tidy, g: TopGrasp, lift_m: float = 0.12, in_turn: bool = False) -> tuple[bool, str]:
    """Pre-grasp, down, close, lift; whether it holds the object, else why not.
    ``in_turn``: on the storage table, the moves there one by one, from the torso used
    off it (as one motion, the way over and down met the top of a soup can 53 mm above
    the grasp in one trial of a 20-seed run, and again on the retry)."""
    t.robot.gripper(g.opening_m)
    above = g.position_m + [0, 0, 0.12]
    at_storage = t.at_storage()
    # (From the carry pose on the storage table: at the carry torso, no torso move down
    # and back up, 1.5 s each.)
    torso = _pick_torso(t, g, above, carry_first=at_storage and not in_turn)
    # Over the object high enough that the joint-space move there cannot dip into it (a
    # 25 cm can is in the way of a sweep from the stowed hand), then straight down.
    hover = g.position_m + [0, 0, t.config.pick_hover_m]
    r, down = None, False  # (down: the motion went on down to the grasp)
    if at_storage:
        hover = _table_hover(t, g, hover, above, torso)
        r, down = _over_table_object(t, g, hover, torso, one_motion=not in_turn)
        if down and not r.ok:
            return False, f"descend: {r.reason}"
    if r is None or not r.ok:  # (the search area: one joint-space move from the stow)
        r = t.robot.move_tcp(g.tcp_to_world(hover), duration_s=3.0, torso_m=torso)
    if not r.ok and "no IK" in r.reason:
        r = t.robot.move_tcp(g.tcp_to_world(above), duration_s=3.0, torso_m=torso)
    # Stopped a little short in free space is fine: the way down starts where the hand is.
    if not r.ok and not (0 < r.position_error_m < 0.03):
        return False, f"pre-grasp: {r.reason}"
    if not down:
        r = t.motion.straight(
            g.position_m, g.yaw_rad, duration_s=2.0, torso_m=torso, fallback_moves=1
        )
        if not r.ok:
            return False, f"descend: {r.reason}"
    closed = t.robot.gripper(0.0)
    if not closed.effector.holding:
        return False, f"fingers closed empty ({closed.effector.opening_m * 1000:.0f} mm)"
    t.motion.lift_to(g.position_m, lift_m, torso)
    if not t.robot.holding():
        return False, "the object slipped out while lifting"
    return True, ""


def _pick_torso(t: Tidy, g: TopGrasp, above: np.ndarray, carry_first: bool) -> float:
    """The floor needs the torso down; a table top may need it up: the first torso from
    which both ``above`` the grasp and the grasp pose have an IK solution (checked here
    with the same kinematics, before the arm moves); ``carry_first``: the carry torso
    first."""
    torsos = (t.config.approach_torso_m, 0.2, 0.38)
    if carry_first:
        torsos = (t.config.carry_torso_m, *torsos)
    return next(
        (
            z
            for z in torsos
            if t.motion.reachable(g.tcp_to_world(above), z)
            and t.motion.reachable(g.tcp_to_world(), z)
        ),
        torsos[0],
    )


def _table_hover(
    t: Tidy, g: TopGrasp, hover: np.ndarray, above: np.ndarray, torso: float
) -> np.ndarray:
    """``hover`` as the pre-grasp over an object on the storage table (beside the tray,
    after an adjustment): raised above everything on the tray (the way there and over is
    in straight lines at that height: a joint-space move knocked a standing chips can off
    it), but no higher than the arm reaches over the spot, down to ``above`` (the far spot
    is out of reach that high: the straight line failed there, and the joint-space move
    made instead swept the fingers through the tray and threw a cracker box off it)."""
    hover = hover.copy()
    hover[2] = max(hover[2], t.above_tray_z())
    while hover[2] > above[2] and not t.motion.reachable(g.tcp_to_world(hover), torso):
        hover[2] -= 0.02
    return hover


def _over_table_object(
    t: Tidy, g: TopGrasp, hover: np.ndarray, torso: float, one_motion: bool
) -> tuple[ArmReply, bool]:
    """From the hand's pose (high beside the base) over an object on the storage table to
    ``hover``, by the carry point on the object's side, the hand turned to the grasp's
    yaw: the way over and down is then the way back to the carry pose reversed, on one arm
    configuration (from the other side of the base the way over began with a change of
    configuration, the one at the grasp had no straight way to the carry pose, and the
    joint-space move made instead threw 5 of 100 objects). ``one_motion``: on down to the
    grasp in the same motion. The last reply, and whether the motion went on down (its
    reply says whether it got there)."""
    q = t.robot.joints()
    tcp, hand_yaw = t.motion.hand()
    z = tcp[2, 3] + torso - q[t.robot.model.torso_joint]  # (after the torso move)
    forward, left = CARRY_OFFSET_M
    via = np.array(
        [*t.motion.beside_base(forward, t.motion.side_of(g.position_m) * left), hover[2]]
    )
    # Up (or down) first where the hand or the hover is lower than above the tray: the way
    # over (the hand's height changing evenly) could pass through what stands there below
    # that height.
    clear = t.above_tray_z() - 0.01
    if abs(z - hover[2]) > 0.01 and min(z, hover[2]) < clear:
        r = t.motion.straight(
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
    poses += line(via, hover, g.yaw_rad) + line(hover, g.position_m, g.yaw_rad)
    if one_motion:
        r = t.robot.move_path(poses, duration_s=5.0, torso_m=torso, branch_from_end=True)
        if r.ok or r.reason.startswith("stopped"):
            return r, True
    # (No path as one motion, or in turn:) the carry point, then over, stopping at each.
    r = t.robot.move_tcp(poses[0], duration_s=2.0, torso_m=torso)
    if r.ok:
        r = t.motion.straight(hover, g.yaw_rad, duration_s=3.0, torso_m=torso, from_free_space=True)
    return r, False
