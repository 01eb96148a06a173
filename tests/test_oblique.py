"""The oblique-view correction from calibration grasps (services/calibration/oblique.py): the
radial fit from along-axis truths on synthetic data, the calibration set put in a scene's
container, and the container query measuring with a calibrated camera pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.bus.codec import NDArray
from services.calibration.oblique import (
    OBLIQUE_SET,
    ObliqueGrasp,
    ObliqueRun,
    axis_center_xy,
    fit_oblique_along,
    fit_run,
    with_oblique_set,
)
from services.calibration.rigid import CalibrationError
from services.perception.container_layout import container_layout
from services.perception.messages import ContainerRequest
from services.world.spec import load_scene

CENTRE = np.array([-0.63, 0.0])


def _grasps(c1: float, noise_m: float = 0.0, seed: int = 0) -> ObliqueRun:
    """Balls at the calibration set's places (container x = UR base -y here), each seen
    ``c1`` times its distance farther out than it is, grasped along the container's x."""
    rng = np.random.default_rng(seed)
    axis = np.array([0.0, -1.0])
    grasps = []
    for x, y in OBLIQUE_SET:
        true = CENTRE + np.array([-y, -x])
        d = true - CENTRE
        seen = true + c1 * d + rng.normal(0, noise_m, 2)
        grasps.append(
            ObliqueGrasp(
                before_m=np.array([*seen, 0.0]),
                measured_m=np.array([*seen, 0.0]),
                tcp_m=np.array([*true, 0.05]),  # the fingers centred it where it was
                axis=axis,
            )
        )
    return ObliqueRun(grasps=grasps, skipped=[], center_xy_m=CENTRE)


def test_the_radial_error_is_recovered_from_along_axis_truths() -> None:
    run = _grasps(c1=0.015)
    corr = fit_run(run)
    # Measured = true + c1 d, so the correction pulls back by c1 / (1 + c1) of the distance.
    assert corr.coefficients[0] == pytest.approx(-0.015 / 1.015, rel=1e-6)
    assert corr.rms_after_m < 1e-9 < corr.rms_before_m
    far = run.grasps[-1]  # towards a corner, 0.17 m out along the axis: 2.6 mm off along it
    assert abs(far.error_m) == pytest.approx(0.015 * abs(OBLIQUE_SET[-1][0]), abs=1e-6)
    fixed = corr.apply(far.measured_m[:2])
    assert np.linalg.norm(fixed - far.tcp_m[:2]) < 1e-6  # across the axis too


def test_noise_leaves_the_fit_close_and_the_residual_at_the_noise() -> None:
    corr = fit_run(_grasps(c1=0.015, noise_m=0.0005, seed=3))
    assert corr.coefficients[0] == pytest.approx(-0.0148, abs=0.003)
    assert corr.rms_after_m < 0.0008 < corr.rms_before_m


def test_grasps_that_see_no_radial_shift_along_their_axis_are_refused() -> None:
    # Balls straight across the closing axis from the centre: their axis sees none of it.
    meas = np.array([[0.0, 0.1], [0.0, -0.1], [0.0, 0.0]])
    axes = np.tile([1.0, 0.0], (3, 1))
    with pytest.raises(CalibrationError, match="away from the camera's centre"):
        fit_oblique_along(meas, np.zeros(3), axes, (0.0, 0.0))
    with pytest.raises(CalibrationError, match="no calibration grasp"):
        fit_run(ObliqueRun(grasps=[], skipped=["ball 1: x"], center_xy_m=CENTRE))


def test_the_axis_meets_the_floor_under_a_tilted_camera() -> None:
    c2w = np.eye(4)
    c2w[:3, :3] = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]  # looking straight down
    c2w[:3, 3] = [0.25, 0.85, 1.45]
    assert axis_center_xy(c2w, 0.45) == pytest.approx([0.25, 0.85])
    tilt = math.radians(2.0)  # turned 2 deg about x: the axis lands 1 m * tan(2 deg) off
    r = np.array(
        [[1, 0, 0], [0, math.cos(tilt), -math.sin(tilt)], [0, math.sin(tilt), math.cos(tilt)]]
    )
    c2w[:3, :3] = r @ c2w[:3, :3]
    assert np.linalg.norm(axis_center_xy(c2w, 0.45) - [0.25, 0.85]) == pytest.approx(
        math.tan(tilt), rel=1e-6
    )


def test_the_calibration_set_replaces_the_containers_stock() -> None:
    spec = load_scene("store_stock")
    layout = container_layout(spec)
    data = {
        "objects": [
            {"type": "rice_ball", "support": "container", "expiry": "2026-12-19T22:00"},
            {"type": "juice", "support": "shelf"},
        ]
    }
    out = with_oblique_set(data, layout, "container")
    inside = [o for o in out["objects"] if o["support"] == "container"]
    assert (
        len(inside) == len(OBLIQUE_SET) and {"type": "juice", "support": "shelf"} in out["objects"]
    )
    # Each ball of its nearest column's type, turned as the stock stands.
    by_place = {(o["pose"]["x_m"], o["pose"]["y_m"]): o for o in inside}
    assert by_place[(0.17, -0.11)]["type"] == "rice_ball"
    assert by_place[(0.17, -0.11)]["expiry"] == "2026-12-19T22:00"
    assert by_place[(0.0, 0.0)]["type"] == "rice_ball_tuna"
    assert by_place[(-0.17, 0.11)]["type"] == "rice_ball_kelp"
    assert "expiry" not in by_place[(-0.17, 0.11)]  # none of its type was removed
    assert all(o["pose"]["yaw_deg"] == 90 for o in inside)
    # Room for the open fingers: 85 mm stroke plus two 12 mm fingers along x, no neighbour
    # within it on the same line.
    pts = np.array(list(by_place))
    for p in pts:
        same_line = pts[(np.abs(pts[:, 1] - p[1]) < 0.06) & (np.abs(pts[:, 0] - p[0]) > 0)]
        assert (np.abs(same_line[:, 0] - p[0]) > 0.085 / 2 + 0.012 + 0.018).all()


def test_a_container_request_refuses_a_camera_pose_that_is_not_rigid() -> None:
    layout = container_layout(load_scene("store_stock"))
    ContainerRequest(layout=layout, camera_to_world=NDArray.of(np.eye(4)))
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(ValueError, match="rigid"):
        ContainerRequest(layout=layout, camera_to_world=NDArray.of(bad))
    with pytest.raises(ValueError, match="finite"):
        ContainerRequest(layout=layout, camera_to_world=NDArray.of(np.full((4, 4), np.nan)))
    with pytest.raises(ValueError, match="4 x 4"):
        ContainerRequest(layout=layout, camera_to_world=NDArray.of(np.eye(3)))
