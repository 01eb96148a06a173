"""Packing benchmark (``stowbot bench packing`` prints it): both tables of one run.

1. Planning time per placement (``bench.packing_timing``): ours coarse-to-fine, ours exact and
   the direct baseline on the same seeded requests.
2. Space efficiency (``bench.packing_efficiency``): objects placed and area used on seeded
   sequences, for ours, fixed-point deposition and spyrrow (when it is installed).

Everything is a plain function of a seed; the CLI adds tables and progress bars.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

from bench.footprints import Step, no_step
from bench.packing_efficiency import EfficiencyReport, run_efficiency
from bench.packing_timing import TimingReport, run_timing


def spyrrow_available() -> bool:
    """Whether the spyrrow reference packer is installed (``pip install spyrrow``)."""
    return importlib.util.find_spec("spyrrow") is not None


@dataclass(kw_only=True, frozen=True)
class PackingRun:
    """What one run does: ``placements`` timed requests (``direct`` of them also planned by
    the slow direct baseline), then ``sequences`` object sequences of ``length``."""

    seed: int = 0
    placements: int = 30
    direct: int = 6
    repeats: int = 3
    gripper: bool = True
    sequences: int = 5
    length: int = 14
    spyrrow_evaluations: int | None = 1_000_000  # None: no spyrrow reference

    @property
    def direct_cases(self) -> int:
        return min(self.direct, self.placements)

    @property
    def steps(self) -> int:
        """How many times :func:`run_packing` calls its ``step``."""
        spyrrow = 3 if self.spyrrow_evaluations is not None else 0
        return (
            2 * self.placements
            + self.direct_cases
            + self.sequences * (3 * self.length + 2 + spyrrow)
        )


@dataclass(kw_only=True, frozen=True)
class PackingFigures:
    timing: TimingReport
    efficiency: EfficiencyReport


def run_packing(run: PackingRun, step: Step = no_step) -> PackingFigures:
    """Time the planners, then pack the sequences (``step`` after each unit of work)."""
    timing = run_timing(
        run.seed,
        run.placements,
        run.direct_cases,
        repeats=run.repeats,
        gripper=run.gripper,
        step=step,
    )
    efficiency = run_efficiency(
        run.seed,
        run.sequences,
        run.length,
        spyrrow_evaluations=run.spyrrow_evaluations,
        step=step,
    )
    return PackingFigures(timing=timing, efficiency=efficiency)


def write_plans(efficiency: EfficiencyReport, out: Path) -> list[Path]:
    """Draw ours' final plan of each sequence into ``out/packing_seq{i}.png``."""
    from services.packing import draw_plan

    written = []
    for i, (free, plan) in enumerate(efficiency.plans):
        if plan:
            path = out / f"packing_seq{i}.png"
            draw_plan(free, plan[-1], path=path)
            written.append(path)
    return written
