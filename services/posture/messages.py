"""Bus messages of the posture service (``perception/posture``, ``perception/base_face``)."""

from __future__ import annotations

import msgspec

from services.bus.codec import Message, NDArray, register
from services.posture.fusion import Decision

_FLOATS = ("float32", "float64")


def _points(name: str, a: NDArray) -> None:
    if len(a.shape) != 2 or a.shape[1] != 3 or a.dtype not in _FLOATS:
        raise ValueError(f"{name} must be float32/float64 [N, 3], got {a.dtype}{list(a.shape)}")


@register
class PostureRequest(Message):
    """Is this object in its default posture? ``points_world`` and the support plane come from
    perception (the object's cloud); ``rgb`` and ``mask`` (the frame and the object's mask in
    it) are needed for CLIP and may be left out, leaving the geometric verifier alone."""

    object_type: str
    points_world: NDArray  # float [N, 3]
    support_normal: tuple[float, float, float]  # unit, pointing up
    support_offset_m: float  # the plane normal . p + offset = 0
    rgb: NDArray | None = None  # uint8 [H, W, 3]
    mask: NDArray | None = None  # bool [H, W]

    def __post_init__(self) -> None:
        _points("points_world", self.points_world)
        if (self.rgb is None) != (self.mask is None):
            raise ValueError("give both rgb and mask, or neither")
        if self.rgb is not None and self.mask is not None:
            if len(self.rgb.shape) != 3 or self.rgb.shape[2] != 3 or self.rgb.dtype != "uint8":
                raise ValueError(
                    f"rgb must be uint8 [H, W, 3], got {self.rgb.dtype}{list(self.rgb.shape)}"
                )
            if self.mask.dtype != "bool" or tuple(self.mask.shape) != tuple(self.rgb.shape[:2]):
                raise ValueError(f"mask must be bool {list(self.rgb.shape[:2])}")


class VerifierScore(msgspec.Struct, kw_only=True):
    verifier: str  # "clip" | "geometric"
    p_default: float | None  # None = unavailable (detail says why)
    detail: str


@register
class PostureReply(Message):
    object_type: str
    category: str  # the prompt category used
    decision: Decision  # default | non_default | abstain (= look from another view)
    p_default: float | None
    margin: float
    reason: str
    verifiers: list[VerifierScore]
    prompt_default: str  # the selected pair CLIP was (or would have been) asked
    prompt_non_default: str


@register
class BaseFaceRequest(Message):
    """Which face of this cloud should go on the floor? ``object_type`` (optional) fixes the
    base axis to the one matching the type's default height; ``along_z_only`` applies the
    paper's rule exactly (top or bottom slice along z of the given frame)."""

    points: NDArray  # float [N, 3], any frame with z up
    object_type: str | None = None
    along_z_only: bool = False

    def __post_init__(self) -> None:
        _points("points", self.points)


class FaceCandidate(msgspec.Struct, kw_only=True):
    normal: tuple[float, float, float]
    flatness_m: float
    spread_m2: float
    score: float


@register
class BaseFaceReply(Message):
    normal: tuple[float, float, float]  # outward normal of the base face, request frame
    rotation: NDArray  # float64 [3, 3]: turns the base face to -z
    flatness_m: float
    spread_m2: float
    candidates: list[FaceCandidate]
