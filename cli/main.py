"""stowbot operator CLI: one Typer app that joins one module per command group."""

from __future__ import annotations

import typer

from cli import (
    arm,
    bench,
    bus,
    calibrate,
    experiment,
    layout,
    pack,
    perceive,
    prompts,
    run,
    scene,
    security,
    sim,
    status,
    tray,
    up,
)
from services.task.registry import DEFAULT_TASK, task

app = typer.Typer(
    name="stowbot",
    help="stowbot: mobile-manipulation services on a Zenoh bus in a SAPIEN scene.",
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
)


def _version(value: bool) -> None:
    if value:
        from importlib.metadata import version

        typer.echo(f"stowbot {version('stowbot')}")
        raise typer.Exit()


@app.callback()
def main(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """Operator CLI."""


app.add_typer(scene.app, name="scene", help="List, inspect and render scenes.")
app.add_typer(sim.app, name="sim", help="Pause, step, resume or reset the running sim host.")
app.add_typer(bus.app, name="bus", help="Look at the bus.")
app.add_typer(
    prompts.app, name="prompts", help="CLIP prompt pairs per object category (human in the loop)."
)
app.add_typer(tray.app, name="tray", help="Tray sizes (layouts/trays.yaml).")
app.add_typer(layout.app, name="layout", help="Shelf layouts (layouts/shelves.yaml).")
app.add_typer(perceive.app, name="perceive", help="Run tidy-up perception on a rendered scene.")
app.add_typer(experiment.app, name="experiment", help="Rerun the papers' experiments.")
app.add_typer(run.app, name="run", help="Run a task end to end in the sim (scored).")
app.add_typer(bench.app, name="bench", help="Benchmarks that print figures.")
app.add_typer(arm.app, name="arm", help="Run URScript programs on the sim robot's arm.")
app.add_typer(security.certs_app, name="certs", help="Certificates of secure mode.")
app.add_typer(security.security_app, name="security", help="Prove what secure mode enforces.")
app.command("status")(status.status)
app.command("up")(up.up)
app.command("demo")(task(DEFAULT_TASK).cli_module().demo)
app.command("pack")(pack.pack)
app.command("calibrate")(calibrate.calibrate)
