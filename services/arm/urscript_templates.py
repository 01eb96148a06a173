"""The store task's URScript programs as templates, and :func:`render` that fills them in.

The store's arm runs semi-static scripts: the motion is fixed, and per item the grasp pose, a
collision-avoiding waypoint and the display pose are filled in. ``{name}`` marks a hole;
:func:`render` fills it with a checked number, bool, pose or joint vector and never with
text, so a value can only ever be a value (no statement can be slipped in).
"""

from __future__ import annotations

import math
import re
from numbers import Real

import numpy as np

from services.arm.urscript import Pose
from services.arm.urscript_check import fmt_number

_HOLE = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)\}")

# Suction: lift an item from its shelf slot and show it at the display position.
PICK_TO_DISPLAY = """\
# Pick an item by suction and hold it at the display position.
# grasp, display: poses; approach_m: the approach along the tool's z (m);
# waypoint: a joint vector clear of the shelf; dwell_s: the vacuum's settle time (s).
def pick_to_display():
  joint_v = 1.0
  tool_v = 0.25
  grasp = {grasp}
  display = {display}
  back_off = p[0, 0, -{approach_m}, 0, 0, 0]
  movej(pose_trans(grasp, back_off), a=1.2, v=joint_v)
  movel(grasp, a=0.5, v=tool_v)
  set_tool_digital_out(0, True)
  sleep({dwell_s})
  movel(pose_trans(grasp, back_off), a=0.5, v=tool_v)
  movej({waypoint}, a=1.2, v=joint_v)
  movel(display, a=0.5, v=tool_v)
  set_tool_digital_out(0, False)
  sleep({dwell_s})
  movel(pose_trans(display, back_off), a=0.5, v=tool_v)
  textmsg("pick_to_display done at ", get_actual_tcp_pose())
end
"""

# Gripper: take an item and set it down on a shelf, opening to open_m on both ends.
PICK_AND_PLACE = """\
# Pick an item with the gripper and place it on a shelf.
# grasp, place: poses; approach_m: the approach along the tool's z (m);
# waypoint: a joint vector clear of the shelf; open_m: the fingers' open width (m).
def pick_and_place():
  grasp = {grasp}
  place = {place}
  back_off = p[0, 0, -{approach_m}, 0, 0, 0]
  rq_move({open_m})
  movej(pose_trans(grasp, back_off), a=1.2, v=1.0)
  movel(grasp, a=0.5, v=0.1)
  rq_close()
  movel(pose_trans(grasp, back_off), a=0.5, v=0.25)
  movej({waypoint}, a=1.2, v=1.0)
  movel(pose_trans(place, back_off), a=0.5, v=0.25)
  movel(place, a=0.5, v=0.1)
  rq_move({open_m})
  movel(pose_trans(place, back_off), a=0.5, v=0.25)
end
"""


# Gripper, top down (the stock task): take items from the container and lift them clear; the
# approach and the lift straight up the arm base's z (pose_add), the hand's turn kept.
STOCK_PICK = """\
# Take items top-down with the gripper and lift them clear.
# grasp: the TCP closed on them; above_m: the approach and lift (m), straight up;
# open_m: the fingers' opening over them (m); carry: the TCP over the grasp, turned as it
# will set them down (a turn about the vertical on its own: made in a joint move to the
# waypoint, a half turn swung the held items and they were set down pushing the board);
# waypoint: a joint vector clear of everything.
def stock_pick():
  grasp = {grasp}
  above = pose_add(grasp, p[0, 0, {above_m}, 0, 0, 0])
  rq_move({open_m})
  movej(above, a=1.2, v=1.0)
  movel(grasp, a=0.5, v=0.1)
  rq_close()
  movel(above, a=0.5, v=0.25)
  movej({carry}, a=1.2, v=1.0)
  movej({waypoint}, a=1.2, v=1.0)
end
"""

# Gripper, top down: set the held items down at their display position and let go by a few
# mm (release_m: the fingers' opening then), back up and out to the waypoint. From the
# waypoint the hand goes straight to over the slots at the carry's height (high_m over the
# place), then straight down: a joint move there swept the held ball through the last row's
# front ball (pushed 20-30 mm sideways).
STOCK_PLACE = """\
# Set held items down top-down and let go.
# place: the TCP as they stand on their slots; high_m: over them at the carry's height (m);
# above_m: the approach and retreat (m), straight up; release_m: the fingers' opening to let
# go (m); waypoint: a joint vector.
def stock_place():
  place = {place}
  high = pose_add(place, p[0, 0, {high_m}, 0, 0, 0])
  above = pose_add(place, p[0, 0, {above_m}, 0, 0, 0])
  movel(high, a=0.5, v=0.25)
  movel(above, a=0.5, v=0.25)
  movel(place, a=0.5, v=0.1)
  rq_move({release_m})
  movel(above, a=0.5, v=0.25)
  movej({waypoint}, a=1.2, v=1.0)
end
"""


# To a joint vector (the waypoint every transport passes).
TO_WAYPOINT = """\
def to_waypoint():
  movej({waypoint}, a=1.2, v=1.0)
end
"""


def placeholders(template: str) -> list[str]:
    """The holes' names in order of first appearance."""
    return list(dict.fromkeys(_HOLE.findall(template)))


def render(template: str, **values: object) -> str:
    """``template`` with every ``{name}`` replaced by ``values[name]`` as URScript: a Pose as
    ``p[...]``, a sequence of numbers as ``[...]``, a number with its shortest exact
    spelling, a bool as True/False. A missing or unused name, a non-finite number, any other
    kind of value, and a brace that is not a hole are ValueErrors."""
    for n, line in enumerate(template.split("\n"), start=1):
        if "{" in (rest := _HOLE.sub("", line)) or "}" in rest:
            raise ValueError(f"template line {n}: a brace that is not a {{name}} hole: {line!r}")
    names = placeholders(template)
    missing = [n for n in names if n not in values]
    extra = sorted(set(values) - set(names))
    problems = []
    if missing:
        problems.append(f"missing {', '.join(missing)}")
    if extra:
        problems.append(f"not in the template: {', '.join(extra)}")
    if problems:
        raise ValueError("render: " + "; ".join(problems))
    literals = {n: _literal(n, values[n]) for n in names}
    return _HOLE.sub(lambda m: literals[m.group(1)], template)


def _literal(name: str, value: object) -> str:
    """One value as a URScript literal, refusing what a script should not be given."""
    if isinstance(value, bool | np.bool_):
        return str(bool(value))
    if isinstance(value, Pose):
        return value.to_script()
    if isinstance(value, Real):
        return _number(name, value)
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = value.tolist()
    if isinstance(value, list | tuple) and all(
        isinstance(x, Real) and not isinstance(x, bool) for x in value
    ):
        return "[" + ", ".join(_number(f"{name}[{i}]", x) for i, x in enumerate(value)) + "]"
    raise ValueError(
        f"render: {name} is {type(value).__name__}; a hole takes a number, a bool, a Pose or "
        "a list of numbers"
    )


def _number(name: str, value: Real) -> str:
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"render: {name} = {x} is not finite")
    return fmt_number(x)
