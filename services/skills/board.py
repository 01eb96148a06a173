"""Pull a sliding shelf board out by its handle, or push it back, with the parallel gripper.

The hand comes down in front of the handle's bar, then straight in at its level, pointing
into the shelf along the slide with its closing axis vertical, so the fingers close on the
bar's top and bottom faces (its 12 mm section between them) with the fingertips short of the
board's edge; it then moves in a straight line along the slide (one path of short steps, the
bar in the fingers, held by their friction: the UR5e's 2 x 100 N on pads of friction 1.0
against a board that takes about 10 N to slide), opens and backs off along the slide.

A hand pointing down with the fingers either side of the bar along the slide would hook it
both ways, but the UR5e's wrist stands 0.29 m above its TCP, so over a lower tier's handle
(the next board 0.35 m above) it struck that board before its fingertips cleared the bar;
from in front the wrist stays behind the hand at the bar's height, on every tier.

Bus only: where the handle is comes from the shelf's map
(``services.world.shelf.handle_in_world``) and how far the board was moved, never from the
simulator; what the board does is physics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.skills.client import RobotClient
from services.skills.motions import Motions


@dataclass(kw_only=True, frozen=True)
class BoardGrip:
    """How the gripper takes a handle's bar. The defaults fit the store's handle (a 12 mm
    bar whose board side is 23 mm before the board's edge, services/world/spec.py
    HandleSpec) and the UR5e's gripper (fingers 65 mm long, the TCP at their middle)."""

    opening_m: float = 0.040  # the finger gap around the bar before closing and after
    # The TCP this far before the bar's middle (toward the robot): the fingertips 20.5 mm
    # past it, 8.5 mm short of the board's edge, the bar's whole depth between the fingers.
    short_m: float = 0.012
    # Straight in onto the bar from this far before it (the fingertips 13.5 mm before the
    # bar), and back as far after letting go. No farther: on the lowest tier, a board pulled
    # 0.2 m and the hand 0.05 m beyond it put the UR5e's forearm on its own body (measured).
    approach_m: float = 0.04
    # The one joint-space move ends this much above the approach's start (straight down to
    # it after): a joint move straight there from the folded arm overshot and put the lower
    # finger on the lowest tier's bar from above (measured).
    above_m: float = 0.06
    speed_m_s: float = 0.05  # along the slide
    step_m: float = 0.01  # between a path's poses
    finish_tol_m: float = 0.003  # a pull or push short of its distance by more: finish it

    def __post_init__(self) -> None:
        for name in ("opening_m", "short_m", "approach_m", "above_m", "speed_m_s", "step_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")
        if self.speed_m_s <= 0 or self.step_m <= 0:
            raise ValueError("speed_m_s and step_m must be > 0")


@dataclass(kw_only=True)
class SlideResult:
    """What a pull or push did, from the robot's own joint states: whether the hand went the
    whole way holding the bar, why not, how far it moved along the slide with the bar in
    its fingers, and the finger gap it closed to on the bar."""

    ok: bool
    reason: str = ""
    moved_m: float = 0.0
    grip_m: float | None = None


def handle_grasp_pose(handle_m, out_dir, short_m: float) -> np.ndarray:
    """The TCP pose (4x4) that takes a handle's bar whose middle is at ``handle_m``: its x
    (the approach) into the shelf against ``out_dir``, its y (the closing axis) up, ``short_m``
    before the bar's middle."""
    out = np.asarray(out_dir, float)
    out = out / np.linalg.norm(out)
    x, y = -out, np.array([0.0, 0.0, 1.0])
    if abs(x @ y) > 1e-6:
        raise ValueError(f"a board slides horizontally, got out_dir {out.tolist()}")
    t = np.eye(4)
    t[:3, :3] = np.stack([x, y, np.cross(x, y)], axis=1)
    t[:3, 3] = np.asarray(handle_m, float) + short_m * out
    return t


def line_poses(pose: np.ndarray, along_m, step_m: float) -> list[np.ndarray]:
    """``pose`` moved by ``along_m`` (a 3-vector) in steps of at most ``step_m``, the start
    left out, its rotation kept."""
    along = np.asarray(along_m, float)
    n = max(1, math.ceil(np.linalg.norm(along) / step_m))
    out = []
    for f in np.linspace(0.0, 1.0, n + 1)[1:]:
        p = pose.copy()
        p[:3, 3] += f * along
        out.append(p)
    return out


def slide_board(
    robot: RobotClient,
    handle_m,
    out_dir,
    distance_m: float,
    grip: BoardGrip = BoardGrip(),
) -> SlideResult:
    """Take the handle whose bar's middle is at ``handle_m`` (world) and move it
    ``distance_m`` along ``out_dir`` (the direction the board slides out; a negative distance
    pushes it in); let go and back off ``grip.approach_m`` along the slide."""
    motion = Motions(robot)
    out = np.asarray(out_dir, float)
    out = out / np.linalg.norm(out)
    at = handle_grasp_pose(handle_m, out, grip.short_m)
    before = at.copy()
    before[:3, 3] += grip.approach_m * out
    if not (r := robot.gripper(grip.opening_m)).ok:
        return SlideResult(ok=False, reason=f"opening the gripper: {r.reason}")
    over = before.copy()
    over[2, 3] += grip.above_m
    if not (r := robot.move_tcp(over, duration_s=3.0)).ok:
        return SlideResult(ok=False, reason=f"before the handle: {r.reason}")
    down_s = grip.above_m / grip.speed_m_s
    r = robot.move_path(line_poses(over, [0.0, 0.0, -grip.above_m], grip.step_m), duration_s=down_s)
    if not r.ok:
        return SlideResult(ok=False, reason=f"down before the handle: {r.reason}")
    in_s = grip.approach_m / grip.speed_m_s
    r = robot.move_path(line_poses(before, -grip.approach_m * out, grip.step_m), duration_s=in_s)
    if not r.ok:
        _back_off(robot, at, out, grip)
        return SlideResult(ok=False, reason=f"onto the handle: {r.reason}")
    closed = robot.gripper(0.0).effector
    if closed is None or not closed.holding:
        gap = "?" if closed is None else f"{closed.opening_m * 1000:.0f} mm"
        _back_off(robot, at, out, grip)
        return SlideResult(ok=False, reason=f"the fingers closed on nothing (at {gap})")
    robot.fresh_state()  # the hand from a joint state published after this point, not one
    start = motion.hand()[0][:3, 3]  # seen before (a loaded machine delivers states late)
    along = distance_m * out
    r = robot.move_path(
        line_poses(at, along, grip.step_m),
        duration_s=max(abs(distance_m) / grip.speed_m_s, 0.5),
    )
    end = at.copy()
    end[:3, 3] += along
    robot.fresh_state()
    moved = float((motion.hand()[0][:3, 3] - start) @ out)
    if r.ok and abs(distance_m - moved) > grip.finish_tol_m:
        # The arm service reports a motion done once the hand stops; against the board's
        # friction the drive can still be closing the last centimetres then (measured: 0.143
        # and 0.183 of a 0.20 m pull in loaded runs). Command the rest and measure again.
        r = robot.move_path([end], duration_s=max(abs(distance_m - moved) / grip.speed_m_s, 0.5))
        robot.fresh_state()
        moved = float((motion.hand()[0][:3, 3] - start) @ out)
    holding = robot.holding()
    result = SlideResult(ok=r.ok and holding, moved_m=moved, grip_m=closed.opening_m)
    if not r.ok:
        result.reason = f"along the slide: {r.reason}"
    elif not holding:
        result.reason = "the bar slipped out of the fingers on the way"
    _back_off(robot, end, out, grip)
    return result


def _back_off(robot: RobotClient, at: np.ndarray, out: np.ndarray, grip: BoardGrip) -> None:
    """Open and move straight back out along the slide, off the bar."""
    robot.gripper(grip.opening_m)
    robot.move_path(
        line_poses(at, grip.approach_m * out, grip.step_m),
        duration_s=grip.approach_m / grip.speed_m_s,
    )


def pull_board(
    robot: RobotClient, handle_m, out_dir, distance_m: float, grip: BoardGrip = BoardGrip()
) -> SlideResult:
    """Pull a board ``distance_m`` out by its handle (see :func:`slide_board`)."""
    return slide_board(robot, handle_m, out_dir, abs(distance_m), grip)


def push_board(
    robot: RobotClient, handle_m, out_dir, distance_m: float, grip: BoardGrip = BoardGrip()
) -> SlideResult:
    """Push a board ``distance_m`` back in by its handle, now at ``handle_m``."""
    return slide_board(robot, handle_m, out_dir, -abs(distance_m), grip)
