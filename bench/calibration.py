"""The store paper's camera calibration (II.B.3: SVD from >= 5 point pairs) measured against
the truth: ``stowbot calibrate``'s own run (its stack, :func:`run_calibration`) per pose count
and seed, each fit scored by the evaluator's truth.

Per run: the pairs used, their residual RMS and max; the fitted camera -> world (the fit's
camera -> UR base after the UR base in the world the robot's FK gave) against the camera's
true pose, in position (mm) and rotation (deg); and where it matters, a point on the
container's floor seen by the true camera and mapped through the fitted one, at the floor's
centre and two opposite corners of its inside (the worst is the figure). The jackknife
standard errors are the procedure's own (none with 5 pairs); the wall time includes the
stack's start.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from services.calibration.procedure import CalibrationResult
from services.calibration.rigid import CalibrationError, rotation_angle_deg
from services.calibration.robot import MoveFailed
from services.calibration.target import Site
from services.common.geometry import rot_z

SCENE = "store"
CAMERA = "container_top"
TARGET_RMS_MM = 2.0  # the target for the residual

# One calibration on a fresh stack: (poses, seed, say) -> its result.
Calibrate = Callable[[int, int, Callable[[str], None]], CalibrationResult]


@dataclass(kw_only=True)
class CalibrationRun:
    poses: int
    seed: int
    wall_s: float
    pairs: int = 0
    residual_rms_mm: float | None = None  # None: the run failed (``error`` says why)
    residual_max_mm: float | None = None
    camera_mm: float | None = None  # fitted camera position - true
    camera_deg: float | None = None  # rotation between them
    floor_mm: list[float] = field(default_factory=list)  # centre, corner, corner
    jackknife_camera_mm: float | None = None
    jackknife_floor_mm: float | None = None
    error: str = ""

    @property
    def floor_worst_mm(self) -> float | None:
        return max(self.floor_mm) if self.floor_mm else None


@dataclass(kw_only=True)
class CalibrationFigures:
    scene: str
    camera: str
    frames: int
    runs: list[CalibrationRun] = field(default_factory=list)

    def of(self, poses: int) -> list[CalibrationRun]:
        return [r for r in self.runs if r.poses == poses]

    @property
    def pose_counts(self) -> list[int]:
        return list(dict.fromkeys(r.poses for r in self.runs))


@dataclass(kw_only=True, frozen=True)
class Summary:
    poses: int
    runs: int
    failed: int
    residual_rms_mm: float | None  # medians over the runs that finished
    camera_mm: float | None
    camera_deg: float | None
    floor_worst_mm: float | None

    @property
    def meets_target(self) -> bool | None:
        if self.residual_rms_mm is None:
            return None
        return self.residual_rms_mm <= TARGET_RMS_MM


def pose_error(fitted: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """A 4 x 4 pose against the true one: position error (mm), rotation between them (deg)."""
    mm = 1e3 * float(np.linalg.norm(fitted[:3, 3] - truth[:3, 3]))
    return mm, rotation_angle_deg(fitted[:3, :3], truth[:3, :3])


def floor_points(site: Site) -> np.ndarray:
    """The container floor's centre and two opposite corners of its inside (world, 3 x 3),
    from the scene file: on its floor (the walls' thickness above its base)."""
    box = site.container
    width, depth, height = box.size_m
    half = np.array([width / 2 - box.wall_m, depth / 2 - box.wall_m])
    z = site.container_top_z_m - height + box.wall_m
    turn = rot_z(site.container_yaw_rad)[:2, :2]
    return np.array(
        [
            [*(site.container_center_xy_m + turn @ (s * half)), z]
            for s in (np.zeros(2), np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
        ]
    )


def floor_errors_mm(fitted: np.ndarray, truth: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    """Each world point as the true camera sees it, mapped back through the fitted camera:
    its distance (mm) from where it is."""
    p = np.c_[points_m, np.ones(len(points_m))]
    mapped = (fitted @ np.linalg.inv(truth) @ p.T).T[:, :3]
    return 1e3 * np.linalg.norm(mapped - points_m, axis=1)


def _mm(v: float | None) -> float | None:
    return None if v is None else 1e3 * v


def score(
    result: CalibrationResult, truth: np.ndarray, *, poses: int, seed: int, wall_s: float
) -> CalibrationRun:
    """One calibration's figures against the camera's true pose (camera -> world)."""
    fit = result.fit.fit
    fitted = result.camera_to_world
    camera_mm, camera_deg = pose_error(fitted, truth)
    return CalibrationRun(
        poses=poses,
        seed=seed,
        wall_s=wall_s,
        pairs=len(result.measurements),
        residual_rms_mm=1e3 * fit.rms_m,
        residual_max_mm=1e3 * fit.max_m,
        camera_mm=camera_mm,
        camera_deg=camera_deg,
        floor_mm=[float(e) for e in floor_errors_mm(fitted, truth, floor_points(result.site))],
        jackknife_camera_mm=_mm(result.spread_camera_m),
        jackknife_floor_mm=_mm(result.spread_floor_m),
    )


def _median(values: list[float | None]) -> float | None:
    got = [v for v in values if v is not None]
    return float(np.median(got)) if got else None


def summarise(figures: CalibrationFigures) -> list[Summary]:
    """Per pose count, the medians over its runs that finished."""
    out = []
    for n in figures.pose_counts:
        runs = figures.of(n)
        out.append(
            Summary(
                poses=n,
                runs=len(runs),
                failed=sum(r.residual_rms_mm is None for r in runs),
                residual_rms_mm=_median([r.residual_rms_mm for r in runs]),
                camera_mm=_median([r.camera_mm for r in runs]),
                camera_deg=_median([r.camera_deg for r in runs]),
                floor_worst_mm=_median([r.floor_worst_mm for r in runs]),
            )
        )
    return out


def measure_calibration(
    poses: list[int],
    seeds: list[int],
    *,
    calibrate: Calibrate,
    frames: int,
    scene: str = SCENE,
    camera: str = CAMERA,
    say: Callable[[int, int, str], None] = lambda poses, seed, message: None,
    done: Callable[[CalibrationRun], None] = lambda run: None,
) -> CalibrationFigures:
    """Every pose count at every seed, one fresh calibration each (``calibrate``), scored
    against the camera's true pose. A run that fails is kept with its reason."""
    from services.evaluator.calibration import true_camera_to_world
    from services.world.spec import load_scene

    truth = true_camera_to_world(load_scene(scene), camera)
    figures = CalibrationFigures(scene=scene, camera=camera, frames=frames)
    for n in poses:
        for seed in seeds:
            t0 = time.monotonic()
            try:
                result = calibrate(n, seed, lambda m, n=n, seed=seed: say(n, seed, m))
            except (CalibrationError, MoveFailed) as exc:
                run = CalibrationRun(
                    poses=n, seed=seed, wall_s=time.monotonic() - t0, error=str(exc)
                )
            else:
                run = score(result, truth, poses=n, seed=seed, wall_s=time.monotonic() - t0)
            figures.runs.append(run)
            done(run)
    return figures
