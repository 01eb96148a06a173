"""``stowbot bench kinematics``: prints ``bench.kinematics``'s µs beside the numpy chain's."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from bench.kinematics import (
    NUMPY_IK_ITERATION_US,
    NUMPY_JACOBIAN_US,
    KinematicsFigures,
    measure_kinematics,
)

console = Console()


def kinematics(
    configurations: Annotated[int, typer.Option(min=1, help="Random configurations.")] = 200,
    repeat: Annotated[int, typer.Option(min=1, help="Calls timed per configuration.")] = 50,
    goals: Annotated[int, typer.Option(min=1, help="IK goals (random reachable poses).")] = 40,
    seed: Annotated[int, typer.Option(help="Seed of the configurations and goals.")] = 0,
) -> KinematicsFigures:
    """FK + Jacobian µs per call and µs per IK iteration (pinocchio), beside the numpy chain's."""
    figures = measure_kinematics(configurations, repeat, goals, seed)
    console.print(kinematics_table(figures))
    console.print("[dim]numpy chain: medians measured before the change, on a quiet machine[/]")
    return figures


def kinematics_table(figures: KinematicsFigures) -> Table:
    table = Table(title="Fetch arm chain (root -> gripper_link, 7 active joints): medians")
    for column in ("", "pinocchio (now)", "numpy chain (before)", "speed-up"):
        table.add_column(column, justify="right" if column else "left")
    for label, ours, before in (
        ("FK + Jacobian, µs per call", figures.jacobian_us, NUMPY_JACOBIAN_US),
        ("IK iteration, µs", figures.ik_iteration_us, NUMPY_IK_ITERATION_US),
    ):
        table.add_row(label, f"{ours:.1f}", f"{before:.0f}", f"{before / ours:.0f}x")
    return table
