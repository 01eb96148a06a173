"""The tray and the kernels at one resolution of the search (a level), and their overlap
counts by FFT correlation (``scipy.fft`` real FFTs, batched over rotations).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft

from services.packing.config import PackingConfig, ScoringRule
from services.packing.kernels import FootprintKernels, KernelPart


@dataclass(kw_only=True, frozen=True)
class Level:
    """One resolution of the search over a lattice of canvas-centre positions."""

    factor: int
    rows: np.ndarray  # fine canvas-centre row of each lattice row
    cols: np.ndarray
    origin: tuple[int, int]  # FFT index of lattice (0, 0)
    fft_shape: tuple[int, int]
    centre: int
    flags: np.ndarray  # kernel bit flags at this resolution (coarse: OR-pooled, conservative)
    bound_flags: np.ndarray | None  # coarse only: cells certainly covered (optimistic kernel)
    occ_fft: np.ndarray  # objects only; zeros beyond the tray (the band may overhang the walls)
    high_fft: np.ndarray | None  # objects above the palm's lower face (None: none, or no palm)
    wall_fft: np.ndarray | None  # objects and walls (ones beyond the tray), for contact


# --- FFT correlation ----------------------------------------------------------------------------


def _max_pool(stack: np.ndarray, factor: int, pad_value: int) -> np.ndarray:
    """OR-pool the last two axes by ``factor`` (bool or bit flags), padding bottom/right."""
    *lead, h, w = stack.shape
    hp, wp = -(-h // factor) * factor, -(-w // factor) * factor
    padded = np.full((*lead, hp, wp), pad_value, stack.dtype)
    padded[..., :h, :w] = stack
    rows = padded[..., 0::factor, :].copy()
    for i in range(1, factor):
        rows |= padded[..., i::factor, :]
    out = rows[..., 0::factor].copy()
    for j in range(1, factor):
        out |= rows[..., j::factor]
    return out


def _and_pool(stack: np.ndarray, factor: int) -> np.ndarray:
    """AND over the windows [f*a - (f - 1), f*a + (f - 1)] of the last two axes (f = factor).

    Coarse kernel cell a is set iff the fine kernel covers that whole window, i.e. iff it covers
    coarse tray cell a for every sub-cell offset of the placement; outside the canvas is empty.
    """
    *lead, h, w = stack.shape
    ch, cw = -(-h // factor), -(-w // factor)
    pad = factor - 1
    padded = np.zeros((*lead, h + 2 * pad + factor, w + 2 * pad + factor), stack.dtype)
    padded[..., pad : pad + h, pad : pad + w] = stack
    rows = padded[..., 0 : factor * ch : factor, :].copy()
    for e in range(1, 2 * factor - 1):
        rows &= padded[..., e : e + factor * ch : factor, :]
    out = rows[..., 0 : factor * cw : factor].copy()
    for e in range(1, 2 * factor - 1):
        out &= rows[..., e : e + factor * cw : factor]
    return out


def _wrapped(kernels: np.ndarray, centre: int, fft_shape: tuple[int, int]) -> np.ndarray:
    """Kernels as float32 arrays of ``fft_shape`` with canvas index ``centre`` moved to index 0."""
    n, k, _ = kernels.shape
    out = np.zeros((n, *fft_shape), np.float32)
    lo, hi = slice(0, centre), slice(centre, k)
    a, b = k - centre, centre
    n0, n1 = fft_shape
    out[:, :a, :a] = kernels[:, hi, hi]
    out[:, :a, n1 - b :] = kernels[:, hi, lo]
    out[:, n0 - b :, :a] = kernels[:, lo, hi]
    out[:, n0 - b :, n1 - b :] = kernels[:, lo, lo]
    return out


def _grid_fft(
    occupied: np.ndarray, fft_shape: tuple[int, int], outside: bool, workers: int
) -> np.ndarray:
    grid = np.full(fft_shape, outside, np.float32)
    grid[: occupied.shape[0], : occupied.shape[1]] = occupied
    return sfft.rfft2(grid, workers=workers)


def correlate(
    grid_fft: np.ndarray, kernels: np.ndarray, level: Level, config: PackingConfig
) -> np.ndarray:
    """Overlap counts (n, *fft_shape): entry [j, r, c] = kernel j with its centre at (r, c)."""
    spectrum = sfft.rfft2(
        _wrapped(kernels, level.centre, level.fft_shape), workers=config.fft_workers
    )
    np.conjugate(spectrum, out=spectrum)
    spectrum *= grid_fft
    return sfft.irfft2(spectrum, s=level.fft_shape, workers=config.fft_workers)


def overlap_counts(level: Level, flags: np.ndarray, config: PackingConfig) -> np.ndarray:
    """Collision counts of kernel flags (n, side, side): body and band on occupied cells, plus
    the palm on high cells."""
    overlap = correlate(level.occ_fft, (flags & KernelPart.UNION) != 0, level, config)
    if level.high_fft is not None:
        overlap += correlate(level.high_fft, (flags & KernelPart.HAND) != 0, level, config)
    return overlap


def make_level(
    occupied: np.ndarray,
    kernels: FootprintKernels,
    factor: int,
    config: PackingConfig,
    window: tuple[int, int, int, int] | None = None,
    high: np.ndarray | None = None,
) -> Level:
    """The tray's FFTs (once per request and level) and the kernels at ``factor``.

    ``window`` (full resolution only) limits the canvas-centre positions searched to rows
    [r0, r1] and columns [c0, c1]; the tray is cropped to what the kernels can reach from there.
    ``high`` (same shape as ``occupied``) are the cells the palm must miss.
    """
    use_high = high is not None and high.any() and bool((kernels.flags & KernelPart.HAND).any())
    h, w = occupied.shape
    over_rows, over_cols = kernels.overhang_px
    radius = kernels.radius_px
    contact = config.scoring is ScoringRule.MOST_CONTACT
    if factor == 1:
        r0, r1, c0, c1 = window if window is not None else (0, h - 1, 0, w - 1)
        g0, g1 = max(0, r0 - radius), min(h, r1 + radius + 1)
        k0, k1 = max(0, c0 - radius), min(w, c1 + radius + 1)
        grid = wall_grid = occupied[g0:g1, k0:k1]  # kernels reach no cell beyond the crop
        high_grid = high[g0:g1, k0:k1] if use_high else None
        flags, bound_flags, centre = kernels.flags, None, radius
        rows, cols, origin = np.arange(r0, r1 + 1), np.arange(c0, c1 + 1), (r0 - g0, c0 - k0)
    else:
        grid = _max_pool(occupied, factor, pad_value=False)
        wall_grid = _max_pool(occupied, factor, pad_value=True)
        high_grid = _max_pool(high, factor, pad_value=False) if use_high else None
        flags = _max_pool(kernels.flags, factor, pad_value=0)
        bound_flags = _and_pool(kernels.flags, factor)
        centre, phase = radius // factor, radius % factor
        rows = factor * np.arange((h - 1 - phase) // factor + 1) + phase
        cols = factor * np.arange((w - 1 - phase) // factor + 1) + phase
        origin = (0, 0)
        over_rows, over_cols = -(-over_rows // factor) + 2, -(-over_cols // factor) + 2
    side = flags.shape[1]
    fft_shape = (
        sfft.next_fast_len(max(grid.shape[0] + over_rows, side), real=True),
        sfft.next_fast_len(max(grid.shape[1] + over_cols, side), real=True),
    )
    return Level(
        factor=factor,
        rows=rows,
        cols=cols,
        origin=origin,
        fft_shape=fft_shape,
        centre=centre,
        flags=flags,
        bound_flags=bound_flags,
        occ_fft=_grid_fft(grid, fft_shape, False, config.fft_workers),
        high_fft=(
            _grid_fft(high_grid, fft_shape, False, config.fft_workers)
            if high_grid is not None
            else None
        ),
        wall_fft=_grid_fft(wall_grid, fft_shape, True, config.fft_workers) if contact else None,
    )
