"""The posture service: posture verification and base-face estimation as bus queryables.

- ``keys.perception("posture")``: :class:`PostureRequest` -> :class:`PostureReply` — the
  geometric verifier on the object's cloud, CLIP on its mask crop (when weights are available
  and the request carries the frame), fused; ``abstain`` means "look from another view".
- ``keys.perception("base_face")``: :class:`BaseFaceRequest` -> :class:`BaseFaceReply`.

Prompt files are read on each request, so a pair selected with ``stowbot prompts select``
applies to the next query. CLIP loads on the first request that needs it; its status is in
the service's health (``stowbot status``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import zenoh

from services.bus import keys
from services.bus.codec import NDArray
from services.bus.config import BusConfig
from services.bus.rpc import RpcError
from services.bus.service import InfoValue, Service
from services.common.yamlio import ConfigError
from services.perception.pointcloud import Plane
from services.posture.base_face import (
    BaseFace,
    BaseFaceConfig,
    base_face_along_z,
    estimate_base_face,
)
from services.posture.clip_verifier import NAME as CLIP
from services.posture.clip_verifier import ClipVerifier
from services.posture.fusion import FusionConfig, fuse
from services.posture.geometric import GeometricVerifier
from services.posture.messages import (
    BaseFaceReply,
    BaseFaceRequest,
    FaceCandidate,
    PostureReply,
    PostureRequest,
    VerifierScore,
)
from services.posture.prompts import category_of, load_category, load_category_map, prompts_dir
from services.posture.shape import default_height_m
from services.posture.verdict import unavailable
from services.world.spec import Catalog, load_catalog

SERVICE_NAME = "posture"
POSTURE_QUERY = "posture"
BASE_FACE_QUERY = "base_face"


def _vec(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


class PostureService(Service):
    def __init__(
        self,
        *,
        robot: str = keys.DEFAULT_ROBOT,
        session: zenoh.Session | None = None,
        bus: BusConfig | None = None,
        clip: ClipVerifier | None = None,
        geometric: GeometricVerifier | None = None,
        fusion: FusionConfig | None = None,
        base_face: BaseFaceConfig | None = None,
        prompts_directory: Path | None = None,
        catalog: Catalog | None = None,
    ) -> None:
        super().__init__(SERVICE_NAME, robot=robot, session=session, bus=bus)
        self.clip = clip or ClipVerifier()
        self.geometric = geometric or GeometricVerifier()
        self.fusion = fusion or FusionConfig()
        self.base_face_config = base_face or BaseFaceConfig()
        self.prompts_directory = prompts_dir(prompts_directory)
        self.catalog = catalog or load_catalog()
        self.posture_key = keys.perception(POSTURE_QUERY, robot)
        self.base_face_key = keys.perception(BASE_FACE_QUERY, robot)
        self._answered = 0

    def on_start(self) -> None:
        self.serve(self.posture_key, PostureRequest, self.verify)
        self.serve(self.base_face_key, BaseFaceRequest, self.base_face)

    def health_info(self) -> dict[str, InfoValue]:
        # (The first clause: the how-to-fix is in the README and in each verdict's detail.)
        return {"clip": self.clip.peek_status().split(";")[0], "answered": self._answered}

    # --- handlers (plain methods: tests call them directly too) ----------------------------
    def verify(self, request: PostureRequest) -> PostureReply:
        model = self.catalog.objects.get(request.object_type)
        if model is None:
            raise RpcError("bad_request", f"unknown object type {request.object_type!r}")
        try:
            category_map = load_category_map(self.prompts_directory, self.catalog)
            category = category_of(request.object_type, category_map, self.catalog)
            pair = load_category(category, self.prompts_directory).selected_pair
        except ConfigError as exc:
            raise RpcError("bad_config", str(exc)) from None
        points = request.points_world.numpy().astype(np.float64)
        support = Plane(
            normal=np.asarray(request.support_normal, float), offset_m=request.support_offset_m
        )
        geometric = self.geometric.verify(points, support, request.object_type, model)
        if request.rgb is None or request.mask is None:
            clip = unavailable(CLIP, "the request carries no image")
        elif not request.mask.numpy().any():
            clip = unavailable(CLIP, "the object mask is empty")
        else:
            clip = self.clip.verify(request.rgb.numpy(), request.mask.numpy(), pair)
        fused = fuse([clip, geometric], self.fusion)
        self._answered += 1
        return PostureReply(
            object_type=request.object_type,
            category=category.value,
            decision=fused.decision,
            p_default=fused.p_default,
            margin=fused.margin,
            reason=fused.reason,
            verifiers=[
                VerifierScore(verifier=r.verifier, p_default=r.p_default, detail=r.detail)
                for r in fused.results
            ],
            prompt_default=pair.default,
            prompt_non_default=pair.non_default,
        )

    def base_face(self, request: BaseFaceRequest) -> BaseFaceReply:
        points = request.points.numpy().astype(np.float64)
        try:
            if request.along_z_only:
                found = base_face_along_z(points, self.base_face_config)
            else:
                found = estimate_base_face(
                    points, self.base_face_config, default_height_m=self._default_height(request)
                )
        except ValueError as exc:
            raise RpcError("bad_request", str(exc)) from None
        self._answered += 1
        return _face_reply(found)

    def _default_height(self, request: BaseFaceRequest) -> float | None:
        if request.object_type is None:
            return None
        model = self.catalog.objects.get(request.object_type)
        if model is None:
            raise RpcError("bad_request", f"unknown object type {request.object_type!r}")
        return default_height_m(model)


def _face_reply(found: BaseFace) -> BaseFaceReply:
    return BaseFaceReply(
        normal=_vec(found.face.normal),
        rotation=NDArray.of(np.asarray(found.rotation, np.float64)),
        flatness_m=found.face.flatness_m,
        spread_m2=found.face.spread_m2,
        candidates=[
            FaceCandidate(
                normal=_vec(f.normal), flatness_m=f.flatness_m, spread_m2=f.spread_m2, score=f.score
            )
            for f in found.candidates
        ],
    )
