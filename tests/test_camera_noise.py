"""The camera noise model: its statistics on synthetic frames, its spec, and the driver path.

The model's functions are checked against the physics they claim (shot-noise variance in
proportion to the signal, depth sigma = a + b z^2, holes only at depth edges, a blur streak
along the image motion); the driver is checked on a tiny rendered scene (64 x 48).
"""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from services.camera.noise import (
    FULL_SCALE_DN,
    depth_edges,
    depth_sigma_m,
    image_motion_px,
    noisy_depth,
    noisy_rgb,
    shot_and_read_noise,
)
from services.common.yamlio import ConfigError
from services.world.camera_noise import CameraNoise
from services.world.spec import load_scene
from tests.conftest import scene_file

K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


# --- RGB ---------------------------------------------------------------------------------
@pytest.mark.parametrize("level_dn", [16.0, 64.0, 128.0, 220.0])
def test_shot_noise_keeps_the_mean_and_its_variance_is_in_proportion_to_the_signal(
    level_dn: float,
) -> None:
    full_well = 10_000.0
    signal = np.full((300, 300, 3), level_dn, np.float32)
    out = shot_and_read_noise(signal, full_well, 0.0, _rng())
    gain = full_well / FULL_SCALE_DN  # electrons per DN
    assert abs(out.mean() - level_dn) < 0.02
    assert out.var() == pytest.approx(level_dn / gain, rel=0.03)


def test_read_noise_adds_its_variance_to_the_shot_noise() -> None:
    signal = np.full((300, 300, 3), 100.0, np.float32)
    out = shot_and_read_noise(signal, 10_000.0, 2.5, _rng())
    assert out.var() == pytest.approx(100.0 * FULL_SCALE_DN / 10_000.0 + 2.5**2, rel=0.03)
    dark = shot_and_read_noise(np.zeros_like(signal), 10_000.0, 2.5, _rng())
    assert dark.std() == pytest.approx(2.5, rel=0.03)


def test_noisy_rgb_is_uint8_keeps_mid_grey_and_clips_at_full_scale() -> None:
    noise = CameraNoise(full_well_e=10_000.0, read_noise_dn=2.5)
    grey = np.full((200, 200, 3), 128, np.uint8)
    out = noisy_rgb(grey, noise, _rng(), None)
    assert out.dtype == np.uint8 and out.shape == grey.shape
    assert abs(out.mean() - 128.0) < 0.05 and out.std() > 2.5
    white = noisy_rgb(np.full_like(grey, 255), noise, _rng(), None)
    assert white.max() == 255 and white.mean() > 250


def test_image_motion_of_a_turn_and_a_sideways_move() -> None:
    """Turning by theta about the camera's y axis moves the image by ~f tan(theta) along u;
    moving sideways by t moves a point at depth z by f t / z; standing still moves nothing."""
    theta = np.deg2rad(0.2)
    turned = np.eye(4)
    turned[:3, :3] = [
        [np.cos(theta), 0, np.sin(theta)],
        [0, 1, 0],
        [-np.sin(theta), 0, np.cos(theta)],
    ]
    du, dv = image_motion_px(np.eye(4), turned, K, 1.0)
    assert du == pytest.approx(-500.0 * np.tan(theta), rel=1e-3) and abs(dv) < 1e-9
    assert np.allclose(image_motion_px(np.eye(4), turned, K, None), (du, dv), rtol=1e-3)
    moved = np.eye(4)
    moved[1, 3] = 0.002  # 2 mm down (OpenCV y)
    du, dv = image_motion_px(np.eye(4), moved, K, 0.5)
    assert dv == pytest.approx(-500.0 * 0.002 / 0.5, rel=1e-6) and abs(du) < 1e-9
    assert np.allclose(image_motion_px(moved, moved, K, 0.5), 0.0)


def _dot_image() -> np.ndarray:
    rgb = np.zeros((61, 61, 3), np.uint8)
    rgb[30, 30] = 255
    return rgb


@pytest.mark.parametrize("blur", [(12.0, 0.0), (0.0, 12.0), (8.0, 8.0)])
def test_blur_streaks_along_the_motion(blur: tuple[float, float]) -> None:
    noise = CameraNoise(exposure_s=0.01, blur_min_px=1.0)
    out = noisy_rgb(_dot_image(), noise, _rng(), np.array(blur)).astype(float)[..., 0]
    assert out.sum() == pytest.approx(255.0, rel=0.05)  # the light is spread, not lost
    rows, cols = np.nonzero(out > 3)
    along = np.array(blur) / np.hypot(*blur)
    offsets = np.stack([cols - 30, rows - 30], 1)
    extent = offsets @ along
    across = offsets @ np.array([-along[1], along[0]])
    assert extent.max() - extent.min() == pytest.approx(np.hypot(*blur), abs=2.0)
    assert np.abs(across).max() <= 1.0


def test_no_blur_when_still_or_below_the_threshold() -> None:
    noise = CameraNoise(exposure_s=0.01, blur_min_px=1.5)
    dot = _dot_image()
    assert np.array_equal(noisy_rgb(dot, noise, _rng(), None), dot)
    assert np.array_equal(noisy_rgb(dot, noise, _rng(), np.array([1.0, 1.0])), dot)
    assert not np.array_equal(noisy_rgb(dot, noise, _rng(), np.array([1.5, 1.0])), dot)


# --- depth -------------------------------------------------------------------------------
DEPTH = CameraNoise(depth_sigma_m=0.0005, depth_sigma_per_m2=0.003)


@pytest.mark.parametrize("z_m", [0.5, 2.0])
def test_depth_sigma_grows_as_a_plus_b_z_squared(z_m: float) -> None:
    plane = np.full((400, 400), z_m, np.float32)
    out = noisy_depth(plane, DEPTH, _rng())
    expected = 0.0005 + 0.003 * z_m**2  # 1.25 mm at 0.5 m, 12.5 mm at 2 m
    assert depth_sigma_m(np.float32(z_m), 0.0005, 0.003) == pytest.approx(expected)
    assert out.std() == pytest.approx(expected, rel=0.03)
    assert abs(out.mean() - z_m) < expected / 50
    assert out.dtype == np.float32


def test_depth_quantised_in_its_unit_and_no_depth_stays_no_depth() -> None:
    depth = np.full((50, 50), 0.8, np.float32)
    depth[:, :10] = 0.0  # nothing hit
    out = noisy_depth(depth, CameraNoise(depth_sigma_m=0.002, depth_quantum_m=0.001), _rng())
    assert np.all(out[:, :10] == 0.0)
    steps = out[:, 10:] / 0.001
    assert np.allclose(steps, np.rint(steps), atol=1e-3) and len(np.unique(out[:, 10:])) > 3


def _step(near_m: float = 0.6, far_m: float = 0.9) -> np.ndarray:
    depth = np.full((400, 100), far_m, np.float32)
    depth[:, 50:] = near_m  # a step between columns 49 and 50
    return depth


def test_holes_at_a_depth_step_and_none_on_a_plane_or_a_slope() -> None:
    noise = CameraNoise(edge_jump_m=0.02, edge_width_px=2, edge_dropout=0.5)
    holes = noisy_depth(_step(), noise, _rng()) == 0
    cols = np.nonzero(holes.any(0))[0]
    assert set(cols) == {48, 49, 50, 51}  # within 1 px of the pixels beside the step
    assert holes[:, 48:52].mean() == pytest.approx(0.5, abs=0.06)
    plane = np.full((100, 100), 0.9, np.float32)
    assert not (noisy_depth(plane, noise, _rng()) == 0).any()
    slope = np.tile(np.linspace(0.5, 1.5, 100, dtype=np.float32), (100, 1))  # 1 cm a pixel
    assert not (noisy_depth(slope, noise, _rng()) == 0).any()
    small_step = _step(0.89, 0.9)  # 1 cm, under the 2 cm jump
    assert not (noisy_depth(small_step, noise, _rng()) == 0).any()


def test_edges_include_silhouettes_against_no_depth() -> None:
    depth = np.zeros((20, 20), np.float32)
    depth[5:15, 5:15] = 0.7
    edges = depth_edges(depth, 0.02, 1)
    assert edges[5, 10] and edges[10, 14] and not edges[10, 10]


def test_random_dropout_fraction() -> None:
    plane = np.full((400, 400), 0.9, np.float32)
    out = noisy_depth(plane, CameraNoise(dropout=0.01), _rng())
    assert (out == 0).mean() == pytest.approx(0.01, rel=0.1)


# --- seeding and defaults ----------------------------------------------------------------
STORE_LIKE = CameraNoise(
    full_well_e=6000.0,
    read_noise_dn=2.0,
    depth_sigma_m=0.0005,
    depth_sigma_per_m2=0.003,
    depth_quantum_m=0.001,
    edge_width_px=2,
    edge_dropout=0.5,
    dropout=0.005,
)


def _frames(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = _rng(seed)
    rgb = np.tile(np.arange(0, 250, 2, dtype=np.uint8)[None, :, None], (40, 1, 3))
    return noisy_rgb(rgb, STORE_LIKE, rng, None), noisy_depth(_step(), STORE_LIKE, rng)


def test_same_seed_same_frames_other_seed_other_frames() -> None:
    a, b, c = _frames(7), _frames(7), _frames(8)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0]) and not np.array_equal(a[1], c[1])


def test_the_defaults_are_no_noise() -> None:
    quiet = CameraNoise()
    assert not quiet.touches_rgb and not quiet.touches_depth
    rgb, depth = _frames(0)
    assert np.array_equal(noisy_rgb(rgb, quiet, _rng(), np.array([20.0, 0.0])), rgb)
    assert np.array_equal(noisy_depth(depth, quiet, _rng()), depth)


# --- the spec ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "field, value",
    [
        ("depth_sigma_m", "-0.001"),
        ("read_noise_dn", "-1"),
        ("dropout", "1.5"),
        ("full_well_e", "10"),
        ("exposure_s", ".nan"),
    ],
)
def test_out_of_range_values_are_refused_naming_the_field(tmp_path, field: str, value: str) -> None:
    text = f"""
    name: bad
    cameras:
      - name: top
        noise:
          {field}: {value}
    """
    with pytest.raises(ConfigError) as err:
        load_scene(str(scene_file(tmp_path, text)))
    assert err.value.field == f"cameras[0].noise.{field}"
    assert err.value.line == 6
    assert err.value.problem.startswith(f"{field} must be")


def test_an_unknown_noise_field_is_refused(tmp_path) -> None:
    text = """
    name: bad
    cameras:
      - {name: top, noise: {depth_sigma: 0.001}}
    """
    with pytest.raises(ConfigError) as err:
        load_scene(str(scene_file(tmp_path, text)))
    assert err.value.field == "cameras[0].noise.depth_sigma"


def test_the_store_cameras_are_noisy_as_their_sensors_are() -> None:
    store = load_scene("store")
    cams = {c.name: c for c in [*store.robot.cameras, *store.cameras]}
    wrist, top = cams["wrist"].noise, cams["container_top"].noise
    assert wrist is not None and top is not None and cams["head"].noise is None
    assert 2.0 <= wrist.read_noise_dn <= 3.0 and wrist.full_well_e == pytest.approx(10_000)
    assert wrist.exposure_s > 0 and not wrist.touches_depth  # an RGB camera
    assert 0.001 <= depth_sigma_m(0.5, top.depth_sigma_m, top.depth_sigma_per_m2) <= 0.002
    assert top.edge_dropout > 0
    for name in ("home_tidyup", "home_tidyup_hard", "home_tidyup_tray_occupied"):
        spec = load_scene(name)
        assert all(c.noise is None for c in [*spec.robot.cameras, *spec.cameras]), name


# --- the driver, on a rendered scene -------------------------------------------------------
NOISY_SCENE = """
name: noisy
cameras:
  - name: top
    pose: {xyz_m: [0.5, 0.0, 1.5]}
    look_at_m: [0.5, 0.0, 0.0]
    width: 64
    height: 48
    noise:
      full_well_e: 6000
      read_noise_dn: 2.0
      depth_sigma_m: 0.0005
      depth_sigma_per_m2: 0.003
      edge_dropout: 0.5
furniture:
  - {kind: table, name: table, pose: {x_m: 0.5}, size_m: [0.6, 0.4, 0.4]}
"""


@pytest.fixture(scope="module")
def noisy_world(tmp_path_factory):
    """A table seen from 1.5 m above by a 64 x 48 camera with a noise block."""
    from services.sim.world import build_world, settle

    path = scene_file(tmp_path_factory.mktemp("noise"), NOISY_SCENE)
    world = build_world(load_scene(str(path)), with_robot=False)
    settle(world, 0.05)
    return world


def _driver(world, name: str, noise: CameraNoise | None):
    """Another camera where the scene's is, with ``noise``."""
    from services.camera.driver import CameraDriver

    return CameraDriver(
        world, msgspec.structs.replace(world.spec.cameras[0], name=name, noise=noise)
    )


@pytest.mark.render
def test_the_driver_gives_noisy_frames_and_without_noise_the_frames_as_rendered(
    noisy_world,
) -> None:
    from services.camera.driver import CameraDriver

    clean = _driver(noisy_world, "clean", None).capture()
    quiet = _driver(noisy_world, "quiet", CameraNoise()).capture(0.5)
    for field in ("rgb", "depth_m", "intrinsics", "camera_to_world"):
        assert np.array_equal(getattr(clean, field), getattr(quiet, field)), field
    spec = noisy_world.spec.cameras[0]
    noisy = CameraDriver(noisy_world, spec).capture()
    again = CameraDriver(noisy_world, spec).capture()  # seeded by the scene seed and the name
    assert np.array_equal(noisy.rgb, again.rgb) and np.array_equal(noisy.depth_m, again.depth_m)
    diff = noisy.rgb.astype(float) - clean.rgb
    assert abs(diff.mean()) < 0.5 and 1.5 < diff.std() < 6.0
    holes = (noisy.depth_m == 0) & (clean.depth_m > 0)
    assert holes.any() and depth_edges(clean.depth_m, 0.02, 1)[holes].all()  # at the table's rim
    valid = noisy.depth_m > 0
    z = clean.depth_m[valid]
    error = (noisy.depth_m[valid] - z) / depth_sigma_m(z, 0.0005, 0.003)
    assert error.std() == pytest.approx(1.0, abs=0.1) and abs(error.mean()) < 0.1


def _gradients(rgb: np.ndarray) -> np.ndarray:
    """Gradient energy along u and along v (a blur spreads an edge: its squares sum less)."""
    grey = rgb.astype(float).sum(2)
    return np.array(
        [np.square(np.diff(grey, axis=1)).sum(), np.square(np.diff(grey, axis=0)).sum()]
    )


@pytest.mark.render
def test_the_driver_blurs_only_while_the_camera_moves_and_along_its_motion(noisy_world) -> None:
    import sapien

    blurry = _driver(noisy_world, "blurry", CameraNoise(exposure_s=0.02, blur_min_px=0.5))
    sharp = _driver(noisy_world, "sharp", None)
    blurry.note_pose(0.0)
    assert np.array_equal(blurry.capture(0.002).rgb, sharp.capture().rgb)  # standing still
    before = sharp.capture().camera_to_world
    for cam in noisy_world.scene.get_cameras():  # both slide 10 mm along world y in 2 ms
        if cam.name in ("blurry", "sharp"):
            pose = cam.entity.pose
            cam.entity.set_pose(sapien.Pose(p=pose.p + [0.0, 0.01, 0.0], q=pose.q))
    moving, still = blurry.capture(0.004), sharp.capture()
    valid = still.depth_m[still.depth_m > 0]
    motion = image_motion_px(before, still.camera_to_world, still.intrinsics, np.median(valid))
    streak = motion * 0.02 / 0.002
    axis = int(np.argmax(np.abs(streak)))
    assert np.abs(streak[axis]) > 3.0 and np.abs(streak[1 - axis]) < 0.1
    ratio = _gradients(moving.rgb) / _gradients(still.rgb)
    assert ratio[axis] < 0.5 and ratio[1 - axis] > 0.85  # the edges across the motion smear
    assert np.array_equal(blurry.capture(0.006).rgb, sharp.capture().rgb)  # stopped again


class _PoseRecorder:
    """A camera driver stand-in for the service: it records the stamps its pose is noted at."""

    def __init__(self, blurs: bool) -> None:
        from services.world.spec import CameraSpec

        self.spec = CameraSpec(name="cam", rate_hz=0.0)
        self.blurs = blurs
        self.noted: list[float] = []

    def note_pose(self, stamp_s: float) -> None:
        self.noted.append(stamp_s)


@pytest.mark.parametrize("blurs", [True, False])
def test_the_camera_service_notes_the_pose_after_every_step_when_it_blurs(
    bus_session, blurs: bool
) -> None:
    from services.camera.service import CameraService

    driver = _PoseRecorder(blurs)
    service = CameraService(driver, robot="r", session=bus_session)  # type: ignore[arg-type]
    for stamp_s in (0.002, 0.004, 0.004):  # the last: a tick while paused
        service.tick(stamp_s)
    assert driver.noted == ([0.002, 0.004, 0.004] if blurs else [])
