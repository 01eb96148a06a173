"""Greedy multi-item grasp planning (services/stock/grasp_plan.py) on synthetic container
detections: 3 -> 2 when three are wider than the opening, the far finger's gap, reach, and a
transport given up after K failed plans."""

from __future__ import annotations

import numpy as np
import pytest

from services.bus.codec import NDArray
from services.perception.messages import ColumnItems, ContainerItem, ContainerReply, ItemGroup
from services.stock.grasp_plan import (
    GraspLimits,
    GraspPlan,
    PlanFailure,
    plan_grasp,
    plan_transport,
)

THICK_M = 0.036


def _item(index: int, x: float, y: float = 0.0) -> ContainerItem:
    return ContainerItem(
        index=index,
        centre_m=(x, y, 0.45),
        along_m=(x - THICK_M / 2, x + THICK_M / 2),
        across_m=(y - 0.05, y + 0.05),
        width_m=THICK_M,
        height_m=0.085,
        area_m2=0.0034,
        box_px=(0, 0, 1, 1),
    )


def _column(type_: str, xs: list[float], y: float = 0.0, first: int = 1) -> ColumnItems:
    items = [_item(first + i, x, y) for i, x in enumerate(xs)]
    groups = [
        ItemGroup(
            items=[it.index for it in items[:n]],
            centroid_m=tuple(np.mean([it.centre_m for it in items[:n]], axis=0)),
            width_m=items[n - 1].along_m[1] - items[0].along_m[0],
        )
        for n in range(1, min(3, len(items)) + 1)
    ]
    return ColumnItems(type=type_, baseline_m=y, items=items, groups=groups)


def _reply(*columns: ColumnItems) -> ContainerReply:
    return ContainerReply(
        stamp_s=0.0,
        columns=list(columns),
        left_out=[],
        labels=NDArray.of(np.zeros((4, 4), np.uint16)),
        floor_height_m=0.41,
        segment_ms=1.0,
    )


LIMITS = GraspLimits(max_opening_m=0.085)


def test_three_wider_than_the_opening_become_two_then_the_rest_one() -> None:
    # 40 mm pitch: two are 76 mm (84 with the margin), three 116 mm.
    reply = _reply(_column("salmon", [-0.2, -0.16, -0.12, -0.08]))
    plan = plan_grasp(reply, "salmon", 3, LIMITS)
    assert isinstance(plan, GraspPlan) and plan.n == 2 and plan.items == (1, 2)
    assert plan.centroid_m[0] == pytest.approx(-0.18)  # eq. 1
    assert plan.width_m == pytest.approx(0.076) and plan.opening_m == pytest.approx(0.084)
    assert "116 mm wide" in plan.dropped[0]
    one = plan_grasp(_reply(_column("salmon", [-0.12, -0.08])), "salmon", 1, LIMITS)
    assert isinstance(one, GraspPlan) and one.n == 1 and not one.dropped


def test_the_scene_pitch_allows_only_one_at_a_time() -> None:
    # store_stock's 50 mm pitch: two are 86 mm from edge to edge, past the 85 mm stroke.
    plan = plan_grasp(_reply(_column("tuna", [-0.2, -0.15, -0.10])), "tuna", 3, LIMITS)
    assert isinstance(plan, GraspPlan) and plan.n == 1 and len(plan.dropped) == 2


def test_fewer_items_than_wanted_and_the_far_fingers_gap() -> None:
    plan = plan_grasp(_reply(_column("kelp", [0.1])), "kelp", 3, LIMITS)
    assert isinstance(plan, GraspPlan) and plan.n == 1
    tight = GraspLimits(max_opening_m=0.085, min_gap_m=0.014)
    # 4 mm behind the first item: the far finger does not fit; the last item has open room.
    assert isinstance(
        plan_grasp(_reply(_column("kelp", [0.0, 0.04])), "kelp", 1, tight), PlanFailure
    )
    last = plan_grasp(_reply(_column("kelp", [0.0])), "kelp", 1, tight)
    assert isinstance(last, GraspPlan)


def test_unreachable_and_missing_types_fail_with_the_reason() -> None:
    reply = _reply(_column("salmon", [-0.2, -0.16]))
    far = plan_grasp(reply, "salmon", 2, LIMITS, reachable=lambda xyz: False)
    assert isinstance(far, PlanFailure) and "reach" in far.reason
    gone = plan_grasp(_reply(_column("salmon", [])), "salmon", 1, LIMITS)
    assert isinstance(gone, PlanFailure) and "no salmon seen" in gone.reason
    assert "no column" in plan_grasp(reply, "tuna", 1, LIMITS).reason
    with pytest.raises(ValueError, match="want"):
        plan_grasp(reply, "salmon", 4, LIMITS)


def test_a_transport_is_retried_on_fresh_detections_then_given_up() -> None:
    empty, full = _reply(_column("salmon", [])), _reply(_column("salmon", [0.0]))
    seen = iter([empty, empty, full])
    got = plan_transport(lambda: next(seen), "salmon", 3, LIMITS, attempts=3)
    assert got.plan is not None and got.attempts == 3 and len(got.failures) == 2
    calls = []
    never = plan_transport(lambda: calls.append(1) or empty, "salmon", 1, LIMITS, attempts=4)
    assert never.plan is None and len(calls) == 4 and "4 plans failed" in never.gave_up
    t = iter([0.0, 100.0])  # the deadline set, then the second try starts past it
    slow = plan_transport(
        lambda: empty, "salmon", 1, LIMITS, attempts=5, timeout_s=1.0, clock=lambda: next(t)
    )
    assert slow.attempts == 1 and "over 1 s" in slow.gave_up
