"""The packing service over a real Zenoh session: plan, world pose via corners, typed errors."""

from __future__ import annotations

import numpy as np
import pytest

from services.bus import keys
from services.bus.codec import NDArray
from services.bus.messages import Ack
from services.bus.rpc import RpcError, call
from services.packing.messages import PackReply, PackRequest
from services.packing.service import PackingService


@pytest.fixture
def packing(bus_session):
    with PackingService(session=bus_session):
        yield bus_session


def _request(free: np.ndarray, obj: np.ndarray, **kw) -> PackRequest:
    return PackRequest(free_mask=NDArray.of(free), object_mask=NDArray.of(obj), **kw)


def test_plan_on_an_empty_tray_lands_inside_it(packing) -> None:
    free = np.ones((290, 370), bool)
    obj = np.ones((60, 160), bool)  # cracker box footprint, 1 mm/px
    # A tray 1 m ahead of the origin, axis-aligned: TL, TR, BL, BR in the world (z = 0.45 m).
    corners = np.array(
        [[1.0, 0.145, 0.45], [1.37, 0.145, 0.45], [1.0, -0.145, 0.45], [1.37, -0.145, 0.45]]
    )
    # Tray y (depth) runs from TL to BL, along world -y: mirrored, as a top view is.
    reply = call(
        packing,
        keys.packing_plan(),
        _request(free, obj, tray_corners_world_m=NDArray.of(corners)),
        PackReply,
        timeout_s=10,
    )
    assert reply.feasible
    assert 0 <= reply.x_mm <= 370 and 0 <= reply.y_mm <= 290
    assert 1.0 <= reply.world_x_m <= 1.37 and -0.145 <= reply.world_y_m <= 0.145
    assert reply.world_z_m == pytest.approx(0.45)
    assert reply.world_x_m == pytest.approx(1.0 + reply.x_mm / 1000, abs=1e-6)
    assert reply.world_y_m == pytest.approx(0.145 - reply.y_mm / 1000, abs=1e-6)


def test_full_tray_answers_no_feasible_placement(packing) -> None:
    free = np.zeros((290, 370), bool)
    reply = call(
        packing,
        keys.packing_plan(),
        _request(free, np.ones((66, 66), bool)),
        PackReply,
        timeout_s=10,
    )
    assert not reply.feasible and "no feasible placement" in reply.reason


def test_wrong_message_is_a_typed_error(packing) -> None:
    with pytest.raises(RpcError) as info:
        call(
            packing, keys.packing_plan(), Ack(detail="not a plan request"), PackReply, timeout_s=10
        )
    assert info.value.code == "bad_request"


def test_request_rejects_a_non_boolean_mask() -> None:
    with pytest.raises(ValueError, match="free_mask must be bool"):
        _request(np.ones((10, 10), np.float32), np.ones((2, 2), bool))
