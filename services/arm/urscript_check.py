"""Static checks of a parsed URScript-subset program, before anything moves.

A UR controller compiles a whole program before it runs any of it; so does this: unknown
functions and variables, argument counts and types, a variable changing type, and limits on
arguments that are constants are all :class:`ScriptError` s here, with a line and column.
Limits on arguments computed from variables are checked again when the call runs.

The built-in functions, their parameters and limits are defined once here (``BUILTINS``);
the interpreter binds arguments with the same :func:`bind`.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from services.arm.urscript_parse import (
    Assign,
    Binary,
    Bool,
    Call,
    CallStmt,
    Def,
    Expr,
    ListLit,
    Module,
    Name,
    Node,
    Num,
    PoseLit,
    ScriptError,
    Stmt,
    Str,
    Unary,
)

# Motion limits, close to a UR's: a UR5e's fastest joints turn at pi rad/s (180 deg/s) and
# URScript accepts joint accelerations up to 40 rad/s^2. The tool speed cap of 1 m/s is this
# project's, deliberately below what a UR's safety configuration may allow (a store aisle).
JOINT_SPEED_MAX = 3.14  # rad/s
JOINT_ACCEL_MAX = 40.0  # rad/s^2
TOOL_SPEED_MAX = 1.0  # m/s
TOOL_ACCEL_MAX = 10.0  # m/s^2
TOOL_OUTPUTS = 2  # a UR's tool connector has digital outputs 0 and 1
STANDARD_OUTPUTS = 8  # the control box's standard digital outputs 0..7
UR_JOINTS = 6


@dataclass(frozen=True)
class VType:
    """A value's static type: number, bool, string, pose, list (of ``length`` numbers) or
    nothing (what a call without a result gives)."""

    kind: str
    length: int = 0

    def describe(self) -> str:
        if self.kind == "list":
            return f"a list of {self.length} number{'' if self.length == 1 else 's'}"
        return {"number": "a number", "bool": "a bool", "string": "a string"}.get(
            self.kind, "a pose" if self.kind == "pose" else "no value"
        )


NUMBER, BOOL, STRING, POSE, NOTHING = (VType(k) for k in "number bool string pose nothing".split())
JOINTS = VType("list", UR_JOINTS)

# A limit returns what is wrong with a number (the message's tail), or None when it is fine.
Limit = Callable[[float], str | None]


def fmt_number(x: float) -> str:
    """A number as a script would spell it: integral values without a fraction, others with
    the shortest spelling that reads back exactly."""
    x = float(x)
    return str(int(x)) if x.is_integer() and abs(x) < 1e15 else repr(x)


def _in_open_closed(high: float, unit: str, what: str) -> Limit:
    def limit(x: float) -> str | None:
        ok = 0 < x <= high
        return None if ok else f"is outside (0, {fmt_number(high)}] {unit} ({what})"

    return limit


def _not_negative(x: float) -> str | None:
    return None if x >= 0 else "must be >= 0"


def _output(count: int, which: str) -> Limit:
    def limit(x: float) -> str | None:
        ok = x.is_integer() and 0 <= x < count
        return None if ok else f"is not a {which} digital output (0 to {count - 1})"

    return limit


@dataclass(frozen=True)
class Param:
    """One parameter of a built-in: its name, what it takes (for messages), the types it
    accepts (None: any value), its default (None: required) and its limit."""

    name: str
    expect: str
    types: frozenset[VType] | None
    default: float | str | None = None
    unit: str = ""
    limit: Limit | None = None


@dataclass(frozen=True)
class Builtin:
    name: str
    params: tuple[Param, ...]
    returns: VType


def _number(
    name: str, unit: str = "", limit: Limit | None = None, default: float | None = None
) -> Param:
    return Param(name, "a number", frozenset({NUMBER}), default, unit, limit)


def _pose(name: str) -> Param:
    return Param(name, "a pose p[...]", frozenset({POSE}))


def _motion(a: float, v: float, a_max: float, v_max: float, u: str, space: str) -> tuple:
    """A move's parameters after its target: a, v, t (s; > 0 makes the move take that long,
    as UR's does) and r (blend radius, m)."""
    a_limit = _in_open_closed(a_max, f"{u}/s^2", f"the {space} acceleration limit")
    v_limit = _in_open_closed(v_max, f"{u}/s", f"the {space} speed limit")
    return (
        _number("a", f"{u}/s^2", a_limit, a),
        _number("v", f"{u}/s", v_limit, v),
        _number("t", "s", _not_negative, 0.0),
        _number("r", "m", _not_negative, 0.0),
    )


def _fn(name: str, returns: VType, *params: Param) -> Builtin:
    return Builtin(name, params, returns)


_JOINTS_OR_POSE = Param(
    "q", "a joint vector [6 numbers] or a pose p[...]", frozenset({JOINTS, POSE})
)
_MOVEJ = _motion(1.4, 1.05, JOINT_ACCEL_MAX, JOINT_SPEED_MAX, "rad", "joint")
_MOVEL = _motion(1.2, 0.25, TOOL_ACCEL_MAX, TOOL_SPEED_MAX, "m", "tool")
_TOOL_OUT = _number("n", limit=_output(TOOL_OUTPUTS, "tool"))
_STANDARD_OUT = _number("n", limit=_output(STANDARD_OUTPUTS, "standard"))
_ON = Param("b", "True or False", frozenset({BOOL}))
BUILTINS: dict[str, Builtin] = {
    b.name: b
    for b in (
        _fn("movej", NOTHING, _JOINTS_OR_POSE, *_MOVEJ),
        _fn("movel", NOTHING, _pose("pose"), *_MOVEL),
        _fn("sleep", NOTHING, _number("t", "s", _not_negative)),
        _fn("set_tool_digital_out", NOTHING, _TOOL_OUT, _ON),
        _fn("set_digital_out", NOTHING, _STANDARD_OUT, _ON),
        _fn("rq_open", NOTHING),
        _fn("rq_close", NOTHING),
        _fn("rq_move", NOTHING, _number("width", "m", _not_negative)),
        _fn("pose_trans", POSE, _pose("p_from"), _pose("p_from_to")),
        _fn("pose_add", POSE, _pose("p_1"), _pose("p_2")),
        _fn("set_tcp", NOTHING, _pose("pose")),
        _fn("get_tcp_offset", POSE),
        _fn("get_actual_tcp_pose", POSE),
        _fn("get_actual_joint_positions", JOINTS),
        _fn("textmsg", NOTHING, Param("s1", "a value", None), Param("s2", "a value", None, "")),
    )
}


def bind(builtin: Builtin, call: Call, filename: str) -> dict[str, Expr | float | str]:
    """Each parameter's argument (an expression) or default, from a call's positional and
    keyword arguments; a wrong count or an unknown or repeated name is a ScriptError."""
    names = ", ".join(p.name for p in builtin.params) or "no arguments"
    where = (call.line, call.column, filename)
    if len(call.args) > len(builtin.params):
        raise ScriptError(
            f"{call.name} takes at most {len(builtin.params)} arguments ({names}), "
            f"got {len(call.args)}",
            *where,
        )
    bound: dict[str, Expr | float | str] = {
        p.name: a for p, a in zip(builtin.params, call.args, strict=False)
    }
    for k in call.keywords:
        if k.name not in {p.name for p in builtin.params}:
            raise ScriptError(
                f"{call.name} has no argument {k.name}= (it takes {names})",
                k.line,
                k.column,
                filename,
            )
        if k.name in bound:
            raise ScriptError(f"{call.name} got {k.name} twice", k.line, k.column, filename)
        bound[k.name] = k.value
    for p in builtin.params:
        if p.name not in bound:
            if p.default is None:
                raise ScriptError(f"{call.name} needs {p.name} (it takes {names})", *where)
            bound[p.name] = p.default
    return {p.name: bound[p.name] for p in builtin.params}


def check_limit(builtin: Builtin, param: Param, x: float, at: Node, filename: str) -> None:
    """A ScriptError at ``at`` where ``x`` is outside the parameter's limit."""
    wrong = param.limit(x) if param.limit else None
    if wrong:
        unit = f" {param.unit}" if param.unit else ""
        raise ScriptError(
            f"{builtin.name}: {param.name} = {fmt_number(x)}{unit} {wrong}",
            at.line,
            at.column,
            filename,
        )


def arith(op: str, a: float, b: float, at: Node, filename: str) -> float:
    """``a op b`` for + - * /, refusing a division by zero and a result that is not finite."""
    if op == "/" and b == 0:
        raise ScriptError("division by zero", at.line, at.column, filename)
    x = {"+": a + b, "-": a - b, "*": a * b}[op] if op != "/" else a / b
    if not math.isfinite(x):
        raise ScriptError(f"the result of '{op}' is not finite", at.line, at.column, filename)
    return x


def constant(e: Expr, filename: str) -> float | None:
    """The value of a number expression made of literals only, else None."""
    if isinstance(e, Num):
        return e.value
    if isinstance(e, Unary) and e.op == "-":
        x = constant(e.operand, filename)
        return None if x is None else -x
    if isinstance(e, Binary) and e.op in ("+", "-", "*", "/"):
        a, b = constant(e.left, filename), constant(e.right, filename)
        return None if a is None or b is None else arith(e.op, a, b, e, filename)
    return None


@dataclass(frozen=True)
class Program:
    """A checked program: ``body`` runs (the last def's, or the file's statements when it has
    no def); ``defs`` are the subroutines it may call, by name."""

    filename: str
    body: tuple[Stmt, ...]
    defs: dict[str, Def] = field(default_factory=dict)


class _Checker:
    """Checks one function body (a def's or the file's): each name keeps its first type and
    is used only where every way through the code before has assigned it."""

    def __init__(
        self,
        filename: str,
        callable_defs: dict[str, Def],
        later: dict[str, Def],
        current: str | None = None,
    ):
        self.filename = filename
        self.current = current
        self.defs = callable_defs
        self.later = later
        self.declared: dict[str, tuple[VType, int]] = {}

    def error(self, message: str, at: Node) -> ScriptError:
        return ScriptError(message, at.line, at.column, self.filename)

    def block(self, body: tuple[Stmt, ...], assigned: frozenset[str]) -> frozenset[str]:
        for s in body:
            if isinstance(s, Assign):
                t = self.expr(s.value, assigned)
                if s.name in BUILTINS or s.name in self.defs or s.name in self.later:
                    raise self.error(f"cannot assign to {s.name}: it is a function", s)
                first = self.declared.setdefault(s.name, (t, s.line))
                if first[0] != t:
                    raise self.error(
                        f"{s.name} holds {first[0].describe()} (line {first[1]}); a variable "
                        f"keeps its type, got {t.describe()}",
                        s,
                    )
                assigned |= {s.name}
            elif isinstance(s, CallStmt):
                self.call(s.call, assigned)
            else:
                ways = []
                for condition, branch in s.branches:
                    if (t := self.expr(condition, assigned)) != BOOL:
                        raise self.error(
                            f"an if condition must be True or False (a comparison), "
                            f"got {t.describe()}",
                            condition,
                        )
                    ways.append(self.block(branch, assigned))
                if s.orelse is not None:
                    assigned = frozenset.intersection(*ways, self.block(s.orelse, assigned))
        return assigned

    def expr(self, e: Expr, assigned: frozenset[str]) -> VType:
        if isinstance(e, Num):
            return NUMBER
        if isinstance(e, Bool):
            return BOOL
        if isinstance(e, Str):
            return STRING
        if isinstance(e, Name):
            return self.name(e, assigned)
        if isinstance(e, ListLit | PoseLit):
            what = "a list's entries (a joint vector)" if isinstance(e, ListLit) else "a pose's"
            for i, item in enumerate(e.items, start=1):
                if (t := self.expr(item, assigned)) != NUMBER:
                    raise self.error(
                        f"{what} entries are numbers; entry {i} is {t.describe()}", item
                    )
            return POSE if isinstance(e, PoseLit) else VType("list", len(e.items))
        if isinstance(e, Unary):
            want = NUMBER if e.op == "-" else BOOL
            if (t := self.expr(e.operand, assigned)) != want:
                raise self.error(f"'{e.op}' needs {want.describe()}, got {t.describe()}", e)
            return want
        if isinstance(e, Binary):
            return self.binary(e, assigned)
        if (t := self.call(e, assigned)) == NOTHING:
            raise self.error(f"{e.name}() gives no value", e)
        return t

    def name(self, e: Name, assigned: frozenset[str]) -> VType:
        if e.name in assigned:
            return self.declared[e.name][0]
        if e.name in self.declared:
            raise self.error(
                f"{e.name} may be unassigned here: it is assigned (line "
                f"{self.declared[e.name][1]}) only on some ways through an if above",
                e,
            )
        if e.name in BUILTINS or e.name in self.defs:
            raise self.error(f"{e.name} is a function: call it as {e.name}(...)", e)
        raise self.error(f"unknown variable {e.name}{_did_you_mean(e.name, assigned)}", e)

    def binary(self, e: Binary, assigned: frozenset[str]) -> VType:
        a, b = self.expr(e.left, assigned), self.expr(e.right, assigned)
        if e.op in ("and", "or"):
            want, gives = {BOOL}, BOOL
        elif e.op in ("==", "!="):
            want, gives = ({a} if a in (NUMBER, BOOL) else {NUMBER, BOOL}), BOOL
        else:
            want, gives = {NUMBER}, (BOOL if e.op in ("<", "<=", ">", ">=") else NUMBER)
        if a not in want or b not in want:
            needs = "True or False" if want == {BOOL} else "numbers"
            if e.op in ("==", "!="):
                needs = "two numbers or two bools"
            hint = " (pose_add and pose_trans combine poses)" if POSE in (a, b) else ""
            raise self.error(
                f"'{e.op}' needs {needs}, got {a.describe()} and {b.describe()}{hint}", e
            )
        constant(e, self.filename)  # a constant's division by zero or overflow, now
        return gives

    def call(self, c: Call, assigned: frozenset[str]) -> VType:
        if c.name in self.defs:
            if c.args or c.keywords:
                raise self.error(f"{c.name}() takes no arguments (a def in this subset)", c)
            return NOTHING
        if c.name == self.current:
            raise self.error(f"{c.name} calls itself: recursion is not supported", c)
        if c.name in self.later:
            raise self.error(
                f"{c.name} is defined below (line {self.later[c.name].line}): a def may call "
                "only the defs above it (no recursion)",
                c,
            )
        if c.name not in BUILTINS:
            known = [*BUILTINS, *self.defs]
            raise self.error(f"unknown function {c.name}{_did_you_mean(c.name, known)}", c)
        builtin = BUILTINS[c.name]
        bound = bind(builtin, c, self.filename)
        for i, p in enumerate(builtin.params):
            arg = bound[p.name]
            if not isinstance(arg, Node):
                continue
            t = self.expr(arg, assigned)
            if p.types is not None and t not in p.types:
                named = f" as {p.name}" if i else ""
                raise self.error(f"{c.name} expects {p.expect}{named}, got {t.describe()}", arg)
            if p.limit and (x := constant(arg, self.filename)) is not None:
                check_limit(builtin, p, x, arg, self.filename)
        return builtin.returns


def _did_you_mean(name: str, known: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean {close[0]}?)" if close else ""


def check(module: Module, filename: str = "<script>") -> Program:
    """A :class:`Program` from a parsed file, or the first static error as a ScriptError."""
    if not module.defs:
        _Checker(filename, {}, {}).block(module.body, frozenset())
        return Program(filename, module.body)
    defs: dict[str, Def] = {}
    for i, d in enumerate(module.defs):
        if d.name in BUILTINS:
            raise ScriptError(
                f"def {d.name}: the name of a built-in function", d.line, d.column, filename
            )
        if d.name in defs:
            raise ScriptError(
                f"def {d.name} is defined twice (first at line {defs[d.name].line})",
                d.line,
                d.column,
                filename,
            )
        later = {x.name: x for x in module.defs[i:] if x.name not in defs}
        _Checker(filename, dict(defs), later, d.name).block(d.body, frozenset())
        defs[d.name] = d
    return Program(filename, module.defs[-1].body, defs)
