"""``python -m services.perception``: the perception service process."""

from __future__ import annotations

import logging

import typer

from services.bus.config import ConnectOption, from_cli
from services.perception.service import PerceptionService

app = typer.Typer(add_completion=False)


@app.command()
def main(connect: ConnectOption = None, log_level: str = "INFO") -> None:
    logging.basicConfig(
        level=log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    PerceptionService(bus=from_cli(connect, connect_timeout_s=10.0)).run_forever()


if __name__ == "__main__":
    app()
