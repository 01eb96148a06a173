"""Calibration's plain functions: the SVD rigid fit (a known transform recovered within the
noise, a reflection turned into a rotation, too few and collinear points refused), rotation
averaging, the fit with an unknown marker offset on the tool, and the stock task's two-stage
correction (the oblique-view regression, the clamp into the container's safe area)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.calibration.correction import (
    container_safe_area,
    correct_target,
    fit_oblique,
    footprint_half_extents,
)
from services.calibration.rigid import (
    CalibrationError,
    average_rotations,
    fit_rigid,
    fit_rigid_tool_offset,
    jackknife_spread_m,
    nearest_rotation,
    orientation_transform,
    rotation_angle_deg,
)
from services.common.geometry import rpy_to_matrix


def _random_rotation(rng) -> np.ndarray:
    return nearest_rotation(rng.normal(size=(3, 3)))


def _pairs(rng, n: int, noise_m: float, r=None, t=None):
    r = _random_rotation(rng) if r is None else r
    t = rng.uniform(-1, 1, 3) if t is None else t
    cam = rng.uniform(-0.3, 0.3, (n, 3)) + [0, 0, 1.0]
    rob = cam @ r.T + t + rng.normal(0, noise_m, (n, 3))
    return cam, rob, r, t


@pytest.mark.parametrize(
    ("n", "noise_m"), [(5, 0.0), (5, 0.001), (20, 0.001), (200, 0.002)], ids=str
)
def test_svd_recovers_a_known_transform_within_the_noise(n: int, noise_m: float) -> None:
    rng = np.random.default_rng(n)
    cam, rob, r, t = _pairs(rng, n, noise_m)
    fit = fit_rigid(cam, rob)
    assert np.linalg.det(fit.rotation) == pytest.approx(1.0)
    if noise_m == 0:
        np.testing.assert_allclose(fit.rotation, r, atol=1e-9)
        np.testing.assert_allclose(fit.translation_m, t, atol=1e-9)
        assert fit.rms_m < 1e-9
        return
    # Translation at the points' centroid within a few noise sigmas / sqrt(n); rotation
    # within noise / (spread of the points) radians.
    c = cam.mean(0)
    err_at_centroid = np.linalg.norm(fit.apply(c) - (r @ c + t))
    assert err_at_centroid < 4 * noise_m * math.sqrt(3 / n)
    assert rotation_angle_deg(fit.rotation, r) < math.degrees(6 * noise_m / 0.17 / math.sqrt(n))
    # The residual RMS estimates the noise (3D: sqrt(3) sigma, fewer degrees of freedom).
    dof = max(1.0, (3 * n - 6) / (3 * n))
    assert fit.rms_m == pytest.approx(math.sqrt(3 * dof) * noise_m, rel=0.6)
    assert len(fit.residuals_m) == n
    np.testing.assert_allclose(
        fit.residuals_m, np.linalg.norm(fit.apply(cam) - rob, axis=1), atol=1e-12
    )


def test_coplanar_points_whose_naive_svd_is_a_reflection_give_the_rotation() -> None:
    """Points in one plane: the correlation matrix has rank 2, the sign of its third
    singular vector is free, and V U^T alone may be a mirror. The det correction gives the
    true rotation."""
    rng = np.random.default_rng(3)
    r_true = rpy_to_matrix((0.3, -0.2, 1.1))
    t_true = np.array([0.2, -0.4, 0.9])
    found_reflection = False
    for _ in range(50):
        cam = np.c_[rng.uniform(-0.2, 0.2, (6, 2)), np.zeros(6)]
        rob = cam @ r_true.T + t_true
        h = (cam - cam.mean(0)).T @ (rob - rob.mean(0))
        u, _, vt = np.linalg.svd(h)
        if np.linalg.det(vt.T @ u.T) < 0:
            found_reflection = True
            fit = fit_rigid(cam, rob)
            assert np.linalg.det(fit.rotation) == pytest.approx(1.0)
            np.testing.assert_allclose(fit.rotation, r_true, atol=1e-9)
            assert fit.rms_m < 1e-9
            break
    assert found_reflection  # (the case the correction is for did come up)


def test_mirrored_points_give_a_rotation_and_large_residuals() -> None:
    """Robot points that are a mirror image of the camera points (a sign error in one axis):
    the fit is still a proper rotation, and the residuals say the pairs do not agree."""
    rng = np.random.default_rng(4)
    cam = rng.uniform(-0.2, 0.2, (8, 3))
    rob = cam * [1, 1, -1]
    fit = fit_rigid(cam, rob)
    assert np.linalg.det(fit.rotation) == pytest.approx(1.0)
    assert fit.rms_m > 0.02


@pytest.mark.parametrize("n", [0, 1, 4], ids=lambda n: f"{n}_pairs")
def test_too_few_pairs_are_refused(n: int) -> None:
    rng = np.random.default_rng(5)
    cam, rob, *_ = _pairs(rng, max(n, 1), 0.0)
    with pytest.raises(CalibrationError, match=f"at least 5 point pairs, got {n}"):
        fit_rigid(cam[:n], rob[:n])


def test_collinear_and_coincident_points_are_refused() -> None:
    line = np.outer(np.linspace(0, 1, 7), [0.3, -0.1, 0.2]) + [0.1, 0.2, 1.0]
    with pytest.raises(CalibrationError, match="lie on one line"):
        fit_rigid(line, line + 0.5)
    same = np.tile([0.1, 0.2, 1.0], (6, 1))
    with pytest.raises(CalibrationError, match="all at one place"):
        fit_rigid(same, same)


def test_bad_shapes_and_values_are_refused() -> None:
    good = np.random.default_rng(6).uniform(size=(6, 3))
    with pytest.raises(CalibrationError, match=r"\[N, 3\]"):
        fit_rigid(good[:, :2], good[:, :2])
    with pytest.raises(CalibrationError, match="6 camera points but 5 robot points"):
        fit_rigid(good, good[:5])
    bad = good.copy()
    bad[2, 1] = np.nan
    with pytest.raises(CalibrationError, match="NaN"):
        fit_rigid(good, bad)


def test_average_of_rotations_is_the_rotation_they_scatter_around() -> None:
    rng = np.random.default_rng(7)
    centre = _random_rotation(rng)
    noisy = [centre @ rpy_to_matrix(rng.normal(0, math.radians(2), 3)) for _ in range(1000)]
    mean = average_rotations(np.array(noisy))
    assert np.linalg.det(mean) == pytest.approx(1.0)
    np.testing.assert_allclose(mean.T @ mean, np.eye(3), atol=1e-12)
    assert rotation_angle_deg(mean, centre) < 0.3  # 2 deg / sqrt(1000) per axis: 4.7 sigma
    # The paper's orientation transform: relative rotations R_robot R_cam^T averaged.
    cams = np.array([_random_rotation(rng) for _ in range(100)])
    robs = np.array([centre @ c @ rpy_to_matrix(rng.normal(0, 0.01, 3)) for c in cams])
    assert rotation_angle_deg(orientation_transform(cams, robs), centre) < 0.4  # 1 deg each
    with pytest.raises(CalibrationError, match="spread too far"):
        average_rotations(np.array([np.eye(3), np.diag([1.0, -1, -1])]))
    with pytest.raises(CalibrationError, match="not a rotation"):
        average_rotations(np.array([np.eye(3), np.diag([1.0, 1, -1])]))


def _tool_poses(rng, n: int, tilt_deg: float) -> np.ndarray:
    poses = np.tile(np.eye(4), (n, 1, 1))
    down = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0.0]]).T  # some fixed orientation
    for i in range(n):
        wobble = rpy_to_matrix(np.radians(rng.uniform(-tilt_deg, tilt_deg, 3)))
        poses[i, :3, :3] = wobble @ down
        poses[i, :3, 3] = rng.uniform([-0.2, 0.5, 0.6], [0.2, 0.8, 0.8])
    return poses


def test_the_fit_finds_an_unknown_marker_offset_on_the_tool() -> None:
    rng = np.random.default_rng(8)
    r, t = rpy_to_matrix((math.pi, 0.05, 1.5)), np.array([0.25, 0.85, 1.45])
    offset = np.array([0.004, -0.003, -0.152])
    poses = _tool_poses(rng, 10, 20.0)
    marker = poses[:, :3, 3] + np.einsum("nij,j->ni", poses[:, :3, :3], offset)
    cam = (marker - t) @ r  # robot = R cam + t
    cam += rng.normal(0, 0.0005, cam.shape)
    got = fit_rigid_tool_offset(cam, poses, np.array([0.0, 0.0, -0.15]))
    assert np.linalg.norm(got.offset_m - offset) < 0.0025  # 5 sigma
    # As good as the fit that knows the offset: 0.28 deg, here 0.75 m from the camera: 4 mm.
    known = fit_rigid(cam, marker)
    assert rotation_angle_deg(got.fit.rotation, r) < rotation_angle_deg(known.rotation, r) + 0.05
    assert np.linalg.norm(got.fit.translation_m - t) < 0.005
    assert got.fit.rms_m < 0.0015
    # The jackknife's standard error at the camera's origin and at a point among the pairs
    # is of the size of the actual errors (within a factor of 3 either way).
    probes = np.array([[0.0, 0.0, 0.0], (np.linalg.inv(r) @ (poses[:, :3, 3].mean(0) - t))])
    spread = jackknife_spread_m(cam, poses, np.array([0.0, 0.0, -0.15]), probes)
    truth = probes @ r.T + t
    actual = np.linalg.norm(got.fit.apply(probes) - truth, axis=1)
    assert np.all(spread > actual / 3) and np.all(spread < 3 * actual + 0.0005)
    # The design's offset alone (5 mm off) leaves residuals the joint fit removes.
    plain = fit_rigid(cam, poses[:, :3, 3] + poses[:, :3, :3] @ np.array([0.0, 0.0, -0.15]))
    assert plain.rms_m > 2 * got.fit.rms_m


def test_the_offset_fit_keeps_the_components_it_is_given() -> None:
    """Turns about one axis only (a tool kept pointing down): the offset along that axis is
    not observable, so it is given; the other two are found."""
    rng = np.random.default_rng(11)
    r, t = rpy_to_matrix((math.pi, 0.02, 1.5)), np.array([0.25, 0.85, 1.45])
    offset = np.array([-0.0141, 0.0012, -0.1508])
    poses = np.tile(np.eye(4), (8, 1, 1))
    down = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0.0]]).T
    for i in range(8):
        yaw = math.radians(rng.uniform(-60, 60))
        poses[i, :3, :3] = rpy_to_matrix((0, 0, yaw)) @ down  # turns about the approach
        poses[i, :3, 3] = rng.uniform([-0.2, 0.5, 0.6], [0.2, 0.8, 0.8])
    marker = poses[:, :3, 3] + np.einsum("nij,j->ni", poses[:, :3, :3], offset)
    cam = (marker - t) @ r + rng.normal(0, 0.0003, marker.shape)
    guess = np.array([offset[0], 0.0, -0.15])  # the height known, the rest a design guess
    with pytest.raises(CalibrationError, match="varies too little"):
        fit_rigid_tool_offset(cam, poses, guess)  # (all three: the height is not seen)
    got = fit_rigid_tool_offset(cam, poses, guess, free=(False, True, True))
    assert got.offset_m[0] == offset[0]
    np.testing.assert_allclose(got.offset_m[1:], offset[1:], atol=0.001)
    assert rotation_angle_deg(got.fit.rotation, r) < 0.2
    assert np.linalg.norm(got.fit.translation_m - t) < 0.003


def test_the_offset_fit_refuses_poses_that_never_turn_the_tool() -> None:
    rng = np.random.default_rng(9)
    poses = _tool_poses(rng, 8, 0.0)
    cam = rng.uniform(-0.2, 0.2, (8, 3))
    with pytest.raises(CalibrationError, match="varies too little"):
        fit_rigid_tool_offset(cam, poses, np.zeros(3))


# --- the two-stage correction ------------------------------------------------------------
def test_the_oblique_regression_recovers_a_radial_shift_and_corrects_it() -> None:
    """Measured centres pulled towards the camera's centre by 4% of their distance from
    it (plus 0.5 mm noise): the fit finds the slope and the correction removes the error."""
    rng = np.random.default_rng(10)
    centre = (0.25, 0.85)
    true = rng.uniform([0.05, 0.70], [0.45, 1.00], (12, 2))
    d = true - centre
    measured = true - 0.04 * d + rng.normal(0, 0.0005, true.shape)
    corr = fit_oblique(measured, true, centre)
    assert corr.coefficients[0] == pytest.approx(0.04 / 0.96, abs=0.005)
    assert corr.rms_before_m > 0.005 and corr.rms_after_m < 0.001
    fixed = corr.apply(measured)
    assert np.abs(fixed - true).max() < 0.002
    # Under the camera nothing moves; z is kept.
    np.testing.assert_allclose(corr.apply(np.array([*centre, 0.4])), [*centre, 0.4])


def test_the_oblique_regression_needs_grasps_at_several_distances() -> None:
    with pytest.raises(CalibrationError, match="different distances"):
        fit_oblique(np.array([[0.3, 0.85]]), np.array([[0.31, 0.85]]), (0.25, 0.85))
    ring = np.array([[0.35, 0.85], [0.15, 0.85], [0.25, 0.95], [0.25, 0.75]])
    with pytest.raises(CalibrationError, match="different distances"):
        fit_oblique(ring, ring * 1.01, (0.25, 0.85))


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0], ids=lambda y: f"container_yaw_{y:g}")
def test_targets_are_clamped_so_the_gripper_fits_inside_the_walls(yaw_deg: float) -> None:
    yaw = math.radians(yaw_deg)
    inner = (0.48, 0.34)  # the store's container: 0.5 x 0.36 outside, 10 mm walls
    gripper = (0.12, 0.06)  # palm: 120 mm along the closing axis, 60 mm across
    area = container_safe_area(
        center_xy_m=(0.25, 0.85), yaw_rad=yaw, inner_size_m=inner, gripper_size_m=gripper,
        grasp_yaw_rad=math.pi / 2, margin_m=0.005,
    )  # fmt: skip
    assert area.half_extents_m == pytest.approx((0.24 - 0.03 - 0.005, 0.17 - 0.06 - 0.005))
    c, s = math.cos(yaw), math.sin(yaw)

    def world(local):
        return np.array([0.25 + c * local[0] - s * local[1], 0.85 + s * local[0] + c * local[1]])

    inside = world((0.1, -0.05))
    out, moved = area.clamp(inside)
    assert not moved and np.allclose(out, inside)
    near_wall = world((0.235, 0.16))  # 5 mm and 10 mm from the inner walls
    out, moved = area.clamp(near_wall)
    assert moved and area.contains(out)
    # The gripper's footprint at the clamped centre stays inside the inner walls.
    back = np.array([[c, s], [-s, c]]) @ (out - [0.25, 0.85])
    fx, fy = footprint_half_extents(*gripper, math.pi / 2)
    assert abs(back[0]) + fx <= inner[0] / 2 and abs(back[1]) + fy <= inner[1] / 2
    np.testing.assert_allclose(back, [0.205, 0.105], atol=1e-9)  # onto the boundary
    # Both stages together; z kept.
    both, clamped = correct_target(np.array([*near_wall, 0.45]), None, area)
    assert clamped and both[2] == 0.45
    with pytest.raises(CalibrationError, match="does not fit"):
        container_safe_area(
            center_xy_m=(0, 0), yaw_rad=0, inner_size_m=(0.1, 0.05), gripper_size_m=gripper
        )
