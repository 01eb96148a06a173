"""Bus benchmark (``stowbot bench bus`` prints it): RGB-D frames through a Zenoh router.

A publisher in a second process (spawned: its own interpreter and Zenoh session) sends
``frames`` RGB-D frames stamped with CLOCK_MONOTONIC to a router; a subscriber here decodes
them and keeps, per frame, the time from the publish stamp to the decoded frame. The figures
are a plain function of the run; the CLI adds the progress bar and the table.
"""

from __future__ import annotations

import multiprocessing
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import msgspec
import numpy as np
import zenoh

from services.bus import codec, keys
from services.bus.codec import DecodeError, NDArray
from services.bus.config import BusConfig, Mode, free_tcp_endpoint, open_session
from services.bus.messages import Header, RGBDFrame

TARGET_P99_MS = 15.0
TARGET_RATE_HZ = 15.0
FRAME_KEY = keys.camera_rgbd("bench")
STARTUP_S = 20.0  # spawning the publisher and matching it to the subscriber
DRAIN_S = 2.0  # after the publisher is done, how long stragglers may take


@dataclass
class BusRun:
    """What the subscriber saw of one run (filled from Zenoh's callback thread)."""

    endpoint: str = ""  # the router's
    latency_s: dict[int, float] = field(default_factory=dict)  # by seq
    frame_bytes: int = 0
    first_s: float = 0.0
    last_s: float = 0.0
    bad_payloads: int = 0
    publisher_exit: int | None = None
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def on_sample(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        try:
            frame = codec.decode(data, RGBDFrame)
        except DecodeError:
            with self.lock:
                self.bad_payloads += 1
            return
        now = time.monotonic()
        with self.lock:
            self.latency_s[frame.header.seq] = now - frame.header.stamp_s
            self.frame_bytes = len(data)
            self.first_s = self.first_s or now
            self.last_s = now

    @property
    def received(self) -> int:
        return len(self.latency_s)


@dataclass(kw_only=True, frozen=True)
class BusFigures:
    """The figures of a run with at least one frame received."""

    p50_ms: float
    p90_ms: float
    p99_ms: float
    max_ms: float
    frames_per_s: float  # nan with a single frame
    frame_mb: float

    @property
    def throughput_mb_s(self) -> float:
        return self.frames_per_s * self.frame_mb


def run_bus(
    frames: int,
    rate_hz: float,
    width: int,
    height: int,
    received: Callable[[int], None] | None = None,
) -> BusRun:
    """One run through a router of its own on a free TCP port; ``received(n)`` is called as
    frames arrive (for a progress bar)."""
    endpoint = free_tcp_endpoint()
    router = open_session(BusConfig(mode=Mode.ROUTER, listen=[endpoint]))
    try:
        return measure(endpoint, frames, rate_hz, width, height, received)
    finally:
        router.close()


def measure(
    endpoint: str,
    frames: int,
    rate_hz: float,
    width: int,
    height: int,
    received: Callable[[int], None] | None = None,
) -> BusRun:
    """Subscribe through the router at ``endpoint``, spawn the publisher, wait for the frames."""
    run = BusRun(endpoint=endpoint)
    session = open_session(BusConfig(mode=Mode.CLIENT, connect=[endpoint]))
    subscriber = session.declare_subscriber(FRAME_KEY, run.on_sample)
    publisher = multiprocessing.get_context("spawn").Process(
        target=publish_frames, args=(endpoint, frames, rate_hz, width, height), daemon=True
    )
    sending_s = frames / rate_hz if rate_hz else frames * 0.05
    deadline = time.monotonic() + STARTUP_S + sending_s + DRAIN_S
    try:
        publisher.start()
        _wait(run, publisher, frames, deadline, received or (lambda _n: None))
    finally:
        publisher.join(timeout=DRAIN_S)
        if publisher.is_alive():
            publisher.terminate()
            publisher.join(timeout=5)
        subscriber.undeclare()
        session.close()
    run.publisher_exit = publisher.exitcode
    return run


def _wait(
    run: BusRun,
    publisher: multiprocessing.process.BaseProcess,
    frames: int,
    deadline: float,
    show: Callable[[int], None],
) -> None:
    """Until every frame arrived, the publisher ended ``DRAIN_S`` ago, or the deadline."""
    ended_at: float | None = None
    while run.received < frames and time.monotonic() < deadline:
        show(run.received)
        if ended_at is None and not publisher.is_alive():
            ended_at = time.monotonic()
        if ended_at is not None and time.monotonic() - ended_at > DRAIN_S:
            break
        time.sleep(0.05)
    show(run.received)


def publish_frames(endpoint: str, frames: int, rate_hz: float, width: int, height: int) -> None:
    """The publisher process: ``frames`` RGB-D frames, stamped with CLOCK_MONOTONIC.

    ``time.monotonic()`` is system-wide on Linux, so the subscriber can compare stamps.
    """
    session = open_session(BusConfig(mode=Mode.CLIENT, connect=[endpoint]))
    try:
        publisher = session.declare_publisher(FRAME_KEY)  # as Service.publish declares it
        _wait_for_subscriber(publisher)
        template = _frame(width, height)
        start = time.monotonic()
        for seq in range(frames):
            if rate_hz:
                time.sleep(max(0.0, start + seq / rate_hz - time.monotonic()))
            header = Header(stamp_s=time.monotonic(), seq=seq, frame_id="bench")
            publisher.put(codec.encode(msgspec.structs.replace(template, header=header)))
        time.sleep(0.5)  # let the last frames leave before the session closes
    finally:
        session.close()


def _wait_for_subscriber(publisher: zenoh.Publisher, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not publisher.matching_status:
        if time.monotonic() > deadline:
            raise TimeoutError(f"no subscriber matched {FRAME_KEY} within {timeout_s:g} s")
        time.sleep(0.01)


def _frame(width: int, height: int) -> RGBDFrame:
    rng = np.random.default_rng(0)
    f = 0.8 * width
    return RGBDFrame(
        header=Header(stamp_s=0.0),
        camera="bench",
        rgb=NDArray.of(rng.integers(0, 256, (height, width, 3), dtype=np.uint8)),
        depth_m=NDArray.of(rng.uniform(0.3, 5.0, (height, width)).astype(np.float32)),
        intrinsics=NDArray.of(np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])),
        camera_to_world=NDArray.of(np.eye(4)),
        near_m=0.1,
        far_m=10.0,
    )


def percentiles_ms(run: BusRun, warmup: int) -> tuple[float, float, float, float]:
    """p50, p90, p99 and max latency (ms) of the frames after the first ``warmup`` (all of
    them when none came after)."""
    measured = [v for seq, v in run.latency_s.items() if seq >= warmup]
    ms = np.asarray(measured or list(run.latency_s.values())) * 1e3
    p50, p90, p99 = np.percentile(ms, [50, 90, 99])
    return float(p50), float(p90), float(p99), float(ms.max())


def figures(run: BusRun, warmup: int) -> BusFigures:
    p50, p90, p99, worst = percentiles_ms(run, warmup)
    span_s = run.last_s - run.first_s
    return BusFigures(
        p50_ms=p50,
        p90_ms=p90,
        p99_ms=p99,
        max_ms=worst,
        frames_per_s=(run.received - 1) / span_s if span_s > 0 else float("nan"),
        frame_mb=run.frame_bytes / 1e6,
    )


def verdict(run: BusRun, frames: int, rate_hz: float, warmup: int) -> bool | None:
    """True/False against the target; None when the run is not at the target's rate."""
    if rate_hz != TARGET_RATE_HZ:
        return None
    return percentiles_ms(run, warmup)[2] < TARGET_P99_MS and run.received == frames
