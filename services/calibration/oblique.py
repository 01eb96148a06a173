"""Calibration grasps for the oblique-view correction (store paper II.B.3, stage 1).

The container's camera looks down from above its centre; an item off that centre is seen
partly from the side, so its measured centre shifts along the line from the camera's
centre, more the farther out it stands (outwards or inwards: which of its faces the camera
sees, and which its depth edges lose, decide; the fit says). The paper fits that error from
rice balls grasped beforehand at several places in the container. Here the grasp itself
says where a ball is: the gripper's two fingers are driven as one (the 2F-85's single
motor), so a ball taken in them sits midway between them, on the TCP's closing axis. Each
ball is taken, lifted 3 cm, set down again and let go by a few mm; the arm leaves the
camera's view and the camera measures the ball again: along the closing axis its true place
is the TCP's (the robot's own kinematics), its measured one the container detection's.
Across the closing axis the grasp says nothing; the radial model
(:func:`fit_oblique_along`) is fitted from the along-axis components.

The calibration set (:data:`OBLIQUE_SET`) stands rice balls upright at seven places, from
under the camera's centre to 0.2 m out, each with room around it for the open fingers;
``stowbot calibrate --grasps`` puts it in the container of the scene it runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import zenoh

from services.bus import keys
from services.bus.codec import NDArray
from services.bus.rpc import call
from services.calibration.correction import ObliqueCorrection
from services.calibration.rigid import CalibrationError
from services.calibration.robot import BusRobot, MoveFailed
from services.calibration.target import Site, top_down_tcp
from services.perception.container_layout import ContainerLayout
from services.perception.messages import ContainerItem, ContainerReply, ContainerRequest

# Where the calibration set's balls stand (the container's x along its columns, y across),
# upright and turned as the stock's are (their 36 mm thickness along x): under the camera's
# centre, 0.10 m out along the middle column, and four 0.20 m out towards the corners, as far
# out as the open fingers (38 mm either side of the TCP) stay clear of the end walls (the
# inside's half length is 0.24 m). The suction pad stands 90 mm off the gripper across its
# closing axis, turned towards the middle column (the container's y = 0), where no ball
# stands beside a grasped one.
OBLIQUE_SET = (
    (0.00, 0.00),
    (-0.10, 0.00),
    (0.10, 0.00),
    (-0.17, -0.11),
    (0.17, -0.11),
    (-0.17, 0.11),
    (0.17, 0.11),
)
OPEN_MARGIN_M = 0.03  # the fingers open this much wider than the ball measures
ABOVE_M = 0.10  # the TCP's approach height above the ball's top
LIFT_M = 0.03  # the held ball lifted off the floor and set down again
RELEASE_M = 0.006  # the fingers open this much wider than the ball to let it go
PAD_HALF_M = 0.0325  # the pads reach this far below the TCP
CLEAR_M = 0.008  # the palm stays this high above the ball, the pads' ends above the floor
MATCH_M = 0.03  # a ball measured after the grasp is the one grasped within this of the TCP


def with_oblique_set(data: dict, layout: ContainerLayout, container: str) -> dict:
    """A scene's data with the container's own items taken out and the calibration set put
    in, each ball of its nearest column's type (the layout's; its expiry that of a removed
    item of the type, if one had one)."""
    objects = data.get("objects", [])
    removed = [o for o in objects if o.get("support") == container]
    expiry = {o["type"]: o["expiry"] for o in removed if o.get("expiry")}
    kept = [o for o in objects if o.get("support") != container]
    for x, y in OBLIQUE_SET:
        col = min(layout.columns, key=lambda c: abs(c.baseline_m - y))
        item = {
            "type": col.type,
            "support": container,
            "pose": {"x_m": x, "y_m": y, "yaw_deg": 90},
            "posture": "default",
        }
        if col.type in expiry:
            item["expiry"] = expiry[col.type]
        kept.append(item)
    return {**data, "objects": kept}


@dataclass(frozen=True, kw_only=True)
class ObliqueGrasp:
    """One calibration grasp (UR base frame): where the camera measured the ball before and
    after, where the closed fingers put it, and the closing axis."""

    before_m: np.ndarray  # [3] measured before the grasp
    measured_m: np.ndarray  # [3] measured after it (the ball where the fingers left it)
    tcp_m: np.ndarray  # [3] the TCP as the fingers closed (its kinematics)
    axis: np.ndarray  # [2] the closing axis (unit)

    @property
    def error_m(self) -> float:
        """Measured minus true along the closing axis."""
        return float((self.measured_m[:2] - self.tcp_m[:2]) @ self.axis)


def fit_oblique_along(
    measured_xy_m: np.ndarray,
    true_along_m: np.ndarray,
    axes: np.ndarray,
    center_xy_m: tuple[float, float],
    degree: int = 1,
) -> ObliqueCorrection:
    """The radial correction e(r) = sum c_k r^k (k = 1..degree) from grasps that know each
    point's true place only along an axis: ``measured_xy_m`` [N, 2] where the camera put
    each, ``true_along_m`` [N] the true position along its unit ``axes`` [N, 2] (dotted with
    it). The correction moves a measured point by e(r) along its radial unit u, so the along-
    axis residual is (true - measured) . a = e(r) (u . a); least squares over the c_k."""
    meas = np.asarray(measured_xy_m, float)[:, :2]
    axes = np.asarray(axes, float)
    true_along = np.asarray(true_along_m, float)
    if not (len(meas) == len(axes) == len(true_along)):
        raise CalibrationError("measured points, axes and true positions differ in number")
    if not (1 <= degree <= 3):
        raise CalibrationError(f"degree must be 1, 2 or 3, got {degree}")
    d = meas - np.asarray(center_xy_m, float)
    r = np.linalg.norm(d, axis=1)
    unit = np.divide(d, r[:, None], out=np.zeros_like(d), where=r[:, None] > 1e-6)
    lever = np.einsum("ij,ij->i", unit, axes)  # how much of the radial shift the axis sees
    informative = np.abs(lever * r) > 0.02
    spread = float(np.ptp(r[informative])) if informative.any() else 0.0
    if informative.sum() < degree or (degree > 1 and spread < 0.02):
        raise CalibrationError(
            f"need {degree} or more calibration grasps away from the camera's centre along "
            f"their closing axis, got {int(informative.sum())}"
        )
    residual = true_along - np.einsum("ij,ij->i", meas, axes)
    basis = np.stack([lever * r ** (k + 1) for k in range(degree)], axis=1)
    coeffs, *_ = np.linalg.lstsq(basis, residual, rcond=None)
    corr = ObliqueCorrection(
        center_xy_m=(float(center_xy_m[0]), float(center_xy_m[1])),
        coefficients=tuple(float(c) for c in coeffs),
    )
    after = residual - basis @ coeffs
    return ObliqueCorrection(
        center_xy_m=corr.center_xy_m,
        coefficients=corr.coefficients,
        rms_before_m=float(np.sqrt(np.mean(residual**2))),
        rms_after_m=float(np.sqrt(np.mean(after**2))),
    )


def axis_center_xy(camera_to_world: np.ndarray, plane_z_m: float) -> np.ndarray:
    """Where the camera's optical axis meets the horizontal plane at ``plane_z_m``."""
    eye, forward = camera_to_world[:3, 3], camera_to_world[:3, 2]
    if abs(forward[2]) < 1e-3:
        raise CalibrationError("the camera looks sideways: its axis meets no floor")
    t = (plane_z_m - eye[2]) / forward[2]
    return (eye + t * forward)[:2]


def _pose(p: np.ndarray, r: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, p
    return m


@dataclass(kw_only=True)
class ObliqueRun:
    grasps: list[ObliqueGrasp]
    skipped: list[str]  # why a ball gave no grasp
    center_xy_m: np.ndarray  # the camera's axis on the floor (UR base frame)


class _Measurer:
    """The container query with the calibrated camera pose (world = the robot's, from its
    base pose): items in the UR base frame."""

    def __init__(self, session, layout, camera: str, c2w, w2b) -> None:
        self.session, self.key, self.w2b = session, keys.perception("container"), w2b
        self.req = ContainerRequest(layout=layout, camera=camera, camera_to_world=NDArray.of(c2w))

    def items(self) -> tuple[list[tuple[ContainerItem, np.ndarray]], float]:
        reply = call(self.session, self.key, self.req, ContainerReply, timeout_s=120.0)
        out = []
        for col in reply.columns:
            for it in col.items:
                p = self.w2b @ np.array([*it.centre_m, 1.0])
                out.append((it, p[:3]))
        floor = (self.w2b @ np.array([0.0, 0.0, reply.floor_height_m, 1.0]))[2]
        return out, float(floor)


def run_oblique(
    session: zenoh.Session,
    robot: BusRobot,
    site: Site,
    layout: ContainerLayout,
    camera_to_world: np.ndarray,
    *,
    grasps: int,
    move_s: float = 2.0,
    say: Callable[[str], None] = lambda m: None,
) -> ObliqueRun:
    """Up to ``grasps`` calibration grasps on the container's balls, farthest from the
    camera's centre first (where the error is largest; the robot already standing at the
    site, the arm clear of the camera's view). ``camera_to_world``: the calibrated camera in
    the odometry frame (fixed there: the robot maps what it measures into its base frame
    from where its base stands now, not from where it stood when calibrating)."""
    q = robot.still_joints()
    b2w = robot.arm_base_to_world(q)
    w2b = np.linalg.inv(b2w)
    measure = _Measurer(session, layout, site.camera.name, camera_to_world, w2b)
    clear = robot.tcp_to_world(q)  # where the arm waits while the camera looks
    items, floor_z = measure.items()
    if not items:
        raise CalibrationError("the container camera found no items for calibration grasps")
    floor_w = (b2w @ np.array([0.0, 0.0, floor_z, 1.0]))[2]
    center = (w2b @ np.array([*axis_center_xy(camera_to_world, floor_w), floor_w, 1.0]))[:2]
    # The closing axis along the container's x (its columns). top_down_tcp(a) puts the TCP's
    # z, on whose side the suction pad stands, against the direction a: a ball off the middle
    # column has the pad turned towards the middle; one on it, towards the robot.
    cx = np.array([math.cos(site.container_yaw_rad), math.sin(site.container_yaw_rad)])
    cy = np.array([-cx[1], cx[0]])
    axis_w = np.array([*cx, 0.0])
    away = site.container_center_xy_m - b2w[:2, 3]
    toward_robot = cy if cy @ away >= 0 else -cy  # `along` that turns the pad to the robot
    axis_b = (w2b[:3, :3] @ axis_w)[:2]
    order = sorted(items, key=lambda ip: -float(np.linalg.norm(ip[1][:2] - center)))
    done, skipped = [], []
    for n, (item, p) in enumerate(order[:grasps]):
        say(f"calibration grasp {n + 1} of {min(grasps, len(order))}")
        p_w = b2w @ np.array([*p, 1.0])
        across = float((p_w[:2] - site.container_center_xy_m) @ cy)
        along = toward_robot if abs(across) < 0.03 else math.copysign(1.0, across) * cy
        rot = top_down_tcp(math.atan2(along[1], along[0]))
        if abs(rot[:, 1] @ axis_w) < 0.99:  # the TCP's y is its closing axis
            raise CalibrationError("the grasp's closing axis is not the container's x")
        top_w = (b2w @ np.array([0.0, 0.0, floor_z + item.height_m, 1.0]))[2]
        palm = robot.model.gripper.palm_offset_m  # the palm's face above the TCP
        grip_z = max(top_w - palm + CLEAR_M, floor_w + PAD_HALF_M + CLEAR_M)
        opening = min(robot.model.gripper.max_opening_m, item.width_m + OPEN_MARGIN_M)
        above = _pose(np.array([p_w[0], p_w[1], top_w + ABOVE_M]), rot)
        at = _pose(np.array([p_w[0], p_w[1], grip_z]), rot)
        lifted = _pose(np.array([p_w[0], p_w[1], grip_z + LIFT_M]), rot)
        # Straight down from the waiting height and straight back up: a joint-space move
        # between the ball and the waiting pose sweeps the hand through the container.
        high = _pose(np.array([p_w[0], p_w[1], max(clear[2, 3], top_w + ABOVE_M)]), rot)
        stage = "opening"
        try:
            robot.gripper(opening)
            stage = "over it"
            robot.move_tcp(high, move_s)
            robot.move_line(high, above, move_s)
            stage = "down to it"
            robot.move_line(above, at, move_s)
            stage = "closing"
            if not robot.gripper(0.0).effector.holding:
                raise MoveFailed("the fingers closed on nothing")
            # Lifted, the ball hangs squeezed between the pads (its faces flat on them): its
            # centre on the TCP along the closing axis. Set down again, it stays there.
            stage = "lifting"
            robot.move_line(at, lifted, move_s / 2)
            robot.move_line(lifted, at, move_s / 2)
            tcp_b = (w2b @ robot.tcp_to_world(robot.still_joints()))[:3, 3]
            # Let go by a few mm only, leaving the ball standing where it was set down.
            stage = "letting go"
            robot.gripper(item.width_m + RELEASE_M)
            stage = "up"
            robot.move_line(at, high, move_s)
            stage = "out of view"
            robot.move_tcp(clear, move_s)
        except MoveFailed as exc:
            skipped.append(f"ball {n + 1} ({stage}): {exc}")
            # Open, straight up from wherever the hand stopped, then away.
            robot.gripper(opening)
            now = robot.tcp_to_world(robot.still_joints())
            up = now.copy()
            up[2, 3] = high[2, 3]
            robot.move_line(now, up, move_s)
            robot.move_tcp(clear, move_s)
            continue
        after, _ = measure.items()
        near = [(it, q_) for it, q_ in after if np.linalg.norm(q_[:2] - tcp_b[:2]) < MATCH_M]
        if not near:
            skipped.append(f"ball {n + 1}: not seen within {MATCH_M * 1000:.0f} mm of the grasp")
            continue
        _, m = min(near, key=lambda iq: float(np.linalg.norm(iq[1][:2] - tcp_b[:2])))
        done.append(ObliqueGrasp(before_m=p, measured_m=m, tcp_m=tcp_b, axis=axis_b))
    return ObliqueRun(grasps=done, skipped=skipped, center_xy_m=center)


def fit_run(run: ObliqueRun, degree: int = 1) -> ObliqueCorrection:
    """The oblique correction from a run's grasps (UR base frame)."""
    if not run.grasps:
        raise CalibrationError("no calibration grasp succeeded: " + "; ".join(run.skipped))
    meas = np.array([g.measured_m[:2] for g in run.grasps])
    axes = np.array([g.axis for g in run.grasps])
    true_along = np.array([g.tcp_m[:2] @ g.axis for g in run.grasps])
    c = run.center_xy_m
    return fit_oblique_along(meas, true_along, axes, (float(c[0]), float(c[1])), degree)
