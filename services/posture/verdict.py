"""What every posture verifier returns: available or not, and P(default posture) when it is."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(kw_only=True, frozen=True)
class VerifierResult:
    """One verifier's answer for one object.

    ``p_default`` is the probability that the object is in its default posture; it is None
    exactly when the verifier is unavailable (no CLIP weights, too few points...), and then
    ``detail`` says why. ``margin`` = |P(default) - P(non-default)|, as the paper's CLIP
    softmax over a prompt pair gives it.
    """

    verifier: str
    p_default: float | None
    detail: str = ""

    def __post_init__(self) -> None:
        if self.p_default is not None and not (0.0 <= self.p_default <= 1.0):
            raise ValueError(f"p_default must be in [0, 1], got {self.p_default}")
        if self.p_default is not None and math.isnan(self.p_default):
            raise ValueError("p_default is NaN")

    @property
    def available(self) -> bool:
        return self.p_default is not None

    @property
    def is_default(self) -> bool | None:
        return None if self.p_default is None else self.p_default >= 0.5

    @property
    def margin(self) -> float | None:
        return None if self.p_default is None else abs(2.0 * self.p_default - 1.0)


def unavailable(verifier: str, why: str) -> VerifierResult:
    return VerifierResult(verifier=verifier, p_default=None, detail=f"unavailable: {why}")
