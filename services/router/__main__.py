"""``python -m services.router``: a Zenoh router, with liveliness and health like any service."""

from __future__ import annotations

import logging

import typer

from services.bus.config import ConnectOption, ListenOption, Mode, from_cli
from services.bus.service import Service

app = typer.Typer(add_completion=False)


@app.command()
def main(
    listen: ListenOption = None, connect: ConnectOption = None, log_level: str = "INFO"
) -> None:
    logging.basicConfig(
        level=log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    bus = from_cli(connect, listen, Mode.ROUTER)
    Service("router", bus=bus).run_forever()


if __name__ == "__main__":
    app()
