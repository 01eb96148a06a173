"""`stowbot run NAME`: a registered task end to end in the sim, scored by the evaluator. Each
task's commands live in its CLI module
(:attr:`~services.task.registry.TaskSpec.cli`)."""

from __future__ import annotations

import typer

from services.task.registry import tasks

app = typer.Typer(
    no_args_is_help=True,
    help="Run the robot's tasks end to end in the sim, scored by the evaluator.",
)

for _spec in tasks().values():
    app.command(_spec.name, help=_spec.summary)(_spec.cli_module().run)
