"""The calibration file: ``calibration/<camera>.yaml`` (where the operator is, or the folder
``$STOWBOT_CALIBRATION_DIR`` names), what ``stowbot calibrate`` writes and the tasks read.

It holds, per area (the container, later shelf tiers), the camera -> robot transform (the
paper's P_ur = R P_cam + t, into the UR controller's base frame as the robot stood), the
point pairs it was fitted from with their residuals, the averaged orientation transform,
and the stock task's corrections when fitted; and, for the whole camera, where the robot
stood and the camera's pose in the robot's odometry frame derived from it.

Loading validates every field (a rotation must be one, residuals must match the pairs...)
and names file, line and field (:func:`services.common.yamlio.load_typed`); saving reads
the text back through the same checks before an atomic replace, so a bad calibration never
overwrites a good one.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import msgspec
import numpy as np
import yaml

from services.calibration.correction import ObliqueCorrection, SafeArea
from services.calibration.rigid import MIN_PAIRS
from services.common.yamlio import (
    FieldProblem,
    atomic_write_text,
    convert_typed,
    load_typed,
    parse_with_lines,
)

CALIBRATION_DIR_ENV = "STOWBOT_CALIBRATION_DIR"
VERSION = 1
Vec3 = tuple[float, float, float]


def calibration_path(camera: str) -> Path:
    """Where ``camera``'s calibration is read and written by default."""
    folder = os.environ.get(CALIBRATION_DIR_ENV)
    return (Path(folder) if folder else Path.cwd() / "calibration") / f"{camera}.yaml"


def _finite(name: str, *values: float) -> None:
    if not all(math.isfinite(v) for v in values):
        raise FieldProblem((name,), f"{name} must be finite numbers")


def _rotation(name: str, rows: list[list[float]]) -> np.ndarray:
    if len(rows) != 3 or any(len(row) != 3 for row in rows):
        shape = [len(row) for row in rows]
        raise FieldProblem((name,), f"{name} must be 3 rows of 3 numbers, got rows of {shape}")
    r = np.asarray(rows, float)
    _finite(name, *r.ravel())
    err = float(np.abs(r.T @ r - np.eye(3)).max())
    if err > 1e-6 or np.linalg.det(r) < 0:
        raise FieldProblem(
            (name,),
            f"{name} is not a rotation (orthonormality error {err:.1e}, det "
            f"{np.linalg.det(r):+.3f})",
        )
    return r


class Transform(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """p_to = rotation @ p_from + translation_m (rotation by rows)."""

    rotation: list[list[float]]
    translation_m: Vec3

    def __post_init__(self) -> None:
        _rotation("rotation", self.rotation)
        _finite("translation_m", *self.translation_m)

    @property
    def matrix(self) -> np.ndarray:
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = np.asarray(self.rotation), self.translation_m
        return m

    @classmethod
    def of(cls, matrix: np.ndarray) -> Transform:
        m = np.asarray(matrix, float)
        return cls(
            rotation=[[round(float(v), 12) for v in row] for row in m[:3, :3]],
            translation_m=tuple(round(float(v), 9) for v in m[:3, 3]),
        )


class PointPair(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    camera_m: Vec3  # the marker's centre as the camera measured it (camera frame)
    robot_m: Vec3  # where the robot had it (robot frame)
    residual_mm: float

    def __post_init__(self) -> None:
        _finite("camera_m", *self.camera_m)
        _finite("robot_m", *self.robot_m)
        if not (self.residual_mm >= 0 and math.isfinite(self.residual_mm)):
            raise FieldProblem(("residual_mm",), "residual_mm must be a number >= 0")


class ObliqueSpec(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """The oblique-view correction (services/calibration/correction.py ObliqueCorrection)."""

    center_xy_m: tuple[float, float]
    coefficients: list[float]  # radial shift = sum c_k r^k, k = 1..
    grasps: int = 0  # how many calibration grasps it was fitted from

    def correction(self) -> ObliqueCorrection:
        return ObliqueCorrection(
            center_xy_m=self.center_xy_m, coefficients=tuple(self.coefficients)
        )

    def __post_init__(self) -> None:
        _finite("center_xy_m", *self.center_xy_m)
        if self.grasps < 0:
            raise FieldProblem(("grasps",), f"grasps must be >= 0, got {self.grasps}")
        if not (1 <= len(self.coefficients) <= 3):
            raise FieldProblem(("coefficients",), "coefficients: 1 to 3 numbers")
        _finite("coefficients", *self.coefficients)


class SafeAreaSpec(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """Where the gripper's centre may go (correction.py SafeArea), in the area's robot frame."""

    center_xy_m: tuple[float, float]
    yaw_deg: float
    half_extents_m: tuple[float, float]

    def __post_init__(self) -> None:
        _finite("center_xy_m", *self.center_xy_m)
        _finite("yaw_deg", self.yaw_deg)
        if not all(h > 0 and math.isfinite(h) for h in self.half_extents_m):
            raise FieldProblem(("half_extents_m",), "half_extents_m must be positive")

    def area(self) -> SafeArea:
        return SafeArea(
            center_xy_m=self.center_xy_m,
            yaw_rad=math.radians(self.yaw_deg),
            half_extents_m=self.half_extents_m,
        )


class AreaCalibration(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    camera_to_robot: Transform
    pairs: list[PointPair]
    residual_rms_mm: float
    residual_max_mm: float
    orientation: list[list[float]] | None = None  # averaged relative rotations (II.C.3)
    oblique: ObliqueSpec | None = None
    safe_area: SafeAreaSpec | None = None

    def __post_init__(self) -> None:
        if len(self.pairs) < MIN_PAIRS:
            raise FieldProblem(
                ("pairs",), f"pairs: at least {MIN_PAIRS} point pairs, got {len(self.pairs)}"
            )
        res = np.array([p.residual_mm for p in self.pairs])
        rms = float(np.sqrt(np.mean(res**2)))
        if abs(rms - self.residual_rms_mm) > 0.01:
            raise FieldProblem(
                ("residual_rms_mm",),
                f"residual_rms_mm {self.residual_rms_mm} is not the pairs' RMS ({rms:.3f})",
            )
        if abs(float(res.max()) - self.residual_max_mm) > 0.01:
            raise FieldProblem(
                ("residual_max_mm",),
                f"residual_max_mm {self.residual_max_mm} is not the pairs' largest "
                f"({res.max():.3f})",
            )
        if self.orientation is not None:
            _rotation("orientation", self.orientation)


class BasePose(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    x_m: float
    y_m: float
    yaw_deg: float

    def __post_init__(self) -> None:
        _finite("x_m", self.x_m)
        _finite("y_m", self.y_m)
        _finite("yaw_deg", self.yaw_deg)


class CalibrationFile(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    camera: str
    scene: str
    robot_frame: str  # the frame the areas' transforms map into (the UR's base)
    base_pose: BasePose  # where the robot stood (odometry)
    camera_to_world: Transform  # the camera in the odometry frame, as seen from there
    areas: dict[str, AreaCalibration]
    marker_offset_tcp_m: Vec3 | None = None  # the target's marker in the TCP frame, as found
    version: int = VERSION
    created: str = ""

    def __post_init__(self) -> None:
        if self.version != VERSION:
            raise FieldProblem(("version",), f"version must be {VERSION}, got {self.version}")
        if not self.camera:
            raise FieldProblem(("camera",), "camera must name the camera")
        if not self.areas:
            raise FieldProblem(("areas",), "areas: at least one area")

    def world_to_robot(self, area: str) -> np.ndarray:
        """The odometry frame -> the area's robot frame, as the calibration has them (for
        the robot standing where it stood then: :attr:`base_pose`)."""
        if area not in self.areas:
            raise KeyError(f"no area {area!r} in the calibration (has {', '.join(self.areas)})")
        to_robot = self.areas[area].camera_to_robot.matrix
        return to_robot @ np.linalg.inv(self.camera_to_world.matrix)


def load_calibration(path: Path | str) -> CalibrationFile:
    return load_typed(path, CalibrationFile)


HEADER = """\
# Camera calibration written by `stowbot calibrate` (services/calibration/file.py): per area,
# the camera -> robot rigid transform (robot = R camera + t; R by rows, t in metres) fitted by
# SVD from the point pairs below, their residuals, and the corrections fitted for the area.
"""


def _plain(obj):
    if isinstance(obj, np.generic):  # numpy scalars as Python numbers
        return obj.item()
    raise NotImplementedError(f"cannot write {type(obj).__name__} to a calibration file")


def dump_calibration(cal: CalibrationFile) -> str:
    data = msgspec.to_builtins(cal, enc_hook=_plain)
    return HEADER + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)


def save_calibration(cal: CalibrationFile, path: Path | str) -> Path:
    """Validate by reading the text back through the loader's checks, then replace the file
    atomically (a failure leaves the old one as it was)."""
    path = Path(path)
    text = dump_calibration(cal)
    data, lines = parse_with_lines(text, str(path))
    if convert_typed(data, CalibrationFile, str(path), lines) != cal:
        raise ValueError("the calibration text does not read back to the same calibration")
    atomic_write_text(path, text)
    return path
