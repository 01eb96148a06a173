"""2D irregular packing by non-overlapping convolution (tidy-up paper III.E, its ref. [12]).

Frames and units: see ``services.packing.kernels``.

Feasibility
    The object dilated by the margin (a disc of ``margin_mm``) must lie on free cells, and dilated
    by the wall margin (``wall_margin_mm``, no less) inside the array, so every placed cell keeps
    more than the margin from other objects and more than the wall margin from the walls. With a
    gripper, its clearance band (``GripperSpec``: the region the fingers sweep while opening,
    rotated with the object), dilated by the same margin, must not cover occupied cells. The band
    *may overhang the tray walls*: the fingers hold the object near its top, far above the 15 mm
    rim, while other objects are as tall as the fingers' reach. With a palm (``GripperSpec``
    palm sizes) and a ``high`` mask (cells whose objects rise above the palm's lower face when
    the object touches down), the palm rectangle, dilated by ``palm_margin_mm``, must miss the
    high cells: it is counted by a second correlation added to the first.
    For every translation the overlap count of the kernels with occupied cells comes from an FFT
    correlation (``scipy.fft`` real FFTs, batched over rotations, tray transforms computed once per
    request); a count below 0.5 is zero (counts are integers). The body-inside-the-tray test is a
    bounding-box test per rotation. The chosen placement is re-checked with plain boolean logic.

Scoring (higher is better; ``ScoringRule``)
    bottom-left (default): pack towards the anchor corner. cost = depth extent + width_weight *
    width extent, each the distance from the anchor corner's wall to the far edge of the
    margin-dilated object; score = 1 - cost / (depth + width_weight * width), in pixels. The
    object slides into the corner and prefers the rotation that is thinnest along the depth, so
    rows fill along the anchor wall.
    most-contact: the fraction of a ring (``contact_ring_mm`` wide, just outside the margin) lying
    on walls or objects, plus 0.1 x the bottom-left score as a tie-break.

Search (``SearchMode``)
    exact: every rotation at full resolution over the whole tray.
    coarse-to-fine (default), with f = coarse_mm_per_px / mm_per_px (4):
    1. Conservative coarse search: a coarse cell is occupied if any of its fine cells is, and the
       coarse kernel is the OR-pool of the fine kernel aligned to the grid, so every
       coarse-feasible placement is fine-feasible. Its best is the incumbent.
    2. Optimistic bound: a second coarse kernel keeps only the cells the object covers whatever
       its sub-cell offset (AND over a (2f - 1)^2 window). A block of f x f fine positions where
       even that kernel collides holds no feasible placement; a block's score plus the most the
       score changes inside a block bounds the fine scores there. No block left: infeasible.
    3. Full resolution: the incumbent's rotation and the rotations whose bound beats it (highest
       first, at most ``refine_rotations``), over the window of blocks that can beat it. When all
       such rotations are in, the result is the exact search's; otherwise the best of those.
       (Most-contact has no such bound: the coarse ranking picks the rotations, whole tray.)
    4. If nothing is verified, the exact search runs. So "no feasible placement" is proven,
       by the bound or by the exact search.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from services.packing.config import Corner, PackingConfig, ScoringRule, SearchMode
from services.packing.correlation import Level, correlate, make_level, overlap_counts
from services.packing.kernels import FootprintKernels, KernelPart, paste

_FREE_BELOW = 0.5  # an FFT overlap count below this is zero (counts are integers)
_CONTACT_TIEBREAK = 0.1
_ROTATION_CHUNK = 12  # rotations per batched FFT at full resolution


# --- scoring and search -------------------------------------------------------------------------


def _bottom_left_cost(
    rows: np.ndarray,
    cols: np.ndarray,
    box: np.ndarray,
    tray_shape: tuple[int, int],
    config: PackingConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Separable bottom-left cost, (n, rows) and (n, cols), normalised so that they sum to <= 1."""
    h, w = tray_shape
    top = config.anchor in (Corner.TOP_LEFT, Corner.TOP_RIGHT)
    left = config.anchor in (Corner.TOP_LEFT, Corner.BOTTOM_LEFT)
    depth = rows[None, :] + box[:, 1, None] + 1 if top else h - (rows[None, :] + box[:, 0, None])
    width = cols[None, :] + box[:, 3, None] + 1 if left else w - (cols[None, :] + box[:, 2, None])
    norm = h + config.width_weight * w
    depth_cost = (depth / norm).astype(np.float32)
    width_cost = (config.width_weight * width / norm).astype(np.float32)
    return depth_cost, width_cost


def rank_translations(
    overlap: np.ndarray,
    contact: np.ndarray | None,
    rotation_ids: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    kernels: FootprintKernels,
    tray_shape: tuple[int, int],
    config: PackingConfig,
) -> list[tuple[float, int, int, int]]:
    """Each rotation's best feasible translation as (score, rotation index, row, col).

    ``overlap`` is (len(rotation_ids), len(rows), len(cols)) counts of band/body cells on
    occupied cells with the canvas centre at fine (rows[t], cols[u]); ``contact`` the fraction of
    ring cells on walls or objects (most-contact scoring only).
    """
    h, w = tray_shape
    box = kernels.body_box[rotation_ids]
    blocked = overlap >= _FREE_BELOW
    outside_rows = (rows[None, :] + box[:, 0, None] < 0) | (rows[None, :] + box[:, 1, None] >= h)
    outside_cols = (cols[None, :] + box[:, 2, None] < 0) | (cols[None, :] + box[:, 3, None] >= w)
    blocked |= outside_rows[:, :, None] | outside_cols[:, None, :]
    depth_cost, width_cost = _bottom_left_cost(rows, cols, box, tray_shape, config)
    score = 1.0 - depth_cost[:, :, None] - width_cost[:, None, :]
    if config.scoring is ScoringRule.MOST_CONTACT:
        if contact is None:
            raise ValueError("most-contact scoring needs the contact fractions")
        score = contact + np.float32(_CONTACT_TIEBREAK) * score
    np.copyto(score, -np.inf, where=blocked)
    flat = score.reshape(len(rotation_ids), -1)
    arg = flat.argmax(axis=1)
    best = flat[np.arange(len(rotation_ids)), arg]
    return [
        (
            float(best[j]),
            int(rotation_ids[j]),
            int(rows[arg[j] // cols.size]),
            int(cols[arg[j] % cols.size]),
        )
        for j in np.flatnonzero(np.isfinite(best))
    ]


def _search(
    level: Level,
    kernels: FootprintKernels,
    rotation_ids: Sequence[int],
    tray_shape: tuple[int, int],
    config: PackingConfig,
) -> list[tuple[float, int, int, int]]:
    """FFT overlap for the given rotations at one level; their best translations, best first."""
    (o0, o1), lh, lw = level.origin, level.rows.size, level.cols.size
    candidates: list[tuple[float, int, int, int]] = []
    ids = np.asarray(rotation_ids, int)
    chunk = _ROTATION_CHUNK * level.factor**2
    for start in range(0, ids.size, chunk):
        sel = ids[start : start + chunk]
        flags = level.flags[sel]
        overlap = overlap_counts(level, flags, config)
        contact = None
        if level.wall_fft is not None:
            ring = (flags & KernelPart.RING) != 0
            contact = correlate(level.wall_fft, ring, level, config)[:, o0 : o0 + lh, o1 : o1 + lw]
            contact /= np.maximum(ring.sum(axis=(1, 2)), 1)[:, None, None]
        overlap = overlap[:, o0 : o0 + lh, o1 : o1 + lw]
        candidates += rank_translations(
            overlap, contact, sel, level.rows, level.cols, kernels, tray_shape, config
        )
    return sorted(candidates, key=lambda cand: -cand[0])


def _upper_bounds(
    level: Level,
    kernels: FootprintKernels,
    tray_shape: tuple[int, int],
    config: PackingConfig,
    incumbent: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Per rotation, an upper bound of the bottom-left score of any fine-feasible placement,
    and the window (r0, r1, c0, c1) of canvas-centre positions that may beat ``incumbent``.

    A coarse block (the f x f fine positions from a lattice point) can hold a feasible placement
    only if the optimistic kernel (cells the object certainly covers) misses every coarse cell
    with an occupied fine cell. A block's bound is its score plus the most the score changes
    within a block; -inf (and an empty window, r0 > r1) where no block can.
    """
    h, w = tray_shape
    f = level.factor
    t, u = np.arange(-1, level.rows.size), np.arange(-1, level.cols.size)  # -1: low edge
    rows, cols = f * t + level.rows[0], f * u + level.cols[0]
    slack = (f - 1) * (1 + config.width_weight) / (h + config.width_weight * w)
    n = len(kernels.yaws_rad)
    bounds = np.full(n, -np.inf)
    windows = np.tile([h, -1, w, -1], (n, 1))
    ids = np.arange(n)
    for start in range(0, n, _ROTATION_CHUNK * f**2):
        sel = ids[start : start + _ROTATION_CHUNK * f**2]
        overlap = overlap_counts(level, level.bound_flags[sel], config)[:, t][:, :, u]
        box = kernels.body_box[sel]
        lo, hi = np.maximum(rows, 0), np.minimum(rows + f - 1, h - 1)
        fit_rows = np.maximum(lo, -box[:, 0, None]) <= np.minimum(hi, h - 1 - box[:, 1, None])
        lo, hi = np.maximum(cols, 0), np.minimum(cols + f - 1, w - 1)
        fit_cols = np.maximum(lo, -box[:, 2, None]) <= np.minimum(hi, w - 1 - box[:, 3, None])
        possible = (overlap < _FREE_BELOW) & fit_rows[:, :, None] & fit_cols[:, None, :]
        depth_cost, width_cost = _bottom_left_cost(rows, cols, box, tray_shape, config)
        score = np.where(
            possible, 1.0 + slack - depth_cost[:, :, None] - width_cost[:, None, :], -np.inf
        )
        bounds[sel] = score.reshape(sel.size, -1).max(axis=1)
        promising = score > incumbent
        for j in np.flatnonzero(promising.any(axis=(1, 2))):
            block_rows = rows[promising[j].any(axis=1)]
            block_cols = cols[promising[j].any(axis=0)]
            windows[sel[j]] = (
                max(block_rows.min(), 0),
                min(block_rows.max() + f - 1, h - 1),
                max(block_cols.min(), 0),
                min(block_cols.max() + f - 1, w - 1),
            )
    return bounds, windows


def _refine_ids(
    hits: list[tuple[float, int, int, int]], bounds: np.ndarray, config: PackingConfig
) -> list[int]:
    """Bottom-left: the best coarse placement's rotation, then the rotations whose upper bound
    beats it, highest bound first; at most ``refine_rotations`` (when they all fit in, the
    result is the exact optimum)."""
    incumbent = hits[0][0] if hits else -np.inf
    ranked = [hits[0][1]] if hits else []
    for j in np.argsort(-bounds, kind="stable"):
        if bounds[j] > incumbent and int(j) not in ranked:
            ranked.append(int(j))
    return sorted(ranked[: config.refine_rotations])


def _refine(
    occupied: np.ndarray,
    kernels: FootprintKernels,
    hits: list[tuple[float, int, int, int]],
    bounds: np.ndarray,
    windows: np.ndarray,
    config: PackingConfig,
    high: np.ndarray | None = None,
) -> list[tuple[float, int, int, int]]:
    """Full-resolution candidates around the coarse result.

    Bottom-left: the refined rotations over the window of blocks that can beat the incumbent.
    Most-contact (no bound): the ``refine_rotations`` best coarse placements, each in a window
    of +-2 coarse cells around it.
    """
    shape = occupied.shape
    if config.scoring is ScoringRule.MOST_CONTACT:
        reach = 2 * config.coarse_factor
        refined = []
        for _score, rotation, row, col in hits[: config.refine_rotations]:
            window = (
                max(row - reach, 0),
                min(row + reach, shape[0] - 1),
                max(col - reach, 0),
                min(col + reach, shape[1] - 1),
            )
            level = make_level(occupied, kernels, 1, config, window, high)
            refined += _search(level, kernels, [rotation], shape, config)
        return refined
    ids = _refine_ids(hits, bounds, config)
    box = windows[ids]
    box = box[box[:, 0] <= box[:, 1]]
    if box.size == 0:
        return []
    window = (
        int(box[:, 0].min()),
        int(box[:, 1].max()),
        int(box[:, 2].min()),
        int(box[:, 3].max()),
    )
    level = make_level(occupied, kernels, 1, config, window, high)
    return _search(level, kernels, ids, shape, config)


def collides(
    occupied: np.ndarray,
    kernels: FootprintKernels,
    rotation: int,
    row: int,
    col: int,
    high: np.ndarray | None = None,
) -> bool:
    """Exact boolean check: body outside the tray, body/band on an occupied cell, or the palm
    on a high cell."""
    h, w = occupied.shape
    r0, r1, c0, c1 = (int(v) for v in kernels.body_box[rotation])
    if row + r0 < 0 or row + r1 >= h or col + c0 < 0 or col + c1 >= w:
        return True
    union = kernels.planes(KernelPart.UNION, [rotation])[0]
    if (paste(union, kernels.radius_px, row, col, (h, w)) & occupied).any():
        return True
    if high is None:
        return False
    hand = kernels.planes(KernelPart.HAND, [rotation])[0]
    return bool((paste(hand, kernels.radius_px, row, col, (h, w)) & high).any())


def first_verified(
    occupied: np.ndarray,
    kernels: FootprintKernels,
    candidates: list[tuple[float, int, int, int]],
    high: np.ndarray | None = None,
) -> tuple[float, int, int, int] | None:
    """The first candidate that passes the exact boolean check."""
    for cand in candidates:
        if not collides(occupied, kernels, cand[1], cand[2], cand[3], high):
            return cand
    return None


def search_placement(
    occupied: np.ndarray,
    kernels: FootprintKernels,
    config: PackingConfig,
    high: np.ndarray | None = None,
) -> tuple[float, int, int, int] | None:
    """Best verified (score, rotation index, row, col) of ``kernels`` on ``occupied``, or None.

    (row, col) is where the canvas centre pixel lands in the tray mask. ``high``: the cells
    the palm must miss (see the module docstring).
    """
    n = len(kernels.yaws_rad)
    if high is not None and high.shape != occupied.shape:
        raise ValueError(f"high mask {high.shape} must match the tray mask {occupied.shape}")
    if config.search is SearchMode.COARSE_TO_FINE and config.coarse_factor > 1:
        coarse = make_level(occupied, kernels, config.coarse_factor, config, high=high)
        hits = _search(coarse, kernels, range(n), occupied.shape, config)
        incumbent = hits[0][0] if hits else -np.inf
        if config.scoring is ScoringRule.MOST_CONTACT:
            incumbent = np.inf  # the bounds are bottom-left bounds: no windows from them
        bounds, windows = _upper_bounds(coarse, kernels, occupied.shape, config, incumbent)
        if not np.isfinite(bounds).any():
            return None  # no coarse block can hold it: proven infeasible
        refined = _refine(occupied, kernels, hits, bounds, windows, config, high)
        ranked = sorted(refined + hits, key=lambda c: -c[0])
        found = first_verified(occupied, kernels, ranked, high)
        if found is not None:
            return found
    fine = make_level(occupied, kernels, 1, config, high=high)
    return first_verified(
        occupied, kernels, _search(fine, kernels, range(n), occupied.shape, config), high
    )
