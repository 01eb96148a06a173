"""Bus fixtures: real Zenoh sessions on localhost, multicast scouting off; a running sim host."""

from __future__ import annotations

import os
import subprocess
import sys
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


_CHILD = "STOWBOT_ISOLATED_CHILD"


def pytest_pyfunc_call(pyfuncitem: pytest.Function) -> bool | None:
    """A test marked ``isolated`` runs in a pytest process of its own (its outcome and, on a
    failure, its output's end reported here). For tests that build and drop SAPIEN render
    scenes in the test process itself, as the benches do: a crash in the renderer's native
    code then fails that test alone instead of taking the whole run down with it (SAPIEN's
    maintainers advise rendering in a process of its own; a CI run died of a segfault right
    after the benches' scenes, which no local run reproduced)."""
    if pyfuncitem.get_closest_marker("isolated") is None or os.environ.get(_CHILD):
        return None
    config = pyfuncitem.config
    child = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", pyfuncitem.nodeid],
        cwd=config.rootpath,
        env={**os.environ, _CHILD: "1"},
        capture_output=True,
        text=True,
    )
    if child.returncode != 0:
        tail = (child.stdout + child.stderr)[-6000:]
        pytest.fail(f"in its own process: exit code {child.returncode}\n{tail}", pytrace=False)
    return True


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
