"""Bus fixtures: real Zenoh sessions on localhost, multicast scouting off."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import zenoh

from services.bus.config import BusConfig, Mode, free_tcp_endpoint, open_session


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
