"""The tidy-up orchestrator as a service: a task service (:mod:`services.task.service`) that
runs the Fig. 3 flow, publishes its events and watches the services the flow needs."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from services.robots.fetch import FETCH
from services.task.runner import TaskEvent
from services.task.service import TaskService
from services.tidyup.context import ObjectOutcome, TidyupConfig
from services.tidyup.flow import TidyupRun
from services.tidyup.site import SiteMap
from services.tidyup.task import TASK
from services.world.spec import ObjectModel


class TidyupService(TaskService):
    def __init__(self, **kwargs) -> None:
        super().__init__(TASK.name, TASK.required, FETCH, **kwargs)

    def run(
        self,
        run_id: str,
        site: SiteMap,
        catalog: dict[str, ObjectModel],
        config: TidyupConfig,
        *,
        on_event: Callable[[TaskEvent], None] = lambda e: None,
        images: Callable[[str, np.ndarray], None] = lambda n, i: None,
        after_object: Callable[[ObjectOutcome], None] = lambda o: None,
    ) -> list[ObjectOutcome]:
        assert self.robot_client is not None
        with self.running():
            flow = TidyupRun(
                self.robot_client,
                site,
                catalog,
                config,
                emit=self.emitter(run_id, on_event),
                images=images,
                after_object=after_object,
            )
            return flow.run()
