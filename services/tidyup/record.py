"""The run record: ``runs/<id>/`` with events (JSON lines), pictures (PNG), per-object
results (JSON lines) and a Markdown report that embeds the pictures. Written as the run goes,
so a run that stops half way still leaves what happened."""

from __future__ import annotations

import json
import math
import statistics
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np

from services.tidyup.flow import ObjectOutcome, TaskEvent


def seconds(value: float) -> str:
    """``12.3 s``, or ``-`` for a median over no objects (NaN)."""
    return "-" if math.isnan(value) else f"{value:.1f} s"


def _png(path: Path, image: np.ndarray) -> None:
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
    outcomes: list[ObjectOutcome]
    scores: dict[str, dict]  # evaluator: object name -> score fields
    fell: list[str]
    sim_s: float
    wall_s: float
    stopped: str = ""  # why the run stopped early, if it did

    @property
    def successes(self) -> int:
        return sum(1 for s in self.scores.values() if s["success"])


@dataclass(kw_only=True)
class RunRecord:
    directory: Path
    system: str
    scene: str
    images: list[tuple[str, str]] = field(default_factory=list)  # (caption, file)
    trials: list[TrialResult] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        self._events = (self.directory / "events.jsonl").open("w")  # a new run, a new record
        self._objects = (self.directory / "objects.jsonl").open("w")
        self.trial = 0

    def event(self, e: TaskEvent) -> None:
        row = {"trial": self.trial, **asdict(e), "step": e.step.value}
        self._events.write(json.dumps(row, default=float) + "\n")
        self._events.flush()

    def image(self, name: str, image: np.ndarray) -> None:
        file = f"t{self.trial}_{name}.png"
        _png(self.directory / file, image)
        self.images.append((f"trial {self.trial}: {name.replace('_', ' ')}", file))

    def object_done(self, outcome: ObjectOutcome, score: dict | None) -> None:
        row = {"trial": self.trial, **asdict(outcome), "evaluator": score}
        self._objects.write(json.dumps(row, default=float) + "\n")
        self._objects.flush()

    def trial_done(self, result: TrialResult) -> None:
        self.trials.append(result)
        self.write_report()

    def close(self) -> None:
        self._events.close()
        self._objects.close()

    # --- the report --------------------------------------------------------------------------
    def summary(self) -> dict:
        outcomes = [o for t in self.trials for o in t.outcomes]
        placed = [o for o in outcomes if o.placed]
        adjusted = [o for o in placed if o.adjusted]
        plain = [o for o in placed if not o.adjusted]
        objects = sum(len(t.scores) for t in self.trials)
        return {
            "trials": len(self.trials),
            "objects": objects,
            "successes": sum(t.successes for t in self.trials),
            "median_sim_s_per_object": statistics.median(o.sim_s for o in placed)
            if placed
            else math.nan,
            "median_sim_s_adjusted": statistics.median(o.sim_s for o in adjusted)
            if adjusted
            else math.nan,
            "median_sim_s_plain": statistics.median(o.sim_s for o in plain) if plain else math.nan,
            "wall_s": sum(t.wall_s for t in self.trials),
            "sim_s": sum(t.sim_s for t in self.trials),
        }

    def write_report(self) -> Path:
        s = self.summary()
        lines = [
            f"# Tidy-up run — {self.system} system on {self.scene}",
            "",
            f"{s['successes']} / {s['objects']} objects on the tray, in the default posture, "
            f"overlapping nothing ({s['trials']} trial(s)). Sim time {s['sim_s']:.0f} s, wall "
            f"time {s['wall_s']:.0f} s. Median sim time per placed object "
            f"{seconds(s['median_sim_s_per_object'])} (with adjustment "
            f"{seconds(s['median_sim_s_adjusted'])}, without {seconds(s['median_sim_s_plain'])}).",
            "",
            "| trial | seed | object | type | placed | evaluator | sim s | wall s | reason |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for t in self.trials:
            for o in t.outcomes:
                lines.append(
                    f"| {t.trial} | {t.seed} | {o.index} | {o.object_type} | "
                    f"{'yes' if o.placed else 'no'} | | {o.sim_s:.1f} | {o.wall_s:.1f} | "
                    f"{o.skipped_reason} |"
                )
            for name, sc in t.scores.items():
                verdict = "success" if sc["success"] else _why(sc)
                lines.append(
                    f"| {t.trial} | {t.seed} | {name} | {sc['type']} | | {verdict} | | | |"
                )
            if t.fell:
                lines.append(f"| {t.trial} | | fell | {', '.join(t.fell)} | | | | | |")
            if t.stopped:
                lines.append(f"| {t.trial} | | stopped | | | | | | {t.stopped} |")
        lines += ["", "## Pictures", ""]
        for caption, file in self.images:
            lines += [f"**{caption}**", "", f"![{caption}]({file})", ""]
        path = self.directory / "report.md"
        path.write_text("\n".join(lines))
        (self.directory / "summary.json").write_text(json.dumps(s, indent=2, default=float))
        return path


def _why(score: dict) -> str:
    parts = []
    if not score["on_tray"]:
        parts.append("not on the tray")
    if not score["default_posture"]:
        parts.append(f"tilted {score['tilt_deg']:.0f} deg")
    if score["overlaps"]:
        parts.append(f"overlaps {', '.join(score['overlaps'])}")
    return "; ".join(parts)
