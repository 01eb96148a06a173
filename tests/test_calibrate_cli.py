"""`stowbot calibrate` and its file: the calibration YAML round trip and its errors (file,
line, field), the site and poses it plans from the scene file, bad input refused before
anything starts, and (slow) the whole calibration on the sim robot, its fitted camera pose
checked against the camera's true pose."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.main import app
from services.calibration.file import (
    AreaCalibration,
    BasePose,
    CalibrationFile,
    PointPair,
    Transform,
    dump_calibration,
    load_calibration,
    save_calibration,
)
from services.calibration.rigid import fit_rigid, nearest_rotation, rotation_angle_deg
from services.calibration.target import (
    TARGET_TYPE,
    TargetDesign,
    calibration_site,
    scene_with_target,
    show_poses,
)
from services.common.yamlio import ConfigError
from services.evaluator.calibration import true_camera_to_world
from services.world.spec import load_scene

runner = CliRunner()


def _calibration() -> CalibrationFile:
    rng = np.random.default_rng(0)
    r = nearest_rotation(rng.normal(size=(3, 3)))
    cam = rng.uniform(-0.2, 0.2, (6, 3)) + [0, 0, 0.8]
    rob = cam @ r.T + [0.1, 0.2, 0.3] + rng.normal(0, 0.001, (6, 3))
    fit = fit_rigid(cam, rob)
    pairs = [
        PointPair(camera_m=tuple(c), robot_m=tuple(p), residual_mm=float(e) * 1000)
        for c, p, e in zip(cam, rob, fit.residuals_m, strict=True)
    ]
    area = AreaCalibration(
        camera_to_robot=Transform.of(fit.matrix),
        pairs=pairs,
        residual_rms_mm=fit.rms_m * 1000,
        residual_max_mm=fit.max_m * 1000,
        orientation=fit.rotation.tolist(),
    )
    return CalibrationFile(
        camera="container_top",
        scene="store",
        robot_frame="ur_base",
        base_pose=BasePose(x_m=0.25, y_m=0.22, yaw_deg=90.0),
        camera_to_world=Transform.of(fit.matrix),
        areas={"container": area},
    )


def test_a_calibration_file_round_trips(tmp_path: Path) -> None:
    cal = _calibration()
    path = save_calibration(cal, tmp_path / "calibration" / "container_top.yaml")
    assert load_calibration(path) == cal
    assert not [p for p in path.parent.iterdir() if p.name != path.name]  # no temp file left
    text = path.read_text()
    assert text.startswith("# Camera calibration") and "camera_to_robot:" in text


def _broken(tmp_path: Path, old: str, new: str) -> Path:
    text = dump_calibration(_calibration())
    assert old in text
    path = tmp_path / "bad.yaml"
    path.write_text(text.replace(old, new, 1))
    return path


def _line_of(path: Path, needle: str) -> int:
    return next(i for i, ln in enumerate(path.read_text().splitlines(), 1) if needle in ln)


@pytest.mark.parametrize(
    ("first", "problem"), [("2.0, ", "not a rotation"), ("2.0, 1.0, ", "3 rows of 3 numbers")]
)
def test_a_rotation_that_is_not_one_is_rejected_with_file_line_and_field(
    tmp_path, first: str, problem: str
) -> None:
    text = dump_calibration(_calibration())
    row = re.search(r"  rotation:\n  - \[([-0-9.e]+), ", text)
    path = tmp_path / "bad.yaml"
    path.write_text(text[: row.start(1)] + first + text[row.end(0) :])
    with pytest.raises(ConfigError) as exc:
        load_calibration(path)
    err = exc.value
    assert err.path == path and err.field == "camera_to_world.rotation"
    assert err.line == _line_of(path, "rotation:") and problem in err.problem


@pytest.mark.parametrize(
    ("old", "new", "field", "problem"),
    [
        ("yaw_deg: 90.0}", "yaw_deg: 90.0, z_m: 1}", "base_pose.z_m", "unknown field"),
        ("residual_rms_mm: ", "residual_rms_mm: 9", "areas.container.residual_rms_mm", "RMS"),
        ("robot_frame: ur_base", "robot_frame:", "robot_frame", "has no value"),
    ],
    ids=["unknown_field", "rms_not_the_pairs", "empty_value"],
)
def test_bad_calibration_fields_are_named(tmp_path, old, new, field, problem) -> None:
    path = _broken(tmp_path, old, new)
    with pytest.raises(ConfigError) as exc:
        load_calibration(path)
    assert exc.value.field == field and problem in exc.value.problem
    assert exc.value.line == _line_of(path, field.split(".")[-1])
    assert str(exc.value).startswith(f"{path}:{exc.value.line}:")


def test_too_few_pairs_in_a_file_are_rejected(tmp_path) -> None:
    text = dump_calibration(_calibration())
    head, pairs = text.split("    pairs:\n")
    items = pairs.split("    - camera_m")
    kept = "    - camera_m".join(items[:5])  # 4 pairs, then the rest of the area
    rest = items[-1][items[-1].index("    residual_rms_mm") :]
    path = tmp_path / "few.yaml"
    path.write_text(head + "    pairs:\n" + kept + rest)
    with pytest.raises(ConfigError, match="at least 5 point pairs, got 4") as exc:
        load_calibration(path)
    assert exc.value.field == "areas.container.pairs"


# --- the site, from the scene file -------------------------------------------------------
def test_the_store_site_puts_the_bar_beside_the_container_over_the_table_edge() -> None:
    scene = load_scene("store")
    site = calibration_site(scene, "container_top")
    design = TargetDesign.from_catalog()
    assert site.container.name == "container" and site.table_top_z_m == pytest.approx(0.40)
    # The robot before the table's side towards its start, facing it.
    assert site.base_pose == pytest.approx((0.25, 0.22, math.pi / 2))
    # The bar along +y, in the 10 cm strip at the table's -x end, its near end 6 cm beyond
    # the table's near edge (y 0.60), its grip 2 cm from that end.
    assert site.bar_yaw_rad == pytest.approx(math.pi / 2)
    assert site.grip_xy_m == pytest.approx((-0.05, 0.56))
    assert site.grip_z_m == pytest.approx(0.40 + design.height_m / 2)
    assert design.grip_to_marker_m == pytest.approx(0.15)
    assert site.target_placement["pose"] == {"x_m": -0.3, "y_m": -0.14, "yaw_deg": 90.0}


def test_the_scene_with_the_bar_loads_and_keeps_the_other_objects(tmp_path) -> None:
    site = calibration_site(load_scene("store"), "container_top")
    path = tmp_path / "store_calibration.yaml"
    path.write_text(scene_with_target("store", site))
    scene = load_scene(str(path))
    store = load_scene("store")
    assert scene.objects[:-1] == store.objects  # (their marker ids follow their order)
    assert scene.objects[-1].type == TARGET_TYPE and scene.objects[-1].support == "side_table"


def test_the_poses_spread_over_the_container_and_turn_the_tool() -> None:
    site = calibration_site(load_scene("store"), "container_top")
    arm = np.array(site.base_pose[:2])
    poses = show_poses(8, site, arm_xy_m=arm, yaw_deg=60, tilt_deg=15)
    xyz = np.array([p for p, _ in poses])
    assert np.all(np.abs(xyz[:, 0] - 0.25) <= 0.13) and np.all(np.abs(xyz[:, 1] - 0.85) <= 0.08)
    assert np.all((0.62 <= xyz[:, 2]) & (xyz[:, 2] <= 0.78))
    assert np.ptp(xyz, axis=0).min() > 0.08  # a volume, not a plane
    rots = [r for _, r in poses]
    angles = [rotation_angle_deg(rots[0], r) for r in rots[1:]]
    assert max(angles) > 60  # (the offset on the tool needs turns)
    for r in rots:  # the approach stays within the tilt of straight down
        assert np.degrees(np.arccos(-r[2, 0])) < 15 * math.sqrt(2) + 1


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["nope"], "no camera 'nope' in scene 'store'"),
        (["wrist"], "camera 'wrist' rides on the robot"),
        (["container_top", "--poses", "4"], "--poses must be at least 5, got 4"),
        (["container_top", "--scene", "missing_scene"], "no scene named 'missing_scene'"),
    ],
    ids=["unknown_camera", "robot_camera", "too_few_poses", "unknown_scene"],
)
def test_bad_input_is_refused_before_anything_starts(tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["calibrate", *args], terminal_width=200)
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert not (tmp_path / "runs").exists()  # no stack was started


# --- end to end on the sim -----------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.render
def test_calibrate_the_container_camera_on_the_sim(tmp_path, monkeypatch) -> None:
    """The real stack (router, sim host with the camera, arm service) and the real fit. The
    fitted camera pose is compared with the scene's: the tolerance follows from the residual
    RMS s over N pairs spread ~0.1 m (rotation ~ s / 0.1 m / sqrt(N) rad, the camera 0.75 m
    away), times 3, plus 1 mm for the frames' principal point, half a pixel off OpenCV's
    convention (measured: 0.500 px), which the fit takes up as a 0.05 deg turn. On the stock
    scene, with three calibration grasps (the calibration set's balls 0.2 m out, where the
    fingers centre each) fitting the oblique-view correction."""
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "container_top.yaml"
    result = runner.invoke(
        app,
        ["calibrate", "container_top", "--scene", "store_stock", "--grasps", "3"]
        + ["--out", str(out), "--json"],
        terminal_width=80,
    )
    assert result.exit_code == 0, result.output
    got = json.loads(result.stdout)
    oblique = got["oblique"]
    assert len(oblique["grasps"]) == 3 and not oblique["skipped"]
    for g in oblique["grasps"]:
        assert g["distance_from_centre_mm"] == pytest.approx(200, abs=15)
        # The calibration's own error at the floor (a few mm) plus the view's: the fingers
        # found each ball within the open margin and left it standing where they put it.
        assert abs(g["error_along_axis_mm"]) < 6.0
    assert oblique["rms_after_mm"] <= oblique["rms_before_mm"] + 1e-9
    spec = load_calibration(out).areas["container"].oblique
    assert spec is not None and spec.grasps == 3
    assert abs(spec.coefficients[0]) < 0.03  # under 6 mm at 0.2 m
    n = got["poses"] - len(got["poses_missed"])
    assert n >= 7 and got["residual_rms_mm"] <= 2.0  # the target
    cal = load_calibration(out)
    area = cal.areas["container"]
    assert area.residual_rms_mm == pytest.approx(got["residual_rms_mm"], abs=0.01)
    truth = true_camera_to_world(load_scene("store"), "container_top")
    fitted = cal.camera_to_world.matrix
    s_m = got["residual_rms_mm"] / 1000
    rot_tol_rad = 3 * s_m / 0.1 / math.sqrt(n) + math.radians(0.05)
    assert rotation_angle_deg(fitted[:3, :3], truth[:3, :3]) < math.degrees(rot_tol_rad)
    pos_err = np.linalg.norm(fitted[:3, 3] - truth[:3, 3])
    assert pos_err < 0.75 * rot_tol_rad + 3 * s_m + 0.001
    # Where it matters: a point on the container's floor, through the camera, lands within
    # what the two tolerances above allow there: the rotation's over the camera's 1.04 m to
    # the floor, plus 3 s + 1 mm. (A bound of 3 s + 1 mm alone left the rotation out: on the
    # 600 x 400 mm crate a fresh run put the floor point 5.1 mm off at s = 1.0 mm, its
    # rotation and position within their tolerances.)
    floor = np.array([0.25, 0.85, 0.41, 1.0])
    mapped = fitted @ np.linalg.inv(truth) @ floor
    reach = np.linalg.norm(truth[:3, 3] - floor[:3])
    assert np.linalg.norm(mapped[:3] - floor[:3]) < rot_tol_rad * reach + 3 * s_m + 0.001
    # The container's safe area in the UR base frame (the robot stood at (0.25, 0.17)
    # facing +y; the UR base's x points back: the container's centre is at x = -0.68): its
    # inside, 580 x 380 mm, less the palm's half diagonal (67 mm) and 5 mm; a target 5 mm
    # from a wall is moved in. (The base stops within 1 cm of its goal.)
    safe = cal.areas["container"].safe_area
    assert safe.center_xy_m == pytest.approx((-0.68, 0.0), abs=0.01)
    assert safe.yaw_deg == pytest.approx(90.0, abs=0.5)
    assert safe.half_extents_m == pytest.approx((0.29 - 0.0721, 0.19 - 0.0721), abs=1e-3)
    yaw = math.radians(safe.yaw_deg)
    at_wall = np.add(safe.center_xy_m, 0.165 * np.array([-math.sin(yaw), math.cos(yaw)]))
    clamped, moved = safe.area().clamp(at_wall)
    inward = np.linalg.norm(clamped - np.asarray(safe.center_xy_m))
    assert moved and inward == pytest.approx(0.19 - 0.0721, abs=1e-3)
