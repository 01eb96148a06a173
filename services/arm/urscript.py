"""A URScript subset for the arm service: parse, check and run the programs a Universal Robots
controller takes, against any :class:`Controller`.

The store task drives its arm with short URScript programs made from templates (see
``urscript_templates``); this module is their interpreter, so that they are checked before
anything moves and run the same way on the sim's arm as they would be read by a UR.

The subset (one statement per line, ``#`` comments, indentation free)::

    def name():  ...  end          program functions, no parameters; the last one is the
                                   program and may call the defs above it (no recursion).
                                   A file without def runs its statements.
    x = expr                       a variable keeps the type of its first assignment
    if c: ... elif c: ... else: ... end
    1.5  True  False  "text"       numbers (all floats), bools, strings (textmsg only)
    [q1, ..., q6]                  a list of numbers: a joint vector (rad)
    p[x, y, z, rx, ry, rz]         a pose: metres, and a rotation vector (axis * angle, rad)
    + - * /  unary -               on numbers only
    == != < <= > >=  and or not    comparisons (not chained) and logic, for if

    movej(q_or_pose, a=1.4, v=1.05, t=0, r=0)   joint move; to a pose, the controller
                                                solves IK. a rad/s^2, v rad/s
    movel(pose, a=1.2, v=0.25, t=0, r=0)        straight tool move; a m/s^2, v m/s
    sleep(t)                                    s
    set_tool_digital_out(n, b)                  tool output 0 or 1 (the vacuum)
    set_digital_out(n, b)                       standard output 0..7
    rq_open()  rq_close()  rq_move(width)       the project's gripper calls: width in m
                                                (Robotiq's URCap rq_move takes 0..255)
    pose_trans(p_from, p_from_to)               T(p_from) T(p_from_to): a pose in a frame
    pose_add(p_1, p_2)                          positions added, rotations R1 R2 (UR)
    set_tcp(pose)                               the TCP from here on: its pose in the tool
                                                flange's frame (UR's tool0); the program's
                                                poses (moves, reads) are of it from then on
    get_tcp_offset()                            the TCP's pose in the flange's frame
    get_actual_tcp_pose()  get_actual_joint_positions()
    textmsg(s1, s2="")                          a message into the report

Limits (``urscript_check``): joint v in (0, 3.14] rad/s, a in (0, 40] rad/s^2; tool v in
(0, 1.0] m/s (this project's cap), a in (0, 10] m/s^2; t, r, sleep and widths >= 0. ``t > 0``
asks a move to take t seconds, as on a UR. ``r`` (blend radius) is checked and recorded, but
the :class:`Controller` has no blending: every move ends at its target.
"""

from __future__ import annotations

import contextlib
import math
import operator
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from services.arm.urscript_check import (
    BUILTINS,
    UR_JOINTS,
    Program,
    arith,
    bind,
    check,
    check_limit,
    fmt_number,
)
from services.arm.urscript_parse import (
    Assign,
    Binary,
    Call,
    CallStmt,
    Expr,
    ListLit,
    Name,
    Node,
    PoseLit,
    ScriptError,
    Stmt,
    Unary,
    parse_module,
)


@dataclass(frozen=True)
class Pose:
    """A TCP pose as URScript writes it: position (m) and rotation vector (rad: the unit axis
    times the angle), in the robot's base frame."""

    x: float
    y: float
    z: float
    rx: float
    ry: float
    rz: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "z", "rx", "ry", "rz"):  # plain floats (not numpy's, not int)
            object.__setattr__(self, name, float(getattr(self, name)))
        if not all(math.isfinite(v) for v in self.as_list()):
            raise ValueError(f"a pose's entries must be finite, got {self.as_list()}")

    @classmethod
    def from_matrix(cls, m: np.ndarray) -> Pose:
        """The pose of a rigid 4x4 transform (its rotation vector's angle in [0, pi])."""
        m = np.asarray(m, dtype=float)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise ValueError("a pose's matrix must be a finite 4x4")
        r = m[:3, :3]
        if not (
            np.allclose(r.T @ r, np.eye(3), atol=1e-6)
            and np.linalg.det(r) > 0
            and np.allclose(m[3], [0, 0, 0, 1])
        ):
            raise ValueError("a pose's matrix must be a rigid transform")
        rv = Rotation.from_matrix(r).as_rotvec()
        return cls(*(float(v) for v in (*m[:3, 3], *rv)))

    def to_matrix(self) -> np.ndarray:
        """The 4x4 homogeneous transform of this pose."""
        m = np.eye(4)
        m[:3, :3] = Rotation.from_rotvec([self.rx, self.ry, self.rz]).as_matrix()
        m[:3, 3] = [self.x, self.y, self.z]
        return m

    def as_list(self) -> list[float]:
        return [self.x, self.y, self.z, self.rx, self.ry, self.rz]

    def to_script(self) -> str:
        """URScript's pose literal, every entry with its shortest exact spelling."""
        return "p[" + ", ".join(fmt_number(v) for v in self.as_list()) + "]"


def pose_trans(p_from: Pose, p_from_to: Pose) -> Pose:
    """UR's pose_trans: ``p_from_to`` (given in the frame ``p_from``) in the base frame,
    i.e. the product of the two transforms."""
    return Pose.from_matrix(p_from.to_matrix() @ p_from_to.to_matrix())


def pose_add(p_1: Pose, p_2: Pose) -> Pose:
    """UR's pose_add: the positions added, the rotations multiplied (R1 R2), per the manual."""
    a, b = p_1.to_matrix(), p_2.to_matrix()
    m = np.eye(4)
    m[:3, :3] = a[:3, :3] @ b[:3, :3]
    m[:3, 3] = a[:3, 3] + b[:3, 3]
    return Pose.from_matrix(m)


class ControllerError(Exception):
    """A controller refusing or failing a command (out of reach, IK failed, a fault)."""


class Controller(Protocol):
    """What a program runs against: the sim's arm through the arm service, or a fake.

    Each call returns when the command is done (a move at its target); a refusal or failure
    raises :class:`ControllerError`. A pose target for ``movej`` means a joint move to the IK
    solution the controller picks.
    """

    def movej(self, q: list[float] | Pose, a: float, v: float, t: float) -> None: ...
    def movel(self, pose: Pose, a: float, v: float, t: float) -> None: ...
    def sleep(self, s: float) -> None: ...
    def set_tool_digital_out(self, n: int, on: bool) -> None: ...
    def set_digital_out(self, n: int, on: bool) -> None: ...
    def gripper(self, command: float | Literal["open", "close"]) -> None: ...
    def set_tcp(self, offset: Pose) -> None: ...
    def tcp_offset(self) -> Pose: ...
    def tcp_pose(self) -> Pose: ...
    def joint_positions(self) -> list[float]: ...


Value = float | bool | str | tuple[float, ...] | Pose


@dataclass
class Motion:
    """One move the program asked for, where, and whether the controller completed it."""

    kind: str  # movej or movel
    target: tuple[float, ...] | Pose
    a: float
    v: float
    t: float
    r: float
    line: int
    column: int
    done: bool = False


@dataclass
class ExecutionReport:
    """What a run did: statements run, each motion, the outputs' last states, the gripper
    commands, textmsg's messages, where the TCP ended, and the error it stopped at."""

    statements: int = 0
    motions: list[Motion] = field(default_factory=list)
    tool_outputs: dict[int, bool] = field(default_factory=dict)
    digital_outputs: dict[int, bool] = field(default_factory=dict)
    gripper: list[float | str] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    final_tcp_pose: Pose | None = None
    error: ScriptError | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def parse(text: str, filename: str = "<script>") -> Program:
    """A checked program from URScript text; the first syntax or static error raises
    :class:`ScriptError` (``filename:line:column: message``)."""
    return check(parse_module(text, filename), filename)


def execute(program: Program, controller: Controller) -> ExecutionReport:
    """Run ``program`` on ``controller``, stopping at the first error: a controller's
    :class:`ControllerError` or a run-time one (a limit broken by a computed value, a
    division by zero) becomes ``report.error`` at the failing call's line and column.
    Other exceptions from the controller are bugs and propagate."""
    run = _Run(program, controller)
    try:
        run.block(program.body, {})
    except ScriptError as e:
        run.report.error = e
    with contextlib.suppress(ControllerError):  # where the arm is, if the controller can say
        run.report.final_tcp_pose = controller.tcp_pose()
    return run.report


def _text(v: Value) -> str:
    if isinstance(v, bool | str):
        return str(v)
    if isinstance(v, Pose):
        return v.to_script()
    if isinstance(v, tuple):
        return "[" + ", ".join(fmt_number(x) for x in v) + "]"
    return fmt_number(v)


_COMPARE: dict[str, Callable[[Value, Value], bool]] = {
    "==": operator.eq,
    "!=": operator.ne,
    "<": operator.lt,
    "<=": operator.le,
    ">": operator.gt,
    ">=": operator.ge,
}


class _Run:
    """One execution: evaluates the checked tree (its types are known to be right) and
    sends commands to the controller."""

    def __init__(self, program: Program, controller: Controller):
        self.program = program
        self.controller = controller
        self.report = ExecutionReport()

    def error(self, message: str, at: Node) -> ScriptError:
        return ScriptError(message, at.line, at.column, self.program.filename)

    def block(self, body: tuple[Stmt, ...], scope: dict[str, Value]) -> None:
        for s in body:
            self.report.statements += 1
            if isinstance(s, Assign):
                scope[s.name] = self.value(s.value, scope)
            elif isinstance(s, CallStmt):
                self.call(s.call, scope)
            else:
                for condition, branch in s.branches:
                    if self.value(condition, scope):
                        self.block(branch, scope)
                        break
                else:
                    self.block(s.orelse or (), scope)

    def value(self, e: Expr, scope: dict[str, Value]) -> Value:
        if isinstance(e, Name):
            return scope[e.name]
        if isinstance(e, ListLit):
            return tuple(float(self.value(i, scope)) for i in e.items)
        if isinstance(e, PoseLit):
            return Pose(*(float(self.value(i, scope)) for i in e.items))
        if isinstance(e, Unary):
            x = self.value(e.operand, scope)
            return not x if e.op == "not" else -x
        if isinstance(e, Binary):
            a = self.value(e.left, scope)
            if e.op == "and":  # short-circuit, as in URScript
                return a and self.value(e.right, scope)
            if e.op == "or":
                return a or self.value(e.right, scope)
            b = self.value(e.right, scope)
            if e.op in _COMPARE:
                return _COMPARE[e.op](a, b)
            return arith(e.op, a, b, e, self.program.filename)
        if isinstance(e, Call):
            return self.call(e, scope)
        return e.value

    def control(self, c: Call, command: Callable, *args: object) -> object:
        """A controller command for call ``c``; its refusal stops the run at ``c``."""
        try:
            return command(*args)
        except ControllerError as e:
            raise self.error(f"{c.name} failed: {e}", c) from e

    def call(self, c: Call, scope: dict[str, Value]) -> Value | None:
        if c.name in self.program.defs:
            self.block(self.program.defs[c.name].body, {})
            return None
        builtin = BUILTINS[c.name]
        args: dict[str, Value] = {}
        bound = bind(builtin, c, self.program.filename)
        for p in builtin.params:
            arg = bound[p.name]
            args[p.name] = self.value(arg, scope) if isinstance(arg, Node) else arg
            if p.limit:
                at = arg if isinstance(arg, Node) else c
                check_limit(builtin, p, args[p.name], at, self.program.filename)
        return getattr(self, f"_{c.name}")(c, args)

    def move(self, c: Call, args: dict[str, Value], target: tuple[float, ...] | Pose) -> None:
        a, v, t, r = (args[k] for k in "avtr")
        motion = Motion(c.name, target, a, v, t, r, c.line, c.column)
        self.report.motions.append(motion)
        command = self.controller.movej if c.name == "movej" else self.controller.movel
        sent = list(target) if isinstance(target, tuple) else target
        self.control(c, command, sent, motion.a, motion.v, motion.t)
        motion.done = True

    def _movej(self, c: Call, args: dict[str, Value]) -> None:
        self.move(c, args, args["q"])

    def _movel(self, c: Call, args: dict[str, Value]) -> None:
        self.move(c, args, args["pose"])

    def _sleep(self, c: Call, args: dict[str, Value]) -> None:
        self.control(c, self.controller.sleep, args["t"])

    def _set_tool_digital_out(self, c: Call, args: dict[str, Value]) -> None:
        n, on = int(args["n"]), bool(args["b"])
        self.control(c, self.controller.set_tool_digital_out, n, on)
        self.report.tool_outputs[n] = on

    def _set_digital_out(self, c: Call, args: dict[str, Value]) -> None:
        n, on = int(args["n"]), bool(args["b"])
        self.control(c, self.controller.set_digital_out, n, on)
        self.report.digital_outputs[n] = on

    def grip(self, c: Call, command: float | Literal["open", "close"]) -> None:
        self.control(c, self.controller.gripper, command)
        self.report.gripper.append(command)

    def _rq_open(self, c: Call, args: dict[str, Value]) -> None:
        self.grip(c, "open")

    def _rq_close(self, c: Call, args: dict[str, Value]) -> None:
        self.grip(c, "close")

    def _rq_move(self, c: Call, args: dict[str, Value]) -> None:
        self.grip(c, args["width"])

    def _pose_trans(self, c: Call, args: dict[str, Value]) -> Pose:
        return pose_trans(args["p_from"], args["p_from_to"])

    def _pose_add(self, c: Call, args: dict[str, Value]) -> Pose:
        return pose_add(args["p_1"], args["p_2"])

    def _set_tcp(self, c: Call, args: dict[str, Value]) -> None:
        self.control(c, self.controller.set_tcp, args["pose"])

    def _get_tcp_offset(self, c: Call, args: dict[str, Value]) -> Pose:
        pose = self.control(c, self.controller.tcp_offset)
        if not isinstance(pose, Pose):
            raise self.error(f"{c.name}: the controller gave {type(pose).__name__}, not a Pose", c)
        return pose

    def _get_actual_tcp_pose(self, c: Call, args: dict[str, Value]) -> Pose:
        pose = self.control(c, self.controller.tcp_pose)
        if not isinstance(pose, Pose):
            raise self.error(f"{c.name}: the controller gave {type(pose).__name__}, not a Pose", c)
        return pose

    def _get_actual_joint_positions(self, c: Call, args: dict[str, Value]) -> tuple[float, ...]:
        q = tuple(float(x) for x in self.control(c, self.controller.joint_positions))
        if len(q) != UR_JOINTS or not all(math.isfinite(x) for x in q):
            raise self.error(
                f"{c.name}: the controller gave {q}, not {UR_JOINTS} finite joint positions", c
            )
        return q

    def _textmsg(self, c: Call, args: dict[str, Value]) -> None:
        self.report.messages.append(_text(args["s1"]) + _text(args["s2"]))
