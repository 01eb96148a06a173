"""``python -m services.arm``: the arm-control service process."""

from __future__ import annotations

import logging

import typer

from services.arm.service import ArmService
from services.bus.config import ConnectOption, from_cli

app = typer.Typer(add_completion=False)


@app.command()
def main(connect: ConnectOption = None, log_level: str = "INFO") -> None:
    logging.basicConfig(
        level=log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    ArmService(bus=from_cli(connect, connect_timeout_s=10.0)).run_forever()


if __name__ == "__main__":
    app()
