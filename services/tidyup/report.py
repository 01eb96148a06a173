"""What the tidy-up's run report says: objects tidied, sim time per placed object (with and
without an adjustment), and a row per object and per evaluator score."""

from __future__ import annotations

import math
import statistics

from services.task.record import RunRecord, TrialResult, seconds


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else math.nan


class TidyupReport:
    def summary(self, trials: list[TrialResult]) -> dict:
        outcomes = [o for t in trials for o in t.outcomes]
        placed = [o for o in outcomes if o.placed]
        return {
            "trials": len(trials),
            "objects": sum(len(t.scores) for t in trials),
            "successes": sum(t.successes for t in trials),
            "median_sim_s_per_object": _median([o.sim_s for o in placed]),
            "median_sim_s_adjusted": _median([o.sim_s for o in placed if o.adjusted]),
            "median_sim_s_plain": _median([o.sim_s for o in placed if not o.adjusted]),
            "wall_s": sum(t.wall_s for t in trials),
            "sim_s": sum(t.sim_s for t in trials),
        }

    def lines(self, record: RunRecord) -> list[str]:
        s = record.summary()
        lines = [
            f"# Tidy-up run — {record.system} system on {record.scene}",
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
        for t in record.trials:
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
        return lines


def _why(score: dict) -> str:
    parts = []
    if not score["on_tray"]:
        parts.append("not on the tray")
    if not score["default_posture"]:
        parts.append(f"tilted {score['tilt_deg']:.0f} deg")
    if score["overlaps"]:
        parts.append(f"overlaps {', '.join(score['overlaps'])}")
    return "; ".join(parts)
