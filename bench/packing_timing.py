"""Planning time per placement (``stowbot bench packing``, first table).

On the tidy-up tray at 1 mm/px with 5 deg rotations (72 for an asymmetric footprint, 36 for a
half-turn symmetric one, 1 for a disc), over seeded random tray states: ours (FFT,
coarse-to-fine), ours exact (FFT, every rotation at full resolution) and the direct
spatial-domain baseline, on the same requests. Plain functions of a seed.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from bench.footprints import Step, crop, footprint_masks, grasp_of, no_step, tray_shape
from services.packing import Placement, plan_placement
from services.packing.baselines import plan_placement_direct
from services.packing.config import GripperSpec, PackingConfig, SearchMode

TARGET_MS = 50.0


@dataclass(kw_only=True, frozen=True)
class TimingCase:
    name: str
    free: np.ndarray
    mask: np.ndarray
    grasp_px: tuple[float, float] | None
    grasp_axis_rad: float
    gripper: GripperSpec | None


@dataclass(kw_only=True, frozen=True)
class TimingRow:
    method: str
    times_ms: list[float]
    rotations: list[int]
    feasible: int

    @property
    def median_ms(self) -> float:
        return statistics.median(self.times_ms)

    @property
    def p90_ms(self) -> float:
        return float(np.percentile(self.times_ms, 90))

    def median_at_rotations(self, count: int) -> float | None:
        picked = [t for t, r in zip(self.times_ms, self.rotations, strict=True) if r == count]
        return statistics.median(picked) if picked else None


def random_tray_state(
    rng: np.random.Generator, masks: dict[str, np.ndarray], count: int, mm_per_px: float
) -> np.ndarray:
    """A free mask with up to ``count`` random footprints dropped at random free poses."""
    free = np.ones(tray_shape(mm_per_px), bool)
    names = sorted(masks)
    for _ in range(count):
        mask = masks[names[rng.integers(len(names))]]
        for _try in range(50):
            yaw = float(rng.uniform(0, 360))
            turned = _turned(mask, yaw)
            h, w = turned.shape
            if h >= free.shape[0] or w >= free.shape[1]:
                break
            r, c = rng.integers(0, free.shape[0] - h), rng.integers(0, free.shape[1] - w)
            window = free[r : r + h, c : c + w]
            if window[turned].all():
                window[turned] = False
                break
    return free


def _turned(mask: np.ndarray, yaw_deg: float) -> np.ndarray:
    h, w = mask.shape
    side = math.ceil(math.hypot(h, w)) + 2
    canvas = np.zeros((side, side), np.uint8)
    y0, x0 = (side - h) // 2, (side - w) // 2
    canvas[y0 : y0 + h, x0 : x0 + w] = mask
    m = cv2.getRotationMatrix2D((side / 2, side / 2), yaw_deg, 1.0)
    return crop(cv2.warpAffine(canvas, m, (side, side), flags=cv2.INTER_NEAREST) > 0)


def timing_cases(
    seed: int, count: int, *, gripper: bool, mm_per_px: float = 1.0
) -> list[TimingCase]:
    """Seeded requests: 0-4 objects already on the tray, then one random object to place."""
    rng = np.random.default_rng(seed)
    masks = footprint_masks(mm_per_px)
    names = sorted(masks)
    cases = []
    for _ in range(count):
        free = random_tray_state(rng, masks, int(rng.integers(0, 5)), mm_per_px)
        name = names[rng.integers(len(names))]
        grasp, axis, spec = grasp_of(masks[name], mm_per_px)
        cases.append(
            TimingCase(
                name=name,
                free=free,
                mask=masks[name],
                grasp_px=grasp if gripper else None,
                grasp_axis_rad=axis if gripper else 0.0,
                gripper=spec if gripper else None,
            )
        )
    return cases


Planner = Callable[..., Placement]


def time_planner(
    method: str,
    planner: Planner,
    cases: Sequence[TimingCase],
    config: PackingConfig,
    repeats: int = 3,
    step: Step = no_step,
) -> tuple[TimingRow, list[Placement]]:
    """Per case, the best of ``repeats`` wall times of one call (after one warm-up call).

    The best of a few is the time the planner needs when nothing else competes for the cores.
    """
    first = cases[0]
    planner(first.free, first.mask, grasp_px=first.grasp_px, gripper=first.gripper, config=config)
    times, results = [], []
    for case in cases:
        best = math.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            result = planner(
                case.free,
                case.mask,
                grasp_px=case.grasp_px,
                grasp_axis_rad=case.grasp_axis_rad,
                gripper=case.gripper,
                config=config,
            )
            best = min(best, (time.perf_counter() - t0) * 1e3)
        times.append(best)
        results.append(result)
        step()
    row = TimingRow(
        method=method,
        times_ms=times,
        rotations=[r.rotations_searched for r in results],
        feasible=sum(r.feasible for r in results),
    )
    return row, results


@dataclass(kw_only=True, frozen=True)
class TimingReport:
    seed: int
    cases: int
    direct_cases: int
    repeats: int
    gripper: bool
    rows: list[TimingRow]
    exact_agreement: int  # direct cases where coarse-to-fine, exact and direct agree on feasibility
    worst_score_gap: float  # max over direct cases of exact score - coarse-to-fine score


def run_timing(
    seed: int,
    cases: int,
    direct_cases: int,
    *,
    repeats: int = 3,
    gripper: bool = True,
    config: PackingConfig = PackingConfig(),
    step: Step = no_step,
) -> TimingReport:
    """Time ours, ours-exact and the direct baseline on the same seeded requests."""
    requests = timing_cases(seed, cases, gripper=gripper, mm_per_px=config.mm_per_px)
    exact = replace(config, search=SearchMode.EXACT)
    subset = requests[:direct_cases]
    runs = (
        ("ours (coarse-to-fine)", plan_placement, requests, config),
        ("ours exact (full res)", plan_placement, requests, exact),
        ("direct (no FFT)", plan_placement_direct, subset, exact),
    )
    timed = [time_planner(m, p, c, cfg, repeats, step) for m, p, c, cfg in runs]
    (ours, ours_results), (full, full_results), (direct, direct_results) = timed
    agree = sum(
        a.feasible == b.feasible == c.feasible
        for a, b, c in zip(ours_results, full_results, direct_results, strict=False)
    )
    gaps = [
        b.score - a.score
        for a, b in zip(ours_results, full_results, strict=True)
        if a.feasible and b.feasible
    ]
    return TimingReport(
        seed=seed,
        cases=cases,
        direct_cases=len(subset),
        repeats=repeats,
        gripper=gripper,
        rows=[ours, full, direct],
        exact_agreement=agree,
        worst_score_gap=max(gaps, default=0.0),
    )
