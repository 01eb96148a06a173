"""Where operator files (tray sizes, CLIP prompt pairs, shelf layouts) are read and
edited: where the operator is, not inside the installed package.

In use: the path the environment variable names; else the current folder's copy (its
``layouts/trays.yaml``, its ``prompts/``) when it has one; else the shipped one. An edit goes
to the file in use, except the shipped one seen from another folder: then the current
folder's copy is made from it first, and the edit goes there (commands run in that folder
read it from then on).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path


def in_use(env: str, relative: str, shipped: Path) -> Path:
    """The operator file or folder in use (see the module's docstring)."""
    if value := os.environ.get(env):
        return Path(value)
    local = Path.cwd() / relative
    return local if local.exists() else shipped


def for_editing(path: Path, relative: str, shipped: Path) -> tuple[Path, bool]:
    """Where an edit of ``path`` (the file or folder in use) is written, and whether the
    current folder's copy was made from the shipped one for it."""
    local = Path.cwd() / relative
    if path.resolve() != shipped.resolve() or local.resolve() == shipped.resolve():
        return path, False
    if local.exists():
        return local, False
    local.parent.mkdir(parents=True, exist_ok=True)
    if shipped.is_dir():
        shutil.copytree(shipped, local, ignore=shutil.ignore_patterns("*.bak"))
    else:
        shutil.copy2(shipped, local)
    return local, True
