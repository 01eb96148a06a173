"""Bus fixtures: real Zenoh sessions on localhost, multicast scouting off; a running sim host."""

from __future__ import annotations

import textwrap
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
import zenoh

from services.bus.config import BusConfig, Mode, free_tcp_endpoint, open_session

if TYPE_CHECKING:  # SAPIEN loads slowly: only the tests that run a sim host import it
    from services.bus.service import Service
    from services.sim.host import SimHost


@pytest.fixture
def unused_endpoint() -> str:
    """A localhost endpoint nothing listens on."""
    return free_tcp_endpoint()


@pytest.fixture
def bus_session() -> Iterator[zenoh.Session]:
    """An in-process peer session that connects to nothing and listens on nothing."""
    session = open_session(BusConfig())
    yield session
    session.close()


@pytest.fixture
def router_endpoint() -> Iterator[str]:
    """A Zenoh router listening on a free localhost port; yields its endpoint."""
    endpoint = free_tcp_endpoint()
    router = open_session(BusConfig(mode=Mode.ROUTER, listen=[endpoint]))
    yield endpoint
    router.close()


def scene_file(directory: Path, text: str, name: str = "scene") -> Path:
    """Write a scene's YAML ``text`` (dedented) to ``directory/name.yaml``."""
    path = directory / f"{name}.yaml"
    path.write_text(textwrap.dedent(text))
    return path


@contextmanager
def running_sim(
    scene: str | Path, *services: type[Service], seed: int | None = None
) -> Iterator[tuple[SimHost, zenoh.Session]]:
    """A sim host running ``scene`` (a name or YAML path; layout ``seed``, default the
    scene's) as fast as it can, on an in-process peer session, with ``services`` started on
    that session; yields the host and the session, then stops the services, the host, and
    closes the session."""
    from services.sim.host import SimHost, SimHostConfig

    with ExitStack() as stack:  # on the way out: services, host, session (also after a failure)
        session = open_session(BusConfig())
        stack.callback(session.close)
        config = SimHostConfig(scene=str(scene), seed=seed, realtime_factor=0.0)
        host = SimHost(config, session=session).start()
        stack.callback(host.stop)
        host.run_in_thread()
        for cls in services:
            stack.callback(cls(session=session).start().stop)
        yield host, session
