"""Dynamic object masks (the tidy-up paper's Fig. 4): from an object's 3D points to the filled
binary footprint the packing planner convolves with the tray mask.

1. Top-down view: the points' world x, y (z is dropped).
2. Dot mask: each point marks the cell it falls in at ``mm_per_px``; an RGB-D object seen
   from the side gives a sparse set of dots (a few mm apart on oblique faces).
3. Filled mask: every cell within half a dot spacing of a point is set (a sample stands for
   the patch of surface around it, so the outermost samples sit about half a spacing inside
   the outline), the gaps are closed morphologically with a disc ``closing_spacings``
   spacings wide, then the outer contours are extracted and filled. Samples of a vertical
   face sit on the outline itself, so there the mask comes out up to half a spacing wide.

The dot spacing is the median distance from each 3D point to its nearest neighbour (the
sampling density on the object's surface), unless the caller knows it.

Masks of objects seen in a non-default posture. The packer needs the mask of the object as it
will sit on the tray, i.e. in its *default* posture. The mask is regenerated from a
re-observation once the posture adjustment (grasp, turn the base face down, place) has put the
object back down in its default posture: that mask is the one packed. Before the adjustment
the default-posture mask is *predicted* by :func:`object_mask` with ``rotation`` set to the
rotation that the base-face estimation says turns the observed object into its default posture
(a 3x3 matrix in the world frame, applied about the points' centroid before the projection).
The prediction uses only the surfaces seen so far, so it may miss the parts that were hidden
(e.g. the underside); it serves planning ahead, never the final placement.

Convention, shared with the tray mask: a :class:`TopDownMask` is an image of a horizontal plane
seen from above — column ``c`` grows with the frame's +x, row ``r`` with its -y, so a PNG of it
looks like the view from above and counter-clockwise on screen is counter-clockwise (+yaw) in
the frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from services.perception.config import MaskConfig


@dataclass(kw_only=True, frozen=True)
class TopDownMask:
    """A binary image of a horizontal plane seen from above.

    Cell (row ``r``, column ``c``) has its centre at ``x = origin_xy_m[0] + c * s`` and
    ``y = origin_xy_m[1] - r * s`` in its frame (the world, or the tray frame), where
    ``s = mm_per_px / 1000``.
    """

    mask: np.ndarray  # bool [H, W]
    mm_per_px: float
    origin_xy_m: tuple[float, float]  # frame x, y of the centre of cell (0, 0)

    @property
    def cell_m(self) -> float:
        return self.mm_per_px / 1000.0

    @property
    def area_mm2(self) -> float:
        return float(self.mask.sum()) * self.mm_per_px**2

    def to_px(self, xy_m: np.ndarray) -> np.ndarray:
        """Fractional (column, row) [N, 2] of frame points [N, 2]."""
        xy = np.asarray(xy_m, float).reshape(-1, 2)
        return np.stack(
            [
                (xy[:, 0] - self.origin_xy_m[0]) / self.cell_m,
                (self.origin_xy_m[1] - xy[:, 1]) / self.cell_m,
            ],
            axis=1,
        )

    def to_xy(self, px: np.ndarray) -> np.ndarray:
        """Frame points [N, 2] of fractional (column, row) [N, 2]."""
        cr = np.asarray(px, float).reshape(-1, 2)
        return np.stack(
            [
                self.origin_xy_m[0] + cr[:, 0] * self.cell_m,
                self.origin_xy_m[1] - cr[:, 1] * self.cell_m,
            ],
            axis=1,
        )

    def cell_centres_xy(self) -> np.ndarray:
        """Frame x, y [H, W, 2] of every cell centre."""
        h, w = self.mask.shape
        cols, rows = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        return self.to_xy(np.stack([cols.ravel(), rows.ravel()], axis=1)).reshape(h, w, 2)

    def centroid_xy_m(self) -> np.ndarray:
        """Frame x, y of the mask's area centroid."""
        rows, cols = np.nonzero(self.mask)
        if len(rows) == 0:
            raise ValueError("empty mask has no centroid")
        return self.to_xy(np.array([[cols.mean(), rows.mean()]]))[0]

    def sample(self, xy_m: np.ndarray) -> np.ndarray:
        """The mask's value at frame points [..., 2] (nearest cell; False outside the image)."""
        xy = np.asarray(xy_m, float)
        cr = np.rint(self.to_px(xy.reshape(-1, 2))).astype(int)
        h, w = self.mask.shape
        inside = (cr[:, 0] >= 0) & (cr[:, 0] < w) & (cr[:, 1] >= 0) & (cr[:, 1] < h)
        out = np.zeros(len(cr), bool)
        out[inside] = self.mask[cr[inside, 1], cr[inside, 0]]
        return out.reshape(xy.shape[:-1])


def grid_around(xy_m: np.ndarray, mm_per_px: float, margin_px: int) -> TopDownMask:
    """An empty mask whose cells cover the points' extent plus ``margin_px`` on every side."""
    s = mm_per_px / 1000.0
    lo, hi = xy_m.min(axis=0), xy_m.max(axis=0)
    cols = int(np.ceil((hi[0] - lo[0]) / s)) + 1 + 2 * margin_px
    rows = int(np.ceil((hi[1] - lo[1]) / s)) + 1 + 2 * margin_px
    origin = (float(lo[0] - margin_px * s), float(hi[1] + margin_px * s))
    return TopDownMask(mask=np.zeros((rows, cols), bool), mm_per_px=mm_per_px, origin_xy_m=origin)


def dot_mask(xy_m: np.ndarray, grid: TopDownMask) -> TopDownMask:
    """Step 2: mark the cell of every point (points outside the grid are dropped)."""
    cr = np.rint(grid.to_px(xy_m)).astype(int)
    h, w = grid.mask.shape
    cr = cr[(cr[:, 0] >= 0) & (cr[:, 0] < w) & (cr[:, 1] >= 0) & (cr[:, 1] < h)]
    mask = np.zeros((h, w), bool)
    mask[cr[:, 1], cr[:, 0]] = True
    return TopDownMask(mask=mask, mm_per_px=grid.mm_per_px, origin_xy_m=grid.origin_xy_m)


def point_spacing_mm(points_m: np.ndarray) -> float:
    """Median distance from each point to its nearest neighbour, in mm.

    Give the 3D points: the spacing of the samples on the object's surface. In the top view
    the points of a vertical face collapse onto one line, so 2D distances would say nothing
    about the gaps between the samples of the top faces.
    """
    pts = np.asarray(points_m, float)
    unique = np.unique(np.round(pts * 1e5), axis=0) / 1e5  # merge points 0.01 mm apart
    if len(unique) < 2:
        raise ValueError("the spacing of fewer than 2 distinct points is undefined")
    dist, _ = cKDTree(unique).query(unique, k=2)
    return float(np.median(dist[:, 1]) * 1000.0)


def _disc(diameter_px: int) -> np.ndarray:
    d = diameter_px | 1  # odd, so the disc is centred
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d))


def fill_points(
    xy_m: np.ndarray, grid: TopDownMask, spacing_mm: float, config: MaskConfig
) -> TopDownMask:
    """Step 3 on ``grid``: the cells within half a spacing of a point, closed, contours filled."""
    to_point_m, _ = cKDTree(xy_m).query(
        grid.cell_centres_xy().reshape(-1, 2), distance_upper_bound=spacing_mm / 1000.0
    )
    img = (to_point_m <= 0.5 * spacing_mm / 1000.0).reshape(grid.mask.shape).astype(np.uint8)
    close_px = int(np.ceil(config.closing_spacings * spacing_mm / grid.mm_per_px))
    if close_px > 1:
        pad = close_px
        img = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
        img = cv2.morphologyEx(img, cv2.MORPH_CLOSE, _disc(close_px))[pad:-pad, pad:-pad]
    contours, _ = cv2.findContours(img, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    filled = np.zeros_like(img)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    return TopDownMask(
        mask=filled.astype(bool), mm_per_px=grid.mm_per_px, origin_xy_m=grid.origin_xy_m
    )


def object_mask(
    points_world: np.ndarray,
    config: MaskConfig | None = None,
    *,
    rotation: np.ndarray | None = None,
    spacing_mm: float | None = None,
) -> TopDownMask:
    """The filled top-down mask of one object's points [N, 3] (world frame, z up).

    ``rotation`` (3x3, world frame) is applied about the points' centroid first: the base-face
    rotation that predicts the default-posture mask (see the module docstring).
    ``spacing_mm`` overrides the dot spacing estimated from the points.
    """
    config = config or MaskConfig()
    pts = np.asarray(points_world, float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 3:
        raise ValueError(f"need object points [N >= 3, 3], got shape {pts.shape}")
    if rotation is not None:
        centroid = pts.mean(axis=0)
        pts = (pts - centroid) @ np.asarray(rotation, float).T + centroid
    xy = pts[:, :2]
    spacing = point_spacing_mm(pts) if spacing_mm is None else spacing_mm
    _positive_spacing(spacing)
    margin = config.margin_px + int(np.ceil(config.closing_spacings * spacing / config.mm_per_px))
    return fill_points(xy, grid_around(xy, config.mm_per_px, margin), spacing, config)


def _positive_spacing(spacing_mm: float) -> None:
    if not (spacing_mm > 0 and np.isfinite(spacing_mm)):
        raise ValueError(f"dot spacing must be a positive number of mm, got {spacing_mm}")
