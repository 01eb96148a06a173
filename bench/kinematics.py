"""The arm chain's FK + Jacobian call and one IK iteration, in µs (``stowbot bench kinematics``).

Fetch's chain from its URDF (root -> gripper_link, the 7 arm joints active), on seeded random
configurations within the joint limits: the median time of one ``Chain.jacobian`` (the tip
pose and its Jacobian: what each IK iteration asks for) and of one damped-least-squares IK
iteration (``solve_ik`` from one seed, its time over its iterations). Beside them, the same
figures of the numpy chain pinocchio replaced, measured before the change.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from services.arm.ik import IKConfig, solve_ik
from services.arm.kinematics import Chain
from services.robots.fetch import FETCH

# The numpy chain (product of 4x4 joint transforms, Jacobian from the joint axes), measured
# medians before pinocchio took over (same figures: one call, one IK iteration), on a quiet
# machine: on a loaded one both columns grow (numpy's small-array calls most), so compare
# the speed-up only from a quiet run.
NUMPY_JACOBIAN_US = 390.0
NUMPY_IK_ITERATION_US = 505.0


@dataclass(kw_only=True, frozen=True)
class KinematicsFigures:
    jacobian_us: float  # median FK + Jacobian call
    ik_iteration_us: float  # median IK iteration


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


def fetch_arm() -> Chain:
    """Fetch's arm chain: root -> gripper_link, the 7 arm joints active."""
    return Chain.from_urdf(
        FETCH.urdf_path(), FETCH.root_link, FETCH.tcp_link, list(FETCH.arm_joints)
    )


def measure_kinematics(
    configurations: int = 200, repeat: int = 50, goals: int = 40, seed: int = 0
) -> KinematicsFigures:
    """Both medians on Fetch's arm: ``configurations`` random configurations, each call timed
    ``repeat`` times; ``goals`` IK goals (the tip poses of other random configurations)."""
    chain = fetch_arm()
    return KinematicsFigures(
        jacobian_us=jacobian_us(chain, _configurations(chain, configurations, seed), repeat),
        ik_iteration_us=ik_iteration_us(chain, _configurations(chain, goals, seed + 1)),
    )
