"""The hand around the base: out of the camera's view for driving, the carry pose, TRANSPORT
(lift, drive to the storage table), setting a held object aside, retreating the arm."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from services.arm.messages import ArmReply
from services.skills.motions import line, top_down_pose
from services.task.errors import StepFailed
from services.tidyup.context import CARRY_OFFSET_M, Item, Tidy
from services.tidyup.grasp import TopGrasp


def set_aside(t: Tidy, item: Item) -> None:
    """A held object that cannot be placed goes down on the table beside the tray."""
    try:
        held = t.robot.gripper(0.0, duration_s=0.3)
        if not held.effector.holding or not t.at_storage():
            return
        tcp, hand_yaw = t.motion.hand()
        spot = t.table_spot(1.0)
        # The TCP sits as far above the object's bottom as when it was picked up.
        drop = item.held_tcp_height or 0.05
        z = t.site.tray_top_z_m + drop + 0.01
        # Up, over and down in straight lines: a joint-space move from above the tray
        # would sweep the held object through what is already on it.
        high = max(tcp[2, 3], z + 0.25)
        torso = t.config.carry_torso_m
        for target in ([tcp[0, 3], tcp[1, 3], high], [*spot, high], [*spot, z]):
            t.motion.straight(
                target,
                hand_yaw,
                duration_s=2.0,
                torso_m=torso,
                from_free_space=True,
                fallback_moves=1,
            )
        t.left_at.append(spot)
    except StepFailed:
        pass


def retreat_arm(t: Tidy) -> None:
    try:
        t.robot.gripper(t.config.grasp.max_opening_m)
        q = t.robot.joints()
        tcp, _ = t.motion.tcp(q)
        t.motion.lift_to(tcp[:3, 3], 0.15, None)
    except StepFailed:
        pass


def stow_for_driving(t: Tidy) -> None:
    """The empty hand up and beside the base (out of the head camera's view) before the
    base drives; the stowed arm stays as it is."""
    if t.robot.model.is_tucked(t.robot.joints()) or _hand_is_aside(t):
        return
    _hand_aside(t)


def _hand_is_aside(t: Tidy) -> bool:
    """The hand high beside the base where ``_hand_aside`` and the carry pose put it."""
    tcp, _ = t.motion.hand()
    forward, left = CARRY_OFFSET_M
    near = min(
        float(np.linalg.norm(tcp[:2, 3] - t.motion.beside_base(forward, side * left)))
        for side in (1.0, -1.0)
    )
    return near < 0.05 and tcp[2, 3] >= t.above_tray_z() - 0.02


def carry_pose(t: Tidy, g: TopGrasp, first_side: float = 1.0) -> None:
    """Hand high and to the left of the base (``first_side`` -1: the right first), where
    the head camera's view of the tray stays clear; it stays over that point of the base
    while the base drives and turns."""
    cfg = t.config
    carry_z = t.carry_z(g)
    forward, left = CARRY_OFFSET_M
    tcp, hand_yaw = t.motion.hand()
    above = tcp[:3, 3] + [0, 0, max(0.0, carry_z - tcp[2, 3])]

    def reached(target) -> tuple[bool, ArmReply]:
        # A straight line from the arm's configuration, the hand pointing down (a
        # joint-space move from a pick on the storage table swung the hand 70 cm round
        # behind the base and threw the mustard bottle it held); a joint-space move where
        # the line has no path. (Solved from its end, the line began with a 4 rad
        # change of configuration, which threw a mustard bottle too.)
        r = t.motion.straight(target, hand_yaw, duration_s=2.5, torso_m=cfg.carry_torso_m)
        if not r.ok and not r.reason.startswith("stopped"):
            r = t.robot.move_tcp(
                top_down_pose(target, hand_yaw), duration_s=2.5, torso_m=cfg.carry_torso_m
            )
        return r.ok or 0 < r.position_error_m < 0.03, r  # (a sag near full reach is fine)

    ok, r = reached(above)
    if not ok:
        raise StepFailed(f"carry pose: {r.reason}")
    for side in (first_side, -first_side):  # the other side if the arm meets something
        ok, r = reached([*t.motion.beside_base(forward, side * left), carry_z])
        if ok:
            return
        reached(above)
    raise StepFailed(f"carry pose: {r.reason}")


def _hand_aside(t: Tidy, side: float = 1.0) -> None:
    """The empty hand out of the head camera's view of the table: high, to the left
    (``side`` +1) or right (-1) of the base."""
    tcp, hand_yaw = t.motion.hand()
    forward, left = CARRY_OFFSET_M
    # Up off whatever the hand is near, to above everything on the tray; no higher when it
    # is there already (each call took it 10 cm higher, the arm into the camera's view).
    above = t.above_tray_z()
    z = tcp[2, 3] if tcp[2, 3] >= above else max(tcp[2, 3] + 0.1, above)
    # Up, then over in a straight line, above everything on the tray.
    for target in ([tcp[0, 3], tcp[1, 3], z], [*t.motion.beside_base(forward, side * left), z]):
        t.motion.straight(
            target,
            hand_yaw,
            duration_s=2.0,
            torso_m=t.config.carry_torso_m,
            from_free_space=True,
            fallback_moves=1,
        )


def transport(
    t: Tidy, g: TopGrasp, while_driving: Callable[[], ArmReply] | None = None
) -> ArmReply | None:
    """Lift straight up (small steps keep the arm's configuration: no sweep through the
    other objects), back the base out of the search area, bring the hand to the carry
    pose, then turn and drive to the storage pose, running ``while_driving`` (an arm move
    relative to the base) beside the turn and drive; its reply is returned. Picked from the
    storage table, the hand only goes to the carry pose."""
    result = None
    if t.at_storage():  # picked from the storage table (after adjusting)
        if t.left_at or not _table_to_carry(t, g):
            side = t.motion.side_of(t.motion.hand()[0][:3, 3])
            _lift_to_carry_z(t, g)
            carry_pose(t, g, first_side=side)  # back the way the hand came
        if while_driving is not None:
            result = while_driving()
    else:
        _lift_to_carry_z(t, g)
        x, y, yaw = t.robot.base_pose()
        sx, sy, syaw = t.site.storage_pose
        ox, _, _ = t.site.overview_pose
        t.robot.drive(ox, y, yaw, speed_m_s=0.3)
        carry_pose(t, g)
        # (The sim host runs an arm trajectory beside the base's; the arm service solves
        # it for the base pose at its start, relative to which the carry pose is held.)
        with ThreadPoolExecutor(max_workers=1) as pool:
            beside = pool.submit(while_driving) if while_driving is not None else None
            t.robot.drive(ox, y, syaw, speed_m_s=0.3)
            t.robot.drive(sx, sy, syaw, speed_m_s=0.3)
            result = beside.result() if beside is not None else None
    if not t.robot.holding():
        raise StepFailed("the object fell while carrying it")
    return result


def _table_to_carry(t: Tidy, g: TopGrasp) -> bool:
    """From over the spot on the storage table (nothing else standing there) level to
    the carry point on its side (outside the tray), then up there, as one motion; whether
    the hand got there. (Straight up first, the arm does not reach the carry height over
    the far spot, and the way round took 9 s.) Up to 6 cm lower where the arm has no path
    that high there (a tall object: the configuration held at the spot meets its
    limits)."""
    cfg = t.config
    tcp, hand_yaw = t.motion.hand()
    forward, left = CARRY_OFFSET_M
    q = t.robot.joints()
    start = tcp[:3, 3] + [0, 0, cfg.carry_torso_m - q[t.robot.model.torso_joint]]
    level = [*t.motion.beside_base(forward, t.motion.side_of(start) * left), start[2]]
    for dz in (0.0, 0.02, 0.04, 0.06):
        up = [*level[:2], max(start[2], t.carry_z(g) - dz)]
        poses = line(start, level, hand_yaw) + line(level, up, hand_yaw)
        r = t.motion.path(poses, duration_s=3.5, torso_m=cfg.carry_torso_m, fallback=[])
        if r.ok or r.reason.startswith("stopped"):
            break
    return r.ok or 0 < r.position_error_m < 0.03


def _lift_to_carry_z(t: Tidy, g: TopGrasp) -> None:
    """Straight up to the carry height (the torso to the carry torso first)."""
    cfg = t.config
    tcp, hand_yaw = t.motion.hand()
    top = [tcp[0, 3], tcp[1, 3], t.carry_z(g)]
    # When the straight line up has no path without a joint jump (the torso rises first
    # and the hand starts low), two joint-space moves up instead.
    r = t.motion.straight(
        top, hand_yaw, duration_s=2.5, torso_m=cfg.carry_torso_m, fallback_moves=2
    )
    if not r.ok and r.reason.startswith("no IK"):
        # Out of reach that high (a tall object picked far ahead, on the storage table):
        # as high as the arm reaches there, the carry pose is nearer.
        for z in np.arange(top[2] - 0.02, tcp[2, 3] + 0.1, -0.02):
            r = t.motion.straight(
                [*top[:2], z], hand_yaw, duration_s=2.5, torso_m=cfg.carry_torso_m
            )
            if r.ok or r.reason.startswith("stopped"):  # (else no motion was made)
                break
    if not r.ok:
        raise StepFailed(f"lifting: {r.reason}")
