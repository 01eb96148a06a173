"""Seeded object layouts: where each object of a scene starts, and in which posture.

Plain numpy: given the scene spec, the catalog and a seed, return a pose per object. The sim
host turns these into actors; the evaluator reads the postures back as ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.common.geometry import rot_x, rot_y, rot_z
from services.world.geometry import part_points
from services.world.products import object_name
from services.world.spec import ObjectModel, Posture, Scene


@dataclass(kw_only=True, frozen=True)
class PlacedObject:
    name: str
    type: str
    posture: Posture
    rotation: np.ndarray  # 3x3, object frame -> world
    position_m: np.ndarray  # object frame origin in the world
    support: str  # "floor" or a furniture name


def posture_rotation(posture: Posture, yaw_rad: float) -> np.ndarray:
    tilt = {
        Posture.DEFAULT: np.eye(3),
        Posture.DEFAULT_ROTATED: np.eye(3),
        Posture.LYING: rot_x(np.pi / 2),
        Posture.LYING_OTHER: rot_y(np.pi / 2),
        Posture.UPSIDE_DOWN: rot_x(np.pi),
    }[posture]
    return rot_z(yaw_rad) @ tilt


def model_points(model: ObjectModel) -> np.ndarray:
    return np.concatenate([part_points(p) for p in model.parts])


def footprint_radius_m(model: ObjectModel, rotation: np.ndarray) -> float:
    pts = model_points(model) @ rotation.T
    return float(np.max(np.hypot(pts[:, 0], pts[:, 1])))


def rest_height_m(model: ObjectModel, rotation: np.ndarray) -> float:
    """Height of the object origin above its support when resting in this rotation."""
    return float(-np.min((model_points(model) @ rotation.T)[:, 2]))


def sample_layout(
    scene: Scene,
    catalog: dict[str, ObjectModel],
    seed: int,
    supports: dict[str, tuple[float, float, float, float]],
) -> list[PlacedObject]:
    """Place every object of ``scene``. ``supports`` maps a surface name (a table, the tray,
    ``shelf:1``...) to (x, y, yaw, z) of its frame; an object's ``pose`` is given in it."""
    rng = np.random.default_rng(seed)
    n = len(scene.objects)
    random_posture = [i for i, o in enumerate(scene.objects) if o.posture is None]
    non_default = set(
        rng.choice(
            random_posture, size=min(scene.non_default_count, len(random_posture)), replace=False
        ).tolist()
    )
    # The jitter of posed objects draws from a stream of its own, so that scenes without it
    # (the tidy-up scenes) lay out exactly as they did before it existed.
    jitter_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
    decided = []  # (spec, model, posture, rotation, support, base_z, xy or None)
    for i, spec in enumerate(scene.objects):
        model = catalog[spec.type]
        if spec.posture is not None:
            posture = spec.posture
        elif i in non_default:
            choices = model.non_default_postures
            posture = choices[int(rng.integers(len(choices)))]
        else:
            posture = (Posture.DEFAULT, Posture.DEFAULT_ROTATED)[int(rng.integers(2))]
        support = spec.support or "floor"
        if support != "floor" and support not in supports:
            raise ValueError(
                f"object {spec.name or spec.type!r} rests on unknown furniture {support!r}; "
                f"known: {', '.join(sorted(supports))}"
            )
        cx, cy, s_yaw, base_z = supports.get(support, (0.0, 0.0, 0.0, 0.0))
        yaw = s_yaw + (
            np.deg2rad(spec.pose.yaw_deg) if spec.pose else float(rng.uniform(-np.pi, np.pi))
        )
        xy = None
        if spec.pose is not None:
            local = np.array([spec.pose.x_m, spec.pose.y_m])
            if scene.jitter is not None:
                dx, dy, dyaw = jitter_rng.uniform(-1.0, 1.0, 3)
                local += scene.jitter.xy_m * np.array([dx, dy])
                yaw += np.deg2rad(scene.jitter.yaw_deg) * dyaw
            xy = np.array([cx, cy]) + rot_z(s_yaw)[:2, :2] @ local
        decided.append((spec, model, posture, posture_rotation(posture, yaw), support, base_z, xy))
    spots = _random_spots(scene, decided, rng)
    placed = []
    for i, (spec, model, posture, rotation, support, base_z, xy) in enumerate(decided):
        xy = spots[i] if xy is None else xy
        z = base_z + rest_height_m(model, rotation) + 0.002
        placed.append(
            PlacedObject(
                name=object_name(spec, i),
                type=spec.type,
                posture=posture,
                rotation=rotation,
                position_m=np.array([xy[0], xy[1], z]),
                support=support,
            )
        )
    if len({p.name for p in placed}) != n:
        raise ValueError("object names in a scene must be unique")
    return placed


class _NoSpot(ValueError):
    pass


def _random_spots(
    scene: Scene, decided: list, rng: np.random.Generator, attempts: int = 100
) -> dict:
    """Spots in the search area for the objects without a pose, ``min_separation_m`` apart
    (from each other and from posed objects on the floor). Placing one by one can paint
    itself into a corner, so a failed layout is drawn again, up to ``attempts`` times."""
    fixed = [
        (float(xy[0]), float(xy[1]), footprint_radius_m(model, rot))
        for _, model, _, rot, support, _, xy in decided
        if xy is not None and support == "floor"
    ]
    todo = [i for i, d in enumerate(decided) if d[6] is None]
    for _ in range(attempts):
        taken, spots = list(fixed), {}
        try:
            for i in todo:
                model, rot = decided[i][1], decided[i][3]
                xy = _free_spot(scene, model, rot, taken, rng)
                taken.append((float(xy[0]), float(xy[1]), footprint_radius_m(model, rot)))
                spots[i] = xy
        except _NoSpot:
            continue
        return spots
    area = scene.search_area
    raise ValueError(
        f"could not place {len(todo)} objects {area.min_separation_m} m apart in a "
        f"{area.size_m[0]} x {area.size_m[1]} m search area in {attempts} layouts; enlarge it "
        "or lower min_separation_m"
    )


def _free_spot(scene, model, rotation, taken, rng, tries: int = 200) -> np.ndarray:
    area = scene.search_area
    assert area is not None
    radius = footprint_radius_m(model, rotation)
    half = np.asarray(area.size_m) / 2 - radius
    if np.any(half <= 0):
        raise ValueError(
            f"search area {area.size_m} is too small for an object of radius {radius:.3f} m"
        )
    for _ in range(tries):
        xy = np.asarray(area.center_m) + rng.uniform(-half, half)
        if all(
            np.hypot(xy[0] - x, xy[1] - y) >= r + radius + area.min_separation_m
            for x, y, r in taken
        ):
            return xy
    raise _NoSpot()
