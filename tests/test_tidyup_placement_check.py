"""The closed-loop check's measurement: where a placed object landed against its plan."""

from __future__ import annotations

import numpy as np
import pytest

from services.tidyup.placement_check import placement_offset


def tray_with(*boxes) -> np.ndarray:
    free = np.ones((145, 185), bool)  # 2 mm/px, 37 x 29 cm
    for r0, r1, c0, c1 in boxes:
        free[r0:r1, c0:c1] = False
    return free


PLANNED = ~tray_with((40, 60, 50, 80))


def test_offset_of_a_shifted_object_in_mm() -> None:
    before = tray_with((0, 20, 0, 40))
    after = tray_with((0, 20, 0, 40), (45, 65, 53, 83))  # 5 rows down, 3 columns right
    seen = placement_offset(before, after, PLANNED, 2.0)
    assert seen is not None
    assert (seen.dx_mm, seen.dy_mm) == pytest.approx((6.0, 10.0))
    assert seen.error_mm == pytest.approx(np.hypot(6, 10))
    assert seen.coverage == pytest.approx((15 * 27) / (20 * 30))
    assert seen.moved_coverage == pytest.approx(1.0)  # the plan moved by the offset: all of it


def test_changes_far_from_the_plan_are_not_the_object() -> None:
    """Another view uncovers/hides cells at the far side of the tray: not counted."""
    before = tray_with((0, 20, 0, 40))
    after = tray_with((0, 20, 0, 40), (40, 60, 50, 80), (120, 145, 150, 185))
    seen = placement_offset(before, after, PLANNED, 2.0)
    assert seen is not None and seen.error_mm == pytest.approx(0.0)
    assert seen.coverage == pytest.approx(1.0)


def test_nothing_new_seen_is_none() -> None:
    before = after = tray_with((0, 20, 0, 40))
    assert placement_offset(before, after, PLANNED, 2.0) is None


def test_bad_inputs_are_rejected() -> None:
    with pytest.raises(ValueError, match="shape"):
        placement_offset(tray_with(), tray_with()[:-1], PLANNED, 2.0)
    with pytest.raises(ValueError, match="empty"):
        placement_offset(tray_with(), tray_with(), np.zeros((145, 185), bool), 2.0)


def test_a_can_4_cm_off_fills_its_moved_footprint_not_its_plan() -> None:
    """A 67 mm can placed 40 mm off its plan covers about a quarter of the plan (the re-place
    gate once read that as "not there") and all of its plan moved by the seen offset."""
    yy, xx = np.mgrid[:145, :185]

    def can(cx, cy):
        return (xx - cx) ** 2 + (yy - cy) ** 2 <= 16.5**2  # 2 mm/px

    planned = can(90.0, 70.0)
    before = tray_with((0, 20, 0, 40))
    after = before & ~can(110.0, 70.0)  # 20 px = 40 mm to the right
    seen = placement_offset(before, after, planned, 2.0)
    assert seen is not None and seen.error_mm == pytest.approx(40.0, abs=1.0)
    assert seen.coverage < 0.3
    assert seen.moved_coverage > 0.95
