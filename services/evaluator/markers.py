"""Ground truth for the marker experiments: where a product is in the simulator."""

from __future__ import annotations

import numpy as np

from services.sim.world import World


def true_pose(world: World, name: str) -> np.ndarray:
    """The product's frame in the world (4 x 4), as the simulator has it."""
    if name not in world.objects:
        raise KeyError(f"no object {name!r} in the world")
    return world.objects[name][1].pose.to_transformation_matrix().astype(np.float64)
