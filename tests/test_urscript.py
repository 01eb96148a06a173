"""The URScript subset: parsing, static checks, limits, pose maths, the interpreter against a
recording controller, and the store's templates."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.arm.urscript import (
    ControllerError,
    Pose,
    ScriptError,
    execute,
    parse,
    pose_add,
    pose_trans,
)
from services.arm.urscript_templates import PICK_AND_PLACE, PICK_TO_DISPLAY, placeholders, render

HOME_Q = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]


class FakeArm:
    """A recording controller: every command in ``calls``; the ``fail_on``-th motion (1-based)
    is refused; movel and a pose movej put the TCP at their target."""

    def __init__(self, fail_on: int | None = None, joints: list[float] | None = None):
        self.calls: list[tuple] = []
        self.fail_on = fail_on
        self.motions = 0
        self.pose = Pose(0.3, 0.0, 0.5, 0.0, math.pi, 0.0)
        self.q = list(joints or HOME_Q)

    def _move(self, *call: object) -> None:
        self.calls.append(call)
        self.motions += 1
        if self.motions == self.fail_on:
            raise ControllerError("target out of reach")

    def movej(self, q: list[float] | Pose, a: float, v: float, t: float) -> None:
        self._move("movej", q, a, v, t)
        if isinstance(q, Pose):
            self.pose = q
        else:
            self.q = list(q)

    def movel(self, pose: Pose, a: float, v: float, t: float) -> None:
        self._move("movel", pose, a, v, t)
        self.pose = pose

    def sleep(self, s: float) -> None:
        self.calls.append(("sleep", s))

    def set_tool_digital_out(self, n: int, on: bool) -> None:
        self.calls.append(("tool_out", n, on))

    def set_digital_out(self, n: int, on: bool) -> None:
        self.calls.append(("digital_out", n, on))

    def gripper(self, command: float | str) -> None:
        self.calls.append(("gripper", command))

    def set_tcp(self, offset: Pose) -> None:
        self.calls.append(("set_tcp", offset))
        self.offset = offset

    def tcp_offset(self) -> Pose:
        return getattr(self, "offset", Pose(0, 0, 0, 0, 0, 0))

    def tcp_pose(self) -> Pose:
        return self.pose

    def joint_positions(self) -> list[float]:
        return self.q


PICK = """\
# A suction pick: above, down, vacuum on, up, waypoint, display, vacuum off.
def pick():
  grasp = p[0.4, 0.1, 0.3, 0, 3.1416, 0]
  above = pose_trans(grasp, p[0, 0, -0.1, 0, 0, 0])
  movej(above, a=1.2, v=1.0)
  movel(grasp, a=0.5, v=0.1)
  set_tool_digital_out(0, True)
  sleep(0.5)
  movel(above, a=0.5, v=0.25)
  movej([0, -1.57, 1.57, -1.57, -1.57, 0])
  movel(p[0.2, -0.3, 0.5, 0, 3.1416, 0], 0.5, 0.25)
  set_tool_digital_out(0, False)
  textmsg("placed at ", get_actual_tcp_pose())
end
"""


def _run(text: str, arm: FakeArm | None = None):
    arm = arm or FakeArm()
    return execute(parse(text, "program.script"), arm), arm


def _error(text: str) -> ScriptError:
    with pytest.raises(ScriptError) as e:
        parse(text, "program.script")
    return e.value


def _close(a: Pose, b: Pose, tol: float = 1e-9) -> bool:
    return np.allclose(a.to_matrix(), b.to_matrix(), atol=tol)


def test_a_pick_program_runs_in_order_and_reports_what_it_did() -> None:
    report, arm = _run(PICK)
    assert report.ok and report.error is None
    grasp = Pose(0.4, 0.1, 0.3, 0, 3.1416, 0)
    above = pose_trans(grasp, Pose(0, 0, -0.1, 0, 0, 0))
    kinds = ["movej", "movel", "tool_out", "sleep", "movel", "movej", "movel", "tool_out"]
    assert [c[0] for c in arm.calls] == kinds
    assert arm.calls[0] == ("movej", above, 1.2, 1.0, 0.0)
    assert arm.calls[1] == ("movel", grasp, 0.5, 0.1, 0.0)
    assert arm.calls[5] == ("movej", HOME_Q, 1.4, 1.05, 0.0)  # UR's defaults
    assert arm.calls[6][2:] == (0.5, 0.25, 0.0)  # a and v given by position
    assert above.z == pytest.approx(0.4)  # the tool's z points down: 0.1 m back is up
    assert report.statements == 11
    assert [(m.kind, m.line, m.done) for m in report.motions] == [
        ("movej", 5, True),
        ("movel", 6, True),
        ("movel", 9, True),
        ("movej", 10, True),
        ("movel", 11, True),
    ]
    assert report.tool_outputs == {0: False}
    assert report.final_tcp_pose == Pose(0.2, -0.3, 0.5, 0, 3.1416, 0)
    assert report.messages == ["placed at p[0.2, -0.3, 0.5, 0, 3.1416, 0]"]


def test_a_file_without_def_runs_its_statements() -> None:
    report, arm = _run("x = 0.1 * 2 + 1 / 4 - -0.05\nsleep(x)\nrq_open()\n")
    assert arm.calls == [("sleep", pytest.approx(0.5)), ("gripper", "open")]
    assert report.statements == 3


def test_the_last_def_is_the_program_and_calls_the_defs_above_it() -> None:
    text = """\
def grip():
  rq_move(0.02)
  w = 1  # a def's variables are its own
end
def settle():
  grip()
  sleep(0.2)
end
def main():
  w = p[0, 0, 0, 0, 0, 0]
  settle()
  rq_close()
  textmsg(w)
end
"""
    report, arm = _run(text)
    assert arm.calls == [("gripper", 0.02), ("sleep", 0.2), ("gripper", "close")]
    assert report.gripper == [0.02, "close"]
    assert report.messages == ["p[0, 0, 0, 0, 0, 0]"]
    assert report.statements == 8


def test_if_elif_else_and_short_circuit_logic() -> None:
    text = """\
z = 0
q = get_actual_joint_positions()
n = 2
if n == 1:
  textmsg("one")
elif n > 1 and not (n >= 3):
  textmsg("two")
else:
  textmsg("many")
end
if False and 1 / z > 0:
  textmsg("never")
elif True or 1 / z > 0:
  textmsg("short-circuit")
end
"""
    report, _ = _run(text)
    assert report.ok and report.messages == ["two", "short-circuit"]


def test_every_builtin_runs() -> None:
    text = """\
movej(get_actual_joint_positions(), 1, 1, 2, 0)
movej(p[0.3, 0, 0.4, 0, 3.14, 0], v=0.5, r=0.01)
movel(pose_add(get_actual_tcp_pose(), p[0, 0, 0.05, 0, 0, 0]), t=1.5)
set_digital_out(7, True)
set_tool_digital_out(1, True)
rq_open()
rq_close()
rq_move(0.05)
sleep(0)
textmsg(1.25, [1, 2])
textmsg(True)
"""
    report, arm = _run(text)
    assert report.ok
    assert arm.calls[0] == ("movej", HOME_Q, 1.0, 1.0, 2.0)
    assert report.motions[1].r == 0.01 and report.motions[2].t == 1.5
    assert arm.calls[2][1].z == pytest.approx(0.4 + 0.05)
    assert report.digital_outputs == {7: True} and report.tool_outputs == {1: True}
    assert report.gripper == ["open", "close", 0.05]
    assert report.messages == ["1.25[1, 2]", "True"]


def test_set_tcp_is_sent_before_the_moves_after_it_and_read_back() -> None:
    text = """\
def pad():
  textmsg(get_tcp_offset())
  set_tcp(p[-0.09, 0, 0.11, 0, -0.7854, 0])
  movel(p[0.4, 0, 0.3, 0, 3.1416, 0], a=0.5, v=0.1)
  textmsg(get_tcp_offset())
end
"""
    report, arm = _run(text)
    assert report.ok, report.error
    assert [c[0] for c in arm.calls] == ["set_tcp", "movel"]
    assert arm.calls[0][1] == Pose(-0.09, 0, 0.11, 0, -0.7854, 0)
    assert report.messages == ["p[0, 0, 0, 0, 0, 0]", "p[-0.09, 0, 0.11, 0, -0.7854, 0]"]
    assert _error("set_tcp([0, 0, 0, 0, 0, 0])\n").line == 1  # a pose, not a joint vector


def test_the_error_reads_file_line_column_message() -> None:
    text = "def pick():\n" + "  sleep(0)\n" * 9 + "  q = [0, 0, 0, 0, 0, 0]\n  movel(q)\nend\n"
    e = _error(text)
    assert str(e) == "program.script:12:9: movel expects a pose p[...], got a list of 6 numbers"
    assert (e.line, e.column, e.filename) == (12, 9, "program.script")


SYNTAX_ERRORS = [
    ("def pick():\n  sleep(1)\n", 1, 1, "'def pick():' is never closed by 'end'"),
    ("if True:\n  sleep(1)\n", 1, 1, "'if' is never closed by 'end'"),
    ("x = (1 + 2\n", 1, 11, "expected ')' to close '('"),
    ("sleep((1 + 2)\n", 1, 14, "expected ',' or ')' in the call to sleep(), got end of line"),
    ("movel(p[0, 0, 0, 0, 0, 0] v=1)\n", 1, 27, "expected ',' or ')' in the call to movel()"),
    ("x = 3 @ 4\n", 1, 7, "unexpected character '@'"),
    ("x = 1.2.3\n", 1, 5, "malformed number '1.2.3'"),
    ("x = 2abc\n", 1, 5, "malformed number '2abc'"),
    ("x = 1e999\n", 1, 5, "number 1e999 is not finite"),
    ('textmsg("abc)\n', 1, 9, "unterminated string"),
    ("x = p[1, 2, 3, 0, 0]\n", 1, 5, "a pose p[x, y, z, rx, ry, rz] has 6 entries, got 5"),
    ("movel(v=1, p[0, 0, 0, 0, 0, 0])\n", 1, 12, "a positional argument after a keyword"),
    ("movel(v=1, v=2)\n", 1, 12, "movel() got v= twice"),
    ("sleep(1)\nend\n", 2, 1, "'end' without an open def or if"),
    ("def f():\n  else:\nend\n", 2, 3, "'else' without an 'if'"),
    ("if True:\nelse:\nelif False:\nend\n", 3, 1, "'elif' after the 'else' of the if at line 1"),
    ("sleep(1) sleep(2)\n", 1, 10, "unexpected 'sleep' after the call to sleep()"),
    ("x = 1 < 2 < 3\n", 1, 11, "comparisons cannot be chained"),
    ("if True\nend\n", 1, 8, "expected ':' after the if condition, got end of line"),
    ("x 1\n", 1, 3, "expected '=' or '(' after 'x', got '1'"),
    ("5 = x\n", 1, 1, "expected a statement (an assignment or a call), got '5'"),
    ("x = \n", 1, 5, "expected a value, got end of line"),
    ("while True:\nend\n", 1, 1, "'while' is not in the supported URScript subset"),
    ("def f():\n  def g():\n  end\nend\n", 2, 3, "a def inside a def is not supported"),
    ("def f(x):\nend\n", 1, 7, "def f() takes no parameters in this subset"),
    ("x = 1\ndef f():\nend\n", 1, 1, "a statement outside a def, in a file of defs"),
]


@pytest.mark.parametrize(("text", "line", "column", "message"), SYNTAX_ERRORS)
def test_a_syntax_error_reports_its_line_and_column(
    text: str, line: int, column: int, message: str
) -> None:
    e = _error(text)
    assert (e.line, e.column) == (line, column), str(e)
    assert message in e.message


SEMANTIC_ERRORS = [
    ("movj(p[0, 0, 0, 0, 0, 0])\n", 1, 1, "unknown function movj (did you mean movej?)"),
    ("grasp = 1\nsleep(grsp)\n", 2, 7, "unknown variable grsp (did you mean grasp?)"),
    ("sleep()\n", 1, 1, "sleep needs t (it takes t)"),
    ("sleep(1, 2)\n", 1, 1, "sleep takes at most 1 arguments (t), got 2"),
    ("movel(p[0, 0, 0, 0, 0, 0], speed=1)\n", 1, 28, "movel has no argument speed="),
    ("movel(p[0, 0, 0, 0, 0, 0], 1, 0.5, a=1)\n", 1, 36, "movel got a twice"),
    ("set_tool_digital_out(0, 1)\n", 1, 25, "expects True or False as b, got a number"),
    ("movej([0, 0, 0])\n", 1, 7, "expects a joint vector [6 numbers] or a pose p[...], got a list"),
    ("sleep(p[0, 0, 0, 0, 0, 0])\n", 1, 7, "sleep expects a number, got a pose"),
    ('x = [1, "a"]\n', 1, 9, "a list's entries (a joint vector) entries are numbers"),
    ("x = 1\nx = p[0, 0, 0, 0, 0, 0]\n", 2, 1, "x holds a number (line 1); a variable keeps"),
    ("if True:\n  x = 1\nend\nsleep(x)\n", 4, 7, "x may be unassigned here"),
    ("x = p[0, 0, 0, 0, 0, 0] + p[0, 0, 0, 0, 0, 0]\n", 1, 25, "(pose_add and pose_trans"),
    ("x = -True\n", 1, 5, "'-' needs a number, got a bool"),
    ("x = 1 == True\n", 1, 7, "'==' needs two numbers or two bools"),
    ("x = sleep(1)\n", 1, 5, "sleep() gives no value"),
    ("x = movel\n", 1, 5, "movel is a function: call it as movel(...)"),
    ("movel = 1\n", 1, 1, "cannot assign to movel: it is a function"),
    ("if 1:\nend\n", 1, 4, "an if condition must be True or False"),
    ("x = 1 / 0\n", 1, 7, "division by zero"),
    ("x = 1e300 * 1e300\n", 1, 11, "the result of '*' is not finite"),
    ("def a():\n  b()\nend\ndef b():\nend\n", 2, 3, "b is defined below (line 4)"),
    ("def a():\n  a()\nend\n", 2, 3, "a calls itself: recursion is not supported"),
    ("def a():\nend\ndef a():\nend\n", 3, 1, "def a is defined twice (first at line 1)"),
    ("def movel():\nend\n", 1, 1, "def movel: the name of a built-in function"),
    ("def a():\nend\ndef b():\n  a(1)\nend\n", 4, 3, "a() takes no arguments"),
]


@pytest.mark.parametrize(("text", "line", "column", "message"), SEMANTIC_ERRORS)
def test_a_semantic_error_is_found_before_anything_runs(
    text: str, line: int, column: int, message: str
) -> None:
    e = _error(text)
    assert (e.line, e.column) == (line, column), str(e)
    assert message in e.message


POSE0 = "p[0.4, 0, 0.3, 0, 3.14, 0]"
LIMITS = [
    (f"movej({POSE0}, v=3.14, a=40)", None),
    (f"movej({POSE0}, v=3.15)", "movej: v = 3.15 rad/s is outside (0, 3.14] rad/s"),
    (f"movej({POSE0}, a=40.5)", "movej: a = 40.5 rad/s^2 is outside (0, 40] rad/s^2"),
    (f"movel({POSE0}, v=1.0, a=10)", None),
    (f"movel({POSE0}, v=1.01)", "movel: v = 1.01 m/s is outside (0, 1] m/s (the tool speed"),
    (f"movel({POSE0}, a=10.5)", "movel: a = 10.5 m/s^2 is outside (0, 10] m/s^2"),
    (f"movel({POSE0}, v=0)", "v = 0 m/s is outside (0, 1] m/s"),
    (f"movel({POSE0}, v=-0.1)", "v = -0.1 m/s is outside"),
    (f"movel({POSE0}, t=-1)", "movel: t = -1 s must be >= 0"),
    (f"movej({POSE0}, r=-0.01)", "movej: r = -0.01 m must be >= 0"),
    ("sleep(-0.1)", "sleep: t = -0.1 s must be >= 0"),
    ("rq_move(-0.01)", "rq_move: width = -0.01 m must be >= 0"),
    ("set_tool_digital_out(2, True)", "n = 2 is not a tool digital output (0 to 1)"),
    ("set_tool_digital_out(0.5, True)", "n = 0.5 is not a tool digital output"),
    ("set_digital_out(8, True)", "n = 8 is not a standard digital output (0 to 7)"),
    ("set_digital_out(-1, True)", "n = -1 is not a standard digital output"),
]


@pytest.mark.parametrize(("call", "message"), LIMITS)
def test_limits_on_constant_arguments_are_checked_before_running(
    call: str, message: str | None
) -> None:
    if message is None:
        assert _run(call + "\n")[0].ok
    else:
        assert message in _error(call + "\n").message


def test_a_limit_broken_by_a_computed_value_stops_the_run_at_that_argument() -> None:
    text = f"speed = 0.6\nmovel({POSE0}, v=speed)\nspeed = speed * 2\nmovel({POSE0}, v=speed)\n"
    text += "rq_close()\n"
    report, arm = _run(text)
    assert not report.ok
    assert (report.error.line, report.error.column) == (4, 37)
    assert "movel: v = 1.2 m/s is outside (0, 1] m/s" in str(report.error)
    assert [c[0] for c in arm.calls] == ["movel"]  # nothing after the error
    assert report.statements == 4


def test_a_division_by_zero_at_run_time_stops_the_run() -> None:
    report, arm = _run("z = 0\nsleep(1 / z)\nsleep(1)\n")
    assert (report.error.line, report.error.column, arm.calls) == (2, 9, [])


def test_the_run_stops_at_the_first_refused_motion_with_its_line() -> None:
    report, arm = _run(PICK, FakeArm(fail_on=3))  # the third motion: movel up at line 9
    assert not report.ok
    e = report.error
    assert (e.line, e.column) == (9, 3)
    assert str(e) == "program.script:9:3: movel failed: target out of reach"
    assert [c[0] for c in arm.calls] == ["movej", "movel", "tool_out", "sleep", "movel"]
    assert [m.done for m in report.motions] == [True, True, False]
    assert report.tool_outputs == {0: True}  # the vacuum still holds: the controller decides
    assert report.final_tcp_pose == Pose(0.4, 0.1, 0.3, 0, 3.1416, 0)
    assert report.statements == 7


def test_a_failure_inside_a_called_def_points_into_that_def() -> None:
    text = "def up():\n  movel(p[0, 0, 1, 0, 0, 0])\nend\ndef main():\n  sleep(0)\n  up()\nend\n"
    report, _ = _run(text, FakeArm(fail_on=1))
    assert (report.error.line, report.error.column) == (2, 3)


def test_a_controller_giving_seven_joints_stops_the_run() -> None:
    report, _ = _run("q = get_actual_joint_positions()\n", FakeArm(joints=[0.0] * 7))
    assert report.error.line == 1 and "not 6 finite joint positions" in report.error.message


def test_pose_trans_composes_transforms_as_ur_does() -> None:
    # Pure translations add.
    assert _close(
        pose_trans(Pose(1, 2, 3, 0, 0, 0), Pose(0.5, 0, -1, 0, 0, 0)), Pose(1.5, 2, 2, 0, 0, 0)
    )
    # 90 deg about z: the frame's x is the base's y, so 1 m along it is +y; rotations add.
    quarter = Pose(0, 0, 0, 0, 0, math.pi / 2)
    got = pose_trans(quarter, Pose(1, 0, 0, 0, 0, math.pi / 4))
    assert _close(got, Pose(0, 1, 0, 0, 0, 3 * math.pi / 4))
    # The script manual's example: p[.2,.5,.1,1.57,0,0] then p[.2,.5,.6,1.57,0,0].
    got = pose_trans(Pose(0.2, 0.5, 0.1, 1.57, 0, 0), Pose(0.2, 0.5, 0.6, 1.57, 0, 0))
    assert got.as_list() == pytest.approx([0.4, -0.0996, 0.60048, 3.14, 0, 0], abs=1e-4)
    # Order matters: the second pose is in the first's frame, not the base's.
    a, b = Pose(0, 0, 0, 0, math.pi / 2, 0), Pose(0, 0, 0, math.pi / 2, 0, 0)
    assert not _close(pose_trans(a, b), pose_trans(b, a))


def test_pose_add_adds_positions_and_multiplies_rotations() -> None:
    got = pose_add(Pose(0.2, 0.5, 0.1, 1.57, 0, 0), Pose(0.2, 0.5, 0.6, 1.57, 0, 0))
    assert got.as_list() == pytest.approx([0.4, 1.0, 0.7, 3.14, 0, 0], abs=1e-9)
    a, b = Pose(1, 0, 0, 0, math.pi / 2, 0), Pose(0, 1, 0, math.pi / 2, 0, 0)
    m = a.to_matrix()[:3, :3] @ b.to_matrix()[:3, :3]
    assert pose_add(a, b).as_list()[:3] == pytest.approx([1, 1, 0])
    assert np.allclose(pose_add(a, b).to_matrix()[:3, :3], m)


def test_pose_maths_in_a_script_match_the_python_functions() -> None:
    text = "a = p[0.1, 0.2, 0.3, 0.1, -0.2, 0.3]\nb = p[0.05, 0, -0.1, 0, 0.5, 0]\n"
    text += "movel(pose_trans(a, b))\nmovel(pose_add(a, b))\n"
    _, arm = _run(text)
    a, b = Pose(0.1, 0.2, 0.3, 0.1, -0.2, 0.3), Pose(0.05, 0, -0.1, 0, 0.5, 0)
    assert arm.calls[0][1] == pose_trans(a, b) and arm.calls[1][1] == pose_add(a, b)


def test_rotation_vectors_round_trip() -> None:
    assert np.allclose(
        Pose(0, 0, 0, 0, 0, math.pi / 2).to_matrix()[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    )
    rng = np.random.default_rng(7)
    for _ in range(50):
        axis = rng.normal(size=3)
        rv = axis / np.linalg.norm(axis) * rng.uniform(0, math.pi - 1e-6)
        pose = Pose(*rng.uniform(-1, 1, 3), *rv)
        back = Pose.from_matrix(pose.to_matrix())
        assert back.as_list() == pytest.approx(pose.as_list(), abs=1e-9)
        m = Rotation.random(random_state=rng).as_matrix()
        t = np.eye(4)
        t[:3, :3] = m
        assert np.allclose(Pose.from_matrix(t).to_matrix(), t, atol=1e-12)
    half = Pose(0, 0, 0, math.pi, 0, 0)  # at pi the axis' sign is free: same rotation
    assert _close(Pose.from_matrix(half.to_matrix()), half)
    assert Pose.from_matrix(np.eye(4)) == Pose(0, 0, 0, 0, 0, 0)


def test_poses_refuse_what_is_not_a_rigid_finite_transform() -> None:
    with pytest.raises(ValueError, match="finite"):
        Pose(0, 0, math.nan, 0, 0, 0)
    with pytest.raises(ValueError, match="rigid"):
        Pose.from_matrix(np.diag([2.0, 1, 1, 1]))
    flip = np.diag([1.0, 1, -1, 1])
    with pytest.raises(ValueError, match="rigid"):
        Pose.from_matrix(flip)
    with pytest.raises(ValueError, match="4x4"):
        Pose.from_matrix(np.eye(3))


GRASP = Pose(0.5, 0.1, 0.2, 0, math.pi, 0)
DISPLAY = Pose(0.3, -0.2, 0.5, 0, math.pi / 2, 0)


def test_the_pick_to_display_template_renders_parses_and_runs() -> None:
    assert placeholders(PICK_TO_DISPLAY) == [
        "grasp",
        "display",
        "approach_m",
        "dwell_s",
        "waypoint",
    ]
    text = render(
        PICK_TO_DISPLAY,
        grasp=GRASP,
        display=DISPLAY,
        approach_m=0.1,
        waypoint=np.array(HOME_Q),
        dwell_s=0.3,
    )
    assert "grasp = p[0.5, 0.1, 0.2, 0, 3.141592653589793, 0]" in text
    assert "movej([0, -1.57, 1.57, -1.57, -1.57, 0], a=1.2, v=joint_v)" in text
    report, arm = _run(text)
    assert report.ok
    kinds = [c[0] if c[0] != "tool_out" else ("vacuum", c[2]) for c in arm.calls]
    assert kinds == [
        "movej",
        "movel",
        ("vacuum", True),
        "sleep",
        "movel",
        "movej",
        "movel",
        ("vacuum", False),
        "sleep",
        "movel",
    ]
    assert arm.calls[1][1] == GRASP and arm.calls[6][1] == DISPLAY
    assert arm.calls[0][1].z == pytest.approx(GRASP.z + 0.1)  # approached from above
    assert report.messages[0].startswith("pick_to_display done at p[")


def test_the_pick_and_place_template_renders_parses_and_runs() -> None:
    text = render(
        PICK_AND_PLACE, grasp=GRASP, place=DISPLAY, approach_m=0.08, waypoint=HOME_Q, open_m=0.085
    )
    report, _ = _run(text)
    assert report.ok and report.gripper == [0.085, "close", 0.085]
    assert len(report.motions) == 7


def test_render_writes_numbers_that_read_back_exactly() -> None:
    x = 0.1 + 0.2  # 0.30000000000000004
    text = render(
        "sleep({x})\nmovej({q})\nset_tool_digital_out(0, {on})\n",
        x=np.float64(x),
        q=(1e-7, -0.0, 2, 1e20, 1 / 3, 5),
        on=np.bool_(True),
    )
    assert text.splitlines()[2] == "set_tool_digital_out(0, True)"
    _, arm = _run(text)
    assert arm.calls[0] == ("sleep", x)
    assert arm.calls[1][1] == [1e-7, 0.0, 2.0, 1e20, 1 / 3, 5.0]


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"a": 1}, "missing b"),
        ({"a": 1, "b": 2, "c": 3}, "not in the template: c"),
        ({"c": 2}, "missing a, b; not in the template: c"),
        ({"a": math.nan, "b": 1}, "a = nan is not finite"),
        ({"a": 1, "b": [0, math.inf]}, "b[1] = inf is not finite"),
        ({"a": "0); rq_open(", "b": 1}, "a is str"),
        ({"a": [[1, 2]], "b": 1}, "a is list"),
        ({"a": {"x": 1}, "b": 1}, "a is dict"),
        ({"a": [True, 1], "b": 1}, "a is list"),
        ({"a": np.zeros((2, 2)), "b": 1}, "a is ndarray"),
    ],
)
def test_render_refuses_missing_extra_and_bad_values(values: dict, message: str) -> None:
    with pytest.raises(ValueError, match="render: ") as e:
        render("sleep({a})\nsleep({b})\n", **values)
    assert message in str(e.value)


def test_render_refuses_a_brace_that_is_not_a_hole() -> None:
    with pytest.raises(ValueError, match="template line 2: a brace"):
        render("sleep({a})\nsleep({ b })\n", a=1)
