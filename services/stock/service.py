"""The stock orchestrator as a service: a task service (:mod:`services.task.service`) that
runs the stock flow (:mod:`services.stock.flow`), publishes its events and watches the
services the flow needs."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from services.robots.ur5e import UR5E
from services.stock.flow import Request, StockConfig, StockRun, TransportOutcome
from services.stock.site import StockSite
from services.stock.task import TASK
from services.task.runner import TaskEvent
from services.task.service import TaskService


class StockService(TaskService):
    def __init__(self, **kwargs) -> None:
        super().__init__(TASK.name, TASK.required, UR5E, **kwargs)

    def run(
        self,
        run_id: str,
        site: StockSite,
        requests: list[Request],
        config: StockConfig,
        *,
        on_event: Callable[[TaskEvent], None] = lambda e: None,
        images: Callable[[str, np.ndarray], None] = lambda n, i: None,
        after_transport: Callable[[TransportOutcome], None] = lambda o: None,
    ) -> list[TransportOutcome]:
        assert self.robot_client is not None
        with self.running():
            flow = StockRun(
                self.robot_client,
                site,
                requests,
                config,
                emit=self.emitter(run_id, on_event),
                images=images,
                after_transport=after_transport,
            )
            return flow.run()
