"""Ground truth for the camera calibration experiment: where a fixed camera really is.

The camera's pose is the scene file's (the sim places it there, exactly): its eye and its
look-at point, in the OpenCV convention the frames use (x right, y down, z forward). The
fitted camera -> world is the fit's camera -> UR base composed with the UR base in the world
that the robot's own forward kinematics gave (its joint states; exact in the sim), so its
error is the fit's.
"""

from __future__ import annotations

import numpy as np

from services.common.geometry import look_at
from services.world.spec import Scene


def true_camera_to_world(scene: Scene, name: str) -> np.ndarray:
    """The fixed camera ``name`` as the scene file sets it (SAPIEN's look-at frame, x
    forward, y left, z up) in the OpenCV convention (x right, y down, z forward), 4 x 4."""
    cams = {c.name: c for c in scene.cameras}
    if name not in cams:
        raise KeyError(f"no fixed camera {name!r} in scene {scene.name!r}")
    cam = cams[name]
    if cam.look_at_m is None:
        raise ValueError(f"camera {name!r} has no look_at_m: its truth is not read from that")
    eye = np.asarray(cam.pose.xyz_m, float)
    r = look_at(eye, np.asarray(cam.look_at_m, float))
    t = np.eye(4)
    t[:3, :3] = np.stack([-r[:, 1], -r[:, 2], r[:, 0]], axis=1)
    t[:3, 3] = eye
    return t
