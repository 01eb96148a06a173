"""The run record of any task: ``runs/<id>/`` with events (JSON lines), pictures (PNG),
per-item results (JSON lines), a Markdown report that embeds the pictures and a summary (JSON).
Written as the run goes, so a run that stops half way still leaves what happened. What the
report says of the items (its table, its figures) is the task's :class:`TaskReport`."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from services.task.runner import ItemOutcome, TaskEvent


def seconds(value: float) -> str:
    """``12.3 s``, or ``-`` for a median over no items (NaN)."""
    return "-" if math.isnan(value) else f"{value:.1f} s"


def write_png(path: Path, image: np.ndarray) -> None:
    """A boolean mask as black and white, an RGB picture as it looks, anything else as is."""
    a = np.asarray(image)
    if a.dtype == bool:
        a = a.astype(np.uint8) * 255
    elif a.ndim == 3 and a.shape[2] == 3:
        a = cv2.cvtColor(a, cv2.COLOR_RGB2BGR)
    cv2.imwrite(str(path), a)


@dataclass(kw_only=True)
class TrialResult:
    trial: int
    seed: int
    outcomes: list[ItemOutcome]
    scores: dict[str, dict]  # evaluator: item name -> score fields (with "success")
    fell: list[str]
    sim_s: float
    wall_s: float
    stopped: str = ""  # why the run stopped early, if it did

    @property
    def successes(self) -> int:
        return sum(1 for s in self.scores.values() if s["success"])


class TaskReport(Protocol):
    """What a task says in its report: the figures (summary.json) and the Markdown above the
    pictures."""

    def summary(self, trials: list[TrialResult]) -> dict: ...
    def lines(self, record: RunRecord) -> list[str]: ...


@dataclass(kw_only=True)
class RunRecord:
    directory: Path
    system: str
    scene: str
    report: TaskReport
    images: list[tuple[str, str]] = field(default_factory=list)  # (caption, file)
    trials: list[TrialResult] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        self._events = (self.directory / "events.jsonl").open("w")  # a new run, a new record
        self._items = (self.directory / "items.jsonl").open("w")
        self.trial = 0

    def event(self, e: TaskEvent) -> None:
        row = {"trial": self.trial, **asdict(e)}
        self._events.write(json.dumps(row, default=float) + "\n")
        self._events.flush()

    def image(self, name: str, image: np.ndarray) -> None:
        file = f"t{self.trial}_{name}.png"
        write_png(self.directory / file, image)
        self.images.append((f"trial {self.trial}: {name.replace('_', ' ')}", file))

    def item_done(self, outcome: ItemOutcome, score: dict | None) -> None:
        row = {"trial": self.trial, **asdict(outcome), "evaluator": score}
        self._items.write(json.dumps(row, default=float) + "\n")
        self._items.flush()

    def trial_done(self, result: TrialResult) -> None:
        self.trials.append(result)
        self.write_report()

    def close(self) -> None:
        self._events.close()
        self._items.close()

    def summary(self) -> dict:
        return self.report.summary(self.trials)

    def write_report(self) -> Path:
        lines = [*self.report.lines(self), "", "## Pictures", ""]
        for caption, file in self.images:
            lines += [f"**{caption}**", "", f"![{caption}]({file})", ""]
        path = self.directory / "report.md"
        path.write_text("\n".join(lines))
        (self.directory / "summary.json").write_text(
            json.dumps(self.summary(), indent=2, default=float)
        )
        return path
