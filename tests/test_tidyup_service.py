"""The orchestrator service notices a killed service through liveliness, within 2 s."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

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
    from services.tidyup.client import RobotClient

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
