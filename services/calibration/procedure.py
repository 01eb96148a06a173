"""``stowbot calibrate``'s run, over the bus: the robot drives to the container's table, takes
the calibration bar, shows its marker to the fixed camera in a few poses over the container,
and puts it back. Each pose pairs the marker's centre measured from the camera's RGB-D pixels
with the robot's own forward kinematics of its TCP; the SVD fit (with the marker's offset on
the tool found alongside) gives the camera -> UR base transform."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import zenoh

from services.arm.messages import ArmReply
from services.bus import keys
from services.bus.messages import Ack, CaptureRequest, RGBDFrame
from services.bus.rpc import RpcError, call
from services.calibration.correction import SafeArea, container_safe_area
from services.calibration.marker import detector, find_marker
from services.calibration.rigid import (
    MIN_OBSERVABILITY,
    MIN_PAIRS,
    CalibrationError,
    ToolOffsetFit,
    fit_rigid_tool_offset,
    jackknife_spread_m,
    offset_observability,
    orientation_transform,
    rotation_angle_deg,
)
from services.calibration.robot import BusRobot, MoveFailed
from services.calibration.target import Site, TargetDesign, show_poses, top_down_tcp
from services.robots.description import RobotDescription

LIFT_M = 0.15  # above the bar's waiting place, on the way in and out
# The bar's frame in the TCP's as the design holds it (x along the bar = -TCP z, z up =
# -TCP x, y = -TCP y): the marker's axes are the bar's (its +z face).
MARKER_IN_TCP_ROT = np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]])


@dataclass(kw_only=True)
class CalibrationConfig:
    camera: str
    poses: int = 8
    frames_per_pose: int = 3
    move_duration_s: float = 2.5
    # The bar turned by up to this from pointing away from the arm and tilted about the
    # closing axis and along itself: the marker's offset on the tool (where the grasp left
    # the bar) is found from these turns. Where they tell its height in the grip too
    # little (at 0 tilt, or at 5 poses), the height is taken from where the TCP closed on
    # the bar as it lay on the table.
    yaw_deg: float = 60.0
    tilt_deg: float = 15.0

    def __post_init__(self) -> None:
        if self.poses < MIN_PAIRS:
            raise CalibrationError(f"--poses must be at least {MIN_PAIRS}, got {self.poses}")
        if not (1 <= self.frames_per_pose <= 30):
            raise CalibrationError(f"frames per pose must be 1-30, got {self.frames_per_pose}")


@dataclass(kw_only=True)
class PoseMeasurement:
    index: int
    marker_camera_m: np.ndarray  # mean of the frames' centres (camera frame)
    spread_mm: float  # the frames' centres' largest distance from their mean
    tcp_to_arm_base: np.ndarray  # the robot's FK, UR base frame
    marker_rotation_camera: np.ndarray  # PnP, the first frame's
    side_px: float
    frames_seen: int


@dataclass(kw_only=True)
class CalibrationResult:
    site: Site
    design: TargetDesign
    measurements: list[PoseMeasurement]
    missed: list[int]  # poses where no frame showed the marker
    fit: ToolOffsetFit
    arm_base_to_world: np.ndarray
    orientation: np.ndarray  # averaged relative rotations (camera -> UR base)
    # Jackknife standard errors (m) of the camera's position and of a point on the
    # container's floor under it, as mapped into the robot frame (None with 5 pairs).
    offset_free: tuple[bool, bool, bool] = (True, True, True)  # which were found (x, y, z)
    spread_camera_m: float | None = None
    spread_floor_m: float | None = None
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def camera_to_arm_base(self) -> np.ndarray:
        return self.fit.fit.matrix

    @property
    def camera_to_world(self) -> np.ndarray:
        return self.arm_base_to_world @ self.camera_to_arm_base

    @property
    def robot_points_m(self) -> np.ndarray:
        """The marker's centre per pose in the UR base frame, at the offset found."""
        return np.array(
            [m.tcp_to_arm_base[:3, :3] @ self.fit.offset_m + m.tcp_to_arm_base[:3, 3]
             for m in self.measurements]
        )  # fmt: skip

    def safe_area(self, model: RobotDescription) -> SafeArea:
        """The container's safe area for the gripper's centre (stage 2 of the stock task's
        correction) in the UR base frame, for a grasp at any yaw: the inside (from the
        scene file) shrunk by the palm's half diagonal and 5 mm."""
        box = self.site.container
        base_inv = np.linalg.inv(self.arm_base_to_world)
        c = base_inv @ np.array([*self.site.container_center_xy_m, 0.0, 1.0])
        base_yaw = math.atan2(self.arm_base_to_world[1, 0], self.arm_base_to_world[0, 0])
        length, width = model.gripper.palm_size_m
        diagonal = math.hypot(length, width)
        return container_safe_area(
            center_xy_m=(float(c[0]), float(c[1])),
            yaw_rad=self.site.container_yaw_rad - base_yaw,
            inner_size_m=(box.size_m[0] - 2 * box.wall_m, box.size_m[1] - 2 * box.wall_m),
            gripper_size_m=(diagonal, diagonal),
        )

    @property
    def orientation_vs_svd_deg(self) -> float:
        return rotation_angle_deg(self.orientation, self.fit.fit.rotation)


def wait_ready(session: zenoh.Session, camera: str, timeout_s: float = 240.0) -> None:
    """Until the arm service and the camera answer (the sim's first frame takes a while)."""
    deadline = time.monotonic() + timeout_s
    arm = cam = False
    while True:
        try:
            if not arm:
                call(session, keys.arm_skill("effector_state"), Ack(), ArmReply, timeout_s=5.0)
                arm = True
            if not cam:
                call(session, keys.camera_capture(camera), CaptureRequest(), RGBDFrame, 60.0)
                cam = True
            return
        except RpcError:
            pass
        except Exception:  # noqa: BLE001 - nobody serves the key yet, or a timeout
            pass
        if time.monotonic() > deadline:
            missing = [n for n, ok in (("arm", arm), (f"camera {camera}", cam)) if not ok]
            raise MoveFailed(f"no answer from {', '.join(missing)} within {timeout_s:g} s")
        time.sleep(0.5)


def _pose(p: np.ndarray, r: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, p
    return m


def _take_bar(robot: BusRobot, site: Site, cfg: CalibrationConfig) -> np.ndarray:
    """Take the bar; returns the TCP's pose (FK) as the fingers closed on it."""
    r = top_down_tcp(site.bar_yaw_rad)
    grip = np.array([*site.grip_xy_m, site.grip_z_m])
    robot.gripper(robot.model.gripper.max_opening_m)
    robot.move_tcp(_pose(grip + [0, 0, LIFT_M], r), cfg.move_duration_s)
    robot.move_tcp(_pose(grip, r), cfg.move_duration_s)
    state = robot.gripper(0.0).effector
    if state is None or not state.holding:
        raise MoveFailed("the gripper closed on nothing: the bar is not where it should wait")
    gripped = robot.tcp_to_world(robot.still_joints())
    robot.move_tcp(_pose(grip + [0, 0, LIFT_M], r), cfg.move_duration_s)
    return gripped


def _put_bar_back(robot: BusRobot, site: Site, cfg: CalibrationConfig) -> None:
    r = top_down_tcp(site.bar_yaw_rad)
    grip = np.array([*site.grip_xy_m, site.grip_z_m + 0.004])  # (let it down, not into it)
    robot.move_tcp(_pose(grip + [0, 0, LIFT_M], r), cfg.move_duration_s)
    robot.move_tcp(_pose(grip, r), cfg.move_duration_s)
    robot.gripper(robot.model.gripper.max_opening_m)
    robot.move_tcp(_pose(grip + [0, 0, LIFT_M], r), cfg.move_duration_s)


def _measure(
    session: zenoh.Session, cfg: CalibrationConfig, design: TargetDesign, aruco
) -> tuple[list, np.ndarray | None]:
    sightings = []
    for _ in range(cfg.frames_per_pose):
        frame = call(session, keys.camera_capture(cfg.camera), CaptureRequest(), RGBDFrame, 60.0)
        # (The frame's own camera_to_world is the sim's: a calibration does not use it.)
        s = find_marker(
            frame.rgb.numpy(),
            frame.depth_m.numpy(),
            frame.intrinsics.numpy(),
            dictionary=design.marker_dictionary,
            side_m=design.marker_side_m,
            aruco=aruco,
        )
        if s is not None:
            sightings.append(s)
    if not sightings:
        return [], None
    return sightings, np.mean([s.center_m for s in sightings], axis=0)


def run_calibration(
    session: zenoh.Session,
    model: RobotDescription,
    site: Site,
    cfg: CalibrationConfig,
    say: Callable[[str], None] = lambda message: None,
) -> CalibrationResult:
    """The whole calibration on a running stack (sim host, camera, arm service)."""
    design = TargetDesign.from_catalog()
    aruco = detector(design.marker_dictionary)
    robot = BusRobot(session, model)
    timings: dict[str, float] = {}
    t0 = time.monotonic()
    try:
        say("driving to the container's table")
        robot.drive(*site.base_pose)
        say("taking the calibration bar")
        gripped = _take_bar(robot, site, cfg)
        timings["setup_s"] = time.monotonic() - t0
        base = robot.arm_base_to_world(robot.joints())
        arm_xy = base[:2, 3]
        # The marker above the TCP: the bar's top where it lay, from the TCP's height then.
        offset0 = design.marker_in_tcp()
        offset0[0] = gripped[2, 3] - (site.grip_z_m + design.marker_z_m)
        measurements, missed = [], []
        t1 = time.monotonic()
        shown = show_poses(
            cfg.poses, site, arm_xy_m=arm_xy, yaw_deg=cfg.yaw_deg, tilt_deg=cfg.tilt_deg
        )
        for i, (goal, rot) in enumerate(shown):
            say(f"pose {i + 1} of {cfg.poses}")
            robot.move_tcp(_pose(goal - rot @ offset0, rot), cfg.move_duration_s)
            q = robot.still_joints()
            sightings, centre = _measure(session, cfg, design, aruco)
            if centre is None:
                missed.append(i)
                continue
            tcp = np.linalg.inv(base) @ robot.tcp_to_world(q)
            spread = max(float(np.linalg.norm(s.center_m - centre)) for s in sightings)
            measurements.append(
                PoseMeasurement(
                    index=i,
                    marker_camera_m=centre,
                    spread_mm=spread * 1000,
                    tcp_to_arm_base=tcp,
                    marker_rotation_camera=sightings[0].pnp_rotation,
                    side_px=sightings[0].side_px,
                    frames_seen=len(sightings),
                )
            )
        timings["poses_s"] = time.monotonic() - t1
        say("putting the bar back")
        _put_bar_back(robot, site, cfg)
    finally:
        robot.close()
    if len(measurements) < MIN_PAIRS:
        raise CalibrationError(
            f"the camera saw the marker in {len(measurements)} of {cfg.poses} poses; at "
            f"least {MIN_PAIRS} are needed"
        )
    cam = np.array([m.marker_camera_m for m in measurements])
    tools = np.array([m.tcp_to_arm_base for m in measurements])
    free = (True, True, True)
    if offset_observability(tools, free) < MIN_OBSERVABILITY:
        free = (False, True, True)  # the height from the grasp
    fit = fit_rigid_tool_offset(cam, tools, offset0, free=free)
    robot_rot = np.array([t[:3, :3] @ MARKER_IN_TCP_ROT for t in tools])
    camera_rot = np.array([m.marker_rotation_camera for m in measurements])
    spread = [None, None]
    if len(measurements) > MIN_PAIRS:
        floor = np.linalg.inv(base) @ np.array(
            [*site.container_center_xy_m, site.container_top_z_m - site.container.size_m[2], 1.0]
        )
        floor_cam = np.linalg.inv(fit.fit.matrix) @ floor
        probes = np.array([np.zeros(3), floor_cam[:3]])
        spread = [float(v) for v in jackknife_spread_m(cam, tools, offset0, probes, free=free)]
    timings["total_s"] = time.monotonic() - t0
    return CalibrationResult(
        site=site,
        design=design,
        measurements=measurements,
        missed=missed,
        fit=fit,
        arm_base_to_world=base,
        orientation=orientation_transform(camera_rot, robot_rot),
        offset_free=free,
        spread_camera_m=spread[0],
        spread_floor_m=spread[1],
        timings_s=timings,
    )
