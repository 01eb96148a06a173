"""`stowbot up`: a Zenoh router and the services as separate processes, with a live status table.

Ctrl-C (or SIGTERM) stops them all: SIGINT to each, newest first, then SIGKILL for any still
running after a grace period. Each process logs to ``<log-dir>/<name>.log``.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import typer
import zenoh
from rich.console import Console, Group
from rich.live import Live
from rich.table import Table

from cli.errors import config_errors
from cli.status import alive_services, health_table
from services.bus.config import DEFAULT_ENDPOINT, BusConfig, Mode, check_endpoint, open_session
from services.world.spec import load_scene

console = Console()


@dataclass(kw_only=True)
class Proc:
    name: str
    argv: list[str]
    log_path: Path
    popen: subprocess.Popen | None = None

    def start(self) -> None:
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        log = self.log_path.open("wb")
        self.popen = subprocess.Popen(
            self.argv,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,  # Ctrl-C in this terminal reaches only `stowbot up`
        )
        log.close()

    @property
    def returncode(self) -> int | None:
        return None if self.popen is None else self.popen.poll()

    def state(self) -> str:
        rc = self.returncode
        return "[green]running[/]" if rc is None else f"[red]exited ({rc})[/]"

    def tail(self, lines: int = 15) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


def _python_module(module: str, *args: str) -> list[str]:
    return [sys.executable, "-m", module, *args]


def _processes(
    endpoint: str, scene: str, seed: int | None, rtf: float, log_dir: Path
) -> list[Proc]:
    sim_args = ["--scene", scene, "--realtime-factor", str(rtf), "--connect", endpoint]
    if seed is not None:
        sim_args += ["--seed", str(seed)]

    def proc(name: str, module: str, *args: str) -> Proc:
        return Proc(name=name, argv=_python_module(module, *args), log_path=log_dir / f"{name}.log")

    return [
        proc("router", "services.router", "--listen", endpoint),
        proc("sim", "services.sim", *sim_args),
        proc("perception", "services.perception", "--connect", endpoint),
        proc("packing", "services.packing", "--connect", endpoint),
        proc("arm", "services.arm", "--connect", endpoint),
        proc("posture", "services.posture", "--connect", endpoint),
    ]


def _wait_for_router(endpoint: str, timeout_s: float) -> zenoh.Session:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return open_session(BusConfig(mode=Mode.CLIENT, connect=[endpoint]))
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def _view(procs: list[Proc], session: zenoh.Session, endpoint: str) -> Group:
    table = Table(title="processes", title_justify="left")
    for col in ("process", "pid", "state", "log"):
        table.add_column(col)
    for p in procs:
        table.add_row(p.name, str(p.popen.pid if p.popen else "-"), p.state(), str(p.log_path))
    # The sim host answers health between renders: allow it more than one frame's time.
    services = alive_services(session, 0.5)
    return Group(
        table, health_table(session, services, endpoint, 1.5), "[dim]Ctrl-C stops everything[/]"
    )


def _stop_all(procs: list[Proc], grace_s: float = 30.0) -> None:
    """Newest first, one at a time: the router goes last, so the others can leave cleanly."""
    for p in reversed(procs):
        if p.popen is None:
            continue
        if p.returncode is None:
            p.popen.send_signal(signal.SIGINT)
        try:
            p.popen.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            p.popen.kill()
            p.popen.wait()


def up(
    scene: Annotated[str, typer.Option(help="Scene name or YAML path.")] = "home_tidyup",
    seed: Annotated[int | None, typer.Option(help="Layout seed (default: the scene's).")] = None,
    listen: Annotated[str, typer.Option(help="Router endpoint.")] = DEFAULT_ENDPOINT,
    realtime_factor: Annotated[
        float, typer.Option(help="Sim speed target; 0 = as fast as possible.")
    ] = 1.0,
    log_dir: Annotated[Path, typer.Option(help="Where each process logs.")] = Path("runs/up"),
    duration_s: Annotated[
        float, typer.Option(help="Stop by itself after this long (0 = until Ctrl-C).")
    ] = 0.0,
) -> None:
    """Start the Zenoh router and the services as separate processes; Ctrl-C stops all."""
    try:
        check_endpoint(listen, listen=True)
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--listen") from None
    with config_errors():
        load_scene(scene)  # fail here, with file/line/field, not inside a child process
    procs = _processes(listen, scene, seed, realtime_factor, log_dir)
    stop = {"now": False}
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    procs[0].start()
    session = None
    code = 0
    try:
        session = _wait_for_router(listen, 15.0)
        for p in procs[1:]:
            p.start()
        t0 = time.monotonic()
        with Live(_view(procs, session, listen), console=console, refresh_per_second=2) as live:
            while not stop["now"]:
                time.sleep(1.0)
                live.update(_view(procs, session, listen))
                dead = [p for p in procs if p.returncode is not None]
                if dead:
                    for p in dead:
                        console.print(
                            f"[red]{p.name} exited with code {p.returncode}[/]; last log lines:"
                        )
                        console.print(p.tail(), markup=False, highlight=False)
                    code = 1
                    break
                if duration_s and time.monotonic() - t0 >= duration_s:
                    break
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        console.print("stopping…")
        if session is not None:
            session.close()
        _stop_all(procs)
        for p in procs:
            console.print(f"  {p.name}: exit code {p.returncode}")
    raise typer.Exit(code)


def demo(
    out: Annotated[Path, typer.Option(help="The run folder.")] = Path("runs/demo"),
) -> None:
    """The main job on the default scene: the tidy-up run on home_tidyup, with its report."""
    from cli.run import print_summary, run_tidyup
    from services.tidyup.flow import System

    record = run_tidyup(
        scene="home_tidyup",
        seed=None,
        objects=None,
        trials=1,
        system=System.PROPOSED,
        out=out,
        realtime_factor=1.0,
    )
    print_summary(record)
    console.print(f"demo done: the report is {record.directory / 'report.md'}")
