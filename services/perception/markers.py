"""Products located by their ArUco markers (store paper II.C.2): plain functions on pixels.

Per frame: a Gaussian filter, then sharpening; OpenCV's ArUco detector with sub-pixel corner
refinement; each marker's pose by the square-marker PnP (``SOLVEPNP_IPPE_SQUARE``); the
product's pose through the marker's predefined offset on it (eq. 3: R_B = R_A R_offset,
t_B = t_A + R_A t_offset), so that any visible marker gives the product. Over a window of
frames (3 s in the paper): the marker that faces the camera most directly is chosen; DBSCAN on
its positions (eps 5 mm, 2 samples) drops sudden false detections; its angles are kept within
mean +- 2 sigma; the mean of what is left is the product's pose.

Frames: a marker's frame is OpenCV's (x right, y up as it reads, z out of its face); poses
are 4 x 4 ``a_to_b`` matrices (a point in a, to b); the camera frame is OpenCV's.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.ndimage import map_coordinates
from scipy.spatial.transform import Rotation
from sklearn.cluster import DBSCAN

from services.perception.messages import ProductMarkers


@dataclass(frozen=True, kw_only=True)
class MarkerConfig:
    blur_sigma_px: float = 0.8  # the Gaussian filter before detection (0: none)
    sharpen: float = 1.0  # unsharp-mask amount after it (0: none)
    dbscan_eps_m: float = 0.005  # paper: 5 mm, above the error, below the products' spacing
    dbscan_min_samples: int = 2  # paper: 2, so an isolated false detection is noise
    angle_sigmas: float = 2.0  # paper: mean +- 2 sigma
    refine_edges: bool = True  # corners from lines fitted to the border's edges (below)
    # A small square's PnP has two poses that explain its corners almost equally (the marker
    # tilted one way or the other about the line of sight: at 600 mm and 40 deg a 6 mm
    # marker's two reproject within 0.05 px of each other, 80 deg apart). When the second's
    # reprojection error is within this factor of the first's, what is known of the product
    # decides (see :func:`choose_pose`). 1: always the better reprojection.
    ambiguity_ratio: float = 3.0


@dataclass(frozen=True, kw_only=True)
class ProductMarker:
    """A marker a product carries, as the product table gives it."""

    product: str
    dictionary: str
    marker_id: int
    side_m: float
    in_object: np.ndarray  # 4 x 4: the marker's frame in the product's frame

    @property
    def key(self) -> tuple[str, int]:
        return self.dictionary, self.marker_id


def markers_of(products: Iterable[ProductMarkers]) -> list[ProductMarker]:
    """Every marker the products of a request carry, by product."""
    return [
        ProductMarker(
            product=p.name,
            dictionary=m.dictionary,
            marker_id=m.marker_id,
            side_m=m.side_m,
            in_object=m.in_object.numpy(),
        )
        for p in products
        for m in p.markers
    ]


@dataclass(frozen=True, kw_only=True)
class Detection:
    dictionary: str
    marker_id: int
    corners_px: np.ndarray  # float32 [4, 2]: top-left, top-right, bottom-right, bottom-left


@dataclass(frozen=True, kw_only=True)
class Sighting:
    """One marker of a product seen in one frame."""

    stamp_s: float
    marker: ProductMarker
    marker_to_world: np.ndarray  # 4 x 4
    facing: float  # cosine between the marker's normal and its direction to the camera

    @property
    def product_to_world(self) -> np.ndarray:
        return self.marker_to_world @ np.linalg.inv(self.marker.in_object)


def preprocess(gray: np.ndarray, config: MarkerConfig = MarkerConfig()) -> np.ndarray:
    """The paper's noise reduction (Gaussian) then edge enhancement (unsharp mask)."""
    out = gray
    if config.blur_sigma_px > 0:
        out = cv2.GaussianBlur(out, (0, 0), config.blur_sigma_px)
    if config.sharpen > 0:
        soft = cv2.GaussianBlur(out, (0, 0), 1.0)
        out = cv2.addWeighted(out, 1.0 + config.sharpen, soft, -config.sharpen, 0)
    return out


_DETECTORS: dict[tuple[str, ...], cv2.aruco.ArucoDetector] = {}


def _detector(dictionaries: tuple[str, ...]) -> cv2.aruco.ArucoDetector:
    """One detector for all of ``dictionaries``: the image is thresholded and its candidate
    squares found once, then each is read against every dictionary (OpenCV's
    detectMarkersMultiDict: 5.7-8.6 ms on a 1440 x 1080 frame against 8.5 ms a dictionary run
    one by one, the same corners)."""
    if dictionaries not in _DETECTORS:
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = 3  # the markers are 20-40 px across
        ds = [cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, d)) for d in dictionaries]
        det = cv2.aruco.ArucoDetector(ds[0], params)
        det.setDictionaries(ds)
        _DETECTORS[dictionaries] = det
    return _DETECTORS[dictionaries]


def detect(
    gray: np.ndarray, dictionaries: Iterable[str], roi_px: tuple[int, int, int, int] | None = None
) -> list[Detection]:
    """ArUco markers of ``dictionaries`` in an (already preprocessed) grey image; only inside
    ``roi_px`` (column_min, row_min, column_max, row_max) when given, corners in the full
    image's pixels."""
    x0 = y0 = 0
    if roi_px is not None:
        x0, y0, x1, y1 = roi_px
        gray = gray[max(0, y0) : y1, max(0, x0) : x1]
        x0, y0 = max(0, x0), max(0, y0)
    names = tuple(sorted(set(dictionaries)))
    if not names:
        return []
    corners, ids, _, which = _detector(names).detectMarkersMultiDict(gray)
    if ids is None:
        return []
    return [
        Detection(
            dictionary=names[int(k)],
            marker_id=int(i),
            corners_px=c.reshape(4, 2) + np.float32([x0, y0]),
        )
        for c, i, k in zip(corners, np.ravel(ids), np.ravel(which), strict=True)
    ]


def refine_corners(gray: np.ndarray, corners_px: np.ndarray, reach_px: float = 2.5) -> np.ndarray:
    """Corners where lines fitted to the marker's four outer edges meet. ArUco's corners lie
    on the black border's contour, which runs through the boundary pixels' centres: 0.3-0.5
    px inside the true square on every side (measured on SAPIEN frames), which sub-pixel
    corner refinement, made for chessboard corners, does not undo; at 0.55 m, where an 8 mm
    marker is 30 px, half a pixel is 5-10 mm of depth. Along each side (its middle 70%) the
    grey profile across the edge is sampled and its mid-level crossing (dark border to white
    quiet zone) taken; a total-least-squares line through those points per side. Grey
    levels are taken as proportional to light (the sim's frames are; a camera with a gamma
    curve needs it undone first). Returns the input corners when an edge cannot be
    measured."""
    c = corners_px.astype(np.float64)
    # Only the marker's patch (with room for the profiles) is read: converting the whole
    # 1440 x 1080 frame to float cost 6 ms a marker, most of a frame's detection time.
    pad = int(np.ceil(reach_px)) + 2
    x0, y0 = np.maximum(np.floor(c.min(0)).astype(int) - pad, 0)
    x1, y1 = np.ceil(c.max(0)).astype(int) + pad + 1
    img = gray[y0:y1, x0:x1].astype(np.float32) / 255.0
    origin = np.array([x0, y0], np.float64)
    center = c.mean(0)
    lines = []
    for i in range(4):
        a, b = c[i], c[(i + 1) % 4]
        length = np.linalg.norm(b - a)
        if length < 6:
            return corners_px
        d = (b - a) / length
        n = np.array([-d[1], d[0]])
        if n @ (a - center) < 0:
            n = -n  # outward
        ts = np.linspace(0.15, 0.85, max(5, int(length * 0.7)))
        ss = np.linspace(-reach_px, reach_px, 21)
        pts = a + ts[:, None] * (b - a)
        grid = pts[:, None, :] + ss[None, :, None] * n  # [T, S, 2] as (x, y)
        local = grid - origin
        prof = map_coordinates(img, [local[..., 1].ravel(), local[..., 0].ravel()], order=1)
        prof = prof.reshape(grid.shape[:2])
        lo, hi = prof.min(1, keepdims=True), prof.max(1, keepdims=True)
        mid = (lo + hi) / 2
        edge = []
        for k in range(len(ts)):
            if hi[k, 0] - lo[k, 0] < 0.08:  # no edge here (a specular patch, an occluder)
                continue
            above = np.nonzero(prof[k] >= mid[k])[0]
            if above.size == 0 or above[0] == 0:
                continue
            j = above[0]
            f = (mid[k, 0] - prof[k, j - 1]) / (prof[k, j] - prof[k, j - 1])
            edge.append(pts[k] + (ss[j - 1] + f * (ss[j] - ss[j - 1])) * n)
        if len(edge) < 3:
            return corners_px
        e = np.asarray(edge)
        m = e.mean(0)
        _, _, vt = np.linalg.svd(e - m)
        lines.append((m, vt[0]))
    out = []
    for i in range(4):  # corner i joins side i-1 (from corner i-1) and side i
        (p1, d1), (p2, d2) = lines[i - 1], lines[i]
        a = np.column_stack([d1, -d2])
        if abs(np.linalg.det(a)) < 1e-6:
            return corners_px
        t = np.linalg.solve(a, p2 - p1)
        out.append(p1 + t[0] * d1)
    out = np.asarray(out)
    if np.abs(out - c).max() > reach_px:  # a line fit gone astray: keep ArUco's
        return corners_px
    return out.astype(np.float32)


def _square(side_m: float) -> np.ndarray:
    h = side_m / 2
    return np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], np.float64)


def marker_poses(
    corners_px: np.ndarray, side_m: float, intrinsics: np.ndarray
) -> list[tuple[np.ndarray, float]]:
    """Both poses of the square's PnP (IPPE) in the camera, with their reprojection errors
    (px), the better first."""
    n, rvecs, tvecs, errors = cv2.solvePnPGeneric(
        _square(side_m).reshape(4, 1, 3),
        corners_px.astype(np.float64).reshape(4, 1, 2),
        intrinsics,
        None,
        flags=cv2.SOLVEPNP_IPPE_SQUARE,
    )
    if not n:
        raise ValueError("PnP found no pose for the marker")
    out = []
    for rvec, tvec, err in zip(rvecs, tvecs, np.ravel(errors), strict=True):
        pose = np.eye(4)
        pose[:3, :3] = cv2.Rodrigues(rvec)[0]
        pose[:3, 3] = tvec.ravel()
        out.append((pose, float(err)))
    return sorted(out, key=lambda pe: pe[1])


def marker_to_camera(corners_px: np.ndarray, side_m: float, intrinsics: np.ndarray) -> np.ndarray:
    """The marker's pose in the camera that best reprojects its corners."""
    return marker_poses(corners_px, side_m, intrinsics)[0][0]


def facing(marker_in_camera: np.ndarray) -> float:
    """How directly a marker faces the camera: the cosine between its normal and the line
    from it to the camera (1: straight on)."""
    t = marker_in_camera[:3, 3]
    return float(marker_in_camera[:3, 2] @ (-t / np.linalg.norm(t)))


@dataclass(kw_only=True)
class FrameSightings:
    sightings: list[Sighting] = field(default_factory=list)
    unknown: list[Detection] = field(default_factory=list)  # ids no product here carries


def sightings_in_frame(
    rgb: np.ndarray,
    intrinsics: np.ndarray,
    camera_to_world: np.ndarray,
    stamp_s: float,
    markers: Sequence[ProductMarker],
    config: MarkerConfig = MarkerConfig(),
    roi_px: tuple[int, int, int, int] | None = None,
    expected: np.ndarray | None = None,
) -> FrameSightings:
    """Every marker of ``markers`` found in one frame, posed in the world; ``expected``: how
    the products roughly stand (:func:`expected_rotation`), to tell a marker's two poses
    apart."""
    raw = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    gray = preprocess(raw, config)
    by_key = {m.key: m for m in markers}
    out = FrameSightings()
    for det in detect(gray, sorted({m.dictionary for m in markers}), roi_px):
        marker = by_key.get((det.dictionary, det.marker_id))
        if marker is None:
            out.unknown.append(det)
            continue
        corners = refine_corners(raw, det.corners_px) if config.refine_edges else det.corners_px
        in_camera = choose_pose(
            marker_poses(corners, marker.side_m, intrinsics),
            marker,
            camera_to_world,
            config,
            expected,
        )
        out.sightings.append(
            Sighting(
                stamp_s=stamp_s,
                marker=marker,
                marker_to_world=camera_to_world @ in_camera,
                facing=facing(in_camera),
            )
        )
    return out


def expected_rotation(facing_xy: tuple[float, float]) -> np.ndarray:
    """A product standing upright with its front (its frame's -y) facing the horizontal
    world direction ``facing_xy`` (a shelf's front, say): its rotation in the world."""
    f = np.array([facing_xy[0], facing_xy[1], 0.0])
    if np.linalg.norm(f) < 1e-9:
        raise ValueError("facing_xy must be a horizontal direction, not zero")
    y = -f / np.linalg.norm(f)
    z = np.array([0.0, 0.0, 1.0])
    return np.column_stack([np.cross(y, z), y, z])


def choose_pose(
    poses: list[tuple[np.ndarray, float]],
    marker: ProductMarker,
    camera_to_world: np.ndarray,
    config: MarkerConfig,
    expected: np.ndarray | None = None,
) -> np.ndarray:
    """Of a marker's two poses (the better reprojection first): the better one, unless the
    other reprojects about as well (``ambiguity_ratio``); then the one that puts the product
    nearer the ``expected`` rotation (how it stands on its shelf: upright, its front the
    shelf's way), or without one, the one that stands it clearly more upright (its z nearer
    the world's by :data:`UPRIGHT_MARGIN`; a turn about the vertical, which "upright"
    cannot tell, is left to reprojection). Poses within :data:`FLIP_MIN_DEG` of each other
    are not a flip: the better reprojection stands (the prior, a shelf's exact front, would
    pull a product turned by a few degrees onto it)."""
    best = poses[0][0]
    if len(poses) < 2 or poses[1][1] > config.ambiguity_ratio * max(poses[0][1], 1e-3):
        return best
    to_object = np.linalg.inv(marker.in_object)
    products = [camera_to_world @ p @ to_object for p, _ in poses[:2]]
    apart = Rotation.from_matrix(products[0][:3, :3].T @ products[1][:3, :3]).magnitude()
    if np.degrees(apart) < FLIP_MIN_DEG:
        return best  # two near-equal poses (nearly straight on): a prior would only bias it
    if expected is not None:
        off = [Rotation.from_matrix(expected.T @ q[:3, :3]).magnitude() for q in products]
        return poses[int(np.argmin(off))][0]
    up = [float(q[2, 2]) for q in products]
    return poses[1][0] if up[1] - up[0] > UPRIGHT_MARGIN else best


# Two poses closer than this are one pose measured twice (a marker seen nearly straight on):
# the better reprojection stands; a prior is for the mirror pose of a marker seen obliquely.
FLIP_MIN_DEG = 10.0
# How much more upright (cosine of the product's z to the world's) the worse-reprojecting of
# a marker's two poses must stand it to be taken: 0.01 is 8 deg of tilt near upright.
UPRIGHT_MARGIN = 0.01


def mean_rotation(rotations: np.ndarray) -> np.ndarray:
    """The chordal mean of rotations [N, 3, 3]: their sum re-orthonormalised by SVD."""
    u, _, vt = np.linalg.svd(rotations.sum(0))
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


@dataclass(frozen=True, kw_only=True)
class PoseEstimate:
    pose: np.ndarray  # 4 x 4: the mean of the kept poses
    kept: np.ndarray  # bool [N]: which of the poses passed the filters
    position_std_m: float  # of the kept positions (RMS distance from their mean)
    angle_std_deg: float  # of the kept rotations (RMS angle from their mean)


def robust_pose(
    poses: np.ndarray,
    config: MarkerConfig = MarkerConfig(),
    *,
    cluster: bool = True,
    angle_filter: bool = True,
) -> PoseEstimate:
    """The paper's two-stage filter over one marker's poses [N, 4, 4] (a time series): DBSCAN
    on positions (the largest cluster is kept; noise points are dropped), then each angle
    within mean +- ``angle_sigmas`` sigma; the mean of the rest. ``cluster`` and
    ``angle_filter`` switch a stage off (the ablation). Raises ValueError when nothing is
    left (every position an isolated outlier)."""
    poses = np.asarray(poses, float)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) == 0:
        raise ValueError("poses must be a non-empty [N, 4, 4] array")
    kept = np.ones(len(poses), bool)
    if cluster:
        labels = DBSCAN(eps=config.dbscan_eps_m, min_samples=config.dbscan_min_samples).fit_predict(
            poses[:, :3, 3]
        )
        clustered = labels[labels >= 0]
        if clustered.size == 0:
            raise ValueError(
                f"no two of {len(poses)} positions lie within {config.dbscan_eps_m * 1e3:g} mm "
                "of each other"
            )
        kept &= labels == np.bincount(clustered).argmax()
    if angle_filter and kept.sum() > 2:
        # Angles as rotation vectors about the kept ones' mean: a flipped pose (PnP's mirror
        # solution) lies many sigma out.
        ref = mean_rotation(poses[kept, :3, :3])
        dev = Rotation.from_matrix(np.einsum("ji,njk->nik", ref, poses[:, :3, :3])).as_rotvec()
        mu, sd = dev[kept].mean(0), dev[kept].std(0)
        inside = np.all(np.abs(dev - mu) <= config.angle_sigmas * sd + 1e-9, axis=1)
        if not (kept & inside).any():
            raise ValueError(f"no pose of {len(poses)} lies within the angles' 2 sigma")
        kept &= inside
    chosen = poses[kept]
    pose = np.eye(4)
    pose[:3, :3] = mean_rotation(chosen[:, :3, :3])
    pose[:3, 3] = chosen[:, :3, 3].mean(0)
    spread = np.linalg.norm(chosen[:, :3, 3] - pose[:3, 3], axis=1)
    angles = Rotation.from_matrix(np.einsum("ji,njk->nik", pose[:3, :3], chosen[:, :3, :3]))
    return PoseEstimate(
        pose=pose,
        kept=kept,
        position_std_m=float(np.sqrt(np.mean(spread**2))),
        angle_std_deg=float(np.degrees(np.sqrt(np.mean(angles.magnitude() ** 2)))),
    )


@dataclass(frozen=True, kw_only=True)
class ProductEstimate:
    product: str
    marker: ProductMarker  # the one it was located by (the most frontal)
    product_to_world: np.ndarray  # 4 x 4
    marker_estimate: PoseEstimate  # of that marker's time series
    sightings: int  # of that marker over the window
    frames: int  # frames it was seen in (by any of its markers)


def chosen_marker(sightings: Sequence[Sighting]) -> ProductMarker:
    """The product's marker that faces the camera most directly (median over the window)."""
    by_key: dict[tuple[str, int], list[Sighting]] = {}
    for s in sightings:
        by_key.setdefault(s.marker.key, []).append(s)
    best = max(by_key.values(), key=lambda ss: (np.median([s.facing for s in ss]), len(ss)))
    return best[0].marker


def estimate_products(
    sightings: Iterable[Sighting],
    config: MarkerConfig = MarkerConfig(),
    *,
    cluster: bool = True,
    angle_filter: bool = True,
) -> tuple[list[ProductEstimate], dict[str, str]]:
    """Each product's pose from a window's sightings, and why the others got none."""
    by_product: dict[str, list[Sighting]] = {}
    for s in sightings:
        by_product.setdefault(s.marker.product, []).append(s)
    found, failed = [], {}
    for name, seen in sorted(by_product.items()):
        marker = chosen_marker(seen)
        series = [s for s in seen if s.marker.key == marker.key]
        try:
            est = robust_pose(
                np.stack([s.marker_to_world for s in series]),
                config,
                cluster=cluster,
                angle_filter=angle_filter,
            )
        except ValueError as exc:
            failed[name] = str(exc)
            continue
        found.append(
            ProductEstimate(
                product=name,
                marker=marker,
                product_to_world=est.pose @ np.linalg.inv(marker.in_object),
                marker_estimate=est,
                sightings=len(series),
                frames=len({s.stamp_s for s in seen}),
            )
        )
    return found, failed
