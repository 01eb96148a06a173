"""`stowbot experiment calibration`: the scoring on synthetic fits (a known turn and shift of
the true camera gives the errors it should, a floor point's error as geometry says), the
loop keeping a failed run with its reason, the table read at 80 columns, bad input refused
before anything starts, and (slow) one real 5-pose calibration on the sim, scored."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console
from typer.testing import CliRunner

from bench.calibration import (
    TARGET_RMS_MM,
    CalibrationFigures,
    CalibrationRun,
    floor_errors_mm,
    floor_points,
    measure_calibration,
    pose_error,
    score,
    summarise,
)
from cli.calibration_experiment import failures, runs_table, status_line, summary_table
from cli.main import app
from services.calibration.procedure import CalibrationResult, PoseMeasurement
from services.calibration.rigid import CalibrationError, RigidFit, ToolOffsetFit
from services.calibration.target import TargetDesign, calibration_site
from services.common.geometry import rot_z
from services.evaluator.calibration import true_camera_to_world
from services.world.spec import load_scene

runner = CliRunner()


def _pose(r: np.ndarray, t) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, t
    return m


def _turn(axis, deg: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return Rotation.from_rotvec(np.radians(deg) * axis).as_matrix()


@pytest.fixture(scope="module")
def store():
    scene = load_scene("store")
    return calibration_site(scene, "container_top"), true_camera_to_world(scene, "container_top")


def test_the_true_camera_looks_straight_down_from_the_scene_files_eye(store) -> None:
    _, truth = store
    assert truth[:3, 3] == pytest.approx([0.25, 0.85, 1.45])
    assert truth[:3, 2] == pytest.approx([0, 0, -1])  # OpenCV z: the optical axis
    assert np.linalg.det(truth[:3, :3]) == pytest.approx(1.0)


def test_a_known_turn_and_shift_give_their_errors() -> None:
    truth = _pose(_turn([0.3, -0.2, 0.9], 70), [0.1, 0.2, 1.3])
    shift = np.array([0.002, -0.001, 0.002])  # 3 mm
    fitted = _pose(truth[:3, :3] @ _turn([1, 2, 0], 0.4), truth[:3, 3] + shift)
    mm, deg = pose_error(fitted, truth)
    assert mm == pytest.approx(3.0) and deg == pytest.approx(0.4)
    assert pose_error(truth, truth) == pytest.approx((0.0, 0.0), abs=1e-5)


def test_the_floor_points_are_its_centre_and_two_inside_corners(store) -> None:
    site, _ = store
    # The container (500 x 360 x 100 mm, 10 mm walls) on the table top at 0.40 m.
    assert floor_points(site) == pytest.approx(
        np.array([[0.25, 0.85, 0.41], [0.01, 0.68, 0.41], [0.49, 1.02, 0.41]])
    )


def test_a_floor_point_moves_with_the_fitted_cameras_turn_and_shift(store) -> None:
    site, truth = store
    points = floor_points(site)
    # Turned about its optical axis (through the floor's centre): the centre stays, a corner
    # r from the axis moves by the chord 2 r sin(theta / 2).
    theta = 0.5
    turned = truth @ _pose(rot_z(math.radians(theta))[:3, :3], [0, 0, 0])
    r = math.hypot(0.24, 0.17)
    chord = 1e3 * 2 * r * math.sin(math.radians(theta) / 2)
    assert floor_errors_mm(turned, truth, points) == pytest.approx([0.0, chord, chord], abs=1e-9)
    # Shifted: every point by the shift.
    shifted = truth.copy()
    shifted[:3, 3] += [0.0, 0.003, -0.004]
    assert floor_errors_mm(shifted, truth, points) == pytest.approx([5.0] * 3)
    # Turned about a horizontal axis: the floor 1.04 m below swings by ~ 1.04 m x angle.
    tilted = truth @ _pose(_turn([1, 0, 0], 0.1), [0, 0, 0])
    assert floor_errors_mm(tilted, truth, points)[0] == pytest.approx(
        1e3 * 1.04 * math.radians(0.1), rel=1e-3
    )


def _result(site, truth: np.ndarray, delta: np.ndarray, residuals_mm) -> CalibrationResult:
    """A calibration whose camera -> UR base is the true one after ``delta`` (camera frame)."""
    base = _pose(rot_z(math.pi / 2)[:3, :3], [0.25, 0.22, 0.45])
    fitted = np.linalg.inv(base) @ truth @ delta
    fit = RigidFit(
        rotation=fitted[:3, :3],
        translation_m=fitted[:3, 3],
        residuals_m=np.asarray(residuals_mm, float) / 1e3,
    )
    measurement = PoseMeasurement(
        index=0,
        marker_camera_m=np.zeros(3),
        spread_mm=0.0,
        tcp_to_arm_base=np.eye(4),
        marker_rotation_camera=np.eye(3),
        side_px=40.0,
        frames_seen=3,
    )
    return CalibrationResult(
        site=site,
        design=TargetDesign.from_catalog(),
        measurements=[measurement] * len(residuals_mm),
        missed=[],
        fit=ToolOffsetFit(fit=fit, offset_m=np.zeros(3), observability=0.1, iterations=3),
        arm_base_to_world=base,
        orientation=fitted[:3, :3],
        spread_camera_m=0.0012,
        spread_floor_m=0.0007,
    )


def test_a_run_is_scored_through_the_arm_base_in_the_world(store) -> None:
    site, truth = store
    delta = _pose(_turn([0, 1, 0], 0.2), [0.003, 0.0, 0.004])  # 5 mm, 0.2 deg
    run = score(
        _result(site, truth, delta, [1.0, 2.0, 1.0, 2.0, 1.0, 1.0]),
        truth,
        poses=6,
        seed=0,
        wall_s=80.0,
    )
    assert run.pairs == 6 and run.residual_max_mm == pytest.approx(2.0)
    assert run.residual_rms_mm == pytest.approx(math.sqrt((4 * 1 + 2 * 4) / 6))
    assert run.camera_mm == pytest.approx(5.0) and run.camera_deg == pytest.approx(0.2)
    assert run.floor_mm == pytest.approx(
        list(floor_errors_mm(truth @ delta, truth, floor_points(site)))
    )
    assert run.floor_worst_mm == max(run.floor_mm) > 5.0
    assert run.jackknife_camera_mm == pytest.approx(1.2)
    assert run.jackknife_floor_mm == pytest.approx(0.7)


def test_the_loop_scores_each_run_and_keeps_a_failed_one_with_its_reason(store) -> None:
    site, truth = store
    asked, said = [], []

    def calibrate(poses: int, seed: int, say) -> CalibrationResult:
        asked.append((poses, seed))
        say("pose 1")
        if (poses, seed) == (8, 1):
            raise CalibrationError("the camera saw the marker in 3 of 8 poses")
        shift = _pose(np.eye(3), [0.001 * (poses + seed), 0, 0])
        return _result(site, truth, shift, [1.0 + seed] * poses)

    figures = measure_calibration(
        [5, 8],
        [0, 1],
        calibrate=calibrate,
        frames=3,
        say=lambda n, seed, m: said.append((n, seed, m)),
    )
    assert asked == [(5, 0), (5, 1), (8, 0), (8, 1)]
    assert said[-1] == (8, 1, "pose 1")
    failed = figures.runs[-1]
    assert failed.residual_rms_mm is None and "3 of 8 poses" in failed.error
    assert [r.camera_mm for r in figures.of(5)] == pytest.approx([5.0, 6.0])
    five, eight = summarise(figures)
    assert (five.runs, five.failed, eight.runs, eight.failed) == (2, 0, 2, 1)
    assert five.residual_rms_mm == pytest.approx(1.5) and five.camera_mm == pytest.approx(5.5)
    assert eight.camera_mm == pytest.approx(8.0)  # the medians of the runs that finished
    assert five.meets_target and eight.meets_target


def _fake_figures() -> CalibrationFigures:
    runs = [
        CalibrationRun(
            poses=n,
            seed=0,
            wall_s=105.3,
            pairs=n,
            residual_rms_mm=rms,
            residual_max_mm=rms * 1.7,
            camera_mm=12.34,
            camera_deg=0.481,
            floor_mm=[1.5, 3.81, 2.2],
            jackknife_camera_mm=None if n == 5 else 11.2,
            jackknife_floor_mm=None if n == 5 else 10.4,
        )
        for n, rms in ((5, 1.01), (8, 1.24), (12, 2.31))
    ]
    runs.append(CalibrationRun(poses=12, seed=1, wall_s=61.0, error="marker not seen"))
    return CalibrationFigures(scene="store", camera="container_top", frames=3, runs=runs)


def test_the_table_and_summaries_read_at_80_columns() -> None:
    figures = _fake_figures()
    console = Console(width=80, record=True)
    console.print(runs_table(figures))
    console.print(summary_table(figures))
    text = console.export_text()
    status = Console(width=80, record=True)
    for run in figures.runs[:3]:  # a run's status line as it ends: one line each
        status.print(status_line(run), highlight=False)
    assert len(status.export_text().splitlines()) == 3
    assert all(len(line) <= 80 for line in text.splitlines())
    assert "…" not in text  # no header or cell cut short
    for needle in ("RMS", "floor", "cam/floor", "11.2/10.4", "3.8", "105", "target"):
        assert needle in text, needle
    rows = [ln for ln in text.splitlines() if ln.startswith("│")]
    assert len(rows) == 4 + 3  # the runs, then a median per pose count
    assert "- │   61 │" in rows[3]  # the failed run: no figures, its time
    assert "2 (1 failed)" in rows[-1] and "2.31" in rows[-1] and "not met" in rows[-1]
    assert f"<= {TARGET_RMS_MM:g}: met" in rows[4]
    assert failures(figures) == ["12 poses, seed 1 failed: marker not seen"]


@pytest.mark.parametrize(
    ("poses", "message"),
    [("4,8", "--poses must be at least 5, got 4"), ("five", "pose counts like 5,8,12")],
)
def test_bad_pose_counts_are_refused_before_anything_starts(
    tmp_path, monkeypatch, poses: str, message: str
) -> None:
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["experiment", "calibration", "--poses", poses])
    assert result.exit_code == 2 and message in result.output
    assert not (tmp_path / "runs").exists()


@pytest.mark.slow
@pytest.mark.render
def test_one_real_calibration_is_scored_and_writes_no_calibration_file(
    tmp_path: Path, monkeypatch
) -> None:
    """`stowbot calibrate`'s stack and procedure at 5 poses (the paper's count), scored: within
    the issue's 2 mm residual, the camera and a floor point within what its residuals allow
    (wide: a wrong convention or composition is off by tens of mm or degrees)."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("STOWBOT_CALIBRATION_DIR", str(tmp_path / "calibration"))
    result = runner.invoke(
        app, ["experiment", "calibration", "--poses", "5", "--seeds", "1", "--json"]
    )
    assert result.exit_code == 0, result.output
    got = json.loads(result.stdout)
    (run,) = got["runs"]
    assert run["error"] == "" and run["pairs"] == 5 and run["poses"] == 5
    assert 0 < run["residual_rms_mm"] <= TARGET_RMS_MM <= got["target_residual_rms_mm"]
    assert run["residual_max_mm"] >= run["residual_rms_mm"]
    assert run["camera_mm"] < 20.0 and run["camera_deg"] < 1.0  # (1 deg: 18 mm at 1 m)
    assert len(run["floor_mm"]) == 3 and run["floor_worst_mm"] < 8.0
    assert run["jackknife_camera_mm"] is None  # none at 5 pairs
    assert got["summary"][0]["meets_target"] is True
    assert not (tmp_path / "calibration").exists()
    (run_dir,) = (tmp_path / "runs").iterdir()
    assert (run_dir / "poses5-seed0" / "scene.yaml").is_file()
