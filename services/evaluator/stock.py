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

import numpy as np

from services.bus.messages import SimTruth, TrueObject
from services.stock.display import Slot, display_positions
from services.stock.layout import ShelfLayout
from services.world.spec import Scene


@dataclass(frozen=True, kw_only=True)
class StockTolerance:
    tolerance_m: float = 0.010
    max_tilt_deg: float = 10.0
    height_tol_m: float = 0.010


@dataclass(frozen=True, kw_only=True)
class SlotScore:
    row: int
    index: int
    type: str
    item: str | None  # the item standing there, if any
    distance_m: float  # the nearest item of the type, horizontally (inf: none)
    tilt_deg: float
    height_m: float  # its frame above where the slot puts it
    success: bool

    def to_dict(self) -> dict:
        return asdict(self)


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
        tilt = tilt_deg(near)
        ok = d <= tol.tolerance_m and tilt <= tol.max_tilt_deg and abs(dz) <= tol.height_tol_m
        scores.append(
            SlotScore(
                row=key[0],
                index=key[1],
                type=slot.type,
                item=near.name if d <= 0.05 else None,
                distance_m=d,
                tilt_deg=tilt,
                height_m=dz,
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
