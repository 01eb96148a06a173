"""The task registry: each task package declares what it needs in its ``task`` module
(``services/<task>/task.py``: ``TASK = TaskSpec(...)``), so that ``stowbot up --task NAME``,
``stowbot run NAME`` and ``stowbot experiment NAME`` assemble it without naming it in code.

Adding a task: a package under ``services/`` with its flow and its ``task.py``, and a CLI module
with its ``run`` command (and ``experiment``, ``demo`` where it has them)."""

from __future__ import annotations

import functools
import importlib
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import services

DEFAULT_TASK = "tidyup"  # the main job (``stowbot demo``)
# Every stack has these: the router first, then the sim host (with its camera and LiDAR).
BASE_SERVICES = ("router", "sim")


@dataclass(kw_only=True, frozen=True)
class TaskSpec:
    name: str
    summary: str
    # The services its orchestrator needs besides the router and the sim host: each runs as
    # ``python -m services.<name>`` in ``stowbot up``, and the orchestrator watches them.
    services: tuple[str, ...]
    default_scene: str
    # The CLI module with its ``run`` command, and ``experiment`` / ``demo`` where it has them.
    cli: str

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ValueError(f"a task name is an identifier, got {self.name!r}")
        unknown = set(self.services) & set(BASE_SERVICES)
        if unknown:
            raise ValueError(f"{self.name}: {sorted(unknown)} are in every stack already")

    @property
    def required(self) -> tuple[str, ...]:
        """The services its orchestrator waits for and watches (the sim host included)."""
        return ("sim", *self.services)

    def cli_module(self) -> ModuleType:
        return importlib.import_module(self.cli)


@functools.cache
def tasks() -> dict[str, TaskSpec]:
    """The registered tasks by name: every ``services/<name>/task.py`` with its ``TASK``."""
    found: dict[str, TaskSpec] = {}
    # (Looked for as files: importing every package to ask would load them all, 1.2 s.)
    for path in sorted(p for root in services.__path__ for p in Path(root).glob("*/task.py")):
        name = path.parent.name
        module = f"services.{name}.task"
        spec = getattr(importlib.import_module(module), "TASK", None)
        if not isinstance(spec, TaskSpec) or spec.name != name:
            raise TypeError(f"{module}.TASK is not a TaskSpec named {name!r}")
        found[spec.name] = spec
    return dict(sorted(found.items()))


def task(name: str) -> TaskSpec:
    known = tasks()
    if name not in known:
        raise KeyError(f"unknown task {name!r}; registered: {', '.join(known) or 'none'}")
    return known[name]
