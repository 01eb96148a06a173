"""The base of every stowbot service: a name on the bus, a liveliness token, a health queryable.

A subclass declares its subscriptions and queryables in :meth:`Service.on_start` (the token
is declared after it, so a service that is seen alive is ready) and releases its own
resources in :meth:`Service.on_stop`. A service runs on a session it is given (tests and
``--in-process`` share one) or opens its own from a :class:`BusConfig` and closes it on stop.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from collections.abc import Callable
from types import FrameType, TracebackType
from typing import Protocol, Self, TypeVar

import zenoh

from services.bus import codec, keys, rpc
from services.bus.codec import DecodeError, Message
from services.bus.config import BusConfig, default_connect, open_session
from services.bus.messages import Health, HealthRequest
from services.bus.rpc import Stats

log = logging.getLogger(__name__)

M = TypeVar("M", bound=Message)
Req = TypeVar("Req", bound=Message)
InfoValue = str | int | float | bool


class _Undeclarable(Protocol):
    def undeclare(self) -> None: ...


_E = TypeVar("_E", bound=_Undeclarable)


class Service:
    def __init__(
        self,
        name: str,
        *,
        robot: str = keys.DEFAULT_ROBOT,
        session: zenoh.Session | None = None,
        bus: BusConfig | None = None,
    ) -> None:
        """Give ``session`` (shared, left open on stop) or ``bus`` (opened on start, closed on
        stop); with neither, a peer connected to :func:`default_connect`."""
        if session is not None and bus is not None:
            raise ValueError("give a Service either a session or a BusConfig, not both")
        self.name = name
        self.robot = robot
        self.alive_key = keys.alive(name, robot)
        self.health_key = keys.health(name, robot)
        self.stats = Stats()
        self._bus = bus if bus is not None else BusConfig(connect=default_connect())
        self._session = session
        self._owns_session = session is None
        self._lock = threading.Lock()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._declared: list[_Undeclarable] = []
        self._token: zenoh.LivelinessToken | None = None
        self._started_at: float | None = None
        self._stopped = False

    # --- lifecycle ------------------------------------------------------------------------
    def on_start(self) -> None:
        """Declare subscriptions and queryables here."""

    def on_stop(self) -> None:
        """Stop threads, release resources; runs before subscriptions and queryables go."""

    def health_info(self) -> dict[str, InfoValue]:
        """Service-specific figures for ``stowbot status``."""
        return {}

    @property
    def session(self) -> zenoh.Session:
        if self._session is None:
            raise RuntimeError(f"service {self.name!r} is not started")
        return self._session

    def start(self) -> Self:
        with self._lock:
            if self._stopped:
                raise RuntimeError(f"service {self.name!r} was stopped; make a new one")
            if self._started_at is not None:
                return self
            if self._session is None:
                self._session = open_session(self._bus)
            self._started_at = time.monotonic()
        try:
            self.on_start()
            self._declared.append(
                rpc.serve(self.session, self.health_key, HealthRequest, self._health)
            )
            self._token = self.session.liveliness().declare_token(self.alive_key)
        except BaseException:
            self.stop()
            raise
        log.info("%s started (%s)", self.alive_key, self._describe_bus())
        return self

    def stop(self) -> None:
        """Withdraw the liveliness token, run on_stop(), undeclare the rest; idempotent."""
        with self._lock:
            if self._stopped:
                return
            self._stopped = True
            started = self._started_at is not None
        if self._token is not None:
            _undeclare(self._token)
        if started:
            try:
                self.on_stop()
            except Exception:
                log.exception("%s: on_stop failed", self.name)
        for entity in [*reversed(self._declared), *self._publishers.values()]:
            _undeclare(entity)
        self._declared.clear()
        self._publishers.clear()
        if self._owns_session and self._session is not None:
            self._session.close()
        log.info("%s stopped", self.alive_key)

    def run_forever(self, stop_event: threading.Event | None = None) -> None:
        """Start, block until SIGINT/SIGTERM (or ``stop_event``), then stop.

        Signal handlers are installed only when called from the main thread.
        """
        event = stop_event or threading.Event()
        restore = _on_signals(event)
        try:
            self.start()
            # A timed wait: a signal that lands on one of Zenoh's threads does not interrupt
            # an untimed wait, and Python runs its handler only once the main thread wakes.
            while not event.wait(0.1):
                pass
        finally:
            self.stop()
            restore()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    # --- bus helpers ----------------------------------------------------------------------
    def publish(self, key: str, msg: Message) -> None:
        """Put ``msg`` on ``key`` (publisher declared once per key). Dropped after stop()."""
        with self._lock:
            if self._stopped:
                return
            publisher = self._publishers.get(key)
            if publisher is None:
                publisher = self._publishers[key] = self.session.declare_publisher(key)
        publisher.put(codec.encode(msg))
        self.stats.add_out()

    def subscribe(
        self, key: str, type_: type[M], callback: Callable[[M], None]
    ) -> zenoh.Subscriber:
        """Call ``callback(msg)`` for each sample on ``key`` that decodes as ``type_``.

        An undecodable sample is counted and dropped; a callback exception is logged.
        """

        def on_sample(sample: zenoh.Sample) -> None:
            self.stats.add_in()
            try:
                msg = codec.decode(sample.payload.to_bytes(), type_)
            except DecodeError as exc:
                self.stats.add_decode_error(str(sample.key_expr), exc)
                return
            try:
                callback(msg)
            except Exception:
                log.exception("%s: callback for %s failed", self.name, sample.key_expr)

        return self._track(self.session.declare_subscriber(key, on_sample))

    def serve(
        self, key: str, request_type: type[Req], handler: rpc.Handler[Req]
    ) -> zenoh.Queryable:
        """Answer queries on ``key`` in Zenoh's callback thread (see :func:`rpc.serve`)."""
        return self._track(rpc.serve(self.session, key, request_type, handler, self.stats))

    def serve_queued(
        self, key: str, request_type: type[Req], handler: rpc.Handler[Req]
    ) -> rpc.QueuedServer[Req]:
        """Answer queries on ``key`` when the owner thread calls ``poll()`` on the result."""
        return self._track(rpc.QueuedServer(self.session, key, request_type, handler, self.stats))

    # --- internals ------------------------------------------------------------------------
    def _track(self, entity: _E) -> _E:
        self._declared.append(entity)
        return entity

    def _health(self, _request: HealthRequest) -> Health:
        return Health(
            service=self.name,
            robot=self.robot,
            pid=os.getpid(),
            uptime_s=time.monotonic() - (self._started_at or time.monotonic()),
            msgs_in=self.stats.msgs_in,
            msgs_out=self.stats.msgs_out,
            decode_errors=self.stats.decode_errors,
            info=self.health_info(),
        )

    def _describe_bus(self) -> str:
        return self._bus.describe() if self._owns_session else "shared session"


def _undeclare(entity: _Undeclarable) -> None:
    try:
        entity.undeclare()
    except zenoh.ZError as exc:
        log.debug("undeclare failed: %s", exc)


def _on_signals(event: threading.Event) -> Callable[[], None]:
    """Set ``event`` on SIGINT/SIGTERM; return a function that restores the old handlers."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def handler(signum: int, _frame: FrameType | None) -> None:
        log.info("received %s, stopping", signal.Signals(signum).name)
        event.set()

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}

    def restore() -> None:
        for sig, old in previous.items():
            signal.signal(sig, old)

    return restore
