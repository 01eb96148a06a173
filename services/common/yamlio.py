"""YAML files in, typed configs out, with errors that name file, line and field.

``load_typed(path, Type)`` parses YAML keeping each node's line, converts the plain data to a
msgspec Struct (which runs each Struct's ``__post_init__`` checks) and, when validation fails,
maps msgspec's path (``$.objects[2].size_m``) back to the line of that node in the file.
``atomic_write_text`` writes via a temporary file in the same folder and an ``os.replace``.
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import msgspec
import yaml

T = TypeVar("T")


class FieldProblem(ValueError):
    """Raised by a cross-field check given to :func:`load_typed`; ``path`` locates the field."""

    def __init__(self, path: tuple, problem: str):
        self.path = path
        super().__init__(problem)


class ConfigError(ValueError):
    """A config file that cannot be used. ``str()`` reads 'file:line: field: problem'."""

    def __init__(self, path: Path | str, line: int | None, field: str | None, problem: str):
        self.path, self.line, self.field, self.problem = Path(path), line, field, problem
        where = f"{self.path}:{line}" if line else f"{self.path}"
        what = f" field '{field}':" if field else ""
        super().__init__(f"{where}:{what} {problem}")


def _plain(node: yaml.Node, lines: dict[tuple, int], path: tuple) -> Any:
    lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = yaml.safe_load(yaml.serialize(key_node))
            if key in out:
                raise ConfigError(
                    key_node.start_mark.name,
                    key_node.start_mark.line + 1,
                    str(key),
                    "duplicate key",
                )
            out[key] = _plain(value_node, lines, (*path, key))
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_plain(n, lines, (*path, i)) for i, n in enumerate(node.value)]
    return yaml.safe_load(yaml.serialize(node))


def parse_with_lines(text: str, name: str) -> tuple[Any, dict[tuple, int]]:
    """Parse YAML text; return plain data and a map from key path to line number."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark else None
        raise ConfigError(
            name, line, None, f"not valid YAML: {getattr(exc, 'problem', exc)}"
        ) from exc
    lines: dict[tuple, int] = {}
    if node is None:
        return None, lines
    return _plain(node, lines, ()), lines


_PATH_TOKEN = re.compile(r"\.([A-Za-z_][\w\-]*)|\[(\d+)\]|\[\"?([^\]\"]+)\"?\]")


def _split_msgspec_path(path: str) -> tuple:
    out: list[Any] = []
    for m in _PATH_TOKEN.finditer(path.removeprefix("$")):
        if m.group(1) is not None:
            out.append(m.group(1))
        elif m.group(2) is not None:
            out.append(int(m.group(2)))
        else:
            out.append(m.group(3))
    return tuple(out)


def _line_for(lines: dict[tuple, int], path: tuple) -> int | None:
    while path and path not in lines:
        path = path[:-1]
    return lines.get(path)


def _dotted(path: tuple) -> str:
    s = ""
    for p in path:
        s += f"[{p}]" if isinstance(p, int) else (f".{p}" if s else str(p))
    return s


def convert_typed(data: Any, type_: type[T], name: str, lines: dict[tuple, int]) -> T:
    """msgspec.convert with errors located in the file: msgspec's own path, extended by the
    path of a :class:`FieldProblem` raised in a Struct's ``__post_init__``."""
    try:
        return msgspec.convert(data, type_, strict=False)
    except msgspec.ValidationError as exc:
        msg = str(exc)
        m = re.search(r" - at `(key|\$[^`]*)`(?: in `(\$[^`]*)`)?$", msg)
        path: tuple = ()
        problem = msg
        if m:
            path = _split_msgspec_path(m.group(2) or m.group(1))
            problem = msg[: m.start()] + (" (a key)" if m.group(2) else "")
            unknown = re.match(r"Object contains unknown field `([^`]+)`", problem)
            if unknown:
                path = (*path, unknown.group(1))
        if isinstance(exc.__cause__, FieldProblem):
            path = (*path, *exc.__cause__.path)
            problem = str(exc.__cause__)
        raise ConfigError(name, _line_for(lines, path), _dotted(path) or None, problem) from exc


def load_typed(path: Path | str, type_: type[T], check: Callable[[T], None] | None = None) -> T:
    """Read a YAML file as ``type_`` or raise ConfigError naming file, line and field.

    ``check`` runs cross-file checks on the result and raises FieldProblem to locate a field.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(path, None, None, f"cannot read: {exc.strerror}") from exc
    data, lines = parse_with_lines(text, str(path))
    if data is None:
        raise ConfigError(path, None, None, "file is empty")
    result = convert_typed(data, type_, str(path), lines)
    if check is not None:
        try:
            check(result)
        except FieldProblem as exc:
            raise ConfigError(
                path, _line_for(lines, exc.path), _dotted(exc.path), str(exc)
            ) from exc
    return result


def atomic_write_text(path: Path | str, text: str, backup: bool = False) -> None:
    """Write ``text`` to ``path`` so that readers see the old or the new file, never half."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if backup and path.exists():
        bak = path.with_suffix(path.suffix + ".bak")
        bak.write_bytes(path.read_bytes())
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
