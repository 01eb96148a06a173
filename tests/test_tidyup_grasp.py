"""Grasp planning for the tidy-up: top grasps and posture-adjustment plans on synthetic clouds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.perception.pointcloud import Plane
from services.skills.motions import top_down_pose
from services.tidyup.grasp import (
    GraspConfig,
    GraspError,
    plan_adjustment,
    plan_tip,
    plan_top_grasp,
    stamp_footprint,
)

FLOOR = Plane(normal=np.array([0.0, 0.0, 1.0]), offset_m=0.0)
RNG = np.random.default_rng(0)


def box_cloud(size, yaw_deg=0.0, centre=(1.0, 0.2), n=3000) -> np.ndarray:
    """Points on the visible (top and sides) surface of a box resting on the floor."""
    p = RNG.uniform(-0.5, 0.5, (n, 3)) * size
    face = RNG.integers(0, 3, n)
    p[np.arange(n), face] = np.sign(RNG.uniform(-1, 1, n)) * np.asarray(size)[face] / 2
    p[:, 2] += size[2] / 2
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    p[:, :2] = p[:, :2] @ np.array([[c, s], [-s, c]]) + centre
    return p


def cylinder_cloud(radius, length, axis, centre, n=3000) -> np.ndarray:
    t = RNG.uniform(-length / 2, length / 2, n)
    a = RNG.uniform(0, 2 * math.pi, n)
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    u = np.cross(axis, [0, 0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    return (
        np.asarray(centre)
        + t[:, None] * axis
        + radius * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v)
    )


def test_upright_can_is_grasped_across_its_diameter_below_the_top() -> None:
    pts = cylinder_cloud(0.033, 0.101, [0, 0, 1], [1.0, 0.2, 0.0505])
    g = plan_top_grasp(pts, FLOOR)
    assert g.width_m == pytest.approx(0.066, abs=0.004)
    assert g.height_m == pytest.approx(0.101, abs=0.003)
    assert g.position_m[2] == pytest.approx(0.101 - GraspConfig().depth_m, abs=0.004)
    np.testing.assert_allclose(g.position_m[:2], [1.0, 0.2], atol=0.003)


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, -60.0, 89.0])
def test_box_fingers_close_along_its_thin_side(yaw_deg) -> None:
    pts = box_cloud((0.16, 0.06, 0.21), yaw_deg)
    g = plan_top_grasp(pts, FLOOR)
    assert g.width_m == pytest.approx(0.06, abs=0.004)
    assert g.length_m == pytest.approx(0.16, abs=0.004)
    thin_axis = math.radians(yaw_deg) + math.pi / 2
    diff = (g.yaw_rad - thin_axis + math.pi / 2) % math.pi - math.pi / 2
    assert abs(diff) < math.radians(3)
    closing = top_down_pose(g.position_m, g.yaw_rad)[:3, 1]
    assert closing[2] == pytest.approx(0.0) and top_down_pose(g.position_m, 0)[2, 0] == -1


def test_too_wide_an_object_is_refused_with_the_reason() -> None:
    pts = box_cloud((0.2, 0.16, 0.06))
    with pytest.raises(GraspError, match="160 mm across"):
        plan_top_grasp(pts, FLOOR, GraspConfig(max_opening_m=0.14))


def test_adjustment_grasps_the_middle_and_turns_the_base_face_down() -> None:
    """A lying chips can is held across its middle (a grip at its end let it pivot 15 deg in
    the fingers during the turn); a short can keeps the TCP 6 cm above its base face."""
    length = 0.25
    pts = cylinder_cloud(0.0375, length, [1, 0, 0], [1.0, 0.0, 0.0375])
    base_normal = np.array([1.0, 0.0, 0.0])  # the base face looks along +x
    plan = plan_adjustment(pts, FLOOR, base_normal)
    assert plan.grasp.position_m[0] == pytest.approx(1.0, abs=0.006)
    assert plan.drop_m == pytest.approx(length / 2, abs=0.008)
    short = plan_adjustment(
        cylinder_cloud(0.033, 0.101, [1, 0, 0], [1.0, 0.0, 0.033]), FLOOR, base_normal
    )
    assert short.drop_m == pytest.approx(0.06, abs=0.004)
    turned = plan.turned_pose(heading_rad=0.0)
    # The object turns with the hand: the base face's normal goes to -z.
    rot = turned[:3, :3] @ plan.grasp.tcp_to_world()[:3, :3].T
    np.testing.assert_allclose(rot @ base_normal, [0, 0, -1], atol=1e-9)
    assert turned[:3, 0] @ [1, 0, 0] == pytest.approx(1.0)  # approach along the robot's heading
    assert turned[2, 3] == pytest.approx(plan.drop_m + plan.set_down_clearance_m, abs=1e-9)


def test_the_turned_object_is_looked_for_where_its_points_went_not_at_the_tcp() -> None:
    """A chips can lying along x, base face at +x, turned and stood at (2, 0): its points
    moved with the hand stand on the support, 25 cm tall and 7.5 cm across, and their centre
    lies off the TCP's point along the approach (the grasp was at the top of the lying can,
    not its axis)."""
    radius, length = 0.0375, 0.25
    pts = cylinder_cloud(radius, length, [1, 0, 0], [1.0, 0.0, radius])
    plan = plan_adjustment(pts, FLOOR, np.array([1.0, 0.0, 0.0]))
    pose = plan.turned_pose(heading_rad=0.0, at_xy=np.array([2.0, 0.0]), support_z_m=0.0)
    stood = plan.turned_points(pts, pose)
    clearance = plan.set_down_clearance_m
    assert stood[:, 2].min() == pytest.approx(clearance, abs=0.006)
    assert stood[:, 2].max() == pytest.approx(length + clearance, abs=0.008)
    centre = 0.5 * (stood[:, :2].min(axis=0) + stood[:, :2].max(axis=0))
    assert np.ptp(stood[:, 0]) == pytest.approx(2 * radius, abs=0.004)
    offset = centre - [2.0, 0.0]
    assert offset[0] == pytest.approx(plan.grasp.tcp_height_m - radius, abs=0.004)
    assert abs(offset[1]) < 0.004 and abs(offset[0]) > 0.01


@pytest.mark.parametrize("normal_deg", [-160, -110, -20, 20, 70, 125, 160])
def test_adjustment_turn_leaves_the_gripper_z_axis_down_whichever_way_the_base_faces(
    normal_deg,
) -> None:
    """The two closing-axis headings are the same grasp; the plan takes the one after whose
    quarter turn the gripper's z axis points down (with the other, the base faces pointing to
    the robot's left ended the turn with it up, and stood 2 of 8 times against 6 of 9)."""
    a = math.radians(normal_deg)
    axis = np.array([math.cos(a), math.sin(a), 0.0])
    pts = cylinder_cloud(0.05, 0.14, axis, [1.0, 0.0, 0.05])
    plan = plan_adjustment(pts, FLOOR, axis)
    turned = plan.turned_pose(heading_rad=-math.pi / 2)
    rot = turned[:3, :3] @ plan.grasp.tcp_to_world()[:3, :3].T
    np.testing.assert_allclose(rot @ axis, [0, 0, -1], atol=1e-9)
    assert turned[:3, 2] @ [0, 0, -1] == pytest.approx(1.0)


def test_adjustment_grips_a_lying_bottle_on_its_body_not_its_cap() -> None:
    body = box_cloud((0.15, 0.058, 0.095), centre=(1.0, 0.0))  # lying: length along x
    cap = cylinder_cloud(0.016, 0.04, [1, 0, 0], [1.0 - 0.075 - 0.02, 0.0, 0.0475], n=600)
    pts = np.vstack([body, cap])
    plan = plan_adjustment(pts, FLOOR, np.array([1.0, 0.0, 0.0]))  # base face at +x
    assert plan.grasp.position_m[0] > 1.0 - 0.075  # on the body (which starts at x = 0.925)
    assert plan.grasp.width_m == pytest.approx(0.058, abs=0.005)


def test_adjustment_is_refused_when_the_base_face_is_already_down() -> None:
    pts = cylinder_cloud(0.033, 0.1, [0, 0, 1], [1.0, 0.0, 0.05])
    with pytest.raises(GraspError):
        plan_adjustment(pts, FLOOR, np.array([0.0, 0.0, -1.0]))


def test_stamped_footprint_turns_like_the_packer() -> None:
    mask = np.zeros((11, 31), bool)
    mask[3:8, 2:29] = True  # 27 x 5 px, long along x
    out = stamp_footprint((60, 60), mask, (15.0, 5.0), 30.0, 30.0, math.pi / 2)
    ys, xs = np.nonzero(out)
    assert out.sum() == mask.sum()
    assert np.ptp(ys) + 1 == 27 and np.ptp(xs) + 1 == 5  # now long along y
    assert (xs.mean(), ys.mean()) == pytest.approx((30.0, 30.0), abs=0.6)


def test_a_box_too_wide_to_grasp_across_where_it_lies_is_pushed_over_its_base_edge() -> None:
    """A cracker box on its wide face (210 x 160 x 60 mm, base face looking along +x): the
    fingers cannot close across its 160 mm, so it is pushed from its far end (-x) up and over
    the bottom edge of its base face, which stays put as the pivot."""
    cfg = GraspConfig(max_opening_m=0.14)
    pts = box_cloud((0.21, 0.16, 0.06), centre=(1.0, 0.2))
    tip = plan_tip(pts, FLOOR, np.array([1.0, 0.0, 0.0]), cfg)
    assert tip is not None
    np.testing.assert_allclose(tip.push_xy, [1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(tip.pivot_m, [1.105, 0.2, 0.0], atol=0.004)
    assert tip.length_m == pytest.approx(0.21, abs=0.005)
    assert tip.height_m == pytest.approx(0.06, abs=0.003)
    # Standing on its base face, 60 mm deep along the push, against the pivot.
    np.testing.assert_allclose(tip.standing_xy, [1.075, 0.2], atol=0.004)
    # The fingers' fronts push: the closing axis lies across the push.
    assert abs(math.cos(tip.yaw_rad)) == pytest.approx(0.0, abs=1e-9)
    arc = [tip.tcp_m(tip.contact_m(0.0, inset_m=0.0), cfg)] + [p[:3, 3] for p in tip.arc(cfg)]
    tips = [xyz - [0, 0, cfg.finger_tip_m] for xyz in arc]  # the fingers' ends
    fronts = [t + [cfg.finger_half_width_m, 0, 0] for t in tips]
    # It starts touching the far face, low (25 mm up)...
    np.testing.assert_allclose(fronts[0][[0, 2]], [0.895, 0.025], atol=0.006)
    # ...pressing in (15 mm once past 10 deg), each pressed point then the same distance from
    # the pivot edge (the point of the box it presses turns about that edge)...
    radii = [math.hypot(f[0] - tip.pivot_m[0], f[2]) for f in fronts]
    assert np.all(np.diff(radii[:4]) < 0)
    assert np.ptp(radii[3:]) < 1e-9
    assert radii[0] - radii[-1] == pytest.approx(0.015, abs=0.002)
    # ...rising to where the far face is once the box stands (its top, 210 mm up, less the
    # press).
    assert fronts[-1][2] == pytest.approx(0.21 - tip.inset_m, abs=0.01)
    assert min(f[2] for f in fronts) >= 0.02  # (the fingers off the floor)
    # Backing off the face the push ended on goes up and back, not into the box.
    away = tip.away_xyz(0.04) - tip.contact_m(math.radians(tip.end_deg))
    assert away[2] > 0.035 and away[0] < 0


@pytest.mark.parametrize(
    ("cloud", "normal"),
    [
        (box_cloud((0.21, 0.06, 0.16)), [1.0, 0, 0]),  # the box on its side: 60 mm across
        (cylinder_cloud(0.0375, 0.25, [1, 0, 0], [1.0, 0.0, 0.0375]), [1.0, 0, 0]),  # chips
        (box_cloud((0.16, 0.21, 0.06)), [0, 0, -1.0]),  # base face down: nothing to turn
    ],
)
def test_no_push_where_a_grasp_across_fits_or_nothing_is_to_turn(cloud, normal) -> None:
    assert plan_tip(cloud, FLOOR, np.array(normal), GraspConfig(max_opening_m=0.14)) is None
