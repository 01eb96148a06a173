"""The perception service on the bus: frames from the camera service, objects and tray out."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import running_sim

from services.bus import keys
from services.bus.rpc import RpcError, call
from services.evaluator.perception import true_tray
from services.perception.messages import ObjectsReply, ObjectsRequest, TrayReply, TrayRequest
from services.perception.service import PerceptionService
from services.world.spec import SCENES_DIR

pytestmark = pytest.mark.render


def _small_copy(tmp_path, scene: str):
    """The shipped scene with a 320 x 240 head camera that renders only on request."""
    text = (SCENES_DIR / f"{scene}.yaml").read_text()
    text = text.replace("width: 640", "width: 320").replace("height: 480", "height: 240")
    text = text.replace("rate_hz: 2", "rate_hz: 0")
    path = tmp_path / f"{scene}_small.yaml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module", params=["home_tidyup", "home_tidyup_tray_occupied"])
def running(request, tmp_path_factory):
    path = _small_copy(tmp_path_factory.mktemp("scenes"), request.param)
    with running_sim(path, PerceptionService) as (host, session):
        yield request.param, host, session


def test_objects_and_tray_from_bus_frames(running) -> None:
    scene, host, session = running
    if scene == "home_tidyup":
        reply = call(
            session, keys.perception("objects"), ObjectsRequest(), ObjectsReply, timeout_s=120
        )
        assert len(reply.objects) == 5
        for obj in reply.objects:
            assert obj.top_mask.numpy().sum() > 1000  # > 10 cm² at 1 mm/px
            assert obj.points_world.shape[1] == 3
        assert reply.support_normal[2] > 0.99  # the floor
        # The picture the masks were cut from comes with them (CLIP's input): each object's
        # image mask covers pixels of its colour, not the grey floor.
        rgb = reply.rgb.numpy()
        for obj in reply.objects:
            mask = obj.image_mask.numpy()
            assert mask.shape == rgb.shape[:2] and rgb.dtype == np.uint8
            px = rgb[mask].astype(int)
            assert np.median(px.max(axis=1) - px.min(axis=1)) > 40  # saturated, not grey
        return
    reply = call(session, keys.perception("tray"), TrayRequest(), TrayReply, timeout_s=120)
    truth = true_tray(host.world, "tray").corners_m()
    errors_mm = [
        1000 * min(np.linalg.norm(truth - c, axis=1)) for c in reply.corners_world_m.numpy()
    ]
    assert max(errors_mm) < 5.0
    free = reply.free_mask.numpy()
    assert free.shape == (290, 370) and 0.5 < reply.free_fraction < 0.98


def test_unknown_tray_size_is_a_typed_error(running) -> None:
    _, _, session = running
    with pytest.raises(RpcError) as info:
        call(session, keys.perception("tray"), TrayRequest(tray="nope"), TrayReply, timeout_s=30)
    assert info.value.code == "bad_request" and "tray_37x29" in info.value.message


def test_a_region_out_of_view_is_a_typed_error(running) -> None:
    """A look for objects around a point the camera does not see says so (it was an
    internal error: a plane fit to no points)."""
    _, _, session = running
    with pytest.raises(RpcError) as info:
        call(
            session,
            keys.perception("objects"),
            ObjectsRequest(roi=(40.0, 40.0, 0.1)),
            ObjectsReply,
            timeout_s=60,
        )
    assert info.value.code == "not_found" and "out of the camera's view" in info.value.message
