"""Geometric posture verifier: the object's point cloud against its type's resting postures.

An object at rest lies on one face of its bounding box, so its type has six resting postures:
the default one (local ``-z`` face down — the catalog's frame has z up in the default posture)
and one per other face. Which model axis is vertical — the principal axis the paper's Table I
prompts talk about ("standing upright" vs "lying") — decides what the camera can measure from
above: the height over the support plane, the footprint (smallest rectangle around the
points seen from above) and how much of that footprint the top slab covers (a bottle's cap is
small, its bottom is not: this is what tells a bottle on its cap from one on its bottom).

For each resting posture the same features are computed from the catalog model; the observed
features pick the postures they fit (Gaussian in log size, so a 6 % height error costs one
sigma) and P(default) is the posterior mass of the default ones, equal priors for default and
non-default. An upside-down can or box rests and looks like its default posture (as the sim's
layout treats it), so it counts as default for those categories. When no resting posture fits
(a leaning object, a merged cluster), an "unmodelled" hypothesis takes the mass and pulls
P(default) to 0.5, which the fusion step turns into "ask for another view".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from services.common.geometry import rot_x, rot_y
from services.perception.pointcloud import Plane
from services.posture.shape import (
    hull_area_m2,
    min_area_rect_m,
    model_surface,
)
from services.posture.verdict import VerifierResult, unavailable
from services.world.spec import ObjectModel, Posture

NAME = "geometric"


@dataclass(kw_only=True, frozen=True)
class GeometricConfig:
    # Measured on the head-camera renders of the Fig. 9 set (640x480): heights within 2 mm;
    # footprint sides up to 18 % short (a lying cylinder's far side is hidden, a bottle's cap
    # may be); top-slab cover within 0.2 of the model's.
    height_sigma: float = 0.06  # log ratio
    footprint_sigma: float = 0.15  # log ratio
    top_cover_sigma: float = 0.2  # fraction of the footprint
    top_slab_fraction: float = 0.1  # the top slab is this share of the height
    height_percentile: float = 99.5  # robust top of the cloud
    unmodelled_sigmas: float = 4.0  # a posture further than this (in sigmas) does not fit
    min_points: int = 30
    model_spacing_m: float = 0.003

    def __post_init__(self) -> None:
        for name in ("height_sigma", "footprint_sigma", "top_cover_sigma", "unmodelled_sigmas"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive")
        if not (0 < self.top_slab_fraction < 0.5):
            raise ValueError("top_slab_fraction must be in (0, 0.5)")
        if not (50 <= self.height_percentile <= 100):
            raise ValueError("height_percentile must be in [50, 100]")
        if self.min_points < 3:
            raise ValueError("min_points must be >= 3")


@dataclass(kw_only=True, frozen=True)
class ShapeFeatures:
    height_m: float
    footprint_long_m: float
    footprint_short_m: float
    top_cover: float  # hull area of the top slab / footprint rectangle area

    def describe(self) -> str:
        return (
            f"h {self.height_m * 1e3:.0f} mm, footprint {self.footprint_long_m * 1e3:.0f}x"
            f"{self.footprint_short_m * 1e3:.0f} mm, top cover {self.top_cover:.2f}"
        )


@dataclass(kw_only=True, frozen=True)
class RestingPose:
    face_down: str  # "-z" = the default posture's bottom face, ...
    posture: Posture
    is_default: bool
    rotation: np.ndarray  # object frame -> world, yaw 0
    features: ShapeFeatures


# Which face is down, the rotation that puts it there, and the scene schema's posture name.
_FACES: tuple[tuple[str, np.ndarray, Posture], ...] = (
    ("-z", np.eye(3), Posture.DEFAULT),
    ("+z", rot_x(math.pi), Posture.UPSIDE_DOWN),
    ("-y", rot_x(math.pi / 2), Posture.LYING),
    ("+y", rot_x(-math.pi / 2), Posture.LYING),
    ("+x", rot_y(math.pi / 2), Posture.LYING_OTHER),
    ("-x", rot_y(-math.pi / 2), Posture.LYING_OTHER),
)


def shape_features(
    heights_m: np.ndarray, plane_xy_m: np.ndarray, config: GeometricConfig
) -> ShapeFeatures:
    """Features of points given as heights above their support and in-plane coordinates."""
    height = float(np.percentile(heights_m, config.height_percentile))
    long_m, short_m = min_area_rect_m(plane_xy_m)
    top = plane_xy_m[heights_m >= height * (1.0 - config.top_slab_fraction)]
    cover = hull_area_m2(top) / max(long_m * short_m, 1e-12)
    return ShapeFeatures(
        height_m=height,
        footprint_long_m=long_m,
        footprint_short_m=short_m,
        top_cover=min(cover, 1.0),
    )


def resting_poses(model: ObjectModel, config: GeometricConfig) -> list[RestingPose]:
    """The six face-down postures of a catalog model with the features each would show."""
    points, _ = model_surface(model, config.model_spacing_m)
    out = []
    for face, rotation, posture in _FACES:
        p = points @ rotation.T
        heights = p[:, 2] - p[:, 2].min()
        is_default = posture is Posture.DEFAULT or (
            posture is Posture.UPSIDE_DOWN and model.upside_down_is_default
        )
        out.append(
            RestingPose(
                face_down=face,
                posture=posture,
                is_default=is_default,
                rotation=rotation,
                features=shape_features(heights, p[:, :2], config),
            )
        )
    return out


def observed_features(
    points_world: np.ndarray, support: Plane, config: GeometricConfig
) -> ShapeFeatures:
    """Features of an object's points (world frame) standing on ``support``."""
    heights = support.height_m(points_world)
    in_plane = points_world @ support.basis()[:, :2]
    return shape_features(heights, in_plane, config)


def distance_sigmas(
    observed: ShapeFeatures, expected: ShapeFeatures, config: GeometricConfig
) -> float:
    """How far the observed features are from a posture's, in sigmas (root of summed squares)."""

    def log_ratio(a: float, b: float) -> float:
        return math.log(max(a, 1e-4) / max(b, 1e-4))

    terms = (
        log_ratio(observed.height_m, expected.height_m) / config.height_sigma,
        log_ratio(observed.footprint_long_m, expected.footprint_long_m) / config.footprint_sigma,
        log_ratio(observed.footprint_short_m, expected.footprint_short_m) / config.footprint_sigma,
        (observed.top_cover - expected.top_cover) / config.top_cover_sigma,
    )
    return math.sqrt(sum(t * t for t in terms))


@dataclass(kw_only=True, frozen=True)
class PostureFit:
    observed: ShapeFeatures
    poses: list[RestingPose]
    distances: list[float]  # sigmas, one per pose
    p_default: float
    p_unmodelled: float

    @property
    def best(self) -> RestingPose:
        return self.poses[int(np.argmin(self.distances))]

    def describe(self) -> str:
        best = self.best
        d = min(self.distances)
        fit = f"best fit: {best.face_down} down ({best.posture.value}, {d:.1f} sigma)"
        if self.p_unmodelled > 0.5:
            fit += "; no resting posture fits well"
        return f"{self.observed.describe()}; {fit}"


def fit_posture(
    observed: ShapeFeatures, poses: list[RestingPose], config: GeometricConfig
) -> PostureFit:
    distances = [distance_sigmas(observed, p.features, config) for p in poses]
    n_default = sum(p.is_default for p in poses)
    # Equal prior mass for "default" and "not default", shared evenly within each group, and
    # the same again for "none of them" at unmodelled_sigmas.
    log_w = np.array(
        [
            math.log(0.5 / (n_default if p.is_default else len(poses) - n_default)) - d * d / 2
            for p, d in zip(poses, distances, strict=True)
        ]
        + [math.log(0.5) - config.unmodelled_sigmas**2 / 2]
    )
    w = np.exp(log_w - log_w.max())
    w /= w.sum()
    is_default = np.array([p.is_default for p in poses])
    p_unmodelled = float(w[-1])
    p_default = float(w[:-1][is_default].sum() + p_unmodelled / 2)
    return PostureFit(
        observed=observed,
        poses=poses,
        distances=distances,
        p_default=min(max(p_default, 0.0), 1.0),
        p_unmodelled=p_unmodelled,
    )


@dataclass(kw_only=True)
class GeometricVerifier:
    """Holds each object type's resting postures (computed once from the catalog)."""

    config: GeometricConfig = field(default_factory=GeometricConfig)
    _poses: dict[str, list[RestingPose]] = field(default_factory=dict, init=False, repr=False)

    def poses(self, object_type: str, model: ObjectModel) -> list[RestingPose]:
        if object_type not in self._poses:
            self._poses[object_type] = resting_poses(model, self.config)
        return self._poses[object_type]

    def fit(
        self, points_world: np.ndarray, support: Plane, object_type: str, model: ObjectModel
    ) -> PostureFit:
        observed = observed_features(points_world, support, self.config)
        return fit_posture(observed, self.poses(object_type, model), self.config)

    def verify(
        self, points_world: np.ndarray, support: Plane, object_type: str, model: ObjectModel
    ) -> VerifierResult:
        if len(points_world) < self.config.min_points:
            return unavailable(
                NAME, f"{len(points_world)} points, fewer than {self.config.min_points}"
            )
        fit = self.fit(points_world, support, object_type, model)
        return VerifierResult(verifier=NAME, p_default=fit.p_default, detail=fit.describe())


@dataclass(kw_only=True, frozen=True)
class Identification:
    object_type: str
    sigmas: float  # distance of the best resting posture of that type
    runner_up: str | None
    runner_up_sigmas: float


def identify(
    verifier: GeometricVerifier,
    points_world: np.ndarray,
    support: Plane,
    candidates: dict[str, ObjectModel],
) -> Identification:
    """Which catalog type is this cloud? The type with a resting posture nearest to the
    observed features (height, footprint, top cover), in sigmas. Product knowledge only."""
    if not candidates:
        raise ValueError("no candidate object types")
    observed = observed_features(points_world, support, verifier.config)
    scored = sorted(
        (
            min(
                distance_sigmas(observed, p.features, verifier.config) for p in verifier.poses(t, m)
            ),
            t,
        )
        for t, m in candidates.items()
    )
    best_d, best = scored[0]
    second_d, second = scored[1] if len(scored) > 1 else (math.inf, None)
    return Identification(
        object_type=best, sigmas=best_d, runner_up=second, runner_up_sigmas=second_d
    )
