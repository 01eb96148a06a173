"""Greedy multi-item grasp planning for the stock task (store paper II.B.1).

Up to three rice balls of one type are taken at once, from one end of their column (the
container detection's items, ordered along the container's x: the gripper closes along it).
A grasp of n is checked against the detection: n items of the type seen, a finger fitting on
either side of them (between the group and the next item of the column, or the container's
wall: a finger's thickness and its clearance), their combined width within the gripper's
opening (with the fingers' clearance), the grasp reachable; if a check fails at both ends of
the column one item is dropped and the smaller grasp checked, down to one. A transport whose
planning fails (nothing of the type seen, or no grasp fits) is tried again on a fresh
detection up to ``attempts`` times, the timeout checked between tries, then given up so the
task goes on to the next.

The fingers are driven as one (the 2F-85's single motor): they close symmetrically about the
TCP, so the TCP goes midway between where the fingers come down, which is the group's centre
(eq. 1) only where both sides have the room; elsewhere the fingers shift towards the roomier
side and the group is pushed onto the TCP as they close.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from services.perception.messages import ColumnItems, ContainerItem, ContainerReply

MAX_AT_ONCE = 3  # the paper's gripper takes up to three rice balls
AVOID_M = 0.02  # a grasp this near one that failed is not tried again


@dataclass(frozen=True, kw_only=True)
class GraspPlan:
    type: str
    items: tuple[int, ...]  # the detection's item indices, in the column's order
    end: str  # "-x" or "+x": the column's end the group is taken from
    centroid_m: tuple[float, float, float]  # eq. 1 (world)
    width_m: float  # the group's outer width along the closing axis
    opening_m: float  # the fingers open this wide over it
    # The TCP's place along the column minus the group's centre (container x): the fingers
    # shifted towards the roomier side.
    tcp_offset_m: float = 0.0
    dropped: tuple[str, ...] = ()  # why larger grasps (or the other end) were not taken

    @property
    def n(self) -> int:
        return len(self.items)


@dataclass(frozen=True, kw_only=True)
class PlanFailure:
    type: str
    reason: str


@dataclass(frozen=True, kw_only=True)
class GraspLimits:
    max_opening_m: float  # the gripper's stroke
    finger_m: float = 0.012  # a finger's thickness along the closing axis
    # The least room between a finger and what it passes, as measured: the detection's
    # regions are 0.5-1.7 mm wider than a ball's 36 mm band, the fingers hold its 35 mm body,
    # so the true room is 1-3 mm more (0.5 mm let a finger land on the next ball's top in a
    # gap measured 13 mm; at 2 mm a seed's first balls, 13 and 15.6 mm off, were never taken).
    clearance_m: float = 0.0015
    margin_m: float = 0.004  # each finger this far off the group where there is room
    # The container's inner walls along its columns (container x); None: no walls.
    walls_m: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not self.max_opening_m > 0:
            raise ValueError("the gripper's opening must be positive")
        for name in ("finger_m", "clearance_m", "margin_m"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be non-negative")
        if self.walls_m is not None and not self.walls_m[0] < self.walls_m[1]:
            raise ValueError(f"walls_m must be (low, high), got {self.walls_m}")


@dataclass(frozen=True)
class Fingers:
    """Where the fingers' inner faces come down along the column (container x)."""

    low_m: float
    high_m: float

    @property
    def opening_m(self) -> float:
        return self.high_m - self.low_m

    @property
    def centre_m(self) -> float:
        return (self.low_m + self.high_m) / 2


def place_fingers(
    lo: float, hi: float, before: float, after: float, limits: GraspLimits
) -> Fingers | str:
    """The fingers' inner faces either side of a group spanning ``lo``..``hi`` (container
    x) with free room from ``before`` to ``after`` (the neighbours' or walls' faces), or why
    they do not fit."""
    f, c, m = limits.finger_m, limits.clearance_m, limits.margin_m
    low_min, low_max = before + c + f, lo - c
    high_min, high_max = hi + c, after - c - f
    if low_min > low_max:
        return f"{(lo - before) * 1000:.0f} mm before it for a finger"
    if high_min > high_max:
        return f"{(after - hi) * 1000:.0f} mm after it for a finger"
    if high_min - low_max > limits.max_opening_m:
        return (
            f"{(hi - lo) * 1000:.0f} mm wide, the fingers open {limits.max_opening_m * 1000:.0f} mm"
        )
    low, high = max(low_min, lo - m), min(high_max, hi + m)
    excess = (high - low) - limits.max_opening_m
    if excess > 0:  # close in on the group, each side as far as it can give
        give_low = min(excess / 2, low_max - low)
        low += give_low
        high -= min(excess - give_low, high - high_min)
        low += max(0.0, (high - low) - limits.max_opening_m)
    return Fingers(low, high)


def _column(reply: ContainerReply, type_: str) -> ColumnItems | None:
    return next((c for c in reply.columns if c.type == type_), None)


def _group_at(
    items: list[ContainerItem], n: int, end: str, limits: GraspLimits
) -> tuple[list[ContainerItem], Fingers | str]:
    """The first ``n`` items from the column's ``end`` and where the fingers go round them."""
    walls = limits.walls_m or (-math.inf, math.inf)
    if end == "-x":
        group, rest = items[:n], items[n:]
        before, after = walls[0], rest[0].along_m[0] if rest else walls[1]
    else:
        group, rest = items[len(items) - n :], items[: len(items) - n]
        before, after = rest[-1].along_m[1] if rest else walls[0], walls[1]
    lo, hi = group[0].along_m[0], group[-1].along_m[1]
    return group, place_fingers(lo, hi, before, after, limits)


def plan_grasp(
    reply: ContainerReply,
    type_: str,
    want: int,
    limits: GraspLimits,
    reachable: Callable[[np.ndarray], bool] = lambda xyz: True,
    avoid: tuple[np.ndarray, ...] = (),
) -> GraspPlan | PlanFailure:
    """The largest grasp of at most ``want`` (1-3) items of ``type_`` that the detection
    allows: greedy, one item fewer each time a check fails at both ends (module docstring).
    ``avoid``: where grasps failed before (world x, y): a group whose centroid is within
    ``AVOID_M`` of one is not tried again."""
    if not 1 <= want <= MAX_AT_ONCE:
        raise ValueError(f"want must be 1 to {MAX_AT_ONCE}, got {want}")
    column = _column(reply, type_)
    if column is None:
        return PlanFailure(type=type_, reason=f"no column of {type_} in the layout")
    items = sorted(column.items, key=lambda it: it.along_m[0])
    if not items:
        return PlanFailure(type=type_, reason=f"no {type_} seen in the container")
    dropped: list[str] = []
    for n in range(min(want, len(items)), 0, -1):
        for end in ("-x", "+x") if n < len(items) else ("-x",):
            group, fingers = _group_at(items, n, end, limits)
            if isinstance(fingers, str):
                dropped.append(f"{n} from {end}: {fingers}")
                continue
            centroid = np.mean([it.centre_m for it in group], axis=0)  # eq. 1
            if any(np.linalg.norm(centroid[:2] - np.asarray(a)[:2]) < AVOID_M for a in avoid):
                dropped.append(f"{n} from {end}: a grasp failed there before")
                continue
            if not reachable(centroid):
                dropped.append(f"{n} from {end}: out of the arm's reach")
                continue
            lo, hi = group[0].along_m[0], group[-1].along_m[1]
            return GraspPlan(
                type=type_,
                items=tuple(it.index for it in group),
                end=end,
                centroid_m=tuple(float(v) for v in centroid),
                width_m=hi - lo,
                opening_m=fingers.opening_m,
                tcp_offset_m=fingers.centre_m - (lo + hi) / 2,
                dropped=tuple(dropped),
            )
    return PlanFailure(type=type_, reason="no grasp fits: " + "; ".join(dropped))


@dataclass(kw_only=True)
class Planning:
    """What planning one transport took: the plan (or None), the failures on the way."""

    plan: GraspPlan | None
    failures: list[PlanFailure] = field(default_factory=list)
    attempts: int = 0
    gave_up: str | None = None  # why, when it gave up


def plan_transport(
    detect: Callable[[], ContainerReply],
    type_: str,
    want: int,
    limits: GraspLimits,
    *,
    attempts: int = 3,
    timeout_s: float = 30.0,
    reachable: Callable[[np.ndarray], bool] = lambda xyz: True,
    avoid: tuple[np.ndarray, ...] = (),
    clock: Callable[[], float] = time.monotonic,
) -> Planning:
    """Plan one transport on fresh detections: up to ``attempts`` tries within ``timeout_s``
    (``detect()`` is called for each), then give it up."""
    if attempts < 1:
        raise ValueError(f"attempts must be at least 1, got {attempts}")
    out = Planning(plan=None)
    deadline = clock() + timeout_s
    while out.attempts < attempts:
        if out.attempts and clock() > deadline:
            out.gave_up = f"planning took over {timeout_s:g} s"
            return out
        out.attempts += 1
        got = plan_grasp(detect(), type_, want, limits, reachable, avoid)
        if isinstance(got, GraspPlan):
            out.plan = got
            return out
        out.failures.append(got)
    out.gave_up = f"{attempts} plans failed: {out.failures[-1].reason}"
    return out
