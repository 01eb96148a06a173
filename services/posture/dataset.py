"""Labelled posture image sets on disk (the paper's Fig. 9 set and its kin).

A folder holds ``labels.json`` and, per image ``NAME``: ``NAME.png`` (the RGB frame),
``NAME_mask.png`` (the object's segmentation mask, from perception) and ``NAME_cloud.npz``
(the object's world points and its support plane, from perception). The labels — which
object and which posture each image shows — are the only thing that comes from the scene the
images were rendered from; the verifiers read the pixels, the mask and the cloud.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import msgspec
import numpy as np

from services.common.yamlio import ConfigError, atomic_write_text, load_typed
from services.perception.pointcloud import Plane
from services.posture.prompts import Category
from services.world.spec import Posture

LABELS_FILE = "labels.json"
TILTED = "tilted"  # resting on no face of its box (leaning, or still moving)
FACE_DOWN_COS = math.cos(math.radians(15))  # an axis this close to vertical: it rests on a face


def shown_posture(rotation: np.ndarray, commanded: Posture) -> str:
    """Which posture an object with this rotation (object -> world) is in: the axis of its
    catalog frame that points up (z: default or upside down, y: lying, x: lying on the other
    side), or "tilted". A default posture keeps the commanded name (default / rotated)."""
    up = np.asarray(rotation, float).T @ np.array([0.0, 0.0, 1.0])
    k = int(np.argmax(np.abs(up)))
    if abs(up[k]) < FACE_DOWN_COS:
        return TILTED
    if k == 2 and up[2] > 0:
        return (commanded if commanded.is_default else Posture.DEFAULT).value
    return {2: Posture.UPSIDE_DOWN, 1: Posture.LYING, 0: Posture.LYING_OTHER}[k].value


def shows_default(shown: str, upside_down_is_default: bool) -> bool:
    """Whether the posture ``shown`` counts as default for an object (upside down too where
    ``upside_down_is_default``: see ``ObjectModel.non_default_postures``)."""
    if shown == TILTED:
        return False
    posture = Posture(shown)
    return posture.is_default or (posture is Posture.UPSIDE_DOWN and upside_down_is_default)


class ImageLabel(msgspec.Struct, kw_only=True, forbid_unknown_fields=True, frozen=True):
    name: str
    object_type: str
    category: Category  # the prompt category it was captured as (the posture mapping's)
    commanded_posture: str  # the posture it was put down in (services.world.spec.Posture)
    yaw_deg: float
    shown_posture: str  # the posture it came to rest in: a Posture value or "tilted"
    is_default: bool  # of the shown posture

    def __post_init__(self) -> None:
        if not self.name or "/" in self.name or self.name.startswith("."):
            raise ValueError(f"name must be a plain file stem, got {self.name!r}")

    @property
    def rgb_file(self) -> str:
        return f"{self.name}.png"

    @property
    def mask_file(self) -> str:
        return f"{self.name}_mask.png"

    @property
    def cloud_file(self) -> str:
        return f"{self.name}_cloud.npz"


class ImageSet(msgspec.Struct, kw_only=True, forbid_unknown_fields=True, frozen=True):
    scene: str
    seed: int
    camera: str
    width: int
    height: int
    images: list[ImageLabel]

    def __post_init__(self) -> None:
        names = [i.name for i in self.images]
        if len(set(names)) != len(names):
            raise ValueError("image names must be unique")


@dataclass(kw_only=True)
class LabelledImage:
    label: ImageLabel
    rgb: np.ndarray  # uint8 [H, W, 3]
    mask: np.ndarray  # bool [H, W]
    points_world: np.ndarray  # [N, 3]
    support: Plane


def write_image(
    directory: Path,
    label: ImageLabel,
    rgb: np.ndarray,
    mask: np.ndarray,
    points_world: np.ndarray,
    support: Plane,
) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(directory / label.rgb_file), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(directory / label.mask_file), mask.astype(np.uint8) * 255)
    np.savez_compressed(
        directory / label.cloud_file,
        points_world=points_world.astype(np.float32),
        support_normal=np.asarray(support.normal, np.float64),
        support_offset_m=np.float64(support.offset_m),
    )


def write_labels(directory: Path, image_set: ImageSet) -> Path:
    path = directory / LABELS_FILE
    atomic_write_text(path, msgspec.json.format(msgspec.json.encode(image_set).decode(), indent=2))
    return path


def load_labels(directory: Path) -> ImageSet:
    """``labels.json`` (JSON is YAML: errors name file, line and field)."""
    return load_typed(directory / LABELS_FILE, ImageSet)


def load_image(directory: Path, label: ImageLabel) -> LabelledImage:
    def need(name: str) -> Path:
        path = directory / name
        if not path.is_file():
            raise ConfigError(directory / LABELS_FILE, None, label.name, f"missing file {path}")
        return path

    bgr = cv2.imread(str(need(label.rgb_file)), cv2.IMREAD_COLOR)
    mask = cv2.imread(str(need(label.mask_file)), cv2.IMREAD_GRAYSCALE)
    if bgr is None or mask is None or bgr.shape[:2] != mask.shape:
        raise ConfigError(
            directory / label.rgb_file,
            None,
            label.name,
            "unreadable image or mask (or sizes differ)",
        )
    with np.load(need(label.cloud_file)) as cloud:
        points = np.asarray(cloud["points_world"], np.float64)
        support = Plane(
            normal=np.asarray(cloud["support_normal"], np.float64),
            offset_m=float(cloud["support_offset_m"]),
        )
    return LabelledImage(
        label=label,
        rgb=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
        mask=mask > 127,
        points_world=points,
        support=support,
    )


def load_image_set(directory: Path) -> tuple[ImageSet, list[LabelledImage]]:
    image_set = load_labels(directory)
    return image_set, [load_image(directory, label) for label in image_set.images]
