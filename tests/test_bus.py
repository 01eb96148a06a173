"""The bus plumbing on real Zenoh sessions: config, Service, request/reply, CLI tools."""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import msgspec
import numpy as np
import pytest
import typer
import zenoh
from click.testing import Result
from typer.testing import CliRunner

from cli.main import app
from services.bus import codec, keys, rpc
from services.bus.codec import DecodeError, NDArray
from services.bus.config import (
    CONNECT_ENV,
    DEFAULT_ENDPOINT,
    BusConfig,
    BusError,
    ConnectOption,
    ListenOption,
    Mode,
    ModeOption,
    check_endpoint,
    default_connect,
    from_cli,
    open_session,
)
from services.bus.messages import (
    Ack,
    ErrorReply,
    Header,
    Health,
    HealthRequest,
    JointTargets,
    LidarScan,
)
from services.bus.sensor import SensorService
from services.bus.service import Service

REPO = Path(__file__).resolve().parents[1]
KEY = "stowbot/test/thing"


def wait_for(predicate: Callable[[], bool], timeout_s: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


def scan(n: int = 8) -> LidarScan:
    return LidarScan(
        header=Header(stamp_s=1.5, seq=3),
        lidar="base",
        angle_min_rad=-1.0,
        angle_increment_rad=0.25,
        range_min_m=0.05,
        range_max_m=10.0,
        ranges_m=NDArray.of(np.linspace(1, 2, n, dtype=np.float32)),
        lidar_to_world=NDArray.of(np.eye(4)),
    )


@pytest.fixture
def service(bus_session: zenoh.Session) -> Iterator[Service]:
    with Service("probe", session=bus_session) as svc:
        yield svc


def liveliness_events(session: zenoh.Session) -> tuple[queue.Queue, zenoh.Subscriber]:
    events: queue.Queue[tuple[zenoh.SampleKind, str]] = queue.Queue()
    sub = session.liveliness().declare_subscriber(
        keys.ALL_ALIVE, lambda s: events.put((s.kind, str(s.key_expr))), history=True
    )
    return events, sub


def test_arm_skills_are_named_in_keys_only() -> None:
    assert keys.arm_skill("effector", "robot1") == "stowbot/robot1/arm/effector"
    with pytest.raises(ValueError, match="no arm skill 'gripper'"):
        keys.arm_skill("gripper")


# --- config -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "endpoint",
    ["127.0.0.1:7447", "tcp/127.0.0.1", "tcp/:7447", "tcp/127.0.0.1:99999", "tcp/127.0.0.1:0"],
    ids=["no-proto", "no-port", "no-host", "port-too-big", "port-zero"],
)
def test_malformed_connect_endpoint_is_rejected(endpoint: str) -> None:
    with pytest.raises(ValueError, match=r"proto/host:port|port must be"):
        BusConfig(connect=[endpoint])


def test_router_listens_on_localhost_7447_by_default() -> None:
    cfg = BusConfig(mode="router")
    assert cfg.mode is Mode.ROUTER
    assert cfg.listen == [DEFAULT_ENDPOINT]


@pytest.mark.parametrize(
    "kwargs, problem",
    [({"mode": "client"}, "connect endpoint"), ({"mode": "bridge"}, "must be one of")],
    ids=["client-without-connect", "unknown-mode"],
)
def test_invalid_config_is_rejected(kwargs: dict, problem: str) -> None:
    with pytest.raises(ValueError, match=problem):
        BusConfig(**kwargs)


def test_zenoh_config_has_multicast_off_and_explicit_listeners() -> None:
    cfg = BusConfig(connect=[DEFAULT_ENDPOINT]).to_zenoh()
    assert cfg.get_json("scouting/multicast/enabled") == "false"
    assert cfg.get_json("listen/endpoints") == "[]"
    assert cfg.get_json("connect/endpoints") == f'["{DEFAULT_ENDPOINT}"]'


@pytest.mark.parametrize(
    "env, expected",
    [
        (None, [DEFAULT_ENDPOINT]),
        ("tcp/10.0.0.2:7447", ["tcp/10.0.0.2:7447"]),
        ("tcp/a:1, tcp/b:2", ["tcp/a:1", "tcp/b:2"]),
    ],
    ids=["unset", "one", "two"],
)
def test_default_connect_reads_env(
    monkeypatch: pytest.MonkeyPatch, env: str | None, expected: list[str]
) -> None:
    if env is None:
        monkeypatch.delenv(CONNECT_ENV, raising=False)
    else:
        monkeypatch.setenv(CONNECT_ENV, env)
    assert default_connect() == expected


def test_open_session_without_router_names_the_endpoint(unused_endpoint: str) -> None:
    with pytest.raises(BusError, match=unused_endpoint):
        open_session(BusConfig(mode="client", connect=[unused_endpoint]))


def test_client_with_connect_timeout_waits_for_a_late_router(unused_endpoint: str) -> None:
    routers: list[zenoh.Session] = []
    late = threading.Timer(
        0.2,
        lambda: routers.append(open_session(BusConfig(mode="router", listen=[unused_endpoint]))),
    )
    late.start()
    try:
        client = open_session(
            BusConfig(mode="client", connect=[unused_endpoint], connect_timeout_s=5)
        )
        assert [str(z) for z in client.info.routers_zid()] == [str(routers[0].zid())]
        client.close()
    finally:
        late.join()
        for router in routers:
            router.close()


@pytest.mark.parametrize(
    "args, expected",
    [
        ([], BusConfig(mode="client", connect=[DEFAULT_ENDPOINT])),
        (["--mode", "router"], BusConfig(mode="router")),
        (
            ["--mode", "peer", "--connect", "tcp/10.0.0.2:7447", "--listen", "tcp/127.0.0.2:0"],
            BusConfig(connect=["tcp/10.0.0.2:7447"], listen=["tcp/127.0.0.2:0"]),
        ),
    ],
    ids=["defaults", "router", "peer-connect-listen"],
)
def test_cli_options_make_a_bus_config(
    monkeypatch: pytest.MonkeyPatch, args: list[str], expected: BusConfig
) -> None:
    monkeypatch.delenv(CONNECT_ENV, raising=False)
    made: list[BusConfig] = []
    tool = typer.Typer()

    @tool.command()
    def main(
        connect: ConnectOption = None, listen: ListenOption = None, mode: ModeOption = Mode.CLIENT
    ) -> None:
        made.append(from_cli(connect, listen, mode))

    result = CliRunner().invoke(tool, args)
    assert result.exit_code == 0, result.output
    assert made == [expected]


def test_cli_option_rejects_a_malformed_endpoint() -> None:
    tool = typer.Typer()

    @tool.command()
    def main(listen: ListenOption = None) -> None:
        raise AssertionError("not reached")

    result = CliRunner().invoke(tool, ["--listen", "localhost"], env={"COLUMNS": "200"})
    assert result.exit_code == 2
    assert "must look like proto/host:port" in result.output


# --- pub/sub ------------------------------------------------------------------------------
def test_pubsub_delivers_typed_message(service: Service) -> None:
    got: queue.Queue[LidarScan] = queue.Queue()
    service.subscribe(KEY, LidarScan, got.put)
    service.publish(KEY, scan())
    msg = got.get(timeout=2)
    assert msg == scan()
    np.testing.assert_array_equal(msg.ranges_m.numpy(), scan().ranges_m.numpy())


def _raw(msg: codec.Message, **patch: dict[str, object]) -> bytes:
    plain = msgspec.msgpack.decode(codec.encode(msg))
    for field, change in patch.items():
        plain[field] = {**plain[field], **change}
    return msgspec.msgpack.encode(plain)


@pytest.mark.parametrize(
    "payload",
    [
        b"\xc1 not msgpack",
        codec.encode(Ack(detail="x")),
        _raw(scan(), ranges_m={"data": b"\0" * 3}),
        _raw(scan(), ranges_m={"dtype": "float16", "data": b"\0" * 16}),
        _raw(scan(), lidar_to_world={"shape": [3, 3], "data": b"\0" * 72}),
    ],
    ids=["garbage", "other-type", "short-array", "bad-dtype", "failed-check"],
)
def test_malformed_payload_is_counted_and_dropped(
    service: Service, bus_session: zenoh.Session, payload: bytes
) -> None:
    got: queue.Queue[LidarScan] = queue.Queue()
    service.subscribe(KEY, LidarScan, got.put)
    bus_session.put(KEY, payload)
    service.publish(KEY, scan())
    assert got.get(timeout=2) == scan()
    assert service.stats.decode_errors == 1
    assert got.empty()


def test_decode_warnings_are_rate_limited(
    service: Service, bus_session: zenoh.Session, caplog: pytest.LogCaptureFixture
) -> None:
    service.subscribe(KEY, LidarScan, lambda _: None)
    with caplog.at_level(logging.WARNING, logger="services.bus.rpc"):
        for _ in range(5):
            bus_session.put(KEY, b"junk")
        assert wait_for(lambda: service.stats.decode_errors == 5)
    assert [r.message.count("undecodable") for r in caplog.records] == [1]


def test_callback_exception_is_logged_and_not_fatal(
    service: Service, caplog: pytest.LogCaptureFixture
) -> None:
    got: queue.Queue[LidarScan] = queue.Queue()

    def callback(msg: LidarScan) -> None:
        if msg.header.seq == 0:
            raise RuntimeError("boom")
        got.put(msg)

    service.subscribe(KEY, LidarScan, callback)
    service.publish(KEY, msgspec.structs.replace(scan(), header=Header(stamp_s=0, seq=0)))
    service.publish(KEY, scan())
    assert got.get(timeout=2).header.seq == 3
    assert any("callback" in r.message and r.exc_info for r in caplog.records)


# --- request/reply ------------------------------------------------------------------------
def count_names(request: JointTargets) -> Ack:
    return Ack(detail=str(len(request.names)))


def test_call_returns_reply(service: Service, bus_session: zenoh.Session) -> None:
    service.serve(KEY, JointTargets, count_names)
    reply = rpc.call(bus_session, KEY, JointTargets(names=["a", "b"], positions=[0, 1]), Ack)
    assert reply == Ack(detail="2")


def test_call_without_server_raises_unavailable_at_once(bus_session: zenoh.Session) -> None:
    start = time.monotonic()
    with pytest.raises(rpc.RpcUnavailable) as info:
        rpc.call(bus_session, KEY, HealthRequest(), Health, timeout_s=10)
    assert time.monotonic() - start < 1.0
    assert info.value.code == "unavailable"


def test_call_through_a_router_without_server_raises_unavailable_at_once(
    router_endpoint: str,
) -> None:
    caller = open_session(BusConfig(mode="client", connect=[router_endpoint]))
    server = open_session(BusConfig(mode="client", connect=[router_endpoint]))
    try:
        rpc.serve(server, "stowbot/test/other", HealthRequest, lambda _: Ack())
        start = time.monotonic()
        with pytest.raises(rpc.RpcUnavailable):
            rpc.call(caller, KEY, HealthRequest(), Health, timeout_s=10)
        assert time.monotonic() - start < 1.0
    finally:
        server.close()
        caller.close()


def test_call_to_a_server_that_drops_the_query_raises_unavailable(
    bus_session: zenoh.Session,
) -> None:
    queryable = bus_session.declare_queryable(KEY, lambda _query: None)
    start = time.monotonic()
    with pytest.raises(rpc.RpcUnavailable):
        rpc.call(bus_session, KEY, HealthRequest(), Health, timeout_s=10)
    assert time.monotonic() - start < 1.0
    queryable.undeclare()


def test_call_serves_a_key_declared_after_a_failed_call(
    service: Service, bus_session: zenoh.Session
) -> None:
    with pytest.raises(rpc.RpcUnavailable):
        rpc.call(bus_session, KEY, JointTargets(names=[], positions=[]), Ack)
    service.serve(KEY, JointTargets, count_names)
    assert rpc.call(bus_session, KEY, JointTargets(names=["a"], positions=[0]), Ack).detail == "1"


def test_call_on_a_closed_session_raises() -> None:
    session = open_session(BusConfig())
    rpc.serve(session, KEY, HealthRequest, lambda _: Ack())
    assert rpc.call(session, KEY, HealthRequest(), Ack) == Ack()
    session.close()
    with pytest.raises(zenoh.ZError, match="closed"):
        rpc.call(session, KEY, HealthRequest(), Ack)


def test_call_times_out_when_no_reply_comes(service: Service, bus_session: zenoh.Session) -> None:
    service.serve_queued(KEY, HealthRequest, lambda _: Ack())  # never polled
    start = time.monotonic()
    with pytest.raises(rpc.RpcTimeout) as info:
        rpc.call(bus_session, KEY, HealthRequest(), Ack, timeout_s=0.3)
    assert 0.25 <= time.monotonic() - start < 1.0
    assert info.value.code == "timeout"


def _raise_busy(_: JointTargets) -> Ack:
    raise rpc.RpcError("busy", "arm is moving")


def _raise_bug(_: JointTargets) -> Ack:
    raise KeyError("oops")


@pytest.mark.parametrize(
    "handler, request_msg, code",
    [
        (_raise_busy, JointTargets(names=[], positions=[]), "busy"),
        (_raise_bug, JointTargets(names=[], positions=[]), "internal"),
        (lambda _: "not a message", JointTargets(names=[], positions=[]), "internal"),
        (count_names, Ack(), "bad_request"),
    ],
    ids=["rpc-error", "handler-raises", "handler-returns-junk", "bad-request"],
)
def test_error_reply_is_raised_as_rpc_error(
    service: Service, bus_session: zenoh.Session, handler, request_msg, code: str
) -> None:
    service.serve(KEY, JointTargets, handler)
    with pytest.raises(rpc.RpcError) as info:
        rpc.call(bus_session, KEY, request_msg, Ack)
    assert info.value.code == code
    assert info.value.key == KEY
    assert service.stats.decode_errors == (code == "bad_request")


def test_error_reply_travels_with_the_stowbot_encoding(
    service: Service, bus_session: zenoh.Session
) -> None:
    service.serve(KEY, JointTargets, _raise_busy)
    (reply,) = bus_session.get(KEY, payload=codec.encode(JointTargets(names=[], positions=[])))
    assert reply.ok is None
    assert reply.err.encoding == rpc.ERROR_ENCODING


def _foreign_error(encoding: str, payload: bytes) -> Callable[[zenoh.Query], None]:
    def on_query(query: zenoh.Query) -> None:
        query.reply_err(payload, encoding=zenoh.Encoding(encoding))

    return on_query


@pytest.mark.parametrize(
    "encoding, payload, expected",
    [
        ("zenoh/string", b"no such thing", rpc.RpcError("remote", "no such thing")),
        # The bytes Zenoh's own timeout carries, but sent by a queryable: not a timeout.
        ("zenoh/bytes", b"Timeout", rpc.RpcError("remote", "Timeout")),
        # An ErrorReply's bytes without the stowbot encoding are not decoded.
        ("zenoh/bytes", codec.encode(ErrorReply(code="busy", message="x")), None),
    ],
    ids=["text", "timeout-lookalike", "unmarked-error-reply"],
)
def test_foreign_error_reply_raises_remote(
    bus_session: zenoh.Session, encoding: str, payload: bytes, expected: rpc.RpcError | None
) -> None:
    queryable = bus_session.declare_queryable(KEY, _foreign_error(encoding, payload))
    with pytest.raises(rpc.RpcError) as info:
        rpc.call(bus_session, KEY, HealthRequest(), Ack)
    queryable.undeclare()
    assert type(info.value) is rpc.RpcError
    assert info.value.code == "remote"
    if expected is not None:
        assert info.value.message == expected.message


def test_undecodable_error_reply_raises_decode_error(bus_session: zenoh.Session) -> None:
    queryable = bus_session.declare_queryable(
        KEY, _foreign_error(str(rpc.ERROR_ENCODING), b"\xc1 junk")
    )
    with pytest.raises(DecodeError, match=f"error reply on {KEY}"):
        rpc.call(bus_session, KEY, HealthRequest(), Ack)
    queryable.undeclare()


def test_reply_of_wrong_type_raises_decode_error(
    service: Service, bus_session: zenoh.Session
) -> None:
    service.serve(KEY, JointTargets, count_names)
    with pytest.raises(DecodeError, match=KEY):
        rpc.call(bus_session, KEY, JointTargets(names=[], positions=[]), Health)


@contextlib.contextmanager
def polling(server: rpc.QueuedServer) -> Iterator[threading.Thread]:
    """Poll ``server`` every 5 ms in an owner thread while the block runs."""
    stop = threading.Event()

    def owner_loop() -> None:
        while not stop.wait(0.005):
            server.poll()

    poller = threading.Thread(target=owner_loop)
    poller.start()
    try:
        yield poller
    finally:
        stop.set()
        poller.join()


def test_queued_server_answers_in_the_polling_thread(
    service: Service, bus_session: zenoh.Session
) -> None:
    answered_in: list[int] = []

    def handler(request: JointTargets) -> Ack:
        answered_in.append(threading.get_ident())
        return count_names(request)

    server = service.serve_queued(KEY, JointTargets, handler)
    with polling(server) as poller:
        reply = rpc.call(bus_session, KEY, JointTargets(names=["a"], positions=[0]), Ack)
    assert reply == Ack(detail="1")
    assert answered_in == [poller.ident]


def test_queued_server_counts_and_answers_a_malformed_request(
    service: Service, bus_session: zenoh.Session
) -> None:
    server = service.serve_queued(KEY, JointTargets, count_names)
    with polling(server), pytest.raises(rpc.RpcError) as info:
        rpc.call(bus_session, KEY, Ack(), Ack)
    assert info.value.code == "bad_request"
    assert service.stats.decode_errors == 1
    with polling(server):
        reply = rpc.call(bus_session, KEY, JointTargets(names=["a"], positions=[0]), Ack)
    assert reply == Ack(detail="1")


# --- service lifecycle --------------------------------------------------------------------
class Counter(Service):
    def on_start(self) -> None:
        self.subscribe(KEY, LidarScan, lambda _: None)

    def health_info(self) -> dict[str, str | int | float | bool]:
        return {"frames": 3, "camera": "head"}


def test_health_reply_has_counters_and_info(bus_session: zenoh.Session) -> None:
    with Counter("counter", session=bus_session) as svc:
        svc.publish("stowbot/test/out", Ack())
        for payload in (codec.encode(scan()), b"junk", codec.encode(scan())):
            bus_session.put(KEY, payload)
        assert wait_for(lambda: svc.stats.msgs_in == 3)
        health = rpc.call(bus_session, keys.health("counter"), HealthRequest(), Health)
    assert (health.service, health.robot, health.pid) == (
        "counter",
        keys.DEFAULT_ROBOT,
        os.getpid(),
    )
    assert (health.msgs_in, health.msgs_out, health.decode_errors) == (3, 1, 1)
    assert health.uptime_s > 0
    assert health.info == {"frames": 3, "camera": "head"}


def test_liveliness_token_seen_over_tcp_until_stop(router_endpoint: str) -> None:
    observer = open_session(BusConfig(mode="client", connect=[router_endpoint]))
    events, sub = liveliness_events(observer)
    svc = Service("watched", bus=BusConfig(connect=[router_endpoint])).start()
    try:
        assert events.get(timeout=3) == (zenoh.SampleKind.PUT, keys.alive("watched"))
        svc.stop()
        assert events.get(timeout=3) == (zenoh.SampleKind.DELETE, keys.alive("watched"))
    finally:
        svc.stop()
        sub.undeclare()
        observer.close()


def test_stop_is_idempotent_and_leaves_a_shared_session_open(bus_session: zenoh.Session) -> None:
    svc = Service("shared", session=bus_session).start()
    svc.stop()
    svc.stop()
    assert not bus_session.is_closed()
    with pytest.raises(RuntimeError, match="stopped"):
        svc.start()


def test_stop_closes_an_owned_session() -> None:
    svc = Service("owner", bus=BusConfig()).start()
    session = svc.session
    svc.stop()
    assert session.is_closed()


def test_service_rejects_a_bad_name(bus_session: zenoh.Session) -> None:
    with pytest.raises(ValueError, match="service 'Bad Name'"):
        Service("Bad Name", session=bus_session)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["sigterm", "sigint"])
def test_run_forever_stops_cleanly_on_signal(router_endpoint: str, sig: signal.Signals) -> None:
    observer = open_session(BusConfig(mode="client", connect=[router_endpoint]))
    events, sub = liveliness_events(observer)
    code = (
        "import sys\n"
        "from services.bus.config import BusConfig\n"
        "from services.bus.service import Service\n"
        "Service('sig', bus=BusConfig(connect=[sys.argv[1]])).run_forever()\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code, router_endpoint], cwd=REPO)
    try:
        assert events.get(timeout=10) == (zenoh.SampleKind.PUT, keys.alive("sig"))
        proc.send_signal(sig)
        assert proc.wait(timeout=5) == 0
        assert events.get(timeout=3) == (zenoh.SampleKind.DELETE, keys.alive("sig"))
    finally:
        proc.kill()
        sub.undeclare()
        observer.close()


# --- sensor service -----------------------------------------------------------------------
@dataclasses.dataclass
class FakeSpec:
    name: str = "front"
    rate_hz: float = 10.0


@dataclasses.dataclass
class FakeDriver:
    spec: FakeSpec = dataclasses.field(default_factory=FakeSpec)


class FakeSensor(SensorService[FakeDriver]):
    kind = "fake"

    def data_key(self) -> str:
        return f"stowbot/test/fake/{self.driver.spec.name}"

    def reading(self, stamp_s: float) -> Header:
        self._read(lambda: None)
        return Header(stamp_s=stamp_s, seq=self._seq)


def test_sensor_service_publishes_at_its_rate_in_sim_time(bus_session: zenoh.Session) -> None:
    got: queue.Queue[Header] = queue.Queue()
    with FakeSensor(FakeDriver(), robot="r1", session=bus_session) as sensor:
        assert (sensor.name, sensor.robot) == ("fake-front", "r1")
        sub = bus_session.declare_subscriber(
            sensor.data_key(), lambda s: got.put(codec.decode(s.payload.to_bytes(), Header))
        )
        for step in range(31):  # 0.3 s of sim time in 10 ms steps at 10 Hz
            sensor.tick(step * 0.01)
        sensor.reset_schedule()
        sensor.tick(0.0)
        sensor.driver.spec.rate_hz = 0.0  # a rate of 0 never publishes
        sensor.tick(10.0)
        assert wait_for(lambda: got.qsize() == 5)
        sub.undeclare()
    assert [(h.stamp_s, h.seq) for h in [got.get() for _ in range(5)]] == [
        (0.0, 1),
        (0.1, 2),
        (0.2, 3),
        (0.3, 4),
        (0.0, 5),
    ]


# --- CLI ----------------------------------------------------------------------------------
def invoke(*args: str) -> Result:
    return CliRunner().invoke(app, list(args), env={"COLUMNS": "200"})


def test_status_lists_a_running_service(router_endpoint: str) -> None:
    with Counter("counter", bus=BusConfig(connect=[router_endpoint])):
        result = invoke("status", "--connect", router_endpoint)
    assert result.exit_code == 0, result.output
    assert "counter" in result.output
    assert keys.DEFAULT_ROBOT in result.output
    assert "frames=3" in result.output
    assert str(os.getpid()) in result.output


def test_status_shows_a_service_whose_health_does_not_answer(router_endpoint: str) -> None:
    session = open_session(BusConfig(connect=[router_endpoint]))
    token = session.liveliness().declare_token(keys.alive("ghost"))
    try:
        result = invoke("status", "--connect", router_endpoint, "--timeout-s", "0.3")
    finally:
        token.undeclare()
        session.close()
    assert result.exit_code == 0, result.output
    assert "ghost" in result.output
    assert "unavailable" in result.output


def test_status_says_when_no_service_answers(router_endpoint: str) -> None:
    result = invoke("status", "--connect", router_endpoint, "--timeout-s", "0.3")
    assert result.exit_code == 1
    assert f"no services seen on {router_endpoint}" in result.output


def test_status_without_router_exits_1(unused_endpoint: str) -> None:
    result = invoke("status", "--connect", unused_endpoint)
    assert result.exit_code == 1
    assert f"no Zenoh router reachable at {unused_endpoint}" in result.output


@pytest.fixture
def publishing(router_endpoint: str) -> Iterator[Callable[[bytes], None]]:
    """Publishes the payload it is given every 20 ms until the test ends."""
    payload: list[bytes] = []
    stop = threading.Event()
    session = open_session(BusConfig(connect=[router_endpoint]))

    def loop() -> None:
        while not stop.wait(0.02):
            if payload:
                session.put(KEY, payload[-1])

    thread = threading.Thread(target=loop)
    thread.start()
    yield payload.append
    stop.set()
    thread.join()
    session.close()


@pytest.mark.parametrize(
    "payload, expected",
    [
        (codec.encode(scan()), ["LidarScan", "ranges_m: float32[8]", "header: stamp_s=1.5"]),
        (b"junk", ["undecodable"]),
    ],
    ids=["message", "undecodable"],
)
def test_bus_echo_prints_one_sample(
    router_endpoint: str, publishing: Callable[[bytes], None], payload: bytes, expected: list[str]
) -> None:
    publishing(payload)
    args = ["bus", "echo", "stowbot/test/*", "-n", "1", "--timeout-s", "5"]
    result = invoke(*args, "--connect", router_endpoint)
    assert result.exit_code == 0, result.output
    assert KEY in result.output
    for text in expected:
        assert text in result.output


def test_bus_echo_gives_up_after_timeout(router_endpoint: str) -> None:
    result = invoke(
        "bus", "echo", KEY, "-n", "1", "--timeout-s", "0.3", "--connect", router_endpoint
    )
    assert result.exit_code == 1
    assert "received 0 of 1" in result.output


@pytest.mark.parametrize(
    "endpoint, ok",
    [
        ("tcp/127.0.0.1:7447", True),
        ("tcp/127.3.2.1:0", True),
        ("tcp/[::1]:7447", True),
        ("tcp/localhost:7447", True),
        ("tcp/0.0.0.0:7447", False),
        ("tcp/[::]:7447", False),
        ("tcp/192.168.1.20:7447", False),
        ("tcp/robot.example:7447", False),
    ],
    ids=["127.0.0.1", "127/8", "::1", "localhost", "any-v4", "any-v6", "lan", "name"],
)
def test_a_listener_beyond_loopback_is_refused_with_the_reason(endpoint: str, ok: bool) -> None:
    """Without a secure mode, a router listening beyond loopback would let anyone on the
    network command the arm: refused, saying why and what to do instead."""
    if ok:
        assert BusConfig(mode="router", listen=[endpoint]).listen == [endpoint]
        return
    with pytest.raises(ValueError, match="would open the bus to the network.*tunnel"):
        BusConfig(mode="router", listen=[endpoint])
    assert check_endpoint(endpoint) == endpoint  # connecting there is another matter
