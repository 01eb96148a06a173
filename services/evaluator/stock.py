"""The stock task's evaluator (ground truth; never for the robot's services): is each item the
run displayed on its planned slot, upright, and did anything fall?

Slots are recomputed from the layout with each board where the truth says it is (pulled out
or pushed back), so a score holds before and after the board goes back in. An item is on its
slot when one of the slot's type stands within ``tolerance_m`` of it (horizontally), its
frame's z within ``max_tilt_deg`` of vertical and its bottom on the board (within
``height_tol_m``). An item has fallen when it is neither in the container nor standing on a
shelf board: knocked over in the container, dropped on the floor or lying on the shelf.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from services.bus.messages import SimTruth, TrueObject
from services.world.display import Slot, display_positions
from services.world.shelf import board_half_m
from services.world.shelf_layouts import ShelfLayout, product_footprint, shelf_furniture
from services.world.spec import Scene


@dataclass(frozen=True, kw_only=True)
class StockTolerance:
    tolerance_m: float = 0.010
    max_tilt_deg: float = 10.0
    height_tol_m: float = 0.010
    # Its front (the label) the slot's way within this: one put down the other way round
    # shows the customer its back.
    max_turn_deg: float = 20.0


@dataclass(frozen=True, kw_only=True)
class SlotScore:
    row: int
    index: int
    type: str
    item: str | None  # the item standing there, if any
    distance_m: float  # the nearest item of the type, horizontally (inf: none)
    tilt_deg: float
    height_m: float  # its frame above where the slot puts it
    turn_deg: float  # its yaw from the slot's (0: the front the layout's way, 180: reversed)
    success: bool

    def to_dict(self) -> dict:
        return asdict(self)


def turn_deg(obj: TrueObject, slot_yaw_deg: float) -> float:
    """How far the object is turned about the vertical from the slot's yaw (0-180 deg)."""
    x = np.asarray(obj.rotation, float)[:, 0]
    yaw = math.degrees(math.atan2(x[1], x[0]))
    return abs((yaw - slot_yaw_deg + 180.0) % 360.0 - 180.0)


def tilt_deg(obj: TrueObject) -> float:
    up = np.asarray(obj.rotation, float)[:, 2]
    return math.degrees(math.acos(float(np.clip(up[2], -1.0, 1.0))))


def slots_now(layout: ShelfLayout, scene: Scene, truth: SimTruth) -> list[Slot]:
    """The layout's slots with each tier's board where the truth has it."""
    shelf = next(f for f in truth.furniture if f.name == layout.shelf)
    slide = list(shelf.slide_m)
    out: list[Slot] = []
    for tier in sorted({r.tier for r in layout.rows}):
        s = slide[tier] if tier < len(slide) else 0.0
        out += [x for x in display_positions(layout, scene, slide_m=s) if x.tier == tier]
    return sorted(out, key=lambda x: (x.row, x.index))


def score_slots(
    truth: SimTruth,
    layout: ShelfLayout,
    scene: Scene,
    wanted: list[tuple[int, int]],
    tol: StockTolerance = StockTolerance(),
) -> list[SlotScore]:
    """Scores of the slots ``wanted`` ((row, index) pairs)."""
    slots = {(s.row, s.index): s for s in slots_now(layout, scene, truth)}
    scores = []
    for key in wanted:
        slot = slots[key]
        cands = [o for o in truth.objects if o.type == slot.type]
        if not cands:
            scores.append(
                SlotScore(
                    row=key[0],
                    index=key[1],
                    type=slot.type,
                    item=None,
                    distance_m=math.inf,
                    tilt_deg=0.0,
                    height_m=0.0,
                    turn_deg=0.0,
                    success=False,
                )
            )
            continue
        target = np.asarray(slot.world_xyz_m)
        near = min(
            cands, key=lambda o: float(np.linalg.norm(np.subtract(o.position_m[:2], target[:2])))
        )
        d = float(np.linalg.norm(np.subtract(near.position_m[:2], target[:2])))
        dz = float(near.position_m[2] - target[2])
        tilt, turn = tilt_deg(near), turn_deg(near, slot.world_yaw_deg)
        ok = (
            d <= tol.tolerance_m
            and tilt <= tol.max_tilt_deg
            and abs(dz) <= tol.height_tol_m
            and turn <= tol.max_turn_deg
        )
        scores.append(
            SlotScore(
                row=key[0],
                index=key[1],
                type=slot.type,
                item=near.name if d <= 0.05 else None,
                distance_m=d,
                tilt_deg=tilt,
                height_m=dz,
                turn_deg=turn,
                success=ok,
            )
        )
    return scores


def fallen(
    truth: SimTruth,
    layout: ShelfLayout,
    scene: Scene,
    container: str,
    tol: StockTolerance = StockTolerance(),
) -> list[str]:
    """Items neither in the container standing nor upright on a board of the shelf."""
    inside = set(truth.objects_in(container))
    shelf = next(f for f in scene.furniture if f.name == layout.shelf)
    boards = [z for z in shelf.tiers_m]
    out = []
    for o in truth.objects:
        upright = tilt_deg(o) <= tol.max_tilt_deg
        if o.name in inside and upright:
            continue
        on_board = any(0.0 < o.position_m[2] - z < 0.1 for z in boards)
        if on_board and upright:
            continue
        out.append(o.name)
    return out


def shelf_picture(layout, scene, truth, filled: list[tuple[int, int]], px_per_m: float = 1400.0):
    """The layout's tiers seen from above (the shelf's front at the bottom): every planned
    slot's outline (green: filled and on it, red: filled and not, grey: not filled this run)
    and each rice ball where it stands (dark), with a legend."""
    import numpy as np

    from services.evaluator.stock import score_slots, slots_now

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
