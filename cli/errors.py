"""How CLI commands report a bad config (one red line naming file, line and field) or an
unusable certificate folder: exit 2."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import typer
from rich.console import Console
from rich.markup import escape

from services.common.yamlio import ConfigError
from services.security.certs import CertError

err_console = Console(stderr=True)


@contextmanager
def config_errors() -> Iterator[None]:
    try:
        yield
    except (ConfigError, CertError) as exc:
        err_console.print(
            f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True
        )
        raise typer.Exit(2) from None
