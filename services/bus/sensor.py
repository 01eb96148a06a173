"""The base of the sim host's sensor services (a camera, a LiDAR), one per configured sensor.

Each has its own name (``<kind>-<sensor name>``), liveliness token and health, and publishes
a reading on :meth:`SensorService.data_key` at its spec's ``rate_hz`` in sim time (never for
a rate of 0) from :meth:`SensorService.tick`, which the sim host calls on the sim thread after
each physics step. A subclass says how to make the message (:meth:`SensorService.reading`),
reading its driver through :meth:`SensorService._read` so that readings are counted and timed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import ClassVar, Generic, Protocol, TypeVar

import zenoh

from services.bus.codec import Message
from services.bus.service import Service

T = TypeVar("T")


class SensorSpec(Protocol):
    @property
    def name(self) -> str: ...
    @property
    def rate_hz(self) -> float: ...


class SensorDriver(Protocol):
    @property
    def spec(self) -> SensorSpec: ...


D = TypeVar("D", bound=SensorDriver)


class SensorService(Service, Generic[D]):
    kind: ClassVar[str]
    """The service name's prefix: ``camera``, ``lidar``."""

    def __init__(self, driver: D, *, robot: str, session: zenoh.Session) -> None:
        super().__init__(f"{self.kind}-{driver.spec.name}", robot=robot, session=session)
        self.driver = driver  # the sim host swaps in a new one on reset
        self._next_s = 0.0
        self._seq = 0  # readings so far
        self._read_ms = 0.0  # how long the last one took

    def data_key(self) -> str:
        """The key the readings are published on."""
        raise NotImplementedError

    def reading(self, stamp_s: float) -> Message:
        """A reading taken now, stamped ``stamp_s``."""
        raise NotImplementedError

    def reset_schedule(self) -> None:
        self._next_s = 0.0

    def tick(self, sim_time_s: float) -> None:
        """Called by the sim host after each physics step, on the sim thread."""
        rate = self.driver.spec.rate_hz
        if rate > 0 and sim_time_s + 1e-9 >= self._next_s:
            self._next_s = sim_time_s + 1.0 / rate
            self.publish(self.data_key(), self.reading(sim_time_s))

    def _read(self, read: Callable[[], T]) -> T:
        """``read()``, counted in ``_seq`` and timed in ``_read_ms``."""
        t0 = time.perf_counter()
        value = read()
        self._read_ms = (time.perf_counter() - t0) * 1e3
        self._seq += 1
        return value
