"""The store paper's marker accuracy test (its Table II) and the filter chain's ablation.

``scenes/marker_test.yaml``: three cards (4x4 6 mm, 6x6 6 mm, 6x6 8 mm) on a table, a
camera with the wrist camera's optics and sensor 600 mm from the middle one at 40 deg. One
measurement per seed (the cards move by millimetres): ``frames`` frames rendered 1/27 s
apart (the paper's camera rate; its 3 s window held 81), each card located from them by the
perception's own functions on the pixels, the error taken against the simulator's truth by
the evaluator. On the same frames the ablation: one frame, the mean of the window, + DBSCAN,
+ 2 sigma (the paper's chain). A detection of an id that no card carries, or of a card's id
more than 2 cm from it, is a false detection. The detection's own time per frame
(preprocessing, detection, corner refinement, PnP) is timed apart from the rendering.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from services.perception.markers import (
    MarkerConfig,
    Sighting,
    estimate_products,
    expected_rotation,
    markers_of,
    sightings_in_frame,
)
from services.perception.messages import ProductMarkers

SCENE = "marker_test"
CAMERA = "marker_test"
PAPER_RATE_HZ = 27.0  # the paper's industrial camera, frames a second
# Table II: five errors (mm) per marker type, and their average.
PAPER_TABLE_II = {
    "marker_card_4x4_6mm": ((11.85, 20.38, 27.09, 11.67, 19.96), 18.19),
    "marker_card_6x6_6mm": ((27.04, 20.02, 13.86, 10.84, 12.05), 16.76),
    "marker_card_6x6_8mm": ((43.43, 43.24, 105.6, 49.23, 54.16), 59.12),
}
LABELS = {
    "marker_card_4x4_6mm": "(i) 4x4 6 mm",
    "marker_card_6x6_6mm": "(ii) 6x6 6 mm",
    "marker_card_6x6_8mm": "(iii) 6x6 8 mm",
}
# The chain's stages, each on the same sightings: (name, one frame only, DBSCAN, 2 sigma).
STAGES = (
    ("one frame", True, False, False),
    ("window mean", False, False, False),
    ("+ DBSCAN", False, True, False),
    ("+ 2 sigma", False, True, True),
)
FALSE_RADIUS_M = 0.02
CARDS_FACE_XY = (0.0, -1.0)  # the cards' fronts face the world's -y (the scene file)
TARGET_MM, TARGET_DEG = 3.0, 2.0  # the targets for the chosen marker type


@dataclass(kw_only=True)
class CardError:
    card: str
    stage: str
    seed: int
    position_mm: float | None  # None: not located (why in ``reason``)
    angle_deg: float | None
    reason: str = ""


@dataclass(kw_only=True)
class MarkerFigures:
    seeds: list[int]
    frames: int
    errors: list[CardError] = field(default_factory=list)
    distance_m: dict[str, float] = field(default_factory=dict)  # card -> from the camera
    angle_deg: dict[str, float] = field(default_factory=dict)  # card -> off its normal
    false_detections: dict[str, int] = field(default_factory=dict)  # dictionary -> count
    detect_ms: list[float] = field(default_factory=list)  # per frame
    render_s: list[float] = field(default_factory=list)  # per frame

    def of(self, card: str, stage: str) -> list[CardError]:
        return [e for e in self.errors if e.card == card and e.stage == stage]


def _errors(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    from scipy.spatial.transform import Rotation

    position = 1e3 * float(np.linalg.norm(estimate[:3, 3] - truth[:3, 3]))
    angle = Rotation.from_matrix(truth[:3, :3].T @ estimate[:3, :3]).magnitude()
    return position, float(np.degrees(angle))


def measure_markers(
    seeds: list[int],
    frames: int = 8,
    config: MarkerConfig = MarkerConfig(),
    done: Callable[[], None] = lambda: None,
) -> MarkerFigures:
    """Render ``frames`` frames per seed and score every stage of the chain on them."""
    from services.camera.driver import CameraDriver
    from services.evaluator.markers import true_pose
    from services.sim.world import build_world, settle
    from services.world.spec import load_scene

    spec = load_scene(SCENE)
    camera = next(c for c in spec.cameras if c.name == CAMERA)
    figures = MarkerFigures(seeds=list(seeds), frames=frames)
    for seed in seeds:
        world = build_world(spec, seed=seed, with_robot=False)
        settle(world, 0.3)
        driver = CameraDriver(world, camera)
        wanted = markers_of([ProductMarkers.of(p) for p in world.products.products])
        truth = {p.name: true_pose(world, p.name) for p in world.products.products}
        types = {p.name: p.type for p in world.products.products}
        sightings: list[Sighting] = []
        steps = max(1, round(world.spec.physics_hz / PAPER_RATE_HZ))
        for i in range(frames):
            for _ in range(steps):
                world.scene.step()
            t0 = time.perf_counter()
            frame = driver.capture()
            figures.render_s.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            seen = sightings_in_frame(
                frame.rgb,
                frame.intrinsics,
                frame.camera_to_world,
                i / PAPER_RATE_HZ,
                wanted,
                config,
                expected=expected_rotation(CARDS_FACE_XY),
            )
            figures.detect_ms.append(1e3 * (time.perf_counter() - t0))
            for s in seen.sightings:
                if np.linalg.norm(s.product_to_world[:3, 3] - truth[s.marker.product][:3, 3]) > (
                    FALSE_RADIUS_M
                ):
                    figures.false_detections[s.marker.dictionary] = (
                        figures.false_detections.get(s.marker.dictionary, 0) + 1
                    )
                else:
                    sightings.append(s)
            for det in seen.unknown:
                figures.false_detections[det.dictionary] = (
                    figures.false_detections.get(det.dictionary, 0) + 1
                )
            if seed == seeds[0] and i == 0:
                cam = frame.camera_to_world
                for name, pose in truth.items():
                    to_camera = cam[:3, 3] - pose[:3, 3]
                    normal = pose[:3, :3] @ np.array([0.0, -1.0, 0.0])  # the cards' front
                    figures.distance_m[types[name]] = float(np.linalg.norm(to_camera))
                    figures.angle_deg[types[name]] = float(
                        np.degrees(np.arccos(normal @ to_camera / np.linalg.norm(to_camera)))
                    )
            done()
        first = min((s.stamp_s for s in sightings), default=0.0)
        for stage, one_frame, cluster, sigma in STAGES:
            used = [s for s in sightings if not one_frame or s.stamp_s == first]
            found, failed = estimate_products(used, config, cluster=cluster, angle_filter=sigma)
            by_name = {f.product: f for f in found}
            for name in truth:
                if name in by_name:
                    mm, deg = _errors(by_name[name].product_to_world, truth[name])
                    figures.errors.append(
                        CardError(
                            card=types[name], stage=stage, seed=seed, position_mm=mm, angle_deg=deg
                        )
                    )
                else:
                    figures.errors.append(
                        CardError(
                            card=types[name],
                            stage=stage,
                            seed=seed,
                            position_mm=None,
                            angle_deg=None,
                            reason=failed.get(name, "not seen"),
                        )
                    )
    return figures
