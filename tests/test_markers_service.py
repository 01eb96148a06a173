"""The perception service's ``markers`` query on the store: the UR5e's wrist camera, aimed at
the middle tier from 0.55 m, gives the products there by their ArUco markers over a window of
its frames (sim time), each within 3 mm of where the simulator has it; the products out of
view are named missing with the reason; each within 2 deg of its true orientation, the
shelf's front (from the map) telling apart the two poses a small marker's corners fit alike."""

from __future__ import annotations

import time

import numpy as np
import pytest
from conftest import running_sim
from scipy.spatial.transform import Rotation

from services.arm.aim import aim_camera
from services.bus import keys
from services.bus.codec import encode
from services.bus.latest import Latest
from services.bus.messages import JointState, JointTargets
from services.bus.rpc import call
from services.common.geometry import rot_z
from services.perception.messages import MarkersReply, MarkersRequest, ProductMarkers
from services.perception.service import PerceptionService
from services.robots.ur5e import UR5E
from services.world.products import object_name, product_table
from services.world.spec import load_catalog, load_scene

pytestmark = [pytest.mark.render, pytest.mark.slow]

TARGET_M = np.array([0.83, -0.05, 0.85])  # the middle tier's products' fronts


def test_the_wrist_camera_locates_the_middle_tiers_products_by_their_markers() -> None:
    scene = load_scene("store")
    wrist = next(c for c in scene.robot.cameras if c.name == "wrist")
    table = product_table(scene, load_catalog().objects)
    tiers = {object_name(o, i): o.support for i, o in enumerate(scene.objects)}
    with running_sim("store", PerceptionService) as (host, session):
        states = Latest(session, keys.joint_state(), JointState)
        now = states.get(timeout_s=60)
        q = dict(zip(now.names, now.positions, strict=True))
        aimed = aim_camera(UR5E, wrist, q, TARGET_M, standoff_m=0.55)
        arm = list(UR5E.arm_joints)
        move = JointTargets(
            names=arm, positions=[aimed[j] for j in arm], duration_s=2.0, command_id=7
        )
        session.put(keys.joint_targets(), encode(move))
        deadline = time.monotonic() + 120
        while 7 not in states.get().done_ids and time.monotonic() < deadline:
            time.sleep(0.1)
        assert 7 in states.get().done_ids, "the arm did not get there"
        shelf = next(f for f in scene.furniture if f.name == "shelf")
        front = rot_z(np.deg2rad(shelf.pose.yaw_deg)) @ np.array([0.0, -1.0, 0.0])
        req = MarkersRequest(
            products=[ProductMarkers.of(p) for p in table.products],
            camera="wrist",
            window_s=30.0,  # the 8 frames stop it first, however slowly the sim runs
            max_frames=8,  # a 30 px marker's yaw and pitch scatter ~3 deg a frame
            facing_xy=(float(front[0]), float(front[1])),  # the shelf's front, from the map
        )
        reply = call(session, keys.perception("markers"), req, MarkersReply, timeout_s=300)
        truth = {n: e.pose.to_transformation_matrix() for n, (_, e) in host.world.objects.items()}
    assert reply.frames == 8 and reply.unknown_detections == 0
    located = {p.name: p for p in reply.products}
    assert len(located) >= 3, reply.missing
    for name, p in located.items():
        assert tiers[name] == "shelf:1", f"{name} is not on the tier in view"
        pose = p.product_to_world.numpy()
        error_mm = 1e3 * np.linalg.norm(pose[:3, 3] - truth[name][:3, 3])
        angle = Rotation.from_matrix(truth[name][:3, :3].T @ pose[:3, :3]).magnitude()
        assert error_mm < 3.0, (name, error_mm)
        assert np.degrees(angle) < 2.0, (name, np.degrees(angle))
        assert p.kept >= 2 and p.sightings <= reply.frames
    # Every product is accounted for: located, or missing with the reason.
    assert set(located) | set(reply.missing) == {p.name for p in table.products}
    assert reply.missing["rice_ball_12"] == "no marker of it seen"  # the top tier, out of view
