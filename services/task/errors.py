"""How a step of a task fails: the reason goes into the run record."""

from __future__ import annotations


class StepFailed(RuntimeError):
    """A step could not be done; ``reason`` is for the run record."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class StepTimeout(StepFailed):
    """A step ran past its time; the arm may still be moving (the flow holds it)."""
