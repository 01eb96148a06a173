"""Greedy multi-item grasp planning for the stock task (store paper II.B.1).

Up to three rice balls of one type are taken at once, from their column's -x end (the
container detection's groups: :class:`services.perception.messages.ItemGroup`, n = 1, 2, 3
consecutive items and their eq. 1 centroid and outer width). A grasp of n is checked against
the detection: n items of the type seen, their combined width within the gripper's opening
(with room for the fingers to close on them), optionally the gap behind the group for the far
finger (``GraspLimits.min_gap_m``: the next item of the column must stand at least that far
from the group's far edge), the centroid reachable; if a check fails one item is dropped and
the smaller grasp checked, down to one. A transport whose planning fails (nothing of the type
seen, or no grasp fits) is tried again on a fresh detection up to ``attempts`` times, the
timeout checked between tries, then given up so the task goes on to the next.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from services.perception.messages import ColumnItems, ContainerReply

MAX_AT_ONCE = 3  # the paper's gripper takes up to three rice balls


@dataclass(frozen=True, kw_only=True)
class GraspPlan:
    type: str
    items: tuple[int, ...]  # the detection's item indices, from the column's -x end
    centroid_m: tuple[float, float, float]  # eq. 1 (world)
    width_m: float  # the group's outer width along the closing axis
    opening_m: float  # the fingers open this wide over it
    dropped: tuple[str, ...] = ()  # why larger grasps were not taken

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
    margin_m: float = 0.008  # the fingers open this much wider than the group, in all
    # The gap the far finger needs behind the group (to the column's next item: a finger's
    # thickness and its clearance); None: not checked (the near end of a column is open).
    min_gap_m: float | None = None

    def __post_init__(self) -> None:
        if not self.max_opening_m > 0 or not self.margin_m >= 0:
            raise ValueError("the gripper's opening must be positive, its margin non-negative")
        if self.min_gap_m is not None and not self.min_gap_m >= 0:
            raise ValueError("min_gap_m must be non-negative")


def _column(reply: ContainerReply, type_: str) -> ColumnItems | None:
    return next((c for c in reply.columns if c.type == type_), None)


def plan_grasp(
    reply: ContainerReply,
    type_: str,
    want: int,
    limits: GraspLimits,
    reachable: Callable[[np.ndarray], bool] = lambda xyz: True,
) -> GraspPlan | PlanFailure:
    """The largest grasp of at most ``want`` (1-3) items of ``type_`` that the detection
    allows: greedy, one item fewer each time a check fails (module docstring)."""
    if not 1 <= want <= MAX_AT_ONCE:
        raise ValueError(f"want must be 1 to {MAX_AT_ONCE}, got {want}")
    column = _column(reply, type_)
    if column is None:
        return PlanFailure(type=type_, reason=f"no column of {type_} in the layout")
    if not column.items:
        return PlanFailure(type=type_, reason=f"no {type_} seen in the container")
    dropped: list[str] = []
    by_index = {it.index: it for it in column.items}
    for n in range(min(want, len(column.groups)), 0, -1):
        group = column.groups[n - 1]
        opening = group.width_m + limits.margin_m
        if opening > limits.max_opening_m:
            dropped.append(
                f"{n}: {group.width_m * 1000:.0f} mm wide, the fingers open "
                f"{limits.max_opening_m * 1000:.0f} mm"
            )
            continue
        if limits.min_gap_m is not None and n < len(column.items):
            last, nxt = by_index[group.items[-1]], column.items[n]
            gap = nxt.along_m[0] - last.along_m[1]
            if gap < limits.min_gap_m:
                dropped.append(f"{n}: {gap * 1000:.0f} mm to the next item for the far finger")
                continue
        if not reachable(np.asarray(group.centroid_m, float)):
            dropped.append(f"{n}: out of the arm's reach")
            continue
        return GraspPlan(
            type=type_,
            items=tuple(group.items),
            centroid_m=tuple(float(v) for v in group.centroid_m),
            width_m=group.width_m,
            opening_m=min(opening, limits.max_opening_m),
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
        got = plan_grasp(detect(), type_, want, limits, reachable)
        if isinstance(got, GraspPlan):
            out.plan = got
            return out
        out.failures.append(got)
    out.gave_up = f"{attempts} plans failed: {out.failures[-1].reason}"
    return out
