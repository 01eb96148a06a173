"""The marker pipeline's stages (services/perception/markers.py) on synthetic data: PnP of a
projected square, detection in a synthetic frame, DBSCAN dropping a burst of false
detections, the 2-sigma filter dropping a flipped pose, eq. 3 finding a product by its second
marker, the most frontal marker chosen; and the request's checks."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.bus.codec import NDArray
from services.perception.markers import (
    MarkerConfig,
    ProductMarker,
    Sighting,
    choose_pose,
    detect,
    estimate_products,
    expected_rotation,
    facing,
    marker_to_camera,
    preprocess,
    refine_corners,
    robust_pose,
    sightings_in_frame,
)
from services.perception.messages import MarkerOnProduct, MarkersRequest, ProductMarkers

K = np.array([[2300.0, 0, 720], [0, 2300.0, 540], [0, 0, 1]])
RNG = np.random.default_rng(7)


def _pose(rotvec_deg=(0, 0, 0), t=(0, 0, 0)) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_rotvec(np.deg2rad(rotvec_deg)).as_matrix()
    pose[:3, 3] = t
    return pose


def _project(pose: np.ndarray, pts: np.ndarray) -> np.ndarray:
    cam = pts @ pose[:3, :3].T + pose[:3, 3]
    uv = cam @ K.T
    return uv[:, :2] / uv[:, 2:]


# A marker 0.6 m before the camera, turned 40 deg about its vertical axis (the paper's test).
SEEN = _pose((0, 180 + 40, 0), (0.02, -0.01, 0.6)) @ _pose((0, 0, 180))


def test_the_square_pnp_recovers_a_projected_markers_pose() -> None:
    h = 0.004
    square = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
    pose = marker_to_camera(_project(SEEN, square), 0.008, K)
    assert np.allclose(pose[:3, 3], SEEN[:3, 3], atol=1e-6)
    assert np.allclose(pose[:3, :3], SEEN[:3, :3], atol=1e-5)
    to_camera = -SEEN[:3, 3] / np.linalg.norm(SEEN[:3, 3])
    assert facing(pose) == pytest.approx(SEEN[:3, 2] @ to_camera)
    assert 35 < np.degrees(np.arccos(facing(pose))) < 40  # 40 deg turned, a little off-axis


def _synthetic_frame(pose: np.ndarray, side_m: float, marker_id: int) -> np.ndarray:
    """A grey frame with one 6x6 marker (and its white quiet zone) warped to ``pose``."""
    px = 240
    img = cv2.aruco.generateImageMarker(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250), marker_id, px
    )
    border = px // 6
    img = cv2.copyMakeBorder(img, border, border, border, border, cv2.BORDER_CONSTANT, value=255)
    s = side_m * (1 + 2 / 6) / 2
    quad = _project(pose, np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]]))
    e = img.shape[0] - 0.5  # OpenCV's pixel centres are integers: an image's edge at -0.5
    src = np.float32([[-0.5, -0.5], [e, -0.5], [e, e], [-0.5, e]])
    # Drawn 8 times finer and averaged down, as a lens integrates light over each pixel.
    ss = 8
    fine = (quad + 0.5) * ss - 0.5
    warp = cv2.getPerspectiveTransform(src, fine.astype(np.float32))
    big = cv2.warpPerspective(img, warp, (1440 * ss, 1080 * ss), borderValue=90)
    frame = cv2.resize(big, (1440, 1080), interpolation=cv2.INTER_AREA)
    return np.dstack([frame] * 3)


def test_a_marker_in_a_frame_is_found_and_posed_in_the_world() -> None:
    marker = ProductMarker(
        product="juice_8",
        dictionary="DICT_6X6_250",
        marker_id=17,
        side_m=0.008,
        in_object=_pose(t=(0, -0.02, 0.0)),
    )
    camera_to_world = _pose((10, 0, 0), (1.0, 2.0, 0.5))
    frame = _synthetic_frame(SEEN, 0.008, 17)
    seen = sightings_in_frame(frame, K, camera_to_world, 0.0, [marker])
    assert len(seen.sightings) == 1 and not seen.unknown
    truth = camera_to_world @ SEEN
    error_mm = 1e3 * np.linalg.norm(seen.sightings[0].marker_to_world[:3, 3] - truth[:3, 3])
    assert error_mm < 5.0  # one frame, a 25 px marker at 0.6 m and 40 deg
    # An id no product asked for carries is counted, not located.
    other = ProductMarker(**{**marker.__dict__, "marker_id": 3})
    assert len(sightings_in_frame(frame, K, camera_to_world, 0.0, [other]).unknown) == 1


def _series(n: int, pos_sd_m: float, ang_sd_deg: float, center=(0.5, 0.1, 0.8)) -> np.ndarray:
    poses = []
    for _ in range(n):
        poses.append(
            _pose(RNG.normal(0, ang_sd_deg, 3), np.asarray(center) + RNG.normal(0, pos_sd_m, 3))
        )
    return np.stack(poses)


def test_dbscan_drops_a_burst_of_false_detections() -> None:
    good = _series(30, 0.0007, 0.3)
    # Three sudden false detections, each on its own, 2-6 cm off.
    burst = np.stack(
        [
            _pose(t=np.array([0.5, 0.1, 0.8]) + d)
            for d in ((0.03, 0, 0), (0, 0.06, 0), (0, 0, -0.02))
        ]
    )
    poses = np.concatenate([good, burst])
    clustered = robust_pose(poses, angle_filter=False)
    assert clustered.kept[:30].all() and not clustered.kept[30:].any()
    est = robust_pose(poses)  # the angles' 2 sigma then drop ~5% per angle of the good ones
    assert est.kept[:30].sum() >= 22 and not est.kept[30:].any()
    assert 1e3 * np.linalg.norm(est.pose[:3, 3] - [0.5, 0.1, 0.8]) < 0.5
    # Without the clustering the burst drags the mean by millimetres.
    naive = robust_pose(poses, cluster=False, angle_filter=False)
    assert 1e3 * np.linalg.norm(naive.pose[:3, 3] - [0.5, 0.1, 0.8]) > 2.0


def test_the_two_sigma_filter_drops_a_flipped_pose() -> None:
    poses = _series(25, 0.0005, 0.4)
    flipped = poses[0].copy()
    flipped[:3, :3] = flipped[:3, :3] @ Rotation.from_rotvec(np.deg2rad([0, 35, 0])).as_matrix()
    poses = np.concatenate([poses, flipped[None]])
    est = robust_pose(poses)
    assert not est.kept[-1]  # same place, so DBSCAN keeps it: the angles drop it
    angle = Rotation.from_matrix(est.pose[:3, :3]).magnitude()
    assert np.degrees(angle) < 0.5
    naive = robust_pose(poses, angle_filter=False)
    assert np.degrees(Rotation.from_matrix(naive.pose[:3, :3]).magnitude()) > 1.0


def test_isolated_positions_only_give_no_pose() -> None:
    poses = np.stack([_pose(t=(0.1 * i, 0, 0)) for i in range(4)])
    with pytest.raises(ValueError, match="within 5 mm"):
        robust_pose(poses)


def _marker(product: str, marker_id: int, in_object: np.ndarray) -> ProductMarker:
    return ProductMarker(
        product=product,
        dictionary="DICT_6X6_250",
        marker_id=marker_id,
        side_m=0.008,
        in_object=in_object,
    )


def test_eq3_locates_a_product_by_its_second_marker() -> None:
    product_to_world = _pose((0, 0, 30), (0.9, -0.1, 0.45))
    front = _marker("sandwich_6", 1, _pose((90, 0, 0), (0, -0.03, 0)))
    # Only its front marker is seen (the top one, id 0, is hidden under the board above).
    seen = [
        Sighting(
            stamp_s=0.1 * i,
            marker=front,
            marker_to_world=product_to_world @ front.in_object,
            facing=0.9,
        )
        for i in range(5)
    ]
    found, failed = estimate_products(seen)
    assert not failed and [f.product for f in found] == ["sandwich_6"]
    assert found[0].marker is front
    assert np.allclose(found[0].product_to_world, product_to_world, atol=1e-9)


def test_the_marker_facing_the_camera_most_directly_is_chosen() -> None:
    product_to_world = _pose(t=(0.9, 0.0, 0.45))
    a, b = _marker("p", 0, _pose()), _marker("p", 1, _pose((90, 0, 0)))
    seen = [
        Sighting(stamp_s=t, marker=m, marker_to_world=product_to_world @ m.in_object, facing=f)
        for t in (0.0, 0.1, 0.2)
        for m, f in ((a, 0.5), (b, 0.95))
    ]
    found, _ = estimate_products(seen)
    assert found[0].marker is b and found[0].sightings == 3 and found[0].frames == 3


def test_a_markers_request_is_checked() -> None:
    marker = MarkerOnProduct(
        dictionary="DICT_6X6_250", marker_id=1, side_m=0.008, in_object=NDArray.of(np.eye(4))
    )
    product = ProductMarkers(name="a", type="juice", markers=[marker])
    MarkersRequest(products=[product])
    with pytest.raises(ValueError, match="at least one product"):
        MarkersRequest(products=[])
    with pytest.raises(ValueError, match="given twice"):
        MarkersRequest(products=[product, ProductMarkers(name="b", type="juice", markers=[marker])])
    with pytest.raises(ValueError, match="window_s"):
        MarkersRequest(products=[product], window_s=-1.0)
    with pytest.raises(ValueError, match="rigid|finite"):
        bad = np.eye(4)
        bad[0, 0] = np.nan
        MarkerOnProduct(
            dictionary="DICT_6X6_250", marker_id=1, side_m=0.008, in_object=NDArray.of(bad)
        )
    with pytest.raises(ValueError, match="ArUco dictionary"):
        MarkerOnProduct(
            dictionary="DICT_9X9_5", marker_id=1, side_m=0.008, in_object=NDArray.of(np.eye(4))
        )
    assert MarkerConfig().dbscan_eps_m == 0.005 and MarkerConfig().dbscan_min_samples == 2


def test_edge_fitted_corners_lie_nearer_the_true_square_than_arucos() -> None:
    frame = _synthetic_frame(SEEN, 0.008, 17)
    gray = preprocess(frame[..., 0])
    (det,) = detect(gray, ["DICT_6X6_250"])
    h = 0.004
    truth = _project(SEEN, np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]]))
    before = np.linalg.norm(det.corners_px - truth, axis=1).mean()
    after = np.linalg.norm(refine_corners(gray, det.corners_px) - truth, axis=1).mean()
    assert after < 0.75 * before, (before, after)


def test_of_a_squares_two_poses_what_is_known_of_the_product_decides_when_they_fit_alike() -> None:
    # A front marker (the product's z is the marker's y), the camera level looking along +y.
    marker = _marker("p", 0, _pose((90, 0, 0)))
    camera_to_world = _pose((-90, 0, 0))
    truth = _pose((0, 0, 5), (0.0, 0.6, 0.0))  # the product, turned 5 deg
    in_camera = np.linalg.inv(camera_to_world) @ truth @ marker.in_object
    # Its mirror pose: turned 60 deg the other way about the vertical, and one tipped 12 deg.
    turned = np.linalg.inv(camera_to_world) @ (truth @ _pose((0, 0, -60))) @ marker.in_object
    tipped = np.linalg.inv(camera_to_world) @ (truth @ _pose((12, 0, 0))) @ marker.in_object
    config = MarkerConfig()
    # The wrong one reprojects a little better: the shelf's front (the product faces -y) decides.
    shelf = expected_rotation((0.0, -1.0))
    assert (
        choose_pose([(turned, 0.04), (in_camera, 0.05)], marker, camera_to_world, config, shelf)
        is in_camera
    )
    # Without it, "upright" tells a tipped pose, not a turned one (reprojection decides that).
    assert (
        choose_pose([(tipped, 0.04), (in_camera, 0.05)], marker, camera_to_world, config)
        is in_camera
    )
    assert (
        choose_pose([(turned, 0.04), (in_camera, 0.05)], marker, camera_to_world, config) is turned
    )
    # Far apart in reprojection, the better one stands; ratio 1: always the better one.
    assert (
        choose_pose([(turned, 0.01), (in_camera, 0.5)], marker, camera_to_world, config, shelf)
        is turned
    )
    strict = MarkerConfig(ambiguity_ratio=1.0)
    assert (
        choose_pose([(turned, 0.04), (in_camera, 0.05)], marker, camera_to_world, strict, shelf)
        is turned
    )
    with pytest.raises(ValueError, match="horizontal direction"):
        expected_rotation((0.0, 0.0))
