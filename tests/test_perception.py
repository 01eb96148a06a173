"""Perception from pixels: Fig. 4 object masks, object detection, tray corners, tray mask.

The synthetic tests build point clouds of known shapes. The rendered tests render the head
camera at 320x240 and score perception with the evaluator (the only reader of ground truth).
"""

from __future__ import annotations

import numpy as np
import pytest

from services.common.geometry import rot_x
from services.perception.config import DetectionConfig, MaskConfig
from services.perception.masks import TopDownMask, object_mask
from services.perception.objects import cluster_masks, detect_objects
from services.perception.pointcloud import Plane
from services.perception.tray import TrayNotFound, locate_tray, perceive_tray
from services.world.trays import load_trays

WIDTH_PX = 320
TRAY = load_trays()["tray_37x29"]


# --- synthetic point clouds -----------------------------------------------------------------
def _sampled_plane(spacing_m: float, half_m: float = 0.2, angle_rad: float = 0.3) -> np.ndarray:
    """A rotated, offset square grid of points in the z = 0 plane (a camera's regular samples)."""
    g = np.arange(-half_m, half_m, spacing_m)
    x, y = np.meshgrid(g, g)
    pts = np.c_[x.ravel(), y.ravel()] + spacing_m * np.array([0.37, 0.61])
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return pts @ np.array([[c, -s], [s, c]]).T


def _disc(p: np.ndarray) -> np.ndarray:
    return np.hypot(p[:, 0], p[:, 1]) <= 0.033  # tomato soup can, Ø66 mm


def _rectangle(p: np.ndarray) -> np.ndarray:
    return (np.abs(p[:, 0]) <= 0.08) & (np.abs(p[:, 1]) <= 0.03)  # cracker box, 160 x 60 mm


def _l_shape(p: np.ndarray) -> np.ndarray:  # the catalog's l_block: 140 x 50 + 50 x 90 mm
    x, y = p[:, 0], p[:, 1]
    bar = (x >= -0.07) & (x <= 0.07) & (y >= -0.07) & (y <= -0.02)
    leg = (x >= -0.07) & (x <= -0.02) & (y >= -0.02) & (y <= 0.07)
    return bar | leg


SHAPES = {
    "disc": (_disc, np.pi * 33.0**2),
    "rectangle": (_rectangle, 160.0 * 60.0),
    "L": (_l_shape, 140.0 * 50.0 + 50.0 * 90.0),
}


@pytest.mark.parametrize("spacing_mm", [2.0, 4.0], ids=lambda s: f"{s:g}mm")
@pytest.mark.parametrize("shape", list(SHAPES), ids=str)
def test_mask_area_of_known_shape(shape: str, spacing_mm: float) -> None:
    inside, area_mm2 = SHAPES[shape]
    xy = _sampled_plane(spacing_mm / 1000.0)
    pts = xy[inside(xy)]
    mask = object_mask(np.c_[pts, np.zeros(len(pts))], MaskConfig(mm_per_px=1.0))
    assert mask.area_mm2 == pytest.approx(area_mm2, rel=0.03)


def _upright_can_surface(spacing_m: float = 0.003) -> np.ndarray:
    """Points on a Ø66 x 101 mm can's top disc and side wall, axis along z."""
    xy = _sampled_plane(spacing_m)
    top = np.c_[xy[_disc(xy)], np.full(_disc(xy).sum(), 0.101)]
    a = np.arange(0, 2 * np.pi, spacing_m / 0.033)
    z = np.arange(0.0, 0.101, spacing_m)
    aa, zz = np.meshgrid(a, z)
    side = np.c_[0.033 * np.cos(aa.ravel()), 0.033 * np.sin(aa.ravel()), zz.ravel()]
    return np.concatenate([top, side])


def test_default_posture_mask_predicted_by_base_face_rotation() -> None:
    """A can seen lying has a 66 x 101 mm footprint; rotated back by the base-face rotation,
    its mask is the Ø66 mm disc of its default posture."""
    lying = _upright_can_surface() @ rot_x(np.pi / 2).T
    rows, cols = np.nonzero(object_mask(lying).mask)
    assert np.ptp(cols) == pytest.approx(66, abs=4) and np.ptp(rows) == pytest.approx(101, abs=4)
    upright = object_mask(lying, rotation=rot_x(-np.pi / 2)).mask
    rows, cols = np.nonzero(upright)
    assert np.ptp(cols) == pytest.approx(66, abs=4) and np.ptp(rows) == pytest.approx(66, abs=4)
    # A disc fills pi/4 of its bounding square.
    assert upright.sum() / ((np.ptp(cols) + 1) * (np.ptp(rows) + 1)) == pytest.approx(
        np.pi / 4, rel=0.03
    )


def test_top_down_mask_is_a_view_from_above() -> None:
    mask = TopDownMask(mask=np.zeros((10, 20), bool), mm_per_px=2.0, origin_xy_m=(1.0, 2.0))
    px = mask.to_px(np.array([[1.0, 2.0], [1.004, 2.0], [1.0, 1.996]]))
    np.testing.assert_allclose(px, [[0, 0], [2, 0], [0, 2]], atol=1e-9)  # +x -> column, -y -> row
    xy = np.array([[1.01, 1.99], [1.03, 1.985]])
    np.testing.assert_allclose(mask.to_xy(mask.to_px(xy)), xy, atol=1e-12)


def test_mask_config_rejects_bad_resolution() -> None:
    with pytest.raises(ValueError, match="mm_per_px"):
        MaskConfig(mm_per_px=0.0)


def _touching_boxes(left_rgb, right_rgb):
    """Two 120 x 120 mm box tops side by side, 50 mm above the floor, seen as a 30 x 60 pixel
    grid (4 mm per pixel): one DBSCAN cluster. Lightness varies across each top (shading)."""
    rows, cols = np.mgrid[0:30, 0:60]
    points = np.stack([cols * 0.004, rows * 0.004, np.full(rows.shape, 0.05)], -1)
    rgb = np.where((cols < 30)[..., None], np.array(left_rgb), np.array(right_rgb))
    shade = 0.6 + 0.4 * rows[..., None] / 29  # top row 60% as bright as the bottom one
    return points, (rgb * shade).astype(np.uint8)


@pytest.mark.parametrize(
    "right_rgb, parts",
    [((40, 160, 40), 2), ((200, 40, 40), 1)],
    ids=["red beside green", "red beside red"],
)
def test_touching_objects_split_by_colour(right_rgb, parts) -> None:
    points, rgb = _touching_boxes((200, 40, 40), right_rgb)
    valid = np.ones(points.shape[:2], bool)
    floor = Plane(normal=np.array([0.0, 0.0, 1.0]), offset_m=0.0)
    config = DetectionConfig()
    assert len(cluster_masks(points, valid, floor, config)) == 1  # geometry alone: one
    masks = cluster_masks(points, valid, floor, config, rgb=rgb)
    assert len(masks) == parts
    if parts == 2:  # left to right, each the pixels of its own colour
        assert masks[0][:, :30].all() and not masks[0][:, 30:].any()
        assert masks[1][:, 30:].all() and not masks[1][:, :30].any()
    off = DetectionConfig(colour_split_ab=0)
    assert len(cluster_masks(points, valid, floor, off, rgb=rgb)) == 1


# --- rendered frames --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tidyup_views():
    from services.sim.staging import build_views
    from services.world.spec import load_scene

    return build_views(load_scene("home_tidyup"), 0, WIDTH_PX)


@pytest.fixture(scope="module")
def occupied_views(tidyup_views):  # built while tidyup's world lives: the renderer stays up
    from services.sim.staging import build_views
    from services.world.spec import load_scene

    return build_views(load_scene("home_tidyup_tray_occupied"), 0, WIDTH_PX)


@pytest.fixture(scope="module")
def search_frame(tidyup_views):
    return tidyup_views.capture_objects()


@pytest.fixture(scope="module")
def occupied_tray_frame(occupied_views):
    return occupied_views.capture_tray("tray")


@pytest.mark.render
def test_detects_the_five_objects(tidyup_views, search_frame) -> None:
    from services.evaluator.perception import score_objects

    found = detect_objects(search_frame).objects
    assert len(found) == 5
    scores, false_positives = score_objects(
        tidyup_views.world, [object_mask(o.points_world) for o in found]
    )
    assert false_positives == 0 and all(s.detection is not None for s in scores)
    assert np.median([s.iou for s in scores]) >= 0.85


@pytest.mark.render
def test_plugged_in_segmenter_is_used(search_frame) -> None:
    """A segmenter's instance masks define the objects (cut to the pixels above the floor)."""

    class FirstOnly:
        def segment(self, frame):
            from services.perception.objects import GeometricSegmenter

            return GeometricSegmenter().segment(frame)[:1]

    found = detect_objects(search_frame, segmenter=FirstOnly()).objects
    assert len(found) == 1


@pytest.mark.render
def test_tray_corners_within_a_few_mm(occupied_views, occupied_tray_frame) -> None:
    from services.evaluator.perception import corner_errors_mm, true_tray

    tray = locate_tray(occupied_tray_frame, TRAY)
    errors = corner_errors_mm(
        tray.corners_world_m, true_tray(occupied_views.world, "tray").corners_m()
    )
    assert np.all(errors < 5.0), errors
    # TL/TR are the far corners: seen higher in the image than BL/BR, and left of them.
    (tl, tr, bl, br) = tray.corners_px
    assert tl[1] < bl[1] and tr[1] < br[1] and tl[0] < tr[0] and bl[0] < br[0]


@pytest.mark.render
def test_tray_mask_marks_both_objects_occupied(occupied_views, occupied_tray_frame) -> None:
    from services.evaluator.perception import rasterize, true_footprint_polygons, true_tray
    from services.perception.tray import tray_grid

    state = perceive_tray(occupied_tray_frame, TRAY)
    truth = true_tray(occupied_views.world, "tray")
    grid = tray_grid(TRAY, state.free.mm_per_px)
    world_xy = truth.tray_to_world_xy(grid.cell_centres_xy().reshape(-1, 2))
    free = state.free.sample(state.world_to_tray_xy(world_xy)).reshape(grid.mask.shape)
    taken_by_any = np.zeros_like(free)
    heights = state.height_mm[~state.free.mask]
    assert heights.min() > 0 and (state.height_mm[state.free.mask] == 0).all()
    for name, height_mm in (("tray_can", 101.0), ("tray_block", 60.0)):
        polygons = [
            truth.world_to_tray_xy(p) for p in true_footprint_polygons(occupied_views.world, name)
        ]
        footprint = rasterize(polygons, grid)
        assert (~free[footprint]).mean() > 0.8, name
        taken_by_any |= footprint
        # The height map over the object's own cells (perceived grid, near the truth's centre).
        seen = state.free.sample(state.world_to_tray_xy(world_xy[footprint.ravel()]))
        cells = state.free.to_px(state.world_to_tray_xy(world_xy[footprint.ravel()][~seen]))
        cr = np.round(cells).astype(int)
        measured = state.height_mm[cr[:, 1], cr[:, 0]]
        assert abs(float(np.median(measured)) - height_mm) < 8.0, (name, np.median(measured))
    assert free[~taken_by_any].mean() > 0.95


@pytest.mark.render
def test_empty_tray_is_free(tidyup_views) -> None:
    state = perceive_tray(tidyup_views.capture_tray("tray"), TRAY)
    assert state.free_fraction > 0.99
    assert state.top_view.shape == (290, 370, 3)


@pytest.mark.render
def test_no_tray_in_view_says_so(search_frame) -> None:
    with pytest.raises(TrayNotFound):
        locate_tray(search_frame, TRAY)


PICTURES = {
    "objects": ("objects_overlay", "object_0_mask", "object_0_fig4"),
    "tray": ("tray_overlay", "tray_top_view", "tray_mask", "tray_mask_overlay"),
}


@pytest.mark.render
@pytest.mark.parametrize("command", list(PICTURES), ids=str)
def test_perceive_command_writes_the_pictures(occupied_views, tmp_path, command: str) -> None:
    """`stowbot perceive objects|tray` end to end (the module's worlds keep the renderer up)."""
    import typer
    from typer.testing import CliRunner

    from cli import perceive

    app = typer.Typer()
    app.add_typer(perceive.app, name="perceive")
    args = ["perceive", command, "--out", str(tmp_path), "--width", str(WIDTH_PX), "--score"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    for name in PICTURES[command]:
        assert (tmp_path / f"{name}.png").stat().st_size > 0
    assert "IoU" in result.output


def test_a_tray_outline_with_both_short_sides_hidden_keeps_the_trays_size() -> None:
    """Only the middle of the two long sides seen (the arm before one short side, a tall
    object on the other), so the seen region is wider than long: the fit took its longer
    side for the tray's length, the real length was then unbounded, and fits of 5.1 m
    ("tray not found") were seen in runs. Both orientations are tried within the tray's
    inner and outer size; the right one fits, and a whole outline is fitted to 1.5 mm."""
    from services.perception.tray import fit_tray_outline, min_area_rectangle

    rng = np.random.default_rng(0)
    a, b = 0.20, 0.16  # true outer half sides
    inner = np.array([0.185, 0.145])
    for _ in range(20):
        u = rng.uniform(-0.6 * a, 0.6 * a, 200)
        long_sides = np.c_[u, np.where(np.arange(200) < 100, b, -b)]
        long_sides += rng.normal(0, 0.001, long_sides.shape)
        band = np.c_[rng.uniform(-0.6 * a, 0.6 * a, 500), rng.uniform(-b, b, 500)]
        rect = fit_tray_outline(long_sides, min_area_rectangle(band), inner, 0.03, 0.003)
        across = abs(np.sin(rect.angle_rad)) > 0.5  # (the first side along v)
        length, width = rect.half_m[::-1] if across else rect.half_m
        assert 0.185 <= length <= 0.215 and width == pytest.approx(b, abs=2e-3)
    t = rng.uniform(-1, 1, 400)
    whole = np.concatenate(
        [
            np.c_[t * a, np.full(400, b)],
            np.c_[t * a, np.full(400, -b)],
            np.c_[np.full(400, a), t * b],
            np.c_[np.full(400, -a), t * b],
        ]
    ) + rng.normal(0, 0.001, (1600, 2))
    rect = fit_tray_outline(whole, min_area_rectangle(whole), inner, 0.03, 0.003)
    np.testing.assert_allclose(np.sort(rect.half_m), [b, a], atol=1.5e-3)
