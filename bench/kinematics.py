"""``stowbot bench kinematics``: the arm chain's FK + Jacobian call and one IK iteration, in µs.

Fetch's chain from its URDF (root -> gripper_link, the 7 arm joints active), on seeded random
configurations within the joint limits: the median time of one ``Chain.jacobian`` (the tip
pose and its Jacobian: what each IK iteration asks for) and of one damped-least-squares IK
iteration (``solve_ik`` from one seed, its time over its iterations). Beside them, the same
figures of the numpy chain pinocchio replaced, measured before the change.
"""

from __future__ import annotations

import time
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from services.arm.ik import IKConfig, solve_ik
from services.arm.kinematics import Chain
from services.robots.fetch import FETCH

# The numpy chain (product of 4x4 joint transforms, Jacobian from the joint axes), measured
# medians before pinocchio took over (same figures: one call, one IK iteration), on a quiet
# machine: on a loaded one both columns grow (numpy's small-array calls most), so compare
# the speed-up only from a quiet run.
NUMPY_JACOBIAN_US = 390.0
NUMPY_IK_ITERATION_US = 505.0

console = Console()


def _configurations(chain: Chain, count: int, seed: int) -> list[dict[str, float]]:
    rng = np.random.default_rng(seed)
    names = chain.active
    lo, hi = chain.limits(names)
    lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
    base = {n: 0.0 for n in chain.movable_names} | {FETCH.torso_joint: 0.2}
    return [
        base | dict(zip(names, rng.uniform(lo, hi).tolist(), strict=True)) for _ in range(count)
    ]


def jacobian_us(chain: Chain, configurations: list[dict[str, float]], repeat: int) -> float:
    """Median over the configurations of one FK + Jacobian call (µs), each timed ``repeat``
    times in a row."""
    per = []
    for q in configurations:
        start = time.perf_counter()
        for _ in range(repeat):
            chain.jacobian(q, chain.active)
        per.append((time.perf_counter() - start) / repeat)
    return float(np.median(per)) * 1e6


def ik_iteration_us(chain: Chain, goals: list[dict[str, float]]) -> float:
    """Median over the goals of one IK solve's time over its iterations (µs): one seed (the
    ready posture), so the iterations counted are all the solve made."""
    config = IKConfig(seeds=1)
    q_now = goals[0] | FETCH.ready_pose
    per = []
    for goal in goals:
        target, _ = chain.fk(goal)
        start = time.perf_counter()
        res = solve_ik(chain, target, q_now, rest=FETCH.ready_pose, config=config)
        per.append((time.perf_counter() - start) / res.iterations)
    return float(np.median(per)) * 1e6


def kinematics(
    configurations: Annotated[int, typer.Option(min=1, help="Random configurations.")] = 200,
    repeat: Annotated[int, typer.Option(min=1, help="Calls timed per configuration.")] = 50,
    goals: Annotated[int, typer.Option(min=1, help="IK goals (random reachable poses).")] = 40,
    seed: Annotated[int, typer.Option(help="Seed of the configurations and goals.")] = 0,
) -> tuple[float, float]:
    """FK + Jacobian µs per call and µs per IK iteration (pinocchio), beside the numpy chain's."""
    chain = Chain.from_urdf(
        FETCH.urdf_path(), FETCH.root_link, FETCH.tcp_link, list(FETCH.arm_joints)
    )
    jac = jacobian_us(chain, _configurations(chain, configurations, seed), repeat)
    ik = ik_iteration_us(chain, _configurations(chain, goals, seed + 1))
    table = Table(title="Fetch arm chain (root -> gripper_link, 7 active joints): medians")
    for column in ("", "pinocchio (now)", "numpy chain (before)", "speed-up"):
        table.add_column(column, justify="right" if column else "left")
    for label, ours, before in (
        ("FK + Jacobian, µs per call", jac, NUMPY_JACOBIAN_US),
        ("IK iteration, µs", ik, NUMPY_IK_ITERATION_US),
    ):
        table.add_row(label, f"{ours:.1f}", f"{before:.0f}", f"{before / ours:.0f}x")
    console.print(table)
    console.print("[dim]numpy chain: medians measured before the change, on a quiet machine[/]")
    return jac, ik
