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


# The C parser where PyYAML has it (libyaml): the scene and layout files parse in ~6 ms with
# it; walking the tree and re-serialising each scalar to load it took ~150 ms.
# Dates and times stay the text they are written as (a schema parses the ones it names, with
# its own error): YAML 1.1 would turn `2026-12-17` into a date that no str field takes.
class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    pass


_Loader.add_constructor("tag:yaml.org,2002:timestamp", yaml.SafeLoader.construct_yaml_str)
_LOADER = _Loader


def _index(node: yaml.Node, path: tuple, lines: dict[tuple, int], name: str) -> None:
    """The line of every key (its own line) and list item under ``node`` by path; a key
    given twice in one mapping is an error that names it by its full path."""
    if isinstance(node, yaml.MappingNode):
        seen: set[str] = set()
        for key_node, value_node in node.value:
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else str(key_node)
            line = key_node.start_mark.line + 1
            if key in seen:
                raise ConfigError(name, line, _dotted((*path, key)), "duplicate key")
            seen.add(key)
            lines[(*path, key)] = line
            _index(value_node, (*path, key), lines, name)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            lines[(*path, i)] = item.start_mark.line + 1
            _index(item, (*path, i), lines, name)


def parse_with_lines(text: str, name: str) -> tuple[Any, dict[tuple, int]]:
    """Parse YAML text; return plain data and a map from key path to line number."""
    loader = _LOADER(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None, {}
        lines: dict[tuple, int] = {(): node.start_mark.line + 1}
        _index(node, (), lines, name)
        return loader.construct_document(node), lines
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark else None
        raise ConfigError(
            name, line, None, f"not valid YAML: {getattr(exc, 'problem', exc)}"
        ) from exc
    finally:
        loader.dispose()


_PATH_TOKEN = re.compile(r"\.([A-Za-z_][\w\-]*)|\[(\d+)\]|\[\"?([^\]\"]+)\"?\]")
ELIDED = "..."  # msgspec's stand-in for a mapping's key in an error path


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


def _elided_keys(data: Any, type_: type, path: tuple) -> tuple:
    """msgspec writes a mapping's key as ``[...]`` in its error paths; find which key of
    each such mapping the error is in by converting with that mapping cut to one entry."""
    if ELIDED not in path:
        return path
    i = path.index(ELIDED)
    holder: Any = data
    for p in path[:i]:
        holder = holder[p]
    if not isinstance(holder, dict):
        return path[:i]
    for key in holder:
        trial = _with_only(data, path[:i], key)
        try:
            msgspec.convert(trial, type_, strict=False)
        except msgspec.ValidationError:
            return _elided_keys(data, type_, (*path[:i], key, *path[i + 1 :]))
    return path[:i]


def _with_only(data: Any, path: tuple, key: Any) -> Any:
    """A copy of ``data`` whose mapping at ``path`` holds only ``key``."""
    if not path:
        return {key: data[key]}
    head, rest = path[0], path[1:]
    copy = dict(data) if isinstance(data, dict) else list(data)
    copy[head] = _with_only(data[head], rest, key)
    return copy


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
            path = _elided_keys(data, type_, _split_msgspec_path(m.group(2) or m.group(1)))
            problem = msg[: m.start()] + (" (a key)" if m.group(2) else "")
            unknown = re.match(r"Object contains unknown field `([^`]+)`", problem)
            if unknown:
                path = (*path, unknown.group(1))
            empty = re.match(r"Expected `([^`]+)`, got `null`", problem)
            if empty:
                problem = f"has no value (expected {empty.group(1)})"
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


def yaml_number(v: float) -> str:
    """Shortest text that reads back as the same float (integers without a decimal point),
    for files written line by line."""
    return str(int(v)) if float(v).is_integer() else repr(float(v))
