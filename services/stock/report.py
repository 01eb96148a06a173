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
            f"Sim time {s['sim_s']:.0f} s, wall time {s['wall_s']:.0f} s.",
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
            "| trial | transport | type | wanted | taken | slots | on slot | arm s | note |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for t, o in transports(record.trials):
            slots = " ".join(f"{r}:{i}" for r, i in o.slots) or "-"
            note = o.skipped_reason or "; ".join(o.dropped)
            lines.append(
                f"| {t.trial} | {o.index} | {o.type} | {o.want} | {o.n} | {slots} | "
                f"{'yes' if grasp_ok(t, o) else 'no'} | {o.arm_sim_s:.1f} | {note} |"
            )
        if any(t.fell for t in record.trials):
            lines += ["", "Fell: " + ", ".join(n for t in record.trials for n in t.fell)]
        return lines


def shelf_picture(layout, scene, truth, filled: list[tuple[int, int]], px_per_m: float = 1400.0):
    """The layout's tiers seen from above (the shelf's front at the bottom): every planned
    slot's outline (green: filled and on it, red: filled and not, grey: not filled this run)
    and each rice ball where it stands (dark), with a legend."""
    import cv2
    import numpy as np

    from services.evaluator.stock import score_slots, slots_now
    from services.stock.layout import product_footprint, shelf_furniture
    from services.world.shelf import board_half_m

    shelf = shelf_furniture(scene, layout.shelf)
    hx, hy = board_half_m(shelf)
    slots = slots_now(layout, scene, truth)
    ok = {(s.row, s.index): s.success for s in score_slots(truth, layout, scene, filled)}
    tiers = sorted({s.tier for s in slots})
    w, h_tier, top = int(2 * hx * px_per_m) + 40, int(2 * hy * px_per_m) + 40, 50
    img = np.full((top + h_tier * len(tiers), w, 3), 255, np.uint8)
    yaw = math.radians(shelf.pose.yaw_deg)
    c, s_ = math.cos(yaw), math.sin(yaw)

    def board_px(tier_i: int, wx: float, wy: float, centre) -> tuple[int, int]:
        # world -> the board's frame (x along it, y to the back), then pixels (back at top)
        dx, dy = wx - centre[0], wy - centre[1]
        bx, by = c * dx + s_ * dy, -s_ * dx + c * dy
        return int(w / 2 + bx * px_per_m), int(top + tier_i * h_tier + h_tier / 2 - by * px_per_m)

    for ti, tier in enumerate(tiers):
        mine = [x for x in slots if x.tier == tier]
        # the board's centre in the world: from a slot's board and world coordinates
        ref = mine[0]
        bx, by = ref.board_xyz_m[:2]
        centre = (ref.world_xyz_m[0] - (c * bx - s_ * by), ref.world_xyz_m[1] - (s_ * bx + c * by))
        p0 = board_px(ti, *_corner(centre, c, s_, -hx, -hy), centre)
        p1 = board_px(ti, *_corner(centre, c, s_, hx, hy), centre)
        cv2.rectangle(img, p0, p1, (200, 200, 200), 2)
        cv2.putText(
            img,
            f"tier {tier} (front at the bottom)",
            (10, top + ti * h_tier + 16),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (60, 60, 60),
            1,
            cv2.LINE_AA,
        )
        for x in mine:
            fp = product_footprint(x.type)
            colour = (170, 170, 170)
            if (x.row, x.index) in ok:
                colour = (40, 160, 40) if ok[(x.row, x.index)] else (220, 40, 40)
            cx, cy = board_px(ti, x.world_xyz_m[0], x.world_xyz_m[1], centre)
            ax, ay = (fp.x_m[1] - fp.x_m[0]) / 2 * px_per_m, (fp.y_m[1] - fp.y_m[0]) / 2 * px_per_m
            cv2.rectangle(
                img, (int(cx - ax), int(cy - ay)), (int(cx + ax), int(cy + ay)), colour, 2
            )
        for o in truth.objects:
            near = [x for x in mine if x.type == o.type]
            if not near or not any(abs(o.position_m[2] - x.world_xyz_m[2]) < 0.03 for x in near):
                continue
            px, py = board_px(ti, o.position_m[0], o.position_m[1], centre)
            if 0 <= px < w and top + ti * h_tier <= py < top + (ti + 1) * h_tier:
                cv2.circle(img, (px, py), 5, (30, 30, 30), -1)
    cv2.putText(
        img,
        "planned slots: green on it, red missed, grey not stocked; dots: rice balls",
        (10, 30),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.55,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    return img


def _corner(centre, c: float, s: float, bx: float, by: float) -> tuple[float, float]:
    return centre[0] + c * bx - s * by, centre[1] + s * bx + c * by
