"""The orchestrator service notices a killed service through liveliness, within 2 s."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np

from services.bus.config import BusConfig, Mode, free_tcp_endpoint, open_session
from services.tidyup.service import TidyupService


def test_a_killed_service_is_noticed_within_two_seconds() -> None:
    endpoint = free_tcp_endpoint()
    router = open_session(BusConfig(mode=Mode.ROUTER, listen=[endpoint]))
    child = subprocess.Popen(
        [sys.executable, "-m", "services.perception", "--connect", endpoint],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    svc = TidyupService(bus=BusConfig(mode=Mode.CLIENT, connect=[endpoint])).start()
    try:
        deadline = time.monotonic() + 60
        while "perception" in svc.missing() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert "perception" not in svc.missing(), "the perception service never came up"
        svc._current = "object 0: grasp start"  # as during a run
        assert svc.lost_reason() is None
        child.send_signal(signal.SIGKILL)  # no goodbye: only the lease can tell
        killed = time.monotonic()
        while svc.lost_reason() is None and time.monotonic() - killed < 10:
            time.sleep(0.02)
        noticed_s = time.monotonic() - killed
        assert svc.lost_reason() == "service 'perception' lost (liveliness)"
        assert noticed_s < 2.0, f"noticed after {noticed_s:.2f} s"
    finally:
        child.kill()
        child.wait()
        svc.stop()
        router.close()


def test_the_clock_after_a_sim_reset_is_the_new_one(bus_session) -> None:
    """The client's last joint state still carries the clock from before a reset; a fresh
    state is the next one published (the first object after a reset was timed at -341 s)."""
    import threading

    from services.bus import keys
    from services.bus.codec import encode
    from services.bus.messages import Header, JointState
    from services.skills.client import RobotClient

    pub = bus_session.declare_publisher(keys.joint_state())
    client = RobotClient(bus_session)
    reset = None

    def publish(stamp_s: float) -> None:
        pub.put(
            encode(
                JointState(header=Header(stamp_s=stamp_s), names=[], positions=[], velocities=[])
            )
        )

    try:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            publish(341.0)
            if client._state is not None:
                break
            time.sleep(0.05)
        assert client.sim_time_s() == 341.0
        time.sleep(0.5)  # the old clock's states still on their way arrive first
        reset = threading.Timer(0.3, publish, args=(0.02,))  # the reset sim's first state
        reset.start()
        assert client.fresh_state().header.stamp_s == 0.02
        assert client.sim_time_s() == 0.02
    finally:
        if reset is not None:  # (its put may still hold the publisher: "Already borrowed")
            reset.join()
        client.close()
        pub.undeclare()


def test_a_look_where_the_head_points_already_is_no_move_and_one_without_waiting_returns(
    bus_session,
) -> None:
    """look_at sends no head move where the camera points at the target already (a wait of
    0.6 s each time it was called there), and with ``wait=False`` sends it and returns at
    once (the adjustment turns the head while the hand goes aside)."""
    from services.bus import keys
    from services.bus.codec import decode, encode
    from services.bus.messages import Header, JointState, JointTargets
    from services.skills.client import RobotClient

    client = RobotClient(bus_session)
    names = [j.name for j in client.head.joints if j.type != "fixed"]
    sent: list[JointTargets] = []
    sub = bus_session.declare_subscriber(
        keys.joint_targets(), lambda s: sent.append(decode(s.payload.to_bytes(), JointTargets))
    )
    pub = bus_session.declare_publisher(keys.joint_state())
    q = dict.fromkeys(names, 0.0)
    target = [1.0, 0.3, 0.4]

    def publish(positions: dict[str, float]) -> None:
        msg = JointState(
            header=Header(stamp_s=1.0),
            names=list(positions),
            positions=list(positions.values()),
            velocities=[0.0] * len(positions),
        )
        pub.put(encode(msg))

    try:
        deadline = time.monotonic() + 10
        while client._state is None and time.monotonic() < deadline:
            publish(q)
            time.sleep(0.05)
        t0 = time.monotonic()
        client.look_at(target, wait=False)  # (nothing reports it done: it does not wait)
        assert time.monotonic() - t0 < 0.5
        deadline = time.monotonic() + 5
        while not sent and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(sent) == 1
        angles = dict(zip(sent[0].names, sent[0].positions, strict=True))
        assert max(abs(v) for v in angles.values()) > 0.1  # (it had to turn)
        publish({**q, **angles})  # the head got there
        time.sleep(0.5)
        client.look_at(target)  # points there already: no move, no wait for one
        client.look_at(np.add(target, [0.0, 0.002, 0.0]))  # (within 0.01 rad)
        time.sleep(0.5)
        assert len(sent) == 1
    finally:
        sub.undeclare()
        pub.undeclare()
        client.close()
