"""Space efficiency (``stowbot bench packing``, second table).

On seeded sequences of footprints (the tidy-up paper's YCB objects plus irregular ones): how
many are placed before the first failure, and the area utilisation, for ours, fixed-point
deposition and spyrrow (the sparrow strip packer, offline, knowing all items). Plain functions
of a seed.
"""

from __future__ import annotations

import math
import statistics
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from bench.footprints import (
    TRAY_DEPTH_MM,
    TRAY_WIDTH_MM,
    Step,
    area_mm2,
    footprint_masks,
    grasp_of,
    no_step,
    tray_shape,
)
from services.packing import Placement, plan_placement
from services.packing.baselines import deposit_fixed_point, fixed_point_spots_px
from services.packing.config import PackingConfig, ScoringRule

OURS = "ours (bottom-left)"
SPYRROW = "spyrrow (offline)"


def object_sequences(seed: int, count: int, length: int) -> list[list[str]]:
    """Seeded sequences of footprint names (uniform draws)."""
    rng = np.random.default_rng(seed)
    names = sorted(footprint_masks())
    return [[names[i] for i in rng.integers(len(names), size=length)] for _ in range(count)]


@dataclass(kw_only=True, frozen=True)
class PackResult:
    method: str
    placed: int  # objects placed before the first failure
    utilisation: float  # those objects' area / tray area
    placed_skipping: int | None = None  # placed when a misfit is skipped and packing goes on
    note: str = ""


def pack_ours(
    method: str,
    sequence: Sequence[str],
    config: PackingConfig,
    *,
    gripper: bool,
    step: Step = no_step,
) -> tuple[PackResult, np.ndarray, list[Placement]]:
    """Place the sequence one by one (online); count up to the first "no feasible placement",
    then skip misfits and go on to the end for ``placed_skipping``."""
    masks = footprint_masks(config.mm_per_px)
    free = np.ones(tray_shape(config.mm_per_px), bool)
    placements: list[Placement] = []
    prefix, area, note = None, 0.0, ""
    for name in sequence:
        grasp, axis, spec = grasp_of(masks[name], config.mm_per_px)
        result = plan_placement(
            free,
            masks[name],
            grasp_px=grasp if gripper else None,
            grasp_axis_rad=axis,
            gripper=spec if gripper else None,
            config=config,
        )
        step()
        if result.footprint is None:
            if prefix is None:
                prefix, note = len(placements), f"first misfit: {name}"
            continue
        free &= ~result.footprint
        placements.append(result)
        if prefix is None:
            area += area_mm2(masks[name], config.mm_per_px)
    result_row = PackResult(
        method=method,
        placed=len(placements) if prefix is None else prefix,
        utilisation=area / (TRAY_WIDTH_MM * TRAY_DEPTH_MM),
        placed_skipping=len(placements),
        note=note,
    )
    return result_row, free, placements


def pack_fixed_point(
    method: str, sequence: Sequence[str], grid: tuple[int, int], mm_per_px: float = 1.0
) -> PackResult:
    """Deposit each object on the next fixed spot; count until the first collision or overhang."""
    masks = footprint_masks(mm_per_px)
    free = np.ones(tray_shape(mm_per_px), bool)
    spots = fixed_point_spots_px(free.shape, grid=grid)
    placed, area, failures = 0, 0.0, Counter[str]()
    for i, name in enumerate(sequence):
        deposit = deposit_fixed_point(free, masks[name], spots[i % len(spots)])
        failed = deposit.collides or deposit.out_of_tray
        if failed:
            failures["collides" if deposit.collides else "overhangs"] += 1
        elif not failures:
            placed += 1
            area += area_mm2(masks[name], mm_per_px)
        free &= ~deposit.footprint
    note = ", ".join(f"{n} {what}" for what, n in failures.items()) + f" of {len(sequence)}"
    return PackResult(
        method=method, placed=placed, utilisation=area / (TRAY_WIDTH_MM * TRAY_DEPTH_MM), note=note
    )


def footprint_polygon_mm(mask: np.ndarray, mm_per_px: float) -> list[tuple[float, float]]:
    """The outer contour of a mask as a polygon in mm (approxPolyDP, 0.5 px tolerance)."""
    up = 4
    big = cv2.resize(mask.astype(np.uint8), None, fx=up, fy=up, interpolation=cv2.INTER_NEAREST)
    contours, _ = cv2.findContours(big, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    contour = max(contours, key=cv2.contourArea)
    poly = cv2.approxPolyDP(contour, 0.5 * up, True).reshape(-1, 2).astype(float)
    return [(float(x), float(y)) for x, y in (poly + 0.5) / up * mm_per_px]


def spyrrow_fits(
    names: Sequence[str],
    margin_mm: float,
    wall_margin_mm: float,
    evaluations: int,
    seed: int,
    mm_per_px: float = 1.0,
) -> tuple[bool, float]:
    """Whether spyrrow fits ``names`` in the tray (strip height = depth; width checked), the
    items ``margin_mm`` apart and ``wall_margin_mm`` from the walls, as ours keeps them."""
    import spyrrow

    masks = footprint_masks(mm_per_px)
    items = [
        spyrrow.Item(name, footprint_polygon_mm(masks[name], mm_per_px), n, None, rotation_step=5.0)
        for name, n in sorted(Counter(names).items())
    ]
    instance = spyrrow.StripPackingInstance("tray", TRAY_DEPTH_MM - 2 * wall_margin_mm, items)
    cfg = spyrrow.StripPackingConfig(
        total_computation_time=120,
        max_evaluations=evaluations,
        seed=seed,
        num_workers=2,
        min_items_separation=margin_mm if margin_mm > 0 else None,
    )
    width = instance.solve(cfg).width
    return width <= TRAY_WIDTH_MM - 2 * wall_margin_mm, width


def pack_spyrrow(
    sequence: Sequence[str],
    start: int,
    margin_mm: float,
    wall_margin_mm: float,
    evaluations: int,
    seed: int,
    step: Step = no_step,
) -> PackResult:
    """The longest prefix spyrrow fits in the tray, searched up or down from ``start`` items."""
    masks = footprint_masks()
    k = max(1, min(start, len(sequence)))
    fits, width = spyrrow_fits(sequence[:k], margin_mm, wall_margin_mm, evaluations, seed)
    step()
    direction = 1 if fits else -1
    best, best_width = (k, width) if fits else (0, math.nan)
    while 1 <= k + direction <= len(sequence):
        k += direction
        fits, width = spyrrow_fits(sequence[:k], margin_mm, wall_margin_mm, evaluations, seed)
        step()
        if fits:
            best, best_width = k, width
        if fits != (direction == 1):
            break
    area = sum(area_mm2(masks[n], 1.0) for n in sequence[:best])
    note = f"strip width {best_width:.0f} mm" if best else "nothing fits"
    return PackResult(
        method="spyrrow (offline)",
        placed=best,
        utilisation=area / (TRAY_WIDTH_MM * TRAY_DEPTH_MM),
        note=note,
    )


@dataclass(kw_only=True, frozen=True)
class EfficiencyReport:
    seed: int
    sequences: list[list[str]]
    results: dict[str, list[PackResult]]  # method -> one result per sequence
    plans: list[tuple[np.ndarray, list[Placement]]]  # ours: final free mask and placements

    def mean_placed(self, method: str) -> float:
        return statistics.mean(r.placed for r in self.results[method])

    def mean_utilisation(self, method: str) -> float:
        return statistics.mean(r.utilisation for r in self.results[method])


def run_efficiency(
    seed: int,
    count: int,
    length: int,
    *,
    spyrrow_evaluations: int | None = 1_000_000,
    config: PackingConfig = PackingConfig(),
    step: Step = no_step,
) -> EfficiencyReport:
    """Every method on the same seeded sequences (spyrrow skipped when its budget is None)."""
    sequences = object_sequences(seed, count, length)
    results: dict[str, list[PackResult]] = {}
    plans = []
    variants = (
        (OURS, replace(config, scoring=ScoringRule.BOTTOM_LEFT), False),
        ("ours (most-contact)", replace(config, scoring=ScoringRule.MOST_CONTACT), False),
        ("ours + gripper clearance", replace(config, scoring=ScoringRule.BOTTOM_LEFT), True),
    )
    for sequence in sequences:
        for method, cfg, gripper in variants:
            result, free, placements = pack_ours(method, sequence, cfg, gripper=gripper, step=step)
            results.setdefault(method, []).append(result)
            if method == OURS:
                plans.append((free, placements))
        for method, grid in (("fixed point (centre)", (1, 1)), ("fixed point (3x2 grid)", (3, 2))):
            results.setdefault(method, []).append(pack_fixed_point(method, sequence, grid))
            step()
        if spyrrow_evaluations is not None:
            start = results[OURS][-1].placed
            spy = pack_spyrrow(
                sequence,
                start,
                config.margin_mm,
                config.wall_margin_mm,
                spyrrow_evaluations,
                seed,
                step,
            )
            results.setdefault(spy.method, []).append(spy)
    return EfficiencyReport(seed=seed, sequences=sequences, results=results, plans=plans)
