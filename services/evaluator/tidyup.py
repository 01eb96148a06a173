"""Scoring a tidy-up run from the simulator's ground truth (``stowbot/sim/truth``).

Per object: is it on the tray (its centre inside the tray's inner rectangle and resting on the
tray floor), in its default posture (its default up axis within ``max_tilt_deg`` of vertical;
for cans and boxes upside down counts, as the posture verifier treats them), overlapping
another object on the tray (footprint hulls from the catalog shapes intersect by more than
``overlap_cm2``), and did anything fall (an object that was on the tray before a placement and
is not on it, or not upright, after). An object counts as a success when it is on the tray, in
its default posture and overlaps nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from services.bus.messages import SimTruth, TrueFurniture, TrueObject
from services.posture.shape import model_surface
from services.world.spec import ObjectModel
from services.world.trays import TraySize


@dataclass(kw_only=True, frozen=True)
class EvalConfig:
    max_tilt_deg: float = 20.0
    overlap_cm2: float = 2.0
    floor_tolerance_m: float = 0.02  # object bottom within this of the tray floor


@dataclass(kw_only=True)
class ObjectScore:
    name: str
    type: str
    on_tray: bool
    default_posture: bool
    overlaps: list[str] = field(default_factory=list)
    tilt_deg: float = 0.0

    @property
    def success(self) -> bool:
        return self.on_tray and self.default_posture and not self.overlaps


def _rotation(obj: TrueObject) -> np.ndarray:
    return np.asarray(obj.rotation, float)


def tilt_deg(obj: TrueObject, model: ObjectModel) -> float:
    """Angle between the object's default up axis and the world's vertical (upside down is
    0 for the categories where it looks default)."""
    up = _rotation(obj)[:, 2]
    c = float(np.clip(up[2], -1.0, 1.0))
    if model.upside_down_is_default:
        c = abs(c)
    return math.degrees(math.acos(c))


def world_points(obj: TrueObject, model: ObjectModel) -> np.ndarray:
    pts, _ = model_surface(model, spacing_m=0.005)
    return pts @ _rotation(obj).T + np.asarray(obj.position_m)


def footprint_hull(obj: TrueObject, model: ObjectModel) -> np.ndarray:
    pts = world_points(obj, model)[:, :2].astype(np.float32)
    return cv2.convexHull(pts).reshape(-1, 2)


def on_tray(obj: TrueObject, model: ObjectModel, tray: TrueFurniture, size: TraySize, cfg) -> bool:
    c, s = math.cos(tray.yaw_rad), math.sin(tray.yaw_rad)
    d = np.asarray(obj.position_m[:2]) - np.asarray(tray.center_xy_m)
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    inside = abs(local[0]) <= size.width_mm / 2000 and abs(local[1]) <= size.depth_mm / 2000
    bottom = float(world_points(obj, model)[:, 2].min())
    return inside and abs(bottom - tray.top_z_m) <= cfg.floor_tolerance_m


def tray_of(truth: SimTruth, name: str | None = None) -> TrueFurniture:
    trays = [f for f in truth.furniture if f.kind == "tray" and (name is None or f.name == name)]
    if not trays:
        raise ValueError("the scene has no tray" + (f" named {name!r}" if name else ""))
    return trays[0]


def score(
    truth: SimTruth,
    catalog: dict[str, ObjectModel],
    sizes: dict[str, TraySize],
    config: EvalConfig | None = None,
) -> dict[str, ObjectScore]:
    cfg = config or EvalConfig()
    tray = tray_of(truth)
    assert tray.tray is not None
    size = sizes[tray.tray]
    scores: dict[str, ObjectScore] = {}
    hulls: dict[str, np.ndarray] = {}
    for obj in truth.objects:
        model = catalog[obj.type]
        t = tilt_deg(obj, model)
        scores[obj.name] = ObjectScore(
            name=obj.name,
            type=obj.type,
            on_tray=on_tray(obj, model, tray, size, cfg),
            default_posture=t <= cfg.max_tilt_deg,
            tilt_deg=t,
        )
        if scores[obj.name].on_tray:
            hulls[obj.name] = footprint_hull(obj, model)
    names = sorted(hulls)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            area, _ = cv2.intersectConvexConvex(hulls[a], hulls[b])
            if area * 1e4 > cfg.overlap_cm2:
                scores[a].overlaps.append(b)
                scores[b].overlaps.append(a)
    return scores


def fell(before: dict[str, ObjectScore], after: dict[str, ObjectScore]) -> list[str]:
    """Objects that were on the tray and upright before, and are not after."""
    return [
        n
        for n, s in before.items()
        if s.on_tray and s.default_posture and not (after[n].on_tray and after[n].default_posture)
    ]
