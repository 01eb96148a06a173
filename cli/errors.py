"""How CLI commands report a bad config (one red line naming file, line and field), an
unusable certificate folder or a refused input: exit 2."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape

from services.common.yamlio import ConfigError
from services.security.certs import CertError

err_console = Console(stderr=True)


def refused(problem: str, unchanged: Path | None = None) -> typer.Exit:
    """Print ``problem`` as one red error line (as written: not read as console markup),
    saying that the file ``unchanged`` was left as it was; returns the exit to raise."""
    tail = f"; {escape(str(unchanged))} is unchanged" if unchanged is not None else ""
    err_console.print(
        f"[bold red]error:[/] {escape(problem)}{tail}", highlight=False, soft_wrap=True
    )
    return typer.Exit(2)


@contextmanager
def config_errors() -> Iterator[None]:
    try:
        yield
    except (ConfigError, CertError) as exc:
        raise refused(str(exc)) from None
