"""The stock task's two-stage correction of a grasp target (store paper II.B.3).

1. The oblique-view centre error: a camera above the container sees an object off its axis
   partly from the side, so the measured centre shifts along the line from the camera's
   centre, more the farther out it is. Calibration grasps at several container positions
   give pairs (measured, where the grasp found the object); :func:`fit_oblique` regresses the
   radial component of their difference on the horizontal distance from the camera's centre
   (a polynomial through 0: no shift under the camera), :func:`ObliqueCorrection.apply`
   adds it back.
2. The clamp into the container's safe area: :func:`container_safe_area` shrinks the
   container's inside by the gripper's footprint (at the grasp's yaw) and a margin;
   :func:`SafeArea.clamp` moves a target outside it onto its inner boundary, so the whole
   gripper fits inside the walls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.calibration.rigid import CalibrationError


@dataclass(frozen=True, kw_only=True)
class ObliqueCorrection:
    """Radial shift e(r) = sum_k c_k r^k (k = 1..K) along the unit vector from
    ``center_xy_m`` (the camera's centre on the work plane, robot frame) to the point."""

    center_xy_m: tuple[float, float]
    coefficients: tuple[float, ...]  # c_1 .. c_K
    rms_before_m: float = 0.0  # the calibration grasps' error, uncorrected and corrected
    rms_after_m: float = 0.0

    def shift_m(self, r_m: np.ndarray) -> np.ndarray:
        r = np.asarray(r_m, float)
        return sum(c * r ** (k + 1) for k, c in enumerate(self.coefficients))

    def apply(self, xy_m: np.ndarray) -> np.ndarray:
        """Corrected points [..., 2] (or [..., 3]: z is kept)."""
        pts = np.array(xy_m, float)
        d = pts[..., :2] - np.asarray(self.center_xy_m)
        r = np.linalg.norm(d, axis=-1, keepdims=True)
        unit = np.divide(d, r, out=np.zeros_like(d), where=r > 1e-9)
        pts[..., :2] += unit * self.shift_m(r)
        return pts


def fit_oblique(
    measured_xy_m: np.ndarray,
    true_xy_m: np.ndarray,
    center_xy_m: tuple[float, float],
    degree: int = 1,
) -> ObliqueCorrection:
    """Least-squares radial correction from calibration grasps: ``measured_xy_m`` [N, 2]
    where the camera put each object, ``true_xy_m`` [N, 2] where the grasp found it."""
    meas = np.asarray(measured_xy_m, float)[:, :2]
    true = np.asarray(true_xy_m, float)[:, :2]
    if meas.shape != true.shape:
        raise CalibrationError(f"{len(meas)} measured points but {len(true)} grasped ones")
    if not (1 <= degree <= 3):
        raise CalibrationError(f"degree must be 1, 2 or 3, got {degree}")
    d = meas - np.asarray(center_xy_m, float)
    r = np.linalg.norm(d, axis=1)
    away = r > 1e-6
    spread = float(np.ptp(r[away])) if away.any() else 0.0
    if away.sum() < degree + 1 or spread < 1e-3:
        raise CalibrationError(
            f"need calibration grasps at {degree + 1} or more different distances from the "
            f"camera's centre, got {int(away.sum())} spanning {spread:.3f} m"
        )
    unit = d[away] / r[away, None]
    radial = np.einsum("ij,ij->i", true[away] - meas[away], unit)
    basis = np.stack([r[away] ** (k + 1) for k in range(degree)], axis=1)
    coeffs, *_ = np.linalg.lstsq(basis, radial, rcond=None)
    corr = ObliqueCorrection(
        center_xy_m=(float(center_xy_m[0]), float(center_xy_m[1])),
        coefficients=tuple(float(c) for c in coeffs),
    )
    after = corr.apply(meas)
    return ObliqueCorrection(
        center_xy_m=corr.center_xy_m,
        coefficients=corr.coefficients,
        rms_before_m=float(np.sqrt(np.mean(np.sum((true - meas) ** 2, axis=1)))),
        rms_after_m=float(np.sqrt(np.mean(np.sum((true - after) ** 2, axis=1)))),
    )


@dataclass(frozen=True, kw_only=True)
class SafeArea:
    """A rectangle in the work plane where the gripper's centre may go: centre, yaw of its
    axes, half extents along them (robot frame)."""

    center_xy_m: tuple[float, float]
    yaw_rad: float
    half_extents_m: tuple[float, float]

    def _local(self, xy: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        d = xy - np.asarray(self.center_xy_m)
        return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)

    def contains(self, xy_m: np.ndarray, tol_m: float = 1e-9) -> np.ndarray:
        loc = self._local(np.asarray(xy_m, float)[..., :2])
        return np.all(np.abs(loc) <= np.asarray(self.half_extents_m) + tol_m, axis=-1)

    def clamp(self, xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Targets [..., 2] (or [..., 3]: z kept) moved onto the area's inner boundary where
        they are outside it, and whether each was moved."""
        pts = np.array(xy_m, float)
        loc = self._local(pts[..., :2])
        h = np.asarray(self.half_extents_m)
        clamped = np.clip(loc, -h, h)
        moved = np.any(np.abs(clamped - loc) > 1e-12, axis=-1)
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        back = np.stack(
            [c * clamped[..., 0] - s * clamped[..., 1], s * clamped[..., 0] + c * clamped[..., 1]],
            -1,
        )
        pts[..., :2] = back + np.asarray(self.center_xy_m)
        return pts, moved


def footprint_half_extents(length_m: float, width_m: float, yaw_rad: float) -> tuple[float, float]:
    """Half extents along x and y of a ``length_m`` x ``width_m`` rectangle turned by
    ``yaw_rad`` (its bounding box)."""
    c, s = abs(math.cos(yaw_rad)), abs(math.sin(yaw_rad))
    a, b = length_m / 2, width_m / 2
    return c * a + s * b, s * a + c * b


def container_safe_area(
    *,
    center_xy_m: tuple[float, float],
    yaw_rad: float,
    inner_size_m: tuple[float, float],
    gripper_size_m: tuple[float, float],
    grasp_yaw_rad: float = 0.0,
    margin_m: float = 0.005,
) -> SafeArea:
    """Where the gripper's centre may go inside a container (inner size along its own x and
    y): the inside shrunk by half the gripper's footprint (``gripper_size_m``: along the
    closing axis with the fingers open, and across it) turned by ``grasp_yaw_rad`` relative
    to the container, and by ``margin_m``."""
    fx, fy = footprint_half_extents(*gripper_size_m, grasp_yaw_rad)
    hx = inner_size_m[0] / 2 - fx - margin_m
    hy = inner_size_m[1] / 2 - fy - margin_m
    if hx < 0 or hy < 0:
        raise CalibrationError(
            f"the gripper ({gripper_size_m[0] * 1000:.0f} x {gripper_size_m[1] * 1000:.0f} mm "
            f"at {math.degrees(grasp_yaw_rad):.0f} deg) does not fit in the container's inside "
            f"({inner_size_m[0] * 1000:.0f} x {inner_size_m[1] * 1000:.0f} mm)"
        )
    return SafeArea(
        center_xy_m=(float(center_xy_m[0]), float(center_xy_m[1])),
        yaw_rad=float(yaw_rad),
        half_extents_m=(hx, hy),
    )


def correct_target(
    xy_m: np.ndarray, oblique: ObliqueCorrection | None, area: SafeArea | None
) -> tuple[np.ndarray, bool]:
    """Both stages in order: the oblique correction, then the clamp; whether it clamped."""
    pts = np.array(xy_m, float)
    if oblique is not None:
        pts = oblique.apply(pts)
    if area is None:
        return pts, False
    out, moved = area.clamp(pts)
    return out, bool(np.any(moved))


def correct_world_points(
    points_world_m: np.ndarray, world_to_robot: np.ndarray, oblique: ObliqueCorrection | None
) -> np.ndarray:
    """Points [N, 3] measured in the world (odometry) frame with a calibrated camera, moved
    by the oblique correction (fitted in the robot frame ``world_to_robot`` maps into) and
    returned in the world frame."""
    pts = np.asarray(points_world_m, float).reshape(-1, 3)
    if oblique is None:
        return pts.copy()
    robot = pts @ world_to_robot[:3, :3].T + world_to_robot[:3, 3]
    robot = oblique.apply(robot)
    back = np.linalg.inv(world_to_robot)
    return robot @ back[:3, :3].T + back[:3, 3]
