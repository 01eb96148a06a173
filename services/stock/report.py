"""What the stock task's run report says: rice balls displayed on their slots, grasps by how many
were taken together (Table I's rows), the time per trial, and a row per transport."""

from __future__ import annotations

import math
import statistics
from collections import defaultdict

from services.stock.flow import TransportOutcome
from services.task.record import RunRecord, TrialResult, seconds

# Table I of the store paper: items grasped together -> (attempts, successes).
PAPER_TABLE_I = {3: (14, 13), 2: (16, 14), 1: (16, 14)}


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else math.nan


def transports(trials: list[TrialResult]) -> list[tuple[TrialResult, TransportOutcome]]:
    return [(t, o) for t in trials for o in t.outcomes if isinstance(o, TransportOutcome)]


def grasp_ok(trial: TrialResult, o: TransportOutcome) -> bool:
    """A grasp succeeded when every item it took stands on its slot (the evaluator's)."""
    keys = [f"{r}:{i}" for r, i in o.slots]
    return bool(keys) and all(trial.scores.get(k, {}).get("success", False) for k in keys)


def by_n(trials: list[TrialResult]) -> dict[int, tuple[int, int]]:
    """Grasps by how many were taken together: (attempts, successes). A transport whose
    planning gave up took nothing and is no grasp attempt."""
    out: dict[int, list[int]] = defaultdict(lambda: [0, 0])
    for t, o in transports(trials):
        if o.n:
            out[o.n][0] += 1
            out[o.n][1] += grasp_ok(t, o)
    return {n: (a, s) for n, (a, s) in sorted(out.items())}


def by_request(trials: list[TrialResult]) -> dict[int, tuple[int, int]]:
    """The paper's trials by how many were asked for at once: (trials, successes). A trial
    succeeds when as many as asked stand on their slots, however many grasps it took (two
    balls that do not fit the opening together are two grasps of one)."""
    groups: dict[tuple[int, int], list[tuple[TrialResult, TransportOutcome]]] = defaultdict(list)
    for t, o in transports(trials):
        groups[(t.trial, o.request)].append((t, o))
    out: dict[int, list[int]] = defaultdict(lambda: [0, 0])
    for group in groups.values():
        asked = group[0][1].want
        placed = sum(o.n for t, o in group if grasp_ok(t, o))
        out[asked][0] += 1
        out[asked][1] += placed == asked
    return {n: (a, s) for n, (a, s) in sorted(out.items())}


def trial_times(trials: list[TrialResult]) -> list[float]:
    """Per request (a trial of the paper's: n of a type), sim seconds from the arm's first
    move to the last placement, for the requests whose every transport displayed."""
    spans: dict[tuple[int, int], list[TransportOutcome]] = defaultdict(list)
    for t, o in transports(trials):
        spans[(t.trial, o.request)].append(o)
    out = []
    for group in spans.values():
        if all(o.displayed for o in group):
            out.append(max(o.placed_at_s for o in group) - min(o.arm_at_s for o in group))
    return out


def check_text(o: TransportOutcome) -> str:
    """The robot's check of a transport in a few characters: "on 3.1 mm", "off 12 mm", "-"."""
    seen = [c for c in o.checks if c.get("seen")]
    if o.check_ok is None or not seen:
        return "-"
    worst = max(
        seen, key=lambda c: c["distance_mm"] if c["distance_mm"] == c["distance_mm"] else 1e9
    )
    d = worst["distance_mm"]
    where = "not seen" if d != d else f"{d:.1f} mm"
    return f"{'on' if o.check_ok else 'off'} {where}"


class StockReport:
    def summary(self, trials: list[TrialResult]) -> dict:
        table = by_n(trials)
        shown = [o for _, o in transports(trials)]
        return {
            "trials": len(trials),
            "slots": sum(len(t.scores) for t in trials),
            "on_slot": sum(t.successes for t in trials),
            "fell": sum(len(t.fell) for t in trials),
            "transports": len(shown),
            "given_up": sum(1 for o in shown if not o.n),
            "grasps_by_n": {str(n): {"attempts": a, "successes": s} for n, (a, s) in table.items()},
            "trials_by_n": {
                str(n): {"trials": a, "successes": s} for n, (a, s) in by_request(trials).items()
            },
            "checked": sum(1 for o in shown if o.check_ok is not None),
            "check_ok": sum(1 for o in shown if o.check_ok),
            # the robot's own look and the evaluator's truth say the same of the transport
            "check_agrees": sum(
                1
                for t, o in transports(trials)
                if o.check_ok is not None and o.check_ok == grasp_ok(t, o)
            ),
            "median_trial_sim_s": _median(trial_times(trials)),
            "median_arm_sim_s_per_transport": _median([o.arm_sim_s for o in shown if o.displayed]),
            "sim_s": sum(t.sim_s for t in trials),
            "wall_s": sum(t.wall_s for t in trials),
        }

    def lines(self, record: RunRecord) -> list[str]:
        s = record.summary()
        lines = [
            f"# Stock run on {record.scene}",
            "",
            f"{s['on_slot']} / {s['slots']} rice balls on their planned slots, upright "
            f"({s['trials']} trial(s)); {s['fell']} fell. {s['transports']} transports, "
            f"{s['given_up']} given up. Median time per trial (the arm's first move to the last "
            f"placement) {seconds(s['median_trial_sim_s'])} of sim time (paper: about 20 s). "
            f"Sim time {s['sim_s']:.0f} s, wall time {s['wall_s']:.0f} s. The robot's check "
            f"(its wrist camera, the items' markers) looked after {s['checked']} transports, "
            f"found {s['check_ok']} on their slots, and agreed with the evaluator "
            f"{s['check_agrees']} times.",
            "",
            "| taken together | grasps | on their slots | paper: grasps | paper: successes |",
            "|---|---|---|---|---|",
        ]
        for n in (3, 2, 1):
            a, ok = by_n(record.trials).get(n, (0, 0))
            pa, ps = PAPER_TABLE_I[n]
            lines.append(f"| {n} | {a} | {ok} | {pa} | {ps} |")
        lines += [
            "",
            "| trial | transport | type | wanted | taken | slots | on slot | check | arm s "
            "| note |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for t, o in transports(record.trials):
            slots = " ".join(f"{r}:{i}" for r, i in o.slots) or "-"
            note = o.skipped_reason or o.check_note or "; ".join(o.dropped)
            lines.append(
                f"| {t.trial} | {o.index} | {o.type} | {o.want} | {o.n} | {slots} | "
                f"{'yes' if grasp_ok(t, o) else 'no'} | {check_text(o)} | {o.arm_sim_s:.1f} | "
                f"{note} |"
            )
        if any(t.fell for t in record.trials):
            lines += ["", "Fell: " + ", ".join(n for t in record.trials for n in t.fell)]
        return lines
