"""The stock task's pieces without a sim: where the hand goes for a grasp and a placement
(services/stock/transport.py), the URScript programs it sends, where the base stands, the
requests of a run and of Table I, the evaluator on synthetic ground truth and the report's
figures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cli.stock import layout_requests, table_requests
from services.arm import urscript
from services.bus.messages import SimTruth, TrueFurniture, TrueObject
from services.calibration.file import calibration_path, load_calibration
from services.evaluator.stock import fallen, score_slots
from services.perception.container_layout import container_layout
from services.robots.ur5e import UR5E
from services.stock import transport as tp
from services.stock.flow import TransportOutcome
from services.stock.grasp_plan import GraspPlan
from services.stock.report import by_n, by_request, grasp_ok, trial_times
from services.stock.site import shelf_pose, stock_site
from services.task.record import TrialResult
from services.world.display import display_positions
from services.world.shelf import slide_out_direction
from services.world.shelf_layouts import load_layouts, product_footprint, shelf_furniture
from services.world.spec import load_scene

CFG = tp.TransportConfig()


@pytest.fixture(scope="module")
def scene():
    return load_scene("store_stock")


@pytest.fixture(scope="module")
def layout():
    return load_layouts()["store_stock"]


def _plan(centroid, offset=0.0, width=0.036) -> GraspPlan:
    return GraspPlan(
        type="rice_ball",
        items=(1,),
        end="-x",
        centroid_m=centroid,
        width_m=width,
        opening_m=width + 0.008,
        tcp_offset_m=offset,
    )


def test_the_grasp_closes_along_the_columns_above_everything(scene) -> None:
    cont = container_layout(scene)
    g = cont.container
    axis = tp.column_axis(cont)
    centre = np.array([*g.to_world(np.array([-0.1, -0.12])), 0.45])
    got = tp.grasp_pose(
        _plan(tuple(centre), offset=-0.004), cont, 0.41, 0.097, None, CFG, "container"
    )
    r = got.tcp[:3, :3]
    np.testing.assert_allclose(r[:, 0], [0, 0, -1], atol=1e-12)  # approach: down
    assert abs(r[:, 1] @ [*axis, 0]) == pytest.approx(1.0)  # closing axis: along the columns
    np.testing.assert_allclose(got.tcp[:2, 3], centre[:2] - 0.004 * axis, atol=1e-12)
    # the pad beside the TCP clears the tallest item (97 mm) by pad_clear_m
    assert got.tcp[2, 3] == pytest.approx(0.41 + 0.097 + CFG.pad_clear_m)
    assert got.drop_m == pytest.approx(0.097 + CFG.pad_clear_m) and not got.clamped
    # low items: the wall's top decides
    low = tp.grasp_pose(_plan(tuple(centre)), cont, 0.41, 0.05, None, CFG, "container")
    assert low.tcp[2, 3] == pytest.approx(0.41 + CFG.wall_top_m + CFG.pad_clear_m)


def test_the_safe_area_keeps_both_fingers_inside(scene) -> None:
    cont = container_layout(scene)
    g = cont.container
    half = g.inner_size_m[0] / 2
    # a centroid measured 5 mm from the -x wall: the fingers (44 mm apart, 12 mm thick)
    # do not fit there, so the TCP moves in to where they do
    near_wall = np.array([*g.to_world(np.array([-half + 0.005, 0.0])), 0.45])
    got = tp.grasp_pose(_plan(tuple(near_wall)), cont, 0.41, 0.097, None, CFG, "container")
    along = g.to_local(got.tcp[:2, 3])[0]
    assert got.clamped and along == pytest.approx(-half + 0.044 / 2 + 0.012)
    assert got.corrected_m == pytest.approx(along - (-half + 0.005))


def test_the_calibration_moves_the_grasp_by_its_oblique_correction(scene) -> None:
    cont = container_layout(scene)
    cal = load_calibration(calibration_path("container_top"))
    oblique = cal.areas["container"].oblique
    assert oblique is not None
    g = cont.container
    far = np.array([*g.to_world(np.array([0.2, 0.12])), 0.45])
    plain = tp.grasp_pose(_plan(tuple(far)), cont, 0.41, 0.097, None, CFG, "container")
    fixed = tp.grasp_pose(_plan(tuple(far)), cont, 0.41, 0.097, cal, CFG, "container")
    moved = float(np.linalg.norm(fixed.tcp[:2, 3] - plain.tcp[:2, 3]))
    # about 7 mm/m of its 0.23 m from the camera's axis
    assert 0.0005 < moved < 0.004 and fixed.corrected_m == pytest.approx(moved)


def test_the_placement_closes_along_the_row_at_the_items_height(scene, layout) -> None:
    slots = display_positions(layout, scene, slide_m=0.35)
    row = [s for s in slots if s.row == 0]
    cont = container_layout(scene)
    grasp = tp.grasp_pose(_plan((0.25, 0.73, 0.45)), cont, 0.41, 0.097, None, CFG, "container")
    tcp = tp.place_pose(row[-1:], grasp, CFG)
    fp = product_footprint("rice_ball")
    board = row[-1].world_xyz_m[2] + fp.z_m[0]
    assert tcp[2, 3] == pytest.approx(board + grasp.drop_m + CFG.drop_m)
    step = np.subtract(row[1].world_xyz_m[:2], row[0].world_xyz_m[:2])
    assert abs(tcp[:3, 1] @ [*(step / np.linalg.norm(step)), 0]) == pytest.approx(1.0)
    two = tp.place_pose(row[:2], grasp, CFG)  # a pair: midway between its slots
    np.testing.assert_allclose(
        two[:2, 3], np.mean([s.world_xyz_m[:2] for s in row[:2]], axis=0), atol=1e-12
    )


@pytest.mark.parametrize("labels", ["+x", "-x"])
def test_the_items_are_put_down_with_their_labels_to_the_shelfs_front(scene, layout, labels):
    """The crate's items look to one end (the container layout says which); taken with the
    TCP's y along the container's x, they are turned so their fronts look out of the shelf
    (put down the other way round, a first version showed the customer their backs)."""
    cont = container_layout(scene)
    cont = type(cont)(
        **{**{f: getattr(cont, f) for f in cont.__struct_fields__}, "labels_toward": labels}
    )
    grasp = tp.grasp_pose(_plan((0.25, 0.73, 0.45)), cont, 0.41, 0.097, None, CFG, "container")
    axis = np.array([*tp.column_axis(cont), 0.0])
    held_front = grasp.front_y * grasp.tcp[:3, 1]  # the items' fronts, in the world, as held
    np.testing.assert_allclose(held_front, axis if labels == "+x" else -axis, atol=1e-12)
    slot = display_positions(layout, scene, slide_m=0.35)[0]
    tcp = tp.place_pose([slot], grasp, CFG)
    # The items keep their turn in the hand: their fronts go where front_y * TCP y goes.
    out = slide_out_direction(shelf_furniture(scene, layout.shelf))
    np.testing.assert_allclose(grasp.front_y * tcp[:3, 1], out, atol=1e-9)
    # The pick turns the hand so over the grasp, lifted, before it carries them.
    carry = tp.carry_pose(grasp, tcp, CFG)
    np.testing.assert_allclose(carry[:3, :3], tcp[:3, :3])
    np.testing.assert_allclose(carry[:3, 3], grasp.tcp[:3, 3] + [0, 0, CFG.above_m])


def test_the_programs_parse_and_carry_the_poses() -> None:
    frame = tp.ArmFrame(UR5E)
    q = {n: 0.0 for n in UR5E.base_joints}
    tcp = np.eye(4)
    tcp[:3, 3] = [0.3, 0.8, 0.5]
    pose = frame.to_base(tcp, q)
    text = tp.pick_program(pose, pose, 0.044, [0.0, -1.2, 1.6, -1.97, -1.57, 0.0], CFG)
    program = urscript.parse(text, "pick.script")
    assert program is not None and "rq_close()" in text and f"{CFG.above_m:g}" in text
    with pytest.raises(ValueError, match="not finite"):
        tp.pick_program(pose, pose, float("nan"), [0.0] * 6, CFG)
    placing = tp.place_program(pose, 0.25, 0.042, [0.0] * 6, CFG)
    urscript.parse(placing, "place.script")
    assert "p[0, 0, 0.25, 0, 0, 0]" in placing  # in at the carry's height, then down
    low = np.eye(4)
    low[2, 3] = 0.8
    assert tp.high_m(low, CFG) == pytest.approx(CFG.waypoint_m[2] - 0.8)
    low[2, 3] = 1.0  # never less than the straight approach
    assert tp.high_m(low, CFG) == CFG.above_m
    urscript.parse(tp.render_waypoint([0.0] * 6), "waypoint.script")


def test_the_base_stands_before_the_shelf_facing_it(scene) -> None:
    shelf = next(f for f in scene.furniture if f.name == "shelf")
    x, y, yaw = shelf_pose(shelf)
    # store_stock's shelf at (0.95, 0) faces -x
    assert (x, y) == pytest.approx((0.95 - 1.1, 0.0)) and yaw == pytest.approx(0.0)


def test_a_run_stocks_the_whole_layout_and_a_table_i_set_is_18(layout) -> None:
    whole = layout_requests(layout, None)
    assert [(r.type, r.n) for r in whole] == [
        ("rice_ball", 8),
        ("rice_ball_tuna", 8),
        ("rice_ball_kelp", 8),
    ]
    assert [r.n for r in layout_requests(layout, 2)] == [2, 2, 2]
    one_set = table_requests(layout)
    assert [r.n for r in one_set] == [1, 2, 3] * 3 and sum(r.n for r in one_set) == 18


def _truth(objects, slide) -> SimTruth:
    return SimTruth(
        sim_time_s=1.0,
        seed=0,
        objects=objects,
        furniture=[
            TrueFurniture(
                name="shelf",
                kind="shelf",
                center_xy_m=(0.95, 0.0),
                yaw_rad=-math.pi / 2,
                top_z_m=1.25,
                size_m=(0.9, 0.4, 1.25),
                slide_m=[0.0, slide, 0.0],
            ),
            TrueFurniture(
                name="container",
                kind="container",
                center_xy_m=(0.25, 0.85),
                yaw_rad=0.0,
                top_z_m=0.5,
                size_m=(0.6, 0.4, 0.1),
                base_z_m=0.4,
            ),
        ],
    )


def _ball(name, xyz, tilt_deg=0.0, type_="rice_ball", yaw_deg=-90.0) -> TrueObject:
    """An item turned by ``yaw_deg`` (the store_stock shelf's slots: -90, their fronts out),
    then leaning by ``tilt_deg``."""
    t, y = math.radians(tilt_deg), math.radians(yaw_deg)
    lean = np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])
    turn = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    rot = (turn @ lean).tolist()
    return TrueObject(name=name, type=type_, position_m=tuple(xyz), rotation=rot, speed_m_s=0.0)


def test_the_evaluator_scores_slots_where_the_board_is(scene, layout) -> None:
    out = {(s.row, s.index): s for s in display_positions(layout, scene, slide_m=0.3)}
    s0, s1, s2 = out[(0, 3)], out[(0, 2)], out[(0, 1)]
    objects = [
        _ball("a", np.add(s0.world_xyz_m, [0.004, 0.0, 0.0])),  # 4 mm off: on it
        _ball("b", np.add(s1.world_xyz_m, [0.0, 0.015, 0.0])),  # 15 mm off: not
        _ball("c", s2.world_xyz_m, tilt_deg=30.0),  # leaning: not
        _ball("d", (0.25, 0.85, 0.45)),  # still in the container
        _ball("e", (0.3, 0.3, 0.02), tilt_deg=90.0),  # on the floor
    ]
    truth = _truth(objects, 0.3)
    got = score_slots(truth, layout, scene, [(0, 3), (0, 2), (0, 1)])
    assert [s.success for s in got] == [True, False, False]
    assert got[0].turn_deg == pytest.approx(0.0, abs=1e-9)
    assert got[0].distance_m == pytest.approx(0.004) and got[0].item == "a"
    assert got[2].tilt_deg == pytest.approx(30.0)
    # the same items with the board pushed back in are 0.3 m from their slots' new places
    assert not any(s.success for s in score_slots(_truth(objects, 0.0), layout, scene, [(0, 3)]))
    assert fallen(truth, layout, scene, "container") == ["c", "e"]
    # on its place but the other way round (its label to the shelf's inside): not displayed
    back = [_ball("a", s0.world_xyz_m, yaw_deg=90.0)]
    (reversed_,) = score_slots(_truth(back, 0.3), layout, scene, [(0, 3)])
    assert reversed_.turn_deg == pytest.approx(180.0) and not reversed_.success


def test_table_i_counts_grasps_by_how_many_and_times_trials() -> None:
    def o(i, req, n, slots, arm, placed, shown=True):
        return TransportOutcome(
            index=i,
            request=req,
            type="rice_ball",
            want=n,
            n=n,
            slots=slots,
            displayed=shown,
            arm_at_s=arm,
            placed_at_s=placed,
        )

    outcomes = [
        o(0, 0, 1, [(0, 4)], 10.0, 26.0),
        o(1, 1, 2, [(0, 2), (0, 3)], 30.0, 48.0),
        o(2, 2, 1, [(0, 1)], 50.0, 66.0),
        o(3, 2, 0, [], 0.0, 0.0, shown=False),  # planning gave up: no grasp
    ]
    scores = {
        "0:4": {"success": True},
        "0:3": {"success": True},
        "0:2": {"success": False},
        "0:1": {"success": True},
    }
    trial = TrialResult(
        trial=0, seed=0, outcomes=outcomes, scores=scores, fell=[], sim_s=70.0, wall_s=80.0
    )
    assert by_n([trial]) == {1: (2, 2), 2: (1, 0)}
    assert grasp_ok(trial, outcomes[0]) and not grasp_ok(trial, outcomes[1])
    assert trial_times([trial]) == [16.0, 18.0]  # request 2 had a failed transport


def test_a_trial_of_three_taken_one_at_a_time_counts_as_one_trial_of_three() -> None:
    def o(i, req, want, slot):
        return TransportOutcome(
            index=i, request=req, type="rice_ball", want=want, n=1, slots=[slot], displayed=True
        )

    # request 0 asked for 3 (three single grasps, all on their slots); request 1 for 2 (one
    # of its two off its slot)
    outcomes = [o(0, 0, 3, (0, 3)), o(1, 0, 2, (0, 2)), o(2, 0, 1, (0, 1))]
    outcomes += [o(3, 1, 2, (1, 3)), o(4, 1, 1, (1, 2))]
    scores = {k: {"success": True} for k in ("0:3", "0:2", "0:1", "1:3")}
    scores["1:2"] = {"success": False}
    trial = TrialResult(
        trial=0, seed=0, outcomes=outcomes, scores=scores, fell=[], sim_s=1.0, wall_s=1.0
    )
    assert by_request([trial]) == {2: (1, 0), 3: (1, 1)}
    assert by_n([trial]) == {1: (5, 4)}


def test_the_base_stands_before_the_container_and_the_shelf(scene, layout) -> None:
    cal = load_calibration(calibration_path("container_top"))
    site = stock_site(scene, layout, container_layout(scene), cal, 0.35)
    # the container at (0.25, 0.85): before its near long side, facing +y
    assert site.container_pose == pytest.approx((0.25, 0.85 - 0.63, math.pi / 2))
    # beside the shelf's front, facing along it (+y, towards the rows filled first): row 0's
    # line (board x -0.3) is the world's y = 0.3, the base 0.1 m back on the empty rows' side
    assert site.display_poses[0] == pytest.approx((0.95 - 0.70, 0.2, math.pi / 2))
    assert site.display_poses[5] == pytest.approx((0.25, -0.4, math.pi / 2))
    assert len(site.slots) == 24 and site.container_name == "container"
