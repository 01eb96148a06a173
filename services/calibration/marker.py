"""The calibration target's marker in one RGB-D frame, from its pixels.

OpenCV's ArUco detector finds the marker, its corners refined by fitting lines to its
contour (CORNER_REFINE_CONTOUR: on the rendered container camera's 35-40 px markers the
centre's error was 0.06 px RMS, against 0.55 px with CORNER_REFINE_SUBPIX and 0.29 px
without refinement, 16 poses measured against the truth); its centre is then
located two ways: a square-marker PnP with the marker's known side (IPPE_SQUARE), and the
ray through its centre pixel (the diagonals' crossing) met with the plane fitted to the
depth pixels inside it. An RGB-D camera's depth fixes the range better than the PnP of a
marker some 40 px wide; the PnP gives the marker's orientation, and its centre where the
depth has too few pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MIN_DEPTH_PIXELS = 30
INNER_FRACTION = 0.8  # of the marker's corners towards its centre: depth edges stay out


@dataclass(frozen=True, kw_only=True)
class MarkerSighting:
    marker_id: int
    corners_px: np.ndarray  # [4, 2], the detector's order (top-left first, clockwise)
    center_px: np.ndarray  # [2], the diagonals' crossing
    pnp_rotation: np.ndarray  # [3, 3] marker -> camera
    pnp_center_m: np.ndarray  # [3] camera frame (OpenCV: x right, y down, z forward)
    depth_center_m: np.ndarray | None  # [3] the centre ray met with the depth plane
    depth_pixels: int

    @property
    def center_m(self) -> np.ndarray:
        """The centre from depth where it has enough pixels, else from the PnP."""
        return self.pnp_center_m if self.depth_center_m is None else self.depth_center_m

    @property
    def side_px(self) -> float:
        c = self.corners_px
        return float(np.mean(np.linalg.norm(c - np.roll(c, 1, axis=0), axis=1)))


def detector(dictionary: str) -> cv2.aruco.ArucoDetector:
    if not hasattr(cv2.aruco, dictionary):
        raise ValueError(f"no ArUco dictionary {dictionary!r} in OpenCV")
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_CONTOUR
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    return cv2.aruco.ArucoDetector(d, params)


def diagonal_crossing(corners: np.ndarray) -> np.ndarray:
    """Where the lines corner 0 - corner 2 and corner 1 - corner 3 cross (the image of the
    square's centre under perspective)."""
    p0, p1, p2, p3 = (np.asarray(c, float) for c in corners)
    d1, d2 = p2 - p0, p3 - p1
    a = np.array([d1, -d2]).T
    s, _ = np.linalg.solve(a, p1 - p0)
    return p0 + s * d1


def _depth_plane_hit(
    depth_m: np.ndarray, k: np.ndarray, corners: np.ndarray, center_px: np.ndarray
) -> tuple[np.ndarray | None, int]:
    inner = center_px + INNER_FRACTION * (corners - center_px)
    mask = np.zeros(depth_m.shape, np.uint8)
    cv2.fillConvexPoly(mask, np.round(inner * 16).astype(np.int32), 1, cv2.LINE_8, shift=4)
    v, u = np.nonzero(mask & (depth_m > 0))
    if len(u) < MIN_DEPTH_PIXELS:
        return None, int(len(u))
    z = depth_m[v, u].astype(float)
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    pts = np.stack([(u - cx) / fx * z, (v - cy) / fy * z, z], axis=1)
    keep = np.ones(len(pts), bool)
    for _ in range(2):  # least-squares plane, then again without the far-off pixels
        c = pts[keep].mean(0)
        _, _, vt = np.linalg.svd(pts[keep] - c, full_matrices=False)
        n = vt[2]
        dist = (pts - c) @ n
        mad = np.median(np.abs(dist[keep])) + 1e-6
        keep = np.abs(dist) < 4 * 1.4826 * mad
    ray = np.array([(center_px[0] - cx) / fx, (center_px[1] - cy) / fy, 1.0])
    denom = ray @ n
    if abs(denom) < 1e-6:
        return None, int(keep.sum())
    return ray * ((c @ n) / denom), int(keep.sum())


def find_marker(
    rgb: np.ndarray,
    depth_m: np.ndarray | None,
    intrinsics: np.ndarray,
    *,
    dictionary: str,
    side_m: float,
    marker_id: int | None = None,
    aruco: cv2.aruco.ArucoDetector | None = None,
) -> MarkerSighting | None:
    """The marker (``marker_id``, else the largest of ``dictionary`` in view) or None."""
    gray = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    corners, ids, _ = (aruco or detector(dictionary)).detectMarkers(gray)
    if ids is None or len(ids) == 0:
        return None
    found = [
        (int(i), c.reshape(4, 2).astype(float)) for i, c in zip(ids.ravel(), corners, strict=True)
    ]
    if marker_id is not None:
        found = [f for f in found if f[0] == marker_id]
        if not found:
            return None
    mid, quad = max(found, key=lambda f: cv2.contourArea(f[1].astype(np.float32)))
    k = np.asarray(intrinsics, float)
    h = side_m / 2
    obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], float)
    ok, rvec, tvec = cv2.solvePnP(obj, quad, k, np.zeros(5), flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        return None
    center = diagonal_crossing(quad)
    hit, n_px = (None, 0) if depth_m is None else _depth_plane_hit(depth_m, k, quad, center)
    return MarkerSighting(
        marker_id=mid,
        corners_px=quad,
        center_px=center,
        pnp_rotation=cv2.Rodrigues(rvec)[0],
        pnp_center_m=tvec.ravel().astype(float),
        depth_center_m=hit,
        depth_pixels=n_px,
    )
