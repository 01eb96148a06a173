"""Packing benchmark logic (``stowbot bench packing`` prints it).

1. Planning time per placement on the tidy-up tray (370 x 290 mm) at 1 mm/px with 5 deg rotations
   (72 for an asymmetric footprint, 36 for a half-turn symmetric one, 1 for a disc), over seeded
   random tray states: ours (FFT, coarse-to-fine), ours exact (FFT, every rotation at full
   resolution) and the direct spatial-domain baseline, on the same requests.
2. Space efficiency on seeded sequences of footprints (the tidy-up paper's YCB objects plus
   irregular ones): how many are placed before the first failure, and the area utilisation, for
   ours, fixed-point deposition and spyrrow (the sparrow strip packer, offline, knowing all items).

Everything is a plain function of a seed; the CLI adds tables and progress bars.
"""

from __future__ import annotations

import math
import statistics
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from services.packing import Placement, plan_placement
from services.packing.baselines import (
    deposit_fixed_point,
    fixed_point_spots_px,
    plan_placement_direct,
)
from services.packing.config import GripperSpec, PackingConfig, ScoringRule, SearchMode

TRAY_WIDTH_MM = 370.0
TRAY_DEPTH_MM = 290.0
RELEASE_CLEARANCE_MM = 20.0  # the gripper opens this much wider than the object to let go
TARGET_MS = 50.0
OURS = "ours (bottom-left)"
SPYRROW = "spyrrow (offline)"

Step = Callable[[], None]


def _nothing() -> None:
    return None


# --- footprints ---------------------------------------------------------------------------------


def _px(mm: float, mm_per_px: float) -> float:
    return mm / mm_per_px


def _disc(diameter_mm: float, mm_per_px: float) -> np.ndarray:
    n = math.ceil(_px(diameter_mm, mm_per_px))
    c = (n - 1) / 2
    y, x = np.mgrid[:n, :n]
    return (x - c) ** 2 + (y - c) ** 2 <= (n / 2) ** 2


def _polygons(
    size_mm: tuple[float, float], polys_mm: list[np.ndarray], mm_per_px: float
) -> np.ndarray:
    w, h = (math.ceil(_px(v, mm_per_px)) for v in size_mm)
    out = np.zeros((h, w), np.uint8)
    for poly in polys_mm:  # one call per polygon: overlaps of one call would cancel out
        pts = np.round(poly / mm_per_px * 16).astype(np.int32)
        cv2.fillPoly(out, [pts], 1, lineType=cv2.LINE_8, shift=4)
    return out.astype(bool)


def _box_mm(x0: float, y0: float, w: float, h: float) -> np.ndarray:
    return np.array([[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h]])


def _rounded_rect(w_mm: float, h_mm: float, r_mm: float, mm_per_px: float) -> np.ndarray:
    mask = _polygons(
        (w_mm, h_mm),
        [_box_mm(r_mm, 0, w_mm - 2 * r_mm, h_mm), _box_mm(0, r_mm, w_mm, h_mm - 2 * r_mm)],
        mm_per_px,
    )
    d = _disc(2 * r_mm, mm_per_px)
    k = d.shape[0]
    for y0, x0 in (
        (0, 0),
        (0, mask.shape[1] - k),
        (mask.shape[0] - k, 0),
        (mask.shape[0] - k, mask.shape[1] - k),
    ):
        mask[y0 : y0 + k, x0 : x0 + k] |= d
    return mask


def _mug(mm_per_px: float) -> np.ndarray:
    body = _disc(80, mm_per_px)
    n = body.shape[0]
    handle_w, handle_h = math.ceil(_px(30, mm_per_px)), math.ceil(_px(12, mm_per_px))
    mask = np.zeros((n, n + handle_w), bool)
    mask[:, :n] = body
    top = (n - handle_h) // 2
    mask[top : top + handle_h, n - math.ceil(_px(4, mm_per_px)) : n + handle_w] = True
    return mask


def _banana(mm_per_px: float) -> np.ndarray:
    """Three 66 x 45 mm boxes along an arc, turned -20, 0, +20 deg: ~190 x 70 mm."""
    polys = []
    for i, deg in enumerate((-20.0, 0.0, 20.0)):
        a = math.radians(deg)
        centre = np.array([30 + 62 * i + 5, 22 + 24 * (1 - math.cos(a)) + 3])
        corners = np.array([[-33, -22.5], [33, -22.5], [33, 22.5], [-33, 22.5]])
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        polys.append(corners @ rot.T + centre)
    return _crop(_polygons((200, 80), polys, mm_per_px))


def _crop(mask: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(mask)
    return mask[rows.min() : rows.max() + 1, cols.min() : cols.max() + 1]


def footprint_masks(mm_per_px: float = 1.0) -> dict[str, np.ndarray]:
    """Top-view footprints of the benchmark objects (YCB sizes from the tidy-up paper)."""
    if mm_per_px <= 0:
        raise ValueError(f"mm_per_px must be > 0, got {mm_per_px}")
    return {
        "tomato_soup_can": _disc(66, mm_per_px),
        "coffee_can": _disc(102, mm_per_px),
        "chips_can": _disc(75, mm_per_px),
        "mustard_bottle": _rounded_rect(95, 58, 20, mm_per_px),
        "cracker_box": np.ones(
            (math.ceil(_px(60, mm_per_px)), math.ceil(_px(160, mm_per_px))), bool
        ),
        "l_shape": _polygons(
            (140, 140), [_box_mm(0, 90, 140, 50), _box_mm(0, 0, 50, 90)], mm_per_px
        ),
        "mug": _mug(mm_per_px),
        "banana": _banana(mm_per_px),
        "bowl": _disc(150, mm_per_px),
    }


def grasp_of(mask: np.ndarray, mm_per_px: float) -> tuple[tuple[float, float], float, GripperSpec]:
    """Grasp at the centroid across the narrow axis; the gripper opens to width + 20 mm."""
    rows, cols = np.nonzero(mask)
    cx, cy = float(cols.mean()), float(rows.mean())
    cov = np.cov(np.stack([cols - cx, rows - cy]))
    evals, evecs = np.linalg.eigh(cov)
    minor = evecs[:, 0] if evals[1] - evals[0] > 1e-6 * evals[1] else np.array([1.0, 0.0])
    axis = math.atan2(minor[1], minor[0])
    extent = (cols - cx) * minor[0] + (rows - cy) * minor[1]
    width_mm = (extent.max() - extent.min() + 1) * mm_per_px
    return (cx, cy), axis, GripperSpec(opening_mm=width_mm + RELEASE_CLEARANCE_MM)


# --- planning time ------------------------------------------------------------------------------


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


def _tray_shape(mm_per_px: float) -> tuple[int, int]:
    return round(TRAY_DEPTH_MM / mm_per_px), round(TRAY_WIDTH_MM / mm_per_px)


def random_tray_state(
    rng: np.random.Generator, masks: dict[str, np.ndarray], count: int, mm_per_px: float
) -> np.ndarray:
    """A free mask with up to ``count`` random footprints dropped at random free poses."""
    free = np.ones(_tray_shape(mm_per_px), bool)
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
    return _crop(cv2.warpAffine(canvas, m, (side, side), flags=cv2.INTER_NEAREST) > 0)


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
    step: Step = _nothing,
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
    step: Step = _nothing,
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


# --- space efficiency ---------------------------------------------------------------------------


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


def _area_mm2(mask: np.ndarray, mm_per_px: float) -> float:
    return float(mask.sum()) * mm_per_px**2


def pack_ours(
    method: str,
    sequence: Sequence[str],
    config: PackingConfig,
    *,
    gripper: bool,
    step: Step = _nothing,
) -> tuple[PackResult, np.ndarray, list[Placement]]:
    """Place the sequence one by one (online); count up to the first "no feasible placement",
    then skip misfits and go on to the end for ``placed_skipping``."""
    masks = footprint_masks(config.mm_per_px)
    free = np.ones(_tray_shape(config.mm_per_px), bool)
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
            area += _area_mm2(masks[name], config.mm_per_px)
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
    free = np.ones(_tray_shape(mm_per_px), bool)
    spots = fixed_point_spots_px(free.shape, grid=grid)
    placed, area, failures = 0, 0.0, Counter[str]()
    for i, name in enumerate(sequence):
        deposit = deposit_fixed_point(free, masks[name], spots[i % len(spots)])
        failed = deposit.collides or deposit.out_of_tray
        if failed:
            failures["collides" if deposit.collides else "overhangs"] += 1
        elif not failures:
            placed += 1
            area += _area_mm2(masks[name], mm_per_px)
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
    step: Step = _nothing,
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
    area = sum(_area_mm2(masks[n], 1.0) for n in sequence[:best])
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
    step: Step = _nothing,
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
