"""How a process joins the bus: a validated :class:`BusConfig`, turned into a Zenoh session.

Multicast scouting is always off: every session names its endpoints. The usual shape is one
router (``stowbot up`` starts it on ``tcp/127.0.0.1:7447``) and every service and CLI tool
connected to it; ``--connect tcp/HOST:PORT`` moves a service to another machine.
"""

from __future__ import annotations

import enum
import ipaddress
import json
import os
import re
import socket
from dataclasses import dataclass, field
from typing import Annotated

import typer
import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
CONNECT_ENV = "STOWBOT_CONNECT"

_ENDPOINT = re.compile(
    r"^(?P<proto>[a-z][a-z0-9+-]*)/(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):(?P<port>\d{1,5})$"
)


class Mode(enum.StrEnum):
    PEER = "peer"
    CLIENT = "client"
    ROUTER = "router"


class BusError(RuntimeError):
    """A Zenoh session could not be opened (bad config, nothing listening, port taken)."""


def check_endpoint(endpoint: str, *, listen: bool = False) -> str:
    """Return ``endpoint`` if it reads ``proto/host:port``; raise ValueError otherwise.

    Port 0 is allowed for a listener only (the OS picks a free port).
    """
    match = _ENDPOINT.match(endpoint)
    if match is None:
        raise ValueError(
            f"endpoint {endpoint!r} must look like proto/host:port, e.g. {DEFAULT_ENDPOINT}"
        )
    port = int(match["port"])
    if port > 65535 or (port == 0 and not listen):
        raise ValueError(f"endpoint {endpoint!r}: port must be in 1..65535")
    if listen and not _loopback(match["host"]):
        raise ValueError(
            f"listening on {endpoint!r} would open the bus to the network: anyone who reaches "
            "it could command the arm and the base and read the simulator's ground truth. "
            "stowbot has no secure mode yet (TLS with certificates, access control), so it "
            f"listens on loopback only (e.g. {DEFAULT_ENDPOINT}); reach it from another "
            "machine through a tunnel (ssh -L 7447:127.0.0.1:7447 HOST, then --connect "
            "tcp/127.0.0.1:7447 there)"
        )
    return endpoint


def _loopback(host: str) -> bool:
    """127.0.0.0/8, ::1 or localhost."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to anything


LEASE_MS = 1000


@dataclass(kw_only=True)
class BusConfig:
    """``mode``: peer (default), client or router. A router with no ``listen`` endpoint
    listens on :data:`DEFAULT_ENDPOINT`. When no router answers, a client fails at once, or
    keeps trying for ``connect_timeout_s`` if that is > 0 (a service started next to a
    starting router); a peer opens anyway and keeps retrying in the background.
    """

    mode: Mode = Mode.PEER
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    connect_timeout_s: float = 0.0

    def __post_init__(self) -> None:
        try:
            self.mode = Mode(self.mode)
        except ValueError:
            choices = ", ".join(m.value for m in Mode)
            raise ValueError(f"mode {self.mode!r} must be one of {choices}") from None
        self.connect = [check_endpoint(e) for e in self.connect]
        self.listen = [check_endpoint(e, listen=True) for e in self.listen]
        if self.mode is Mode.ROUTER and not self.listen:
            self.listen = [DEFAULT_ENDPOINT]
        if self.mode is Mode.CLIENT and not self.connect:
            raise ValueError("a client needs at least one connect endpoint")
        if self.connect_timeout_s < 0:
            raise ValueError(f"connect_timeout_s must be >= 0, got {self.connect_timeout_s}")

    def to_zenoh(self) -> zenoh.Config:
        cfg = zenoh.Config()
        cfg.insert_json5("mode", json.dumps(self.mode.value))
        cfg.insert_json5("scouting/multicast/enabled", "false")
        # With multicast off the scouting delay (500 ms by default) only slows every open.
        cfg.insert_json5("scouting/delay", "0")
        # Always explicit: Zenoh's default peer listener is tcp/[::]:0 on every interface.
        cfg.insert_json5("listen/endpoints", json.dumps(self.listen))
        cfg.insert_json5("connect/endpoints", json.dumps(self.connect))
        if self.connect_timeout_s > 0:
            cfg.insert_json5("connect/timeout_ms", str(round(self.connect_timeout_s * 1000)))
        # A killed process's session (and its liveliness tokens) is dropped after one lease
        # without keep-alives: 1 s instead of Zenoh's 10 s, so the orchestrator notices a
        # lost service within 2 s. Keep-alives come from Zenoh's own threads, not the GIL.
        cfg.insert_json5("transport/link/tx/lease", str(LEASE_MS))
        return cfg

    def describe(self) -> str:
        """``client -> tcp/127.0.0.1:7447`` for messages and logs."""
        parts = [self.mode.value]
        if self.connect:
            parts.append("-> " + ", ".join(self.connect))
        if self.listen:
            parts.append("listening on " + ", ".join(self.listen))
        return " ".join(parts)


def open_session(cfg: BusConfig) -> zenoh.Session:
    try:
        return zenoh.open(cfg.to_zenoh())
    except zenoh.ZError as exc:
        raise BusError(f"cannot open a Zenoh session ({cfg.describe()}): {exc}") from exc


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """``tcp/HOST:PORT`` with a port free right now (for routers of tests and benchmarks)."""
    with socket.socket() as s:
        s.bind((host, 0))
        return f"tcp/{host}:{s.getsockname()[1]}"


def default_connect() -> list[str]:
    """``$STOWBOT_CONNECT`` (endpoints separated by commas or spaces), else the local router."""
    raw = os.environ.get(CONNECT_ENV, "")
    endpoints = [e for e in re.split(r"[,\s]+", raw) if e]
    try:
        return [check_endpoint(e) for e in endpoints] or [DEFAULT_ENDPOINT]
    except ValueError as exc:
        raise ValueError(f"${CONNECT_ENV}: {exc}") from None


def from_cli(
    connect: list[str] | None,
    listen: list[str] | None = None,
    mode: Mode = Mode.CLIENT,
    connect_timeout_s: float = 0.0,
) -> BusConfig:
    """The BusConfig of a command that took :data:`ConnectOption` / :data:`ListenOption`.

    Without ``--connect`` a client or peer connects to :func:`default_connect`; a router
    connects to nothing unless told.
    """
    try:
        if not connect and mode is not Mode.ROUTER:
            connect = default_connect()
        return BusConfig(
            mode=mode,
            connect=list(connect or []),
            listen=list(listen or []),
            connect_timeout_s=connect_timeout_s,
        )
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from None


def _check_connect(values: list[str] | None) -> list[str] | None:
    return _check_all(values, listen=False)


def _check_listen(values: list[str] | None) -> list[str] | None:
    return _check_all(values, listen=True)


def _check_all(values: list[str] | None, *, listen: bool) -> list[str] | None:
    try:
        return [check_endpoint(v, listen=listen) for v in values or []] or None
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from None


ConnectOption = Annotated[
    list[str] | None,
    typer.Option(
        "--connect",
        metavar="PROTO/HOST:PORT",
        help=f"Zenoh endpoint to connect to, proto/host:port (repeatable). "
        f"Default: ${CONNECT_ENV} or {DEFAULT_ENDPOINT}.",
        callback=_check_connect,
        show_default=False,
    ),
]
ListenOption = Annotated[
    list[str] | None,
    typer.Option(
        "--listen",
        metavar="PROTO/HOST:PORT",
        help="Zenoh endpoint to listen on, proto/host:port (repeatable).",
        callback=_check_listen,
        show_default=False,
    ),
]
ModeOption = Annotated[Mode, typer.Option("--mode", help="Zenoh session mode.")]
