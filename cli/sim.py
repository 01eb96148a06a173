"""`stowbot sim status | pause | resume | step N | reset [--seed S]`: drive the sim host's clock."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from cli.bus import cli_session
from services.bus import keys
from services.bus.config import ConnectOption
from services.bus.messages import SimCommand, SimOp, SimStatus
from services.bus.rpc import RpcError, call

app = typer.Typer(no_args_is_help=True)
console = Console()


def _send(cmd: SimCommand, connect: list[str] | None, timeout_s: float = 30.0) -> None:
    with cli_session(connect, console) as session:
        try:
            st = call(session, keys.SIM_CONTROL, cmd, SimStatus, timeout_s=timeout_s)
        except RpcError as exc:
            console.print(f"[red]error:[/] {escape(str(exc))}")
            raise typer.Exit(1) from None
    state = "paused" if st.paused else "running"
    cameras, lidars = ", ".join(st.cameras) or "-", ", ".join(st.lidars) or "-"
    console.print(
        f"{st.scene} (seed {st.seed}): {state}, t = {st.sim_time_s:.3f} s, step {st.step} "
        f"at {st.physics_hz:g} Hz; cameras {cameras}; lidars {lidars}"
    )


@app.command()
def status(connect: ConnectOption = None) -> None:
    """Print the sim host's scene, clock and sensors."""
    _send(SimCommand(op=SimOp.STATUS), connect)


@app.command()
def pause(connect: ConnectOption = None) -> None:
    """Pause physics (sensors still answer capture requests)."""
    _send(SimCommand(op=SimOp.PAUSE), connect)


@app.command()
def resume(connect: ConnectOption = None) -> None:
    """Resume physics."""
    _send(SimCommand(op=SimOp.RESUME), connect)


@app.command()
def step(
    steps: Annotated[
        int, typer.Argument(min=1, max=1_000_000, help="Physics steps to advance.")
    ] = 1,
    connect: ConnectOption = None,
) -> None:
    """Advance a paused sim by N physics steps."""
    _send(SimCommand(op=SimOp.STEP, steps=steps), connect)


@app.command()
def reset(
    seed: Annotated[int | None, typer.Option(help="New layout seed (default: keep).")] = None,
    connect: ConnectOption = None,
) -> None:
    """Rebuild the scene (same seed, or a new one)."""
    _send(SimCommand(op=SimOp.RESET, seed=seed), connect)
