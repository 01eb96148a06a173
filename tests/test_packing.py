"""Tray packing by FFT non-overlap: placements are checked here with plain boolean geometry.

The checks re-draw the object at the returned pose from its own pixels (no FFT, no kernels of
the planner) and look at the tray cells under it and within the margin.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.packing import (
    Corner,
    GripperSpec,
    PackingConfig,
    ScoringRule,
    SearchMode,
    Symmetry,
    detect_symmetry,
    draw_plan,
    fit_tray_transform,
    plan_placement,
    tray_to_world,
    world_to_tray,
)
from services.packing.baselines import (
    deposit_fixed_point,
    fixed_point_spots_px,
    plan_placement_direct,
)
from services.packing.kernels import reference_point_px

EXACT = SearchMode.EXACT


def disc(diameter_px: int) -> np.ndarray:
    c = (diameter_px - 1) / 2
    y, x = np.mgrid[:diameter_px, :diameter_px]
    return (x - c) ** 2 + (y - c) ** 2 <= (diameter_px / 2) ** 2


def rect(w_px: int, h_px: int) -> np.ndarray:
    return np.ones((h_px, w_px), bool)


def l_shape() -> np.ndarray:
    mask = np.zeros((70, 70), bool)
    mask[45:, :] = True
    mask[:, :25] = True
    return mask


def object_points_in_tray(mask: np.ndarray, placement, grasp_px=None) -> np.ndarray:
    """Tray-pixel positions (x, y) of sub-pixel samples of every object pixel at the pose."""
    gx, gy = reference_point_px(mask, grasp_px)
    rows, cols = np.nonzero(mask)
    offsets = np.array([(dx, dy) for dx in (-0.4, 0.0, 0.4) for dy in (-0.4, 0.0, 0.4)])
    pts = (np.stack([cols, rows], axis=1)[:, None, :] + offsets).reshape(-1, 2) - (gx, gy)
    c, s = math.cos(placement.yaw_rad), math.sin(placement.yaw_rad)
    turned = pts @ np.array([[c, s], [-s, c]])
    return turned + (placement.x_px, placement.y_px)


def clearance_to_occupied_px(free: np.ndarray, points_xy: np.ndarray) -> float:
    """Smallest distance (px, centre to centre) from a sample's tray pixel to an occupied cell
    or the wall (the ring of cells just outside the tray); -1 if a sample leaves the tray."""
    h, w = free.shape
    x, y = np.rint(points_xy[:, 0]).astype(int), np.rint(points_xy[:, 1]).astype(int)
    if (x < 0).any() or (y < 0).any() or (x >= w).any() or (y >= h).any():
        return -1.0
    padded = np.zeros((h + 2, w + 2), np.uint8)
    padded[1:-1, 1:-1] = free
    dist = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
    return float(dist[y, x].min())


# --- property: a returned placement never overlaps and never leaves the tray --------------------


def band_points_in_tray(
    grasp_px: tuple[float, float], axis_rad: float, gripper: GripperSpec, placement
) -> np.ndarray:
    """Tray-pixel positions (x, y) of a grid of points over the gripper band at the pose."""
    half_len = gripper.opening_mm / 2 + gripper.finger_thickness_mm
    half_wid = gripper.finger_width_mm / 2
    a, b = np.meshgrid(np.linspace(-half_len, half_len, 25), np.linspace(-half_wid, half_wid, 7))
    turn = axis_rad + placement.yaw_rad
    along = np.array([math.cos(turn), math.sin(turn)])
    across = np.array([-along[1], along[0]])
    return a.reshape(-1, 1) * along + b.reshape(-1, 1) * across + (placement.x_px, placement.y_px)


def band_clearance_px(free: np.ndarray, points_xy: np.ndarray) -> float:
    """Smallest distance from a band sample inside the tray to an occupied cell (walls free)."""
    h, w = free.shape
    x, y = np.rint(points_xy[:, 0]).astype(int), np.rint(points_xy[:, 1]).astype(int)
    inside = (x >= 0) & (y >= 0) & (x < w) & (y < h)
    padded = np.pad(free.astype(np.uint8), 1, constant_values=1)
    dist = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
    return float(dist[y[inside], x[inside]].min()) if inside.any() else math.inf


@st.composite
def tray_and_object(draw):
    h, w = draw(st.integers(30, 90)), draw(st.integers(30, 90))
    free = np.ones((h, w), np.uint8)
    for _ in range(draw(st.integers(0, 6))):
        x, y, r = draw(st.integers(0, w - 1)), draw(st.integers(0, h - 1)), draw(st.integers(2, 12))
        cv2.circle(free, (x, y), r, 0, -1)
    oh, ow = draw(st.integers(2, 28)), draw(st.integers(2, 28))
    bits = draw(st.lists(st.booleans(), min_size=oh * ow, max_size=oh * ow))
    obj = np.array(bits, bool).reshape(oh, ow)
    obj[oh // 2, ow // 2] = True
    gripper = draw(
        st.none()
        | st.builds(
            GripperSpec,
            opening_mm=st.integers(5, 40),
            finger_width_mm=st.integers(2, 10),
            finger_thickness_mm=st.integers(1, 6),
        )
    )
    config = PackingConfig(
        rotation_step_deg=15,
        margin_mm=draw(st.integers(0, 3)),
        search=draw(st.sampled_from(list(SearchMode))),
        scoring=draw(st.sampled_from(list(ScoringRule))),
        anchor=draw(st.sampled_from(list(Corner))),
    )
    axis = draw(st.floats(0, math.pi))
    return free.astype(bool), obj, gripper, axis, config


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tray_and_object())
def test_placement_never_overlaps_or_leaves_the_tray(case) -> None:
    free, obj, gripper, axis, config = case
    grasp = (float(obj.shape[1] // 2), float(obj.shape[0] // 2))
    placement = plan_placement(
        free, obj, grasp_px=grasp, grasp_axis_rad=axis, gripper=gripper, config=config
    )
    if not placement.feasible:
        assert placement.reason.startswith("no feasible placement")
        return
    assert not (placement.footprint & ~free).any()
    assert not (placement.clearance & ~free).any()
    assert placement.footprint.sum() >= obj.sum()  # nothing of it was cut off by the tray edge
    clearance = clearance_to_occupied_px(free, object_points_in_tray(obj, placement, grasp))
    assert clearance > config.margin_mm, "object within the margin of occupied cells or walls"
    if gripper is not None:
        band = band_clearance_px(free, band_points_in_tray(grasp, axis, gripper, placement))
        assert band >= config.margin_mm, "gripper band within the margin of other objects"


# --- feasibility --------------------------------------------------------------------------------


def test_full_tray_is_infeasible_with_a_reason() -> None:
    free = np.zeros((290, 370), bool)
    placement = plan_placement(free, disc(66))
    assert not placement.feasible
    assert placement.reason.startswith("no feasible placement: no free space for object 66x66 mm")
    assert placement.footprint is None


def test_too_big_object_names_its_size_and_the_rotations() -> None:
    placement = plan_placement(np.ones((290, 370), bool), rect(412, 120))
    assert not placement.feasible
    assert placement.reason == (
        "no feasible placement: object 412x120 mm does not fit in the 370x290 mm tray "
        "in any of 36 rotations (half-turn symmetric) with 5 mm margin (12 mm to the walls)"
    )


@pytest.mark.parametrize("search", [SearchMode.COARSE_TO_FINE, EXACT], ids=str)
def test_long_object_fits_only_when_turned_upright_to_lying(search: SearchMode) -> None:
    """350 x 30 mm presented vertically, tray 374 x 100 mm: 350 + 2 x 12 mm wall margin."""
    placement = plan_placement(
        np.ones((100, 374), bool), rect(30, 350), config=PackingConfig(search=search)
    )
    assert placement.feasible
    assert abs(abs(math.sin(placement.yaw_rad)) - 1) < 1e-9
    assert placement.footprint.sum() == 350 * 30


def test_long_object_fits_only_diagonally() -> None:
    """350 x 20 mm with its margin is 360 long: only the diagonal of a 290 mm square holds it."""
    placement = plan_placement(np.ones((290, 290), bool), rect(350, 20))
    assert placement.feasible
    assert 30 <= math.degrees(placement.yaw_rad) % 90 <= 60
    assert not (placement.footprint & ~np.ones((290, 290), bool)).any()


def test_margin_is_kept_from_objects_and_walls() -> None:
    free = np.ones((150, 200), bool)
    free[:, 60:70] = False
    free[80:, :] = False
    obj = rect(40, 30)
    placement = plan_placement(free, obj, config=PackingConfig(margin_mm=5))
    assert placement.feasible
    assert clearance_to_occupied_px(free, object_points_in_tray(obj, placement)) > 5


def test_walls_keep_their_own_wider_margin() -> None:
    """A 40 x 30 mm box, not turned: a 64 x 54 mm tray holds it 12 mm from each wall, a 63 x 53
    mm one does not; beside an object it keeps only the 5 mm margin."""
    obj = rect(40, 30)
    config = PackingConfig(margin_mm=5, wall_margin_mm=12, rotation_step_deg=360)
    placement = plan_placement(np.ones((54, 64), bool), obj, config=config)
    assert placement.feasible
    rows, cols = np.nonzero(placement.footprint)
    assert (rows.min(), cols.min(), rows.max(), cols.max()) == (12, 12, 41, 51)
    assert not plan_placement(np.ones((53, 63), bool), obj, config=config).feasible
    # Between the left wall and an object: 12 mm from the wall and 5 from the object fits.
    free = np.ones((60, 120), bool)
    free[:, 12 + 40 + 5 :] = False
    assert plan_placement(free, obj, config=config).feasible
    free[:, 12 + 40 + 4 :] = False
    assert not plan_placement(free, obj, config=config).feasible
    with pytest.raises(ValueError, match="wall_margin_mm"):
        PackingConfig(margin_mm=5, wall_margin_mm=4)


# --- gripper clearance --------------------------------------------------------------------------


def pocket_tray() -> np.ndarray:
    """A 50 x 50 mm free pocket between other objects, in a 120 x 120 mm tray."""
    free = np.zeros((120, 120), bool)
    free[35:85, 35:85] = True
    return free


GRIPPER = GripperSpec(opening_mm=50, finger_width_mm=20, finger_thickness_mm=10)


def test_object_alone_fits_the_pocket() -> None:
    assert plan_placement(pocket_tray(), rect(30, 30)).feasible


def test_gripper_clearance_rejects_a_squeezed_placement() -> None:
    placement = plan_placement(pocket_tray(), rect(30, 30), gripper=GRIPPER)
    assert not placement.feasible
    assert "gripper clearance (50 mm opening, 20 mm wide fingers) hits other objects" in (
        placement.reason
    )


def test_fingers_may_overhang_the_tray_walls() -> None:
    """A 54 x 54 mm empty tray: the object fits, the 70 mm finger band sticks out over the rim."""
    placement = plan_placement(np.ones((54, 54), bool), rect(30, 30), gripper=GRIPPER)
    assert placement.feasible
    band = placement.clearance
    assert band[:, 0].any() or band[0, :].any()  # reaches the rim
    assert not (placement.footprint & ~np.ones((54, 54), bool)).any()


def test_fingers_keep_clear_of_neighbours() -> None:
    """Space for the can on the left, but fingers across it hit the box; it rotates the grasp."""
    free = np.ones((100, 200), bool)
    free[:, 55:70] = False  # a neighbour right of the free slot
    obj = disc(30)
    grip = GripperSpec(opening_mm=40, finger_width_mm=10, finger_thickness_mm=8)
    placement = plan_placement(free, obj, grasp_axis_rad=0.0, gripper=grip)
    assert placement.feasible
    assert not (placement.clearance & ~free).any()


PALM = GripperSpec(
    opening_mm=40, finger_width_mm=10, finger_thickness_mm=8, palm_length_mm=90, palm_width_mm=50
)


def palm_cells(placement, grasp_axis_rad: float, gripper: GripperSpec, shape) -> np.ndarray:
    """Tray cells under the palm rectangle at the placement (centre sampling)."""
    rows, cols = np.mgrid[: shape[0], : shape[1]]
    turn = grasp_axis_rad + placement.yaw_rad
    dx, dy = cols - placement.x_px, rows - placement.y_px
    along = dx * math.cos(turn) + dy * math.sin(turn)
    across = -dx * math.sin(turn) + dy * math.cos(turn)
    return (np.abs(along) <= gripper.palm_length_mm / 2) & (
        np.abs(across) <= gripper.palm_width_mm / 2
    )


def tall_neighbour_tray() -> tuple[np.ndarray, np.ndarray]:
    """A 200 x 120 mm tray with a tall box along the top wall; its free cells and the high ones."""
    free = np.ones((120, 200), bool)
    free[:30, 40:160] = False
    return free, ~free


def test_palm_keeps_off_taller_neighbours_only() -> None:
    """Packed into the top-left corner, a can's palm would reach over the tall box beside it.
    Marked high, the box pushes the palm (and so the can) away; not marked, it does not."""
    free, high = tall_neighbour_tray()
    can = disc(30)
    low = plan_placement(free, can, gripper=PALM, grasp_axis_rad=math.pi / 2)
    assert low.feasible
    assert (palm_cells(low, math.pi / 2, PALM, free.shape) & high).any()  # would hit if tall
    tall = plan_placement(free, can, gripper=PALM, grasp_axis_rad=math.pi / 2, high_mask=high)
    assert tall.feasible
    assert not (tall.footprint & ~free).any()
    assert not (palm_cells(tall, math.pi / 2, PALM, free.shape) & high).any()


@pytest.mark.parametrize("search", list(SearchMode), ids=str)
def test_palm_constraint_matches_the_direct_search(search: SearchMode) -> None:
    free, high = tall_neighbour_tray()
    free[80:, 150:] = False  # a low object: the palm may pass over it
    obj = l_shape()[::2, ::2]
    config = PackingConfig(search=search, rotation_step_deg=30, margin_mm=2)
    args = dict(gripper=PALM, grasp_axis_rad=0.3, high_mask=high, config=config)
    fft = plan_placement(free, obj, **args)
    direct = plan_placement_direct(free, obj, **args)
    assert fft.feasible and direct.feasible
    assert fft.score == pytest.approx(direct.score, abs=0.01 if search is not EXACT else 1e-6)
    if search is EXACT:
        assert (fft.x_px, fft.y_px, fft.yaw_rad) == (direct.x_px, direct.y_px, direct.yaw_rad)


def test_palm_over_tall_objects_everywhere_is_infeasible_with_the_reason() -> None:
    free = np.ones((100, 100), bool)
    free[:, :20] = free[:, 80:] = False  # tall walls of objects left and right
    high = ~free
    palm = GripperSpec(
        opening_mm=20, finger_width_mm=5, finger_thickness_mm=2, palm_length_mm=99, palm_width_mm=99
    )
    placement = plan_placement(free, disc(20), gripper=palm, high_mask=high)
    assert not placement.feasible
    assert "palm over taller objects" in placement.reason
    assert plan_placement(free, disc(20), gripper=palm).feasible


def test_bad_palm_is_rejected() -> None:
    with pytest.raises(ValueError, match="palm"):
        GripperSpec(palm_length_mm=80)
    with pytest.raises(ValueError, match="palm_width_mm"):
        GripperSpec(palm_length_mm=80, palm_width_mm=-1)


# --- symmetry -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("mask", "expected", "rotations"),
    [
        (disc(66), Symmetry.CIRCULAR, 1),
        (rect(160, 60), Symmetry.HALF_TURN, 36),
        (l_shape(), Symmetry.NONE, 72),
    ],
    ids=["disc", "rectangle", "L"],
)
def test_symmetry_sets_the_rotations_searched(mask, expected, rotations) -> None:
    assert detect_symmetry(mask) is expected
    assert plan_placement(np.ones((290, 370), bool), mask).rotations_searched == rotations


def test_off_centre_grasp_breaks_a_discs_symmetry() -> None:
    placement = plan_placement(
        np.ones((200, 200), bool), disc(40), grasp_px=(10.0, 19.5), gripper=GRIPPER
    )
    assert placement.symmetry is Symmetry.NONE
    assert placement.rotations_searched == 72


# --- scoring and search -------------------------------------------------------------------------


@pytest.mark.parametrize("corner", list(Corner), ids=str)
def test_bottom_left_packs_into_the_anchor_corner(corner: Corner) -> None:
    free = np.ones((100, 150), bool)
    placement = plan_placement(free, rect(30, 20), config=PackingConfig(anchor=corner))
    rows, cols = np.nonzero(placement.footprint)
    top = corner in (Corner.TOP_LEFT, Corner.TOP_RIGHT)
    left = corner in (Corner.TOP_LEFT, Corner.BOTTOM_LEFT)
    assert (rows.min() if top else 99 - rows.max()) == 12  # the wall margin
    assert (cols.min() if left else 149 - cols.max()) == 12
    assert rows.max() - rows.min() + 1 == 20  # lying flat along the depth wall


def test_most_contact_nestles_against_an_object() -> None:
    free = np.ones((120, 160), bool)
    free[40:80, 60:100] = False
    # The contact ring lies just outside the 5 mm margin: walls count with a wall margin as wide.
    config = PackingConfig(scoring=ScoringRule.MOST_CONTACT, wall_margin_mm=5.0)
    placement = plan_placement(free, rect(20, 20), config=config)
    gap = clearance_to_occupied_px(free, object_points_in_tray(rect(20, 20), placement))
    assert 5 < gap <= 5 + config.contact_ring_mm + 1
    rows, cols = np.nonzero(placement.footprint)
    assert rows.min() == 5 or cols.min() == 5 or rows.max() == 114 or cols.max() == 154


def random_tray(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    free = np.ones((145, 185), np.uint8)
    for _ in range(4):
        x, y = int(rng.integers(0, 185)), int(rng.integers(0, 145))
        cv2.circle(free, (x, y), int(rng.integers(10, 25)), 0, -1)
    shapes = [l_shape(), rect(50, 20), disc(30)]
    return free.astype(bool), shapes[seed % 3]


@pytest.mark.parametrize("seed", range(6), ids=lambda s: f"seed{s}")
def test_coarse_to_fine_scores_close_to_the_exact_search(seed: int) -> None:
    free, obj = random_tray(seed)
    fast = plan_placement(free, obj)
    exact = plan_placement(free, obj, config=PackingConfig(search=EXACT))
    assert fast.feasible and exact.feasible
    assert not (fast.footprint & ~free).any()
    assert exact.score - 0.01 <= fast.score <= exact.score + 1e-6


@pytest.mark.parametrize("seed", range(3), ids=lambda s: f"seed{s}")
@pytest.mark.parametrize("scoring", list(ScoringRule), ids=str)
def test_direct_baseline_agrees_with_the_fft_search(seed: int, scoring: ScoringRule) -> None:
    free, obj = random_tray(seed)
    free, obj = free[::2, ::2], obj[::2, ::2]
    config = PackingConfig(search=EXACT, rotation_step_deg=30, margin_mm=2, scoring=scoring)
    fft = plan_placement(free, obj, gripper=GRIPPER, config=config)
    direct = plan_placement_direct(free, obj, gripper=GRIPPER, config=config)
    assert fft.feasible == direct.feasible
    if fft.feasible:
        assert (fft.x_px, fft.y_px, fft.yaw_rad) == (direct.x_px, direct.y_px, direct.yaw_rad)
        assert fft.score == pytest.approx(direct.score, abs=1e-6)


# --- fixed-point deposition ---------------------------------------------------------------------


def test_fixed_point_stacks_on_the_centre() -> None:
    free = np.ones((290, 370), bool)
    centre = fixed_point_spots_px(free.shape, grid=(1, 1))[0]
    first = deposit_fixed_point(free, disc(66), centre)
    assert not first.collides and not first.out_of_tray
    second = deposit_fixed_point(free & ~first.footprint, disc(66), centre)
    assert second.collides


def test_fixed_point_grid_overhangs_with_a_big_object() -> None:
    free = np.ones((290, 370), bool)
    spot = fixed_point_spots_px(free.shape, grid=(3, 2))[0]
    assert deposit_fixed_point(free, disc(150), spot).out_of_tray


# --- tray frame to world ------------------------------------------------------------------------


@pytest.mark.parametrize("mirrored", [False, True], ids=["proper", "mirrored"])
def test_corners_to_world_round_trip(mirrored: bool) -> None:
    """A tray turned by 30 deg and moved; its top view possibly mirrored against a z-up world."""
    width, depth = 370.0, 290.0
    theta = math.radians(30)
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    linear = 0.001 * rot @ (np.diag([1.0, -1.0]) if mirrored else np.eye(2))
    shift = np.array([1.2, -0.4])

    def truth(x_mm: float, y_mm: float) -> np.ndarray:
        return linear @ (x_mm, y_mm) + shift

    corners = np.array([truth(0, 0), truth(width, 0), truth(0, depth), truth(width, depth)])
    corners = np.hstack([corners, np.full((4, 1), 0.75)])
    transform = fit_tray_transform(corners, width_mm=width, depth_mm=depth)
    assert transform.rms_residual_m < 1e-9
    pose = tray_to_world(transform, 120.0, 80.0, math.radians(40))
    np.testing.assert_allclose((pose.x_m, pose.y_m), truth(120.0, 80.0), atol=1e-9)
    assert pose.z_m == pytest.approx(0.75)
    heading = linear @ (math.cos(math.radians(40)), math.sin(math.radians(40)))
    assert pose.yaw_rad == pytest.approx(math.atan2(heading[1], heading[0]))
    back = world_to_tray(transform, pose)
    np.testing.assert_allclose(back, (120.0, 80.0, math.radians(40)), atol=1e-9)


def test_world_pose_of_a_planned_placement() -> None:
    corners = np.array([[0.0, 0.0], [0.37, 0.0], [0.0, 0.29], [0.37, 0.29]])
    transform = fit_tray_transform(corners, width_mm=370, depth_mm=290)
    placement = plan_placement(np.ones((290, 370), bool), disc(66))
    pose = tray_to_world(transform, placement.x_mm, placement.y_mm, placement.yaw_rad)
    np.testing.assert_allclose(
        (pose.x_m, pose.y_m, pose.z_m, pose.yaw_rad), (0.045, 0.045, 0.0, 0.0), atol=1e-12
    )


def test_bad_corners_are_rejected() -> None:
    with pytest.raises(ValueError, match="4 finite points"):
        fit_tray_transform(np.zeros((3, 2)), width_mm=370, depth_mm=290)
    with pytest.raises(ValueError, match="degenerate"):
        fit_tray_transform(np.zeros((4, 2)), width_mm=370, depth_mm=290)


# --- inputs and drawing -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mm_per_px": 0}, "mm_per_px must be > 0"),
        ({"rotation_step_deg": 7}, "divide 360"),
        ({"margin_mm": -1}, "margin_mm"),
        ({"scoring": "tightest"}, "tightest"),
    ],
    ids=["mm_per_px", "step", "margin", "scoring"],
)
def test_bad_config_is_rejected(kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        PackingConfig(**kwargs)


def test_config_accepts_enum_values_as_strings() -> None:
    assert PackingConfig(scoring="most-contact").scoring is ScoringRule.MOST_CONTACT


@pytest.mark.parametrize(
    ("free", "obj", "kwargs", "message"),
    [
        (np.ones((50, 50), bool), np.zeros((5, 5), bool), {}, "object_mask is empty"),
        (np.ones((50, 50), bool), np.ones((5, 5, 2), bool), {}, "2D"),
        (np.ones((50, 50)) * 0.5, np.ones((5, 5), bool), {}, "bool"),
        (np.ones((50, 50), bool), np.ones((5, 5), bool), {"grasp_px": (9.0, 1.0)}, "outside"),
    ],
    ids=["empty", "3d", "float", "grasp"],
)
def test_bad_masks_are_rejected(free, obj, kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        plan_placement(free, obj, **kwargs)


def test_bad_gripper_is_rejected() -> None:
    with pytest.raises(ValueError, match="opening_mm"):
        GripperSpec(opening_mm=0)


def test_plan_png(tmp_path: Path) -> None:
    free = np.ones((100, 150), bool)
    free[:40, 100:] = False
    placement = plan_placement(free, l_shape()[::2, ::2], gripper=GRIPPER)
    path = tmp_path / "plan.png"
    image = draw_plan(free, placement, path=path)
    assert cv2.imread(str(path)).shape == image.shape == (28 + 200, 300, 3)
    infeasible = plan_placement(np.zeros((100, 150), bool), disc(10))
    assert draw_plan(np.zeros((100, 150), bool), infeasible).shape == (228, 300, 3)
