"""Scoring a labelled image set with every verifier and every candidate prompt pair.

For each image: the geometric verifier on its cloud, CLIP on its mask crop against each
candidate pair of the image's prompt category (when CLIP weights are available), and the
fusion of the geometric result with CLIP's selected pair. The accuracies per pair are what
an operator compares when picking a pair (``stowbot prompts evaluate|tune``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from services.posture.clip_verifier import NAME as CLIP
from services.posture.clip_verifier import ClipVerifier, crop_to_mask
from services.posture.dataset import LabelledImage
from services.posture.fusion import Decision, FusedVerdict, FusionConfig, fuse
from services.posture.geometric import GeometricVerifier
from services.posture.prompts import Category, CategoryMap, CategoryPrompts, category_of
from services.posture.verdict import VerifierResult, unavailable
from services.world.spec import Catalog


@dataclass(kw_only=True)
class ImageResult:
    image: LabelledImage
    category: Category  # the prompt category it was scored with
    geometric: VerifierResult
    pair_scores: np.ndarray | None  # [n_pairs, 2] CLIP softmax per candidate pair, or None
    clip: VerifierResult  # with the category's selected pair
    fused: FusedVerdict

    @property
    def truth(self) -> bool:
        return self.image.label.is_default


@dataclass(kw_only=True)
class Evaluation:
    results: list[ImageResult]
    prompts: dict[Category, CategoryPrompts]
    clip_status: str  # "<model> on <device>" or "unavailable: ..."
    clip_available: bool

    def for_category(self, category: Category) -> list[ImageResult]:
        return [r for r in self.results if r.category is category]

    def pair_accuracy(self, category: Category) -> list[tuple[int, int]] | None:
        """(correct, total) per candidate pair of ``category``; None without CLIP."""
        rows = self.for_category(category)
        if not self.clip_available or not rows:
            return None
        n_pairs = len(self.prompts[category].pairs)
        correct = [0] * n_pairs
        for r in rows:
            assert r.pair_scores is not None
            for k in range(n_pairs):
                correct[k] += bool(r.pair_scores[k, 0] >= 0.5) == r.truth
        return [(c, len(rows)) for c in correct]


@dataclass(kw_only=True)
class Verifiers:
    clip: ClipVerifier
    geometric: GeometricVerifier = field(default_factory=GeometricVerifier)
    fusion: FusionConfig = field(default_factory=FusionConfig)


def evaluate(
    images: Sequence[LabelledImage],
    *,
    prompts: dict[Category, CategoryPrompts],
    category_map: CategoryMap,
    catalog: Catalog,
    verifiers: Verifiers,
) -> Evaluation:
    categories = [category_of(i.label.object_type, category_map, catalog) for i in images]
    geometric = [
        verifiers.geometric.verify(
            i.points_world, i.support, i.label.object_type, catalog.objects[i.label.object_type]
        )
        for i in images
    ]
    scores, clip_status = _clip_scores(images, categories, prompts, verifiers.clip)
    results = []
    for k, image in enumerate(images):
        cat = categories[k]
        pair_scores = None if scores is None else scores[k]
        if pair_scores is None:
            clip = unavailable(CLIP, clip_status.removeprefix("unavailable: "))
        else:
            pair = prompts[cat].selected_pair
            p = float(pair_scores[prompts[cat].selected - 1, 0])
            clip = VerifierResult(
                verifier=CLIP, p_default=p, detail=f"{pair.default!r} vs {pair.non_default!r}"
            )
        results.append(
            ImageResult(
                image=image,
                category=cat,
                geometric=geometric[k],
                pair_scores=pair_scores,
                clip=clip,
                fused=fuse([clip, geometric[k]], verifiers.fusion),
            )
        )
    return Evaluation(
        results=results, prompts=prompts, clip_status=clip_status, clip_available=scores is not None
    )


def _clip_scores(
    images: Sequence[LabelledImage],
    categories: list[Category],
    prompts: dict[Category, CategoryPrompts],
    clip: ClipVerifier,
) -> tuple[list[np.ndarray] | None, str]:
    """Per image, its category's pair scores [n_pairs, 2]; None (and why) without weights."""
    if not clip.available:
        return None, clip.status()
    out: list[np.ndarray] = [np.empty(0)] * len(images)
    for cat in dict.fromkeys(categories):
        idx = [k for k, c in enumerate(categories) if c is cat]
        crops = [clip.crop(images[k].rgb, images[k].mask) for k in idx]
        for k, s in zip(idx, clip.score(crops, prompts[cat].pairs), strict=True):
            out[k] = s
    return out, clip.status()


# --- contact sheet ----------------------------------------------------------------------------
GREEN, RED, AMBER, GREY = (40, 160, 60), (200, 40, 40), (220, 150, 20), (120, 120, 120)


def _mark(result: VerifierResult, truth: bool) -> tuple[str, tuple[int, int, int]]:
    if not result.available:
        return "n/a", GREY
    pred = "default" if result.is_default else "non-def"
    return pred, GREEN if result.is_default == truth else RED


def _fused_mark(fused: FusedVerdict, truth: bool) -> tuple[str, tuple[int, int, int]]:
    if fused.decision is Decision.ABSTAIN:
        return "abstain", AMBER
    ok = (fused.decision is Decision.DEFAULT) == truth
    return fused.decision.value.replace("_", "-"), GREEN if ok else RED


def _fitting_scale(text: str, width_px: int, scale: float = 0.4) -> float:
    (w, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    return scale if w <= width_px else scale * width_px / w


def contact_sheet(
    results: Sequence[ImageResult], tile_px: int = 200, columns: int = 5
) -> np.ndarray:
    """RGB grid: each object's crop, its truth and each verifier's prediction (green = right,
    red = wrong, amber = abstained, grey = unavailable); the border shows the fused answer."""
    text_px = 80
    rows = max(1, -(-len(results) // columns))
    sheet = np.full((rows * (tile_px + text_px), columns * tile_px, 3), 255, np.uint8)
    for n, r in enumerate(results):
        y, x = (n // columns) * (tile_px + text_px), (n % columns) * tile_px
        crop = crop_to_mask(r.image.rgb, r.image.mask, margin=0.15)
        tile = cv2.resize(crop, (tile_px - 8, tile_px - 8), interpolation=cv2.INTER_AREA)
        label, colour = _fused_mark(r.fused, r.truth)
        sheet[y : y + tile_px, x : x + tile_px] = colour
        sheet[y + 4 : y + tile_px - 4, x + 4 : x + tile_px - 4] = tile
        geom, geom_colour = _mark(r.geometric, r.truth)
        clip, clip_colour = _mark(r.clip, r.truth)
        lines = [
            (r.image.label.name, (0, 0, 0)),
            (f"truth: {'default' if r.truth else 'non-default'}", (0, 0, 0)),
            (f"geometric: {geom}", geom_colour),
            (f"clip: {clip}", clip_colour),
            (f"fused: {label}", colour),
        ]
        for i, (text, c) in enumerate(lines):
            scale = _fitting_scale(text, tile_px - 8)
            cv2.putText(
                sheet,
                text,
                (x + 4, y + tile_px + 14 + 15 * i),
                cv2.FONT_HERSHEY_SIMPLEX,
                scale,
                c,
                1,
                cv2.LINE_AA,
            )
    return sheet
