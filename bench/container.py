"""Container detection (store paper II.B.2) over seeded store_stock layouts, emptied as in a run.

Per seed the scene's 27 rice balls are laid out (each moved by up to 3 mm, turned by up to
3 deg), and the container camera's frame is taken; then, as the stock task would, a column is
picked (seeded) and one to three balls are taken out of it from its -x end, the world steps on,
and the next frame is taken, until the container is empty or ``max_frames`` frames are taken.
Once per seed, after the first take from a column, the next ball of that column is knocked over
onto its face in the emptied space (it settles in physics): it must be left out, not counted.
Each frame goes through perception's own functions on its pixels; the evaluator scores it
against the simulator's truth (the renderer's entity per pixel for the masks, the catalog hull
at the true pose for the centres and widths).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from services.perception.container_columns import locate_items
from services.perception.container_layout import ContainerLayout, container_layout

if TYPE_CHECKING:
    from services.calibration.file import CalibrationFile

SCENE = "store_stock"
CAMERA = "container_top"
# The targets: right count and type per column in >= 99 % of frames; mask IoU >= 0.85;
# centroid error <= 3 mm after the corrections (the calibration helper's; raw error here).
TARGET_FRAMES_OK = 0.99
TARGET_IOU = 0.85
TARGET_CENTROID_MM = 3.0
SETTLE_S = 0.1  # after items are taken out (the rest stand still; a knocked-over one: 0.5 s)


@dataclass(kw_only=True)
class FrameRecord:
    seed: int
    step: int
    score: object  # services.evaluator.container.FrameScore
    segment_ms: float
    # With a calibration: the same frame's items after its oblique correction (the score
    # above: measured through the calibrated camera pose, uncorrected).
    corrected: object | None = None
    render_s: float


@dataclass(kw_only=True)
class ContainerFigures:
    seeds: list[int]
    frames: list[FrameRecord] = field(default_factory=list)
    calibration: str | None = None  # the calibration file the frames were measured through

    def ious(self) -> np.ndarray:
        return np.array([v for f in self.frames for v in f.score.ious])

    def item_errors(self) -> list:
        return [e for f in self.frames for e in f.score.items]

    def group_errors(self, n: int) -> list:
        return [g for f in self.frames for g in f.score.groups if g.n == n]

    def frames_ok(self) -> int:
        return sum(f.score.columns_ok for f in self.frames)


def _knock_over(world, name: str, towards_m: float, yaw_rad: float) -> None:
    """Lay the ball ``name`` on its face, its centre moved ``towards_m`` along the container's
    x (into the emptied space), just above the floor; physics settles it."""
    import sapien

    from services.common.geometry import matrix_to_quat_wxyz, rot_x
    from services.world.geometry import part_points

    placed, entity = world.objects[name]
    model = world.catalog.objects[placed.type]
    pose = entity.pose.to_transformation_matrix().astype(np.float64)
    hull = np.concatenate([part_points(p, 24) for p in model.parts])
    floor_z = pose[2, 3] + float((hull @ pose[:3, :3].T)[:, 2].min())
    turn = pose[:3, :3] @ rot_x(np.pi / 2)[:3, :3]  # its thickness axis upright: on its face
    xyz = pose[:3, 3] + np.array([np.cos(yaw_rad), np.sin(yaw_rad), 0.0]) * towards_m
    xyz[2] = floor_z - float((hull @ turn.T)[:, 2].min()) + 0.002
    entity.set_pose(sapien.Pose(p=xyz, q=matrix_to_quat_wxyz(turn)))


def measure_container(
    seeds: list[int],
    max_frames: int = 20,
    knock_over: bool = True,
    done: Callable[[], None] = lambda: None,
    calibration: CalibrationFile | None = None,
    area: str = "container",
) -> tuple[ContainerFigures, ContainerLayout]:
    """Render, locate and score the container's frames of every seed (module docstring).
    With a ``calibration`` (``stowbot calibrate``), frames are measured through its camera
    pose instead of the installed one, and scored again after its oblique correction."""
    from services.calibration.correction import correct_world_points
    from services.camera.driver import CameraDriver
    from services.evaluator.container import score_frame, true_items
    from services.sim.world import build_world, settle
    from services.world.spec import load_scene

    if calibration is not None and area not in calibration.areas:
        raise ValueError(
            f"the calibration has no area {area!r} (has {', '.join(calibration.areas)})"
        )
    spec = load_scene(SCENE)
    layout = container_layout(spec)
    camera = next(c for c in spec.cameras if c.name == CAMERA)
    yaw = np.deg2rad(layout.container.yaw_deg)
    figures = ContainerFigures(seeds=list(seeds))
    for seed in seeds:
        world = build_world(spec, seed=seed, with_robot=False)
        settle(world, 0.3)
        driver = CameraDriver(world, camera)
        rng = np.random.default_rng([seed, 19])
        along = {
            n: float(layout.container.to_local(e.pose.p[:2])[0])
            for n, (_, e) in world.objects.items()
        }
        queues = {
            c.type: sorted(
                [n for n, (p, _) in world.objects.items() if p.type == c.type], key=along.get
            )
            for c in layout.columns
        }
        knocked = not knock_over
        lying: list[str] = []  # knocked over: it stays where it fell, the takes pass it by
        for step in range(max_frames):
            t0 = time.perf_counter()
            frame = driver.capture()
            render_s = time.perf_counter() - t0
            names = [n for q in queues.values() for n in q] + lying
            truth = true_items(world, driver.entity_ids(), yaw, names)
            camera_xy = frame.camera_to_world[:2, 3]
            if calibration is not None:
                frame = dataclasses.replace(
                    frame, camera_to_world=calibration.camera_to_world.matrix
                )
            t0 = time.perf_counter()
            result = locate_items(frame, layout)
            ms = 1e3 * (time.perf_counter() - t0)
            score = score_frame(result, truth, layout, camera_xy)
            corrected = None
            if calibration is not None:
                fitted = calibration.areas[area].oblique
                oblique = None if fitted is None else fitted.correction()
                w2r = calibration.world_to_robot(area)
                for item in result.items:
                    item.centre_m = correct_world_points(item.centre_m, w2r, oblique)[0]
                corrected = score_frame(result, truth, layout, camera_xy)
            figures.frames.append(
                FrameRecord(
                    seed=seed,
                    step=step,
                    score=score,
                    segment_ms=ms,
                    render_s=render_s,
                    corrected=corrected,
                )
            )
            done()
            full = [t for t, q in queues.items() if q]
            if not full:
                break
            column = full[int(rng.integers(len(full)))]
            take = int(rng.integers(1, 4))
            for name in queues[column][:take]:
                world.scene.remove_entity(world.objects[name][1])
            queues[column] = queues[column][take:]
            settle_s = SETTLE_S
            if not knocked and len(queues[column]) > 1:
                _knock_over(world, queues[column][0], -0.03, yaw)
                lying.append(queues[column].pop(0))
                knocked, settle_s = True, 0.5
            settle(world, settle_s)
    return figures, layout
