"""The step runner every task uses: items in turn, each a script of steps, each step under a
deadline, its start and end an event.

A task's flow hands the runner one function per item (``one_item``) and calls
:meth:`StepRunner.timed` for each of its steps. At a step's deadline (wall time) the robot
client's current bus call or wait stops (:class:`~services.task.errors.StepTimeout`), the arm
is held where it is, and the step fails; a failed step gives the item up (its outcome says
why) and the run goes on with the next one, unless a service the task needs was lost.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, TypeVar

from services.task.errors import StepFailed, StepTimeout


@dataclass(kw_only=True)
class TaskEvent:
    item_index: int
    step: str
    phase: str  # "start" | "done" | "failed" | "info"
    sim_time_s: float
    wall_time_s: float
    detail: str = ""
    data: dict = field(default_factory=dict)


@dataclass(kw_only=True)
class ItemOutcome:
    """What became of one item (an object to tidy, a product to stock); tasks extend it."""

    index: int
    skipped_reason: str = ""
    sim_s: float = 0.0
    wall_s: float = 0.0
    step_sim_s: dict[str, float] = field(default_factory=dict)


class Robot(Protocol):
    """What the runner needs of the robot client (:class:`~services.skills.client.RobotClient`)."""

    deadline: tuple[float, str] | None

    def sim_time_s(self) -> float: ...
    def abort_check(self) -> str | None: ...
    def stop_arm(self, force: bool = False) -> object: ...


Outcome = TypeVar("Outcome", bound=ItemOutcome)


@dataclass(kw_only=True)
class StepRunner:
    robot: Robot
    step_timeout_s: float = 600.0  # wall time per step before the item is given up
    step_timeouts_s: dict[str, float] = field(default_factory=dict)  # per step name
    emit: Callable[[TaskEvent], None] = lambda e: None
    wall0: float = field(default_factory=time.perf_counter)

    def event(self, index: int, step: str, phase: str, detail: str = "", **data) -> None:
        self.emit(
            TaskEvent(
                item_index=index,
                step=str(step),
                phase=phase,
                sim_time_s=self.robot.sim_time_s(),
                wall_time_s=time.perf_counter() - self.wall0,
                detail=detail,
                data=data,
            )
        )

    def timed(self, outcome: ItemOutcome, step: str, fn, *args, **kwargs):
        """Run one step under its timeout (wall time): every bus call and wait of the robot
        client stops at the deadline; the arm is then held where it is."""
        step = str(step)
        t0 = self.robot.sim_time_s()
        limit = self.step_timeouts_s.get(step, self.step_timeout_s)
        self.robot.deadline = (time.monotonic() + limit, f"{step} timed out ({limit:g} s)")
        self.event(outcome.index, step, "start")
        try:
            result = fn(*args, **kwargs)
        except StepFailed as exc:
            self.robot.deadline = None
            if isinstance(exc, StepTimeout):
                self.robot.stop_arm(force=True)
            self.event(outcome.index, step, "failed", exc.reason)
            outcome.step_sim_s[step] = self.robot.sim_time_s() - t0
            raise
        finally:
            self.robot.deadline = None
        dt = self.robot.sim_time_s() - t0
        outcome.step_sim_s[step] = outcome.step_sim_s.get(step, 0.0) + dt
        self.event(outcome.index, step, "done", f"{dt:.1f} s sim")
        return result

    def run_items(
        self,
        new_outcome: Callable[[int], Outcome],
        one_item: Callable[[Outcome], bool],
        *,
        max_items: int | None = None,
        after_item: Callable[[Outcome], None] = lambda o: None,
    ) -> list[Outcome]:
        """Items in turn until ``one_item`` says there is none left (returns False), up to
        ``max_items``, or a lost service stops the run. A step that fails gives its item up
        (``skipped_reason``); each item's sim and wall time are measured."""
        outcomes: list[Outcome] = []
        index = 0
        while max_items is None or index < max_items:
            outcome = new_outcome(index)
            t_sim, t_wall = self.robot.sim_time_s(), time.perf_counter()
            try:
                more = one_item(outcome)
            except StepFailed as exc:
                outcome.skipped_reason = exc.reason
                more = True
            outcome.sim_s = self.robot.sim_time_s() - t_sim
            outcome.wall_s = time.perf_counter() - t_wall
            if not more:
                break
            outcomes.append(outcome)
            after_item(outcome)
            if self.robot.abort_check():
                break  # a lost service: the run stops here, the record says why
            index += 1
        return outcomes
