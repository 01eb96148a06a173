"""The geometric verifier and base-face estimation against targets (``stowbot bench posture``).

1. Seeded random postures, rendered: the home tidy-up scene with each of its five objects put
   down in a random posture (half default, half not) at a random spot and yaw, seen from the
   head camera; perception finds the objects in the frame (depth -> points -> support plane ->
   DBSCAN) and the geometric verifier judges each cloud. Target: >= 96 % correct. The same
   clouds give the base face a camera sees from above.
2. Base faces of seeded random orientations of a box (cracker box), cylinders (the three cans)
   and a bottle (mustard): the whole 3D shape (surface samples, 1 mm noise) — target >= 98 % —
   and, harder, the part of it one random viewpoint sees.

This is an evaluator: it reads the sim's object poses, but only to label what each object
shows and to match detections to objects; the verifier and the base-face estimate see points.
The figures are plain functions of a seed; the CLI adds the progress bars and the tables.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import msgspec
import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.transform import Rotation

from services.posture.base_face import BaseFace, estimate_base_face
from services.posture.dataset import TILTED, shown_posture, shows_default
from services.posture.geometric import GeometricVerifier
from services.posture.shape import (
    default_height_m,
    facing,
    model_surface,
)
from services.world.spec import ObjectModel, Posture, Scene, load_catalog, load_scene

TARGET_VERIFIER = 0.96
TARGET_BASE_FACE = 0.98
BASE_FACE_TOLERANCE_DEG = 20.0  # the chosen face's normal within this of a true base normal
MATCH_RADIUS_M = 0.1  # a detection further than this from every object matches none
SETTLE_S = 1.5
# Lying objects take more floor than home_tidyup's 0.55 x 0.9 m search area has room for at
# 8 cm apart; this one still lies within the head camera's view from the start pose.
SEARCH_AREA_M = (0.7, 1.1)
SHAPE_VIEW, ONE_VIEW = "3D shape", "one view"
BASE_FACE_TYPES = ("cracker_box", "tomato_soup_can", "coffee_can", "chips_can", "mustard_bottle")


@dataclass(kw_only=True, frozen=True)
class Sample:
    scene_seed: int
    object_type: str
    shown: str
    truth: bool
    p_default: float | None  # None: missed by perception, or verifier unavailable
    base_face_ok: bool | None  # None: not measured (missed or tilted)

    @property
    def correct(self) -> bool:
        return self.p_default is not None and (self.p_default >= 0.5) == self.truth


def random_postures(spec: Scene, rng: np.random.Generator) -> Scene:
    """The scene with each object's posture drawn: default or not with equal odds."""
    catalog = load_catalog().objects
    objects = []
    for o in spec.objects:
        choices = (
            (Posture.DEFAULT, Posture.DEFAULT_ROTATED)
            if rng.random() < 0.5
            else catalog[o.type].non_default_postures
        )
        objects.append(msgspec.structs.replace(o, posture=choices[int(rng.integers(len(choices)))]))
    return msgspec.structs.replace(spec, objects=objects, non_default_count=0)


def base_normals(model: ObjectModel) -> list[np.ndarray]:
    """Outward normals (object frame) of the faces that are a correct base."""
    down = [np.array([0.0, 0.0, -1.0])]
    return down + [np.array([0.0, 0.0, 1.0])] if model.upside_down_is_default else down


def base_face_ok(found: BaseFace, rotation: np.ndarray, model: ObjectModel) -> bool:
    """Is the chosen face (cloud frame = world) a base face of the object rotated so?"""
    n_object = rotation.T @ found.face.normal
    cos_tol = math.cos(math.radians(BASE_FACE_TOLERANCE_DEG))
    return any(float(n_object @ b) >= cos_tol for b in base_normals(model))


def _build_random(
    base: Scene, rng: np.random.Generator, layout_seed: int, build_world, tries: int = 20
):
    """A world with random postures; when the lying objects find no room in the search area,
    another layout seed places the same postures (so crowded draws are not dropped)."""
    spec = random_postures(base, rng)
    for k in range(tries):
        try:
            return spec, build_world(spec, seed=layout_seed + 1000 * k)
        except ValueError as exc:  # "could not place 5 objects ... apart"
            last = exc
    raise RuntimeError(f"no room for the objects after {tries} layouts: {last}")


def rendered_samples(
    scenes: int, seed: int, width: int | None, step: Callable[[], None] = lambda: None
) -> list[Sample]:
    """``scenes`` rendered scenes of random postures: a sample per object; ``step()`` after
    each scene."""
    from services.camera.driver import CameraDriver
    from services.common.geometry import quat_wxyz_to_matrix
    from services.perception.objects import detect_objects
    from services.sim.staging import head_camera, look_at_search_area
    from services.sim.world import build_world, settle

    base = load_scene("home_tidyup")
    assert base.search_area is not None
    base = msgspec.structs.replace(
        base, search_area=msgspec.structs.replace(base.search_area, size_m=SEARCH_AREA_M)
    )
    rng = np.random.default_rng(seed)
    verifier = GeometricVerifier()
    samples: list[Sample] = []
    for i in range(scenes):
        spec, world = _build_random(base, rng, seed + i, build_world)
        settle(world, SETTLE_S)
        look_at_search_area(world)
        settle(world, 0.1)
        frame = CameraDriver(world, head_camera(spec, width)).capture()
        found = detect_objects(frame)
        placed = list(world.objects.values())
        # Labelling and matching only: where each object is and how it rests.
        truth_xy = np.array([e.pose.p[:2] for _, e in placed])
        seen_xy = np.array([o.centroid_m[:2] for o in found.objects]).reshape(-1, 2)
        cost = np.linalg.norm(truth_xy[:, None] - seen_xy[None], axis=2)
        rows, cols = linear_sum_assignment(cost) if len(seen_xy) else ([], [])
        match = {r: c for r, c in zip(rows, cols, strict=True) if cost[r, c] < MATCH_RADIUS_M}
        for k, (p, entity) in enumerate(placed):
            model = world.catalog.objects[p.type]
            rotation = quat_wxyz_to_matrix(entity.pose.q)
            shown = shown_posture(rotation, p.posture)
            p_default, face_ok = None, None
            if k in match:
                obj = found.objects[match[k]]
                p_default = verifier.verify(
                    obj.points_world, found.support, p.type, model
                ).p_default
                if shown != TILTED:
                    found_face = estimate_base_face(
                        obj.points_world, default_height_m=default_height_m(model)
                    )
                    face_ok = base_face_ok(found_face, rotation, model)
            samples.append(
                Sample(
                    scene_seed=seed + i,
                    object_type=p.type,
                    shown=shown,
                    truth=shows_default(shown, model.upside_down_is_default),
                    p_default=p_default,
                    base_face_ok=face_ok,
                )
            )
        step()
    return samples


@dataclass(kw_only=True, frozen=True)
class FaceTrial:
    object_type: str
    view: str  # SHAPE_VIEW | ONE_VIEW
    ok: bool


def synthetic_base_faces(
    orientations: int, seed: int, noise_m: float = 0.001, step: Callable[[], None] = lambda: None
) -> list[FaceTrial]:
    """Random orientations of each base-face type, as a whole shape and as seen from one side;
    ``step()`` after each orientation (``len(BASE_FACE_TYPES) * orientations`` in all)."""
    catalog = load_catalog().objects
    rng = np.random.default_rng(seed)
    trials = []
    for obj_type in BASE_FACE_TYPES:
        model = catalog[obj_type]
        points, normals = model_surface(model, spacing_m=0.004)
        height = default_height_m(model)
        for _ in range(orientations):
            rotation = Rotation.random(random_state=rng).as_matrix()
            p, n = points @ rotation.T, normals @ rotation.T
            seen = facing(n, rng.normal(size=3))
            for name, cloud in ((SHAPE_VIEW, p), (ONE_VIEW, p[seen])):
                noisy = cloud + rng.normal(scale=noise_m, size=cloud.shape)
                found = estimate_base_face(noisy, default_height_m=height)
                trials.append(
                    FaceTrial(
                        object_type=obj_type, view=name, ok=base_face_ok(found, rotation, model)
                    )
                )
            step()
    return trials


def verifier_rate(samples: list[Sample]) -> float:
    """The share of samples the verifier judged right (a missed object counts wrong)."""
    return sum(s.correct for s in samples) / len(samples) if samples else 0.0


def base_face_rate(trials: list[FaceTrial], view: str = SHAPE_VIEW) -> float:
    """The share of ``view``'s trials whose chosen face is a base."""
    rows = [t for t in trials if t.view == view]
    return sum(t.ok for t in rows) / len(rows) if rows else 0.0
