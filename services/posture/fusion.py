"""Fusing the posture verifiers, and abstaining when the evidence is weak.

The paper's discussion (V) asks for "a robust mechanism to handle prediction uncertainty" after
CLIP's 3 errors in 25. Here every available verifier gives P(default); the fused probability
is the weighted mean of their log-odds (each clipped to ``max_log_odds`` so one saturated
verifier cannot silence the other). Two verifiers that disagree with similar confidence cancel
out. When the fused margin |P(default) - P(non-default)| is below ``min_margin`` the answer is
ABSTAIN: look again from another viewpoint before grasping. No verifier available also
abstains, and says so.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from services.posture.verdict import VerifierResult


class Decision(enum.Enum):
    DEFAULT = "default"
    NON_DEFAULT = "non_default"
    ABSTAIN = "abstain"  # ask for another view


def _default_weights() -> dict[str, float]:
    return {"clip": 1.0, "geometric": 1.0}


@dataclass(kw_only=True, frozen=True)
class FusionConfig:
    min_margin: float = 0.3  # below this fused margin: abstain (P(default) in (0.35, 0.65))
    max_log_odds: float = 4.0  # |log-odds| cap per verifier (P = 0.018 .. 0.982)
    weights: Mapping[str, float] = field(default_factory=_default_weights)

    def __post_init__(self) -> None:
        if not (0 <= self.min_margin < 1):
            raise ValueError(f"min_margin must be in [0, 1), got {self.min_margin}")
        if not self.max_log_odds > 0:
            raise ValueError("max_log_odds must be positive")
        for name, w in self.weights.items():
            if not (w >= 0 and math.isfinite(w)):
                raise ValueError(f"weight of {name!r} must be a finite number >= 0, got {w}")


@dataclass(kw_only=True, frozen=True)
class FusedVerdict:
    decision: Decision
    p_default: float | None  # None when no verifier was available
    margin: float
    used: tuple[str, ...]  # verifiers that contributed
    results: tuple[VerifierResult, ...]
    reason: str

    @property
    def ask_another_view(self) -> bool:
        return self.decision is Decision.ABSTAIN


def _log_odds(p: float, cap: float) -> float:
    eps = 1.0 / (1.0 + math.exp(cap))
    p = min(max(p, eps), 1.0 - eps)
    return math.log(p / (1.0 - p))


def fuse(results: Sequence[VerifierResult], config: FusionConfig | None = None) -> FusedVerdict:
    config = config or FusionConfig()
    used = [r for r in results if r.available and config.weights.get(r.verifier, 1.0) > 0]
    if not used:
        why = "; ".join(f"{r.verifier}: {r.detail}" for r in results) or "no verifier given"
        return FusedVerdict(
            decision=Decision.ABSTAIN,
            p_default=None,
            margin=0.0,
            used=(),
            results=tuple(results),
            reason=f"no verifier available ({why})",
        )
    weights = [config.weights.get(r.verifier, 1.0) for r in used]
    z = sum(
        w * _log_odds(r.p_default, config.max_log_odds) for w, r in zip(weights, used, strict=True)
    ) / sum(weights)
    p = 1.0 / (1.0 + math.exp(-z))
    margin = abs(2.0 * p - 1.0)
    names = tuple(r.verifier for r in used)
    if margin < config.min_margin:
        decision = Decision.ABSTAIN
        reason = f"margin {margin:.2f} < {config.min_margin:.2f}: ask for another view"
    else:
        decision = Decision.DEFAULT if p >= 0.5 else Decision.NON_DEFAULT
        reason = f"margin {margin:.2f} from {' + '.join(names)}"
    return FusedVerdict(
        decision=decision,
        p_default=p,
        margin=margin,
        used=names,
        results=tuple(results),
        reason=reason,
    )
