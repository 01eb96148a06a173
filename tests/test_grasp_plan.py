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
    # Two 40 mm apart are 76 mm (84 with the fingers' margins), these three 136 mm; the third
    # stands 60 mm on, so the far finger has 24 mm between the pair and it.
    reply = _reply(_column("salmon", [-0.2, -0.16, -0.10]))
    plan = plan_grasp(reply, "salmon", 3, LIMITS)
    assert isinstance(plan, GraspPlan) and plan.n == 2 and plan.items == (1, 2)
    assert plan.end == "-x" and plan.centroid_m[0] == pytest.approx(-0.18)  # eq. 1
    assert plan.width_m == pytest.approx(0.076) and plan.opening_m == pytest.approx(0.084)
    assert plan.tcp_offset_m == pytest.approx(0.0)  # room on both sides: centred
    assert "136 mm wide" in plan.dropped[0]
    one = plan_grasp(_reply(_column("salmon", [-0.12, -0.08])), "salmon", 1, LIMITS)
    # 4 mm between them: one finger fits at neither end's inner side...
    assert isinstance(one, PlanFailure) and "4 mm after it" in one.reason
    both = plan_grasp(_reply(_column("salmon", [-0.12, -0.08])), "salmon", 2, LIMITS)
    assert isinstance(both, GraspPlan) and both.n == 2  # ...but both together fit


def test_the_scene_pitch_allows_only_one_at_a_time() -> None:
    # store_stock's 60 mm pitch: two are 96 mm from edge to edge, past the 85 mm stroke; one
    # has 24 mm to the next for the far finger (12 mm and 1.5 mm either side).
    plan = plan_grasp(_reply(_column("tuna", [-0.24, -0.18, -0.12])), "tuna", 3, LIMITS)
    assert isinstance(plan, GraspPlan) and plan.n == 1 and len(plan.dropped) == 3
    assert "96 mm wide" in plan.dropped[-1]
    assert plan.end == "-x" and plan.tcp_offset_m == pytest.approx(0.0)
    assert plan.opening_m == pytest.approx(0.036 + 0.008)
    # 50 mm apart (14 mm gaps) the far finger fits at neither inner side; with 17 mm to
    # the next the fingers shift 0.25 mm towards the open end.
    tight = plan_grasp(_reply(_column("tuna", [-0.2, -0.15, -0.10])), "tuna", 1, LIMITS)
    assert isinstance(tight, PlanFailure) and "14 mm after it" in tight.reason
    shifted = plan_grasp(_reply(_column("tuna", [-0.2, -0.147])), "tuna", 1, LIMITS)
    assert isinstance(shifted, GraspPlan) and shifted.tcp_offset_m == pytest.approx(-0.00025)


def test_a_finger_between_items_or_against_the_wall() -> None:
    walled = GraspLimits(max_opening_m=0.085, walls_m=(-0.24, 0.24))
    # The first item 10 mm from the -x wall and 9 mm from the next: neither end of a
    # two-item column takes one alone; the +x end's item has 28 mm to its wall.
    reply = _reply(_column("kelp", [-0.212, -0.167]))
    plan = plan_grasp(reply, "kelp", 1, walled)
    assert isinstance(plan, PlanFailure)
    assert "10 mm before it" in plan.reason and "9 mm before it" in plan.reason
    free = _reply(_column("kelp", [-0.1, -0.045, 0.2]))
    got = plan_grasp(free, "kelp", 1, walled)
    assert isinstance(got, GraspPlan) and got.items == (1,) and got.end == "-x"
    # Squeezed between its neighbours, the fingers keep their clearance on both sides.
    mid = plan_grasp(_reply(_column("kelp", [0.0])), "kelp", 1, walled)
    assert isinstance(mid, GraspPlan) and mid.tcp_offset_m == pytest.approx(0.0)
    assert mid.opening_m == pytest.approx(0.044)
    with pytest.raises(ValueError, match="walls_m"):
        GraspLimits(max_opening_m=0.085, walls_m=(0.2, -0.2))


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


def test_a_grasp_that_failed_is_not_tried_there_again() -> None:
    reply = _reply(_column("kelp", [-0.2, -0.1, 0.0]))
    first = plan_grasp(reply, "kelp", 1, LIMITS)
    assert isinstance(first, GraspPlan) and first.items == (1,)
    again = plan_grasp(reply, "kelp", 1, LIMITS, avoid=(np.array([-0.201, 0.0]),))
    assert isinstance(again, GraspPlan) and again.items == (3,) and again.end == "+x"
    assert "failed there before" in again.dropped[-1]
