"""CLIP posture verifier (tidy-up paper, III.C): the object's crop against a prompt pair.

The image is cropped to the object's segmentation mask (its box, grown by a margin, squared so
CLIP's centre crop keeps all of it), encoded once, and compared with both prompts of each pair;
a softmax over the two similarities (scaled by the model's logit scale) gives P(default).

Weights: open_clip builds any architecture offline but its weights must come from somewhere.
``ClipConfig.checkpoint`` (or ``$STOWBOT_CLIP_CHECKPOINT``) is one of

- a checkpoint file (``.pt``/``.bin``/``.safetensors``) for ``ClipConfig.model_name``
  (``$STOWBOT_CLIP_MODEL``, default ViT-B-32);
- an open_clip model folder: ``open_clip_config.json`` beside the weights (``local-dir:``);
- a pretrained tag of the model (e.g. ``openai``), fetched or read from open_clip's cache.

With none of them, or when they cannot be read, the verifier is *unavailable* and says why and
how to provide weights; it never returns scores from an untrained model.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from services.posture.prompts import PromptPair
from services.posture.verdict import VerifierResult, unavailable

log = logging.getLogger(__name__)

NAME = "clip"
CHECKPOINT_ENV = "STOWBOT_CLIP_CHECKPOINT"
MODEL_ENV = "STOWBOT_CLIP_MODEL"
DEFAULT_MODEL = "ViT-B-32"  # the CLIP the paper cites [17] comes in this size
WEIGHT_SUFFIXES = (".pt", ".pth", ".bin", ".safetensors")
FOLDER_WEIGHT_SUFFIXES = (".safetensors", ".bin", ".pth")  # what open_clip looks for in a folder
HOW_TO = (
    f"set {CHECKPOINT_ENV}=/path/to/checkpoint (a {'/'.join(WEIGHT_SUFFIXES)} file for "
    f"{MODEL_ENV}, or an open_clip folder with open_clip_config.json) or a pretrained tag "
    "such as 'openai'"
)


class ClipUnavailable(RuntimeError):
    """No usable CLIP weights; the message says why and how to provide them."""


@dataclass(kw_only=True, frozen=True)
class ClipConfig:
    model_name: str = DEFAULT_MODEL
    checkpoint: str | None = None  # file, open_clip folder, or pretrained tag
    device: str = "auto"  # "auto": cuda when available, else cpu
    batch_size: int = 16
    crop_margin: float = 0.15  # grow the mask's box by this share of its size on each side

    def __post_init__(self) -> None:
        if not self.model_name:
            raise ValueError("model_name must not be empty")
        if self.batch_size < 1:
            raise ValueError("batch_size must be >= 1")
        if not (0 <= self.crop_margin <= 2):
            raise ValueError("crop_margin must be in [0, 2]")

    @classmethod
    def from_env(cls, **values: Any) -> ClipConfig:
        """A config whose model and checkpoint default to the environment variables."""
        values.setdefault("model_name", os.environ.get(MODEL_ENV) or DEFAULT_MODEL)
        values.setdefault("checkpoint", os.environ.get(CHECKPOINT_ENV) or None)
        return cls(**values)


def pick_device(requested: str) -> str:
    import torch

    if requested != "auto":
        return requested
    return "cuda" if torch.cuda.is_available() else "cpu"


@dataclass(kw_only=True, frozen=True)
class WeightsSource:
    """How open_clip should be called for a checkpoint setting."""

    model_name: str  # may carry open_clip's "local-dir:" schema
    pretrained: str | None
    description: str


def resolve_weights(config: ClipConfig) -> WeightsSource:
    """Where the weights come from, or ClipUnavailable naming what is missing."""
    ref = config.checkpoint
    if ref is None:
        raise ClipUnavailable(f"no CLIP weights; {HOW_TO}")
    path = Path(ref).expanduser()
    if path.is_dir():
        if not (path / "open_clip_config.json").is_file():
            raise ClipUnavailable(f"folder {path} has no open_clip_config.json; {HOW_TO}")
        if not any(p.suffix in FOLDER_WEIGHT_SUFFIXES for p in path.iterdir()):
            # open_clip would build the model with random weights: refuse instead.
            raise ClipUnavailable(
                f"folder {path} holds no {'/'.join(FOLDER_WEIGHT_SUFFIXES)} weights; {HOW_TO}"
            )
        return WeightsSource(
            model_name=f"local-dir:{path}", pretrained=None, description=f"open_clip folder {path}"
        )
    if path.is_file():
        return WeightsSource(
            model_name=config.model_name,
            pretrained=str(path),
            description=f"{config.model_name} from {path}",
        )
    if "/" in ref or path.suffix in WEIGHT_SUFFIXES:
        raise ClipUnavailable(f"no such checkpoint file or folder: {path}; {HOW_TO}")
    import open_clip  # torch loads here, not before weights are in sight

    tags = open_clip.list_pretrained_tags_by_model(config.model_name)
    if ref not in tags:
        known = ", ".join(tags) or "none"
        raise ClipUnavailable(
            f"{ref!r} is neither a file nor a pretrained tag of {config.model_name} "
            f"(tags: {known}); {HOW_TO}"
        )
    return WeightsSource(
        model_name=config.model_name, pretrained=ref, description=f"{config.model_name}/{ref}"
    )


@dataclass(kw_only=True)
class _Loaded:
    model: Any
    preprocess: Any
    tokenizer: Any
    device: str
    source: WeightsSource


def crop_to_mask(rgb: np.ndarray, mask: np.ndarray, margin: float) -> np.ndarray:
    """The square around the mask's box, grown by ``margin``; outside the image is edge-padded."""
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        raise ValueError("the object mask is empty")
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    side = int(round(max(r1 - r0, c1 - c0) * (1 + 2 * margin)))
    cr, cc = (r0 + r1) // 2, (c0 + c1) // 2
    top, left = cr - side // 2, cc - side // 2
    h, w = mask.shape
    pad = max(0, -top, -left, top + side - h, left + side - w)
    padded = np.pad(rgb, ((pad, pad), (pad, pad), (0, 0)), mode="edge") if pad else rgb
    return padded[top + pad : top + pad + side, left + pad : left + pad + side]


@dataclass(kw_only=True)
class ClipVerifier:
    """Loads the model on first use (thread-safe) and scores crops against prompt pairs."""

    config: ClipConfig = field(default_factory=ClipConfig.from_env)
    _loaded: _Loaded | None = field(default=None, init=False, repr=False)
    _error: str | None = field(default=None, init=False, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, init=False, repr=False)

    def status(self) -> str:
        """'<model> on <device>' once loaded, or 'unavailable: <why>; <how to fix>'."""
        try:
            loaded = self._load()
        except ClipUnavailable as exc:
            return f"unavailable: {exc}"
        return f"{loaded.source.description} on {loaded.device}"

    def peek_status(self) -> str:
        """As :meth:`status`, but without loading: 'not loaded yet' before the first use."""
        with self._lock:
            if self._loaded is not None:
                return f"{self._loaded.source.description} on {self._loaded.device}"
            if self._error is not None:
                return f"unavailable: {self._error}"
        return "not loaded yet (loads on first use)"

    @property
    def available(self) -> bool:
        try:
            self._load()
        except ClipUnavailable:
            return False
        return True

    def _load(self) -> _Loaded:
        with self._lock:
            if self._loaded is not None:
                return self._loaded
            if self._error is not None:
                raise ClipUnavailable(self._error)
            try:
                self._loaded = _open(self.config)
            except ClipUnavailable as exc:
                self._error = str(exc)
                raise
            return self._loaded

    def score(self, crops: Sequence[np.ndarray], pairs: Sequence[PromptPair]) -> np.ndarray:
        """P(default) and P(non-default) per crop and pair: [n_crops, n_pairs, 2], rows sum to 1.

        Raises ClipUnavailable without weights.
        """
        loaded = self._load()
        import torch
        from PIL import Image

        if not pairs:
            raise ValueError("no prompt pairs to score")
        texts = [t for p in pairs for t in (p.default, p.non_default)]
        with torch.no_grad():
            tokens = loaded.tokenizer(texts).to(loaded.device)
            text = loaded.model.encode_text(tokens).double()
            text = text / text.norm(dim=-1, keepdim=True)
            scale = float(loaded.model.logit_scale.exp())
            out = []
            for start in range(0, len(crops), self.config.batch_size):
                batch = torch.stack(
                    [
                        loaded.preprocess(Image.fromarray(np.ascontiguousarray(c)))
                        for c in crops[start : start + self.config.batch_size]
                    ]
                ).to(loaded.device)
                image = loaded.model.encode_image(batch).double()
                image = image / image.norm(dim=-1, keepdim=True)
                logits = scale * image @ text.T  # [batch, 2 * n_pairs]
                out.append(logits.reshape(len(batch), len(pairs), 2).softmax(dim=-1).cpu().numpy())
        if not out:
            return np.zeros((0, len(pairs), 2))
        return np.concatenate(out)

    def crop(self, rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
        return crop_to_mask(rgb, mask, self.config.crop_margin)

    def verify(self, rgb: np.ndarray, mask: np.ndarray, pair: PromptPair) -> VerifierResult:
        """P(default) for one object with one pair, or an 'unavailable' result."""
        try:
            p = self.score([self.crop(rgb, mask)], [pair])[0, 0, 0]
        except ClipUnavailable as exc:
            return unavailable(NAME, str(exc))
        return VerifierResult(
            verifier=NAME,
            p_default=float(p),
            detail=f"P({pair.default!r}) = {p:.3f} vs P({pair.non_default!r}) = {1 - p:.3f}",
        )


def _open(config: ClipConfig) -> _Loaded:
    source = resolve_weights(config)
    import open_clip  # after resolve_weights: no torch import without weights in sight

    device = pick_device(config.device)
    try:
        model, _, preprocess = open_clip.create_model_and_transforms(
            source.model_name, pretrained=source.pretrained, device=device
        )
        tokenizer = open_clip.get_tokenizer(source.model_name)
    except Exception as exc:  # a download that failed offline, a corrupt or mismatched file
        raise ClipUnavailable(
            f"could not load {source.description}: {type(exc).__name__}: {exc}; {HOW_TO}"
        ) from exc
    model.eval()
    log.info("CLIP %s loaded on %s", source.description, device)
    return _Loaded(
        model=model, preprocess=preprocess, tokenizer=tokenizer, device=device, source=source
    )
