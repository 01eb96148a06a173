"""The processes of a stack: a Zenoh router, the sim host and the services a task needs, each
a ``python -m services.<name>`` child with its own log; started in order, stopped newest first."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import zenoh

from services.bus.config import BusConfig, Mode, open_session
from services.task.registry import TaskSpec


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


def processes(
    task: TaskSpec, endpoint: str, scene: str, seed: int | None, rtf: float, log_dir: Path
) -> list[Proc]:
    """The router, the sim host and the services ``task`` needs, in start order."""
    sim_args = ["--scene", scene, "--realtime-factor", str(rtf), "--connect", endpoint]
    if seed is not None:
        sim_args += ["--seed", str(seed)]

    def proc(name: str, module: str, *args: str) -> Proc:
        return Proc(name=name, argv=_python_module(module, *args), log_path=log_dir / f"{name}.log")

    return [
        proc("router", "services.router", "--listen", endpoint),
        proc("sim", "services.sim", *sim_args),
        *(proc(name, f"services.{name}", "--connect", endpoint) for name in task.services),
    ]


def wait_for_router(endpoint: str, timeout_s: float) -> zenoh.Session:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return open_session(BusConfig(mode=Mode.CLIENT, connect=[endpoint]))
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def stop_all(procs: list[Proc], grace_s: float = 30.0) -> None:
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
