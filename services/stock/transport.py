"""Where the hand goes for one transport of the stock task, and the URScript programs that take
it there (store paper II.B.3: the semi-static template of grasp, waypoint and display).

The grasp: top-down over the group the planner chose (:mod:`services.stock.grasp_plan`), the
closing axis along the container's columns, the TCP at the group's centroid (eq. 1) moved by
the two-stage correction (the oblique-view shift fitted by ``stowbot calibrate --grasps``,
then clamped to where both fingers fit inside the container: the paper's safe area) and by the
planner's finger shift. Its height: the suction pad stands 90 mm off the gripper across its
closing axis about as low as the TCP, over the next column or the container's wall, so the TCP
stays ``pad_clear_m`` above the tallest item seen and the wall's top; the fingers then hold the
items' upper part.

The display: the held items keep their height below the TCP, so the TCP goes to the slots'
centre at the board's height plus that drop; the closing axis along the row; the fingers open
by ``release_m`` only (the neighbours stand a finger's width away).

Poses are computed in the world (odometry) frame and handed to the arm in the UR's base frame,
where a URScript program's poses are, from where the base stands now.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.arm import urscript_templates as templates
from services.arm.kinematics import Chain
from services.arm.urscript import Pose
from services.calibration.correction import SafeArea, correct_world_points
from services.calibration.file import CalibrationFile
from services.calibration.target import top_down_tcp
from services.perception.container_layout import ContainerLayout
from services.robots.description import RobotDescription
from services.stock.grasp_plan import GraspLimits, GraspPlan
from services.world.display import Slot
from services.world.shelf_layouts import product_footprint


@dataclass(frozen=True, kw_only=True)
class TransportConfig:
    pad_clear_m: float = 0.010  # the TCP (and the pad beside it) above the tallest item
    wall_top_m: float = 0.09  # the container's walls above its floor
    above_m: float = 0.13  # the approach and lift, straight up (clears the walls and items)
    release_m: float = 0.006  # the fingers open this much wider than the items to let go
    drop_m: float = 0.003  # the items set down from this high above the board
    finger_width_m: float = 0.022  # a finger across its closing axis
    # The waypoint every transport passes, and the carry pose while the base drives: the hand
    # pointing down here (the base's forward, left, and the height; m), solved once.
    waypoint_m: tuple[float, float, float] = (0.23, -0.2, 1.05)


@dataclass(frozen=True, kw_only=True)
class Grasp:
    tcp: np.ndarray  # 4x4, world
    opening_m: float
    drop_m: float  # the TCP above the items' bottom
    corrected_m: float  # how far the two-stage correction moved the TCP (xy)
    clamped: bool  # the safe area's stage moved it
    front_y: float = 1.0  # the held items' fronts (labels) along the TCP's +y (1) or -y (-1)


def column_axis(layout: ContainerLayout) -> np.ndarray:
    """The container's x (its columns, the closing axis) in world x, y."""
    return layout.container.axes()[0]


def grasp_limits(layout: ContainerLayout, model: RobotDescription) -> GraspLimits:
    half = layout.container.inner_size_m[0] / 2
    assert model.gripper is not None
    return GraspLimits(max_opening_m=model.gripper.max_opening_m, walls_m=(-half, half))


def safe_area(layout: ContainerLayout, opening_m: float, cfg: TransportConfig) -> SafeArea:
    """Where the TCP may go (world) for both fingers, ``opening_m`` apart, to fit inside."""
    g = layout.container
    finger = GraspLimits.__dataclass_fields__["finger_m"].default
    return SafeArea(
        center_xy_m=tuple(g.centre_xy_m),
        yaw_rad=math.radians(g.yaw_deg),
        half_extents_m=(
            max(0.0, g.inner_size_m[0] / 2 - opening_m / 2 - finger),
            max(0.0, g.inner_size_m[1] / 2 - cfg.finger_width_m / 2),
        ),
    )


def grasp_pose(
    plan: GraspPlan,
    layout: ContainerLayout,
    floor_z_m: float,
    tallest_m: float,
    calibration: CalibrationFile | None,
    cfg: TransportConfig,
    area: str,
) -> Grasp:
    """The TCP closed on the plan's group (module docstring), world frame."""
    axis = column_axis(layout)
    raw = np.asarray(plan.centroid_m, float)
    centre = raw.copy()
    if calibration is not None:
        fitted = calibration.areas[area].oblique
        oblique = None if fitted is None else fitted.correction()
        centre = correct_world_points(raw, calibration.world_to_robot(area), oblique)[0]
    xy = centre[:2] + plan.tcp_offset_m * axis
    inside, moved = safe_area(layout, plan.opening_m, cfg).clamp(xy)
    z = floor_z_m + max(tallest_m, cfg.wall_top_m) + cfg.pad_clear_m
    # The closing axis along the columns, the TCP's y against the items' fronts (front_y -1):
    # place_pose turns the TCP's y against the slot's front, so they go down fronts out; where
    # that turns the hand half round between crate and shelf, the pick's carry move makes the
    # turn over the grasp, on its own.
    fronts = axis if layout.labels_toward == "+x" else -axis
    tcp = np.eye(4)
    tcp[:3, :3] = top_down_tcp(math.atan2(-fronts[0], fronts[1]))  # (its y: -fronts)
    tcp[:3, 3] = [inside[0], inside[1], z]
    return Grasp(
        tcp=tcp,
        opening_m=plan.opening_m,
        drop_m=z - floor_z_m,
        corrected_m=float(np.linalg.norm(inside - raw[:2] - plan.tcp_offset_m * axis)),
        clamped=bool(moved),
        front_y=-1.0,
    )


def place_pose(slots: list[Slot], grasp: Grasp, cfg: TransportConfig) -> np.ndarray:
    """The TCP as the held items stand on ``slots`` (consecutive in one row; world, the board
    pulled out as the slots were computed), ``grasp.drop_m`` above their bottom, the closing
    axis along the row (the items' thickness: their own y), turned so that their fronts look
    the slots' way (the slot's -y: an item put down the other way round shows the customer
    its back, and its label to the shelf's inside)."""
    xyz = np.mean([s.world_xyz_m for s in slots], axis=0)
    board_z = xyz[2] + product_footprint(slots[0].type).z_m[0]  # (the frame above the bottom)
    yaw = math.radians(slots[0].world_yaw_deg)
    front = np.array([math.sin(yaw), -math.cos(yaw)])  # the slot's -y
    tcp_y = grasp.front_y * front
    drop_m = grasp.drop_m
    tcp = np.eye(4)
    tcp[:3, :3] = top_down_tcp(math.atan2(tcp_y[0], -tcp_y[1]))  # (its y: tcp_y)
    tcp[:3, 3] = [xyz[0], xyz[1], board_z + drop_m + cfg.drop_m]
    return tcp


class ArmFrame:
    """World poses into the UR base frame of a URScript program, from the base joints."""

    def __init__(self, model: RobotDescription) -> None:
        ik = model.analytic_ik
        if ik is None:
            raise ValueError(f"{model.name} takes no URScript (not a UR arm)")
        self.mount = Chain.from_urdf(
            model.urdf_path(), model.root_link, ik.mount_link, list(model.base_joints)
        )

    def to_base(self, world: np.ndarray, q: dict[str, float]) -> Pose:
        base, _ = self.mount.fk(q)
        return Pose.from_matrix(np.linalg.inv(base) @ np.asarray(world, float))


def carry_pose(grasp: Grasp, place: np.ndarray, cfg: TransportConfig) -> np.ndarray:
    """The TCP lifted ``above_m`` over the grasp, turned as ``place`` (world): where the pick
    turns the hand about the vertical, on its own, before the waypoint."""
    pose = np.array(place, float)
    pose[:3, 3] = grasp.tcp[:3, 3] + [0.0, 0.0, cfg.above_m]
    return pose


def pick_program(
    grasp: Pose, carry: Pose, opening_m: float, waypoint: list[float], cfg: TransportConfig
) -> str:
    return templates.render(
        templates.STOCK_PICK,
        grasp=grasp,
        above_m=cfg.above_m,
        open_m=opening_m,
        carry=carry,
        waypoint=waypoint,
    )


def high_m(place_world: np.ndarray, cfg: TransportConfig) -> float:
    """How far over the place (world) the hand comes in: at the waypoint's height."""
    return max(cfg.above_m, cfg.waypoint_m[2] - float(place_world[2, 3]))


def place_program(
    place: Pose, high: float, release_m: float, waypoint: list[float], cfg: TransportConfig
) -> str:
    """``high``: over the place at the carry's height (:func:`high_m`)."""
    return templates.render(
        templates.STOCK_PLACE,
        place=place,
        high_m=high,
        above_m=cfg.above_m,
        release_m=release_m,
        waypoint=waypoint,
    )


def render_waypoint(waypoint: list[float]) -> str:
    return templates.render(templates.TO_WAYPOINT, waypoint=waypoint)
