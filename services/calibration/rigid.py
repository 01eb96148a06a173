"""Rigid transforms from corresponding points (the store paper's eq. 2, P_ur = R P_cam + t)
and the averaging of rotations (its per-area orientation transform).

:func:`fit_rigid`: centroids of both point sets, the correlation matrix of the centred
points, R from its SVD (the last singular vector's sign corrected when the product would be
a reflection), t = c_robot - R c_cam; residuals per pair and their RMS.

:func:`average_rotations`: the elementwise mean of rotation matrices, re-orthonormalised by
SVD (the nearest rotation to the mean); :func:`orientation_transform` averages the relative
rotations R_robot R_cam^T of pairs of orientations, as the paper does per area and tier.

:func:`fit_rigid_tool_offset`: the same fit when the robot-side point is a marker carried on
the tool at an unknown offset (a target held in the gripper sits where the grasp left it):
the offset and (R, t) are found together, alternating the SVD fit with the least-squares
offset, which needs the tool's orientation to vary between the poses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_PAIRS = 5  # the paper's five pairs
# Points closer to a line than this fraction of their spread (second over first singular
# value of the centred points) leave the rotation about that line undetermined.
COLLINEAR_RATIO = 1e-3


class CalibrationError(ValueError):
    """Input a calibration cannot be computed from (too few pairs, degenerate points)."""


@dataclass(frozen=True, kw_only=True)
class RigidFit:
    """``robot = rotation @ camera + translation_m``, with the pairs' residuals."""

    rotation: np.ndarray  # [3, 3], det +1
    translation_m: np.ndarray  # [3]
    residuals_m: np.ndarray  # [N] |R p_cam + t - p_robot| per pair

    @property
    def rms_m(self) -> float:
        return float(np.sqrt(np.mean(self.residuals_m**2)))

    @property
    def max_m(self) -> float:
        return float(self.residuals_m.max())

    @property
    def matrix(self) -> np.ndarray:
        """The 4x4 transform (camera -> robot)."""
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = self.rotation, self.translation_m
        return m

    def apply(self, points_m: np.ndarray) -> np.ndarray:
        """Camera points [..., 3] in the robot frame."""
        return np.asarray(points_m, float) @ self.rotation.T + self.translation_m


def _points(name: str, points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise CalibrationError(f"{name} must be an [N, 3] array of points, got shape {p.shape}")
    if not np.isfinite(p).all():
        raise CalibrationError(f"{name} has a NaN or an infinite coordinate")
    return p


def check_spread(name: str, points: np.ndarray, min_pairs: int = MIN_PAIRS) -> None:
    """Refuse fewer than ``min_pairs`` points, or points on one line (or all in one place):
    the rotation about that line would be undetermined."""
    n = len(points)
    if n < min_pairs:
        raise CalibrationError(f"need at least {min_pairs} point pairs, got {n}")
    s = np.linalg.svd(points - points.mean(0), compute_uv=False)
    if s[0] < 1e-9:
        raise CalibrationError(f"the {name} are all at one place: no transform is determined")
    if s[1] < COLLINEAR_RATIO * s[0]:
        raise CalibrationError(
            f"the {name} lie on one line (spread across it {s[1] / s[0]:.1e} of the spread "
            "along it): the rotation about that line is undetermined; use points that span "
            "a plane or a volume"
        )


def _rotation_from_correlation(h: np.ndarray) -> np.ndarray:
    """For the correlation matrix H = sum p_cam p_robot^T = U S V^T: R = V diag(1, 1, d) U^T
    with d = det(V U^T), so that a reflection (d = -1) becomes the best proper rotation."""
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


def fit_rigid(camera_m: np.ndarray, robot_m: np.ndarray, *, min_pairs: int = MIN_PAIRS) -> RigidFit:
    """The rigid transform taking ``camera_m`` [N, 3] onto ``robot_m`` [N, 3] (least squares,
    SVD); raises :class:`CalibrationError` for fewer than ``min_pairs`` pairs, mismatched
    sets, or points on one line."""
    cam, rob = _points("camera points", camera_m), _points("robot points", robot_m)
    if len(cam) != len(rob):
        raise CalibrationError(f"{len(cam)} camera points but {len(rob)} robot points")
    check_spread("camera points", cam, min_pairs)
    check_spread("robot points", rob, min_pairs)
    c_cam, c_rob = cam.mean(0), rob.mean(0)
    h = (cam - c_cam).T @ (rob - c_rob)  # correlation matrix, 3x3
    r = _rotation_from_correlation(h)
    t = c_rob - r @ c_cam
    residuals = np.linalg.norm(cam @ r.T + t - rob, axis=1)
    return RigidFit(rotation=r, translation_m=t, residuals_m=residuals)


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """The rotation nearest a 3x3 matrix (Frobenius), by SVD, det +1."""
    u, _, vt = np.linalg.svd(np.asarray(m, float))
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


def average_rotations(rotations: np.ndarray) -> np.ndarray:
    """The mean of rotation matrices [K, 3, 3], re-orthonormalised by SVD."""
    rs = np.asarray(rotations, float)
    if rs.ndim != 3 or rs.shape[1:] != (3, 3) or len(rs) == 0:
        raise CalibrationError(f"need [K >= 1, 3, 3] rotations, got shape {rs.shape}")
    if not np.isfinite(rs).all():
        raise CalibrationError("a rotation has a NaN or an infinite entry")
    for i, r in enumerate(rs):
        if np.abs(r.T @ r - np.eye(3)).max() > 1e-3 or np.linalg.det(r) < 0:
            raise CalibrationError(f"rotation {i} is not a rotation matrix")
    mean = rs.mean(0)
    s = np.linalg.svd(mean, compute_uv=False)
    if s[-1] < 1e-3:
        raise CalibrationError(
            "the rotations are spread too far (some nearly opposite) to have a mean"
        )
    return nearest_rotation(mean)


def orientation_transform(camera_rot: np.ndarray, robot_rot: np.ndarray) -> np.ndarray:
    """The camera -> robot rotation from pairs of orientations of the same things: the mean of
    the relative rotations R_robot R_cam^T, re-orthonormalised (store paper II.C.3)."""
    cam, rob = np.asarray(camera_rot, float), np.asarray(robot_rot, float)
    if cam.shape != rob.shape:
        raise CalibrationError(f"{len(cam)} camera orientations but {len(rob)} robot ones")
    return average_rotations(rob @ np.transpose(cam, (0, 2, 1)))


def rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The angle of the rotation between two rotation matrices, degrees."""
    c = (np.trace(np.asarray(a).T @ np.asarray(b)) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


# --- a marker carried on the tool ----------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class ToolOffsetFit:
    fit: RigidFit  # camera -> robot, with the residuals at the estimated offset
    offset_m: np.ndarray  # [3] the marker in the tool frame
    observability: float  # smallest / largest singular value of the offset's equations
    iterations: int


# Below this the tool's orientations vary too little (a few degrees) for the offset.
MIN_OBSERVABILITY = 0.02


def _offset_equations(q: np.ndarray, mask: np.ndarray) -> np.ndarray:
    a = np.concatenate([np.tile(np.eye(3), (len(q), 1, 1)), -q[:, :, mask]], axis=2)
    return a.reshape(3 * len(q), -1)


def offset_observability(
    tool_to_robot: np.ndarray, free: tuple[bool, bool, bool] = (True, True, True)
) -> float:
    """How well the tool poses [N, 4, 4] tell a marker's offset on the tool (its ``free``
    components) from the transform's translation: the smallest over the largest singular
    value of the linear equations t - Q_i o = ... (0: not at all; the tool never turned)."""
    q = np.asarray(tool_to_robot, float)[:, :3, :3]
    s = np.linalg.svd(_offset_equations(q, np.asarray(free, bool)), compute_uv=False)
    return float(s[-1] / s[0])


def fit_rigid_tool_offset(
    camera_m: np.ndarray,
    tool_to_robot: np.ndarray,
    offset0_m: np.ndarray,
    *,
    free: tuple[bool, bool, bool] = (True, True, True),
    min_pairs: int = MIN_PAIRS,
    iterations: int = 200,
    tol_m: float = 1e-8,
) -> ToolOffsetFit:
    """Camera -> robot from marker points ``camera_m`` [N, 3] seen by the camera and the tool
    poses ``tool_to_robot`` [N, 4, 4] that carried the marker at one unknown offset in the
    tool frame (``offset0_m``: a first guess, e.g. the design's; the components not ``free``
    are kept as given). Minimises sum |R p_i + t - (P_i + Q_i o)|^2 over R, t and the free
    part of o by alternating the SVD fit (given o) and the linear least squares for (t, o)
    (given R); each step lowers the same sum.

    Raises :class:`CalibrationError` when the tool's orientations vary too little for the
    free offset to be found (it would trade off against t): turn the tool more, or give
    the offset (``free`` all False is the plain :func:`fit_rigid` at ``offset0_m``)."""
    cam = _points("camera points", camera_m)
    poses = np.asarray(tool_to_robot, float)
    if poses.shape != (len(cam), 4, 4):
        raise CalibrationError(f"need one [4, 4] tool pose per point, got shape {poses.shape}")
    mask = np.asarray(free, bool)
    q, p = poses[:, :3, :3], poses[:, :3, 3]
    o = np.asarray(offset0_m, float).reshape(3).copy()
    a = _offset_equations(q, mask)
    observability = offset_observability(poses, free)
    check_spread("camera points", cam, min_pairs)
    if mask.any() and observability < MIN_OBSERVABILITY:
        raise CalibrationError(
            f"the tool's orientation varies too little between the poses to find the marker's "
            f"offset on it (observability {observability:.3f} < {MIN_OBSERVABILITY}): turn "
            "the tool more between the poses, or give the offset"
        )
    fit = fit_rigid(cam, p + np.einsum("nij,j->ni", q, o), min_pairs=min_pairs)
    it = 0
    while mask.any() and it < iterations:
        it += 1
        fixed = np.einsum("nij,j->ni", q[:, :, ~mask], o[~mask])
        b = (p + fixed - cam @ fit.rotation.T).reshape(-1)
        sol, *_ = np.linalg.lstsq(a, b, rcond=None)  # t - Q_i o = P_i - R p_i
        o_new = o.copy()
        o_new[mask] = sol[3:]
        fit = fit_rigid(cam, p + np.einsum("nij,j->ni", q, o_new), min_pairs=min_pairs)
        moved = np.linalg.norm(o_new - o)
        o = o_new
        if moved < tol_m:
            break
    return ToolOffsetFit(fit=fit, offset_m=o, observability=observability, iterations=it)


def jackknife_spread_m(
    camera_m: np.ndarray,
    tool_to_robot: np.ndarray,
    offset0_m: np.ndarray,
    probes_camera_m: np.ndarray,
    *,
    free: tuple[bool, bool, bool] = (True, True, True),
) -> np.ndarray:
    """How far the fit's mapping of camera points ``probes_camera_m`` [K, 3] moves when one
    pair at a time is left out: the jackknife estimate of its standard error (3D, metres,
    per probe; sqrt((N - 1) / N * sum |x_i - mean|^2)). Needs one pair more than the fit."""
    cam = _points("camera points", camera_m)
    poses = np.asarray(tool_to_robot, float)
    probes = _points("probe points", probes_camera_m)
    n = len(cam)
    if n <= MIN_PAIRS:
        raise CalibrationError(f"a jackknife needs more than {MIN_PAIRS} pairs, got {n}")
    mapped = []
    for i in range(n):
        keep = np.arange(n) != i
        f = fit_rigid_tool_offset(cam[keep], poses[keep], offset0_m, free=free)
        mapped.append(f.fit.apply(probes))
    mapped = np.array(mapped)  # [N, K, 3]
    dev = mapped - mapped.mean(0)
    return np.sqrt((n - 1) / n * np.sum(dev**2, axis=(0, 2)))
