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


def test_a_request_can_ask_for_a_wider_margin(packing) -> None:
    """A 40 x 40 mm box beside a taken half of the tray: 5 mm from it with the packer's own
    margin, 20 mm with the margin asked for (the plan after a blocked placement)."""
    free = np.ones((100, 200), bool)
    free[:, :100] = False  # the left half taken

    def gap(**kw) -> float:
        reply = call(
            packing,
            keys.packing_plan(),
            _request(free, np.ones((40, 40), bool), **kw),
            PackReply,
            timeout_s=10,
        )
        assert reply.feasible, reply
        return reply.x_mm - 20 - 100  # the box's left edge to the taken half

    assert gap() == pytest.approx(5, abs=1.0)
    assert gap(margin_mm=20.0) == pytest.approx(20, abs=1.0)
    with pytest.raises(ValueError, match="margin_mm"):
        _request(free, np.ones((4, 4), bool), margin_mm=-1.0)


def test_a_tall_neighbour_is_kept_the_tall_margin_from(packing) -> None:
    """The same box beside the same taken half: 5 mm from it when what stands there is 10 cm
    tall, 12 mm (``tall_margin_mm``) when it is 20 cm tall (a chips can tips when touched)."""
    free = np.ones((100, 200), bool)
    free[:, :100] = False

    def gap(height_mm: float) -> float:
        heights = np.where(free, 0.0, height_mm).astype(np.float32)
        reply = call(
            packing,
            keys.packing_plan(),
            _request(free, np.ones((40, 40), bool), height_mm=NDArray.of(heights)),
            PackReply,
            timeout_s=10,
        )
        assert reply.feasible, reply
        return reply.x_mm - 20 - 100

    assert gap(100.0) == pytest.approx(5, abs=1.0)
    assert gap(200.0) == pytest.approx(12, abs=1.0)


def test_wrong_message_is_a_typed_error(packing) -> None:
    with pytest.raises(RpcError) as info:
        call(
            packing, keys.packing_plan(), Ack(detail="not a plan request"), PackReply, timeout_s=10
        )
    assert info.value.code == "bad_request"


def test_request_rejects_a_non_boolean_mask() -> None:
    with pytest.raises(ValueError, match="free_mask must be bool"):
        _request(np.ones((10, 10), np.float32), np.ones((2, 2), bool))


def _disc(d: int) -> np.ndarray:
    r = (d - 1) / 2
    yy, xx = np.mgrid[:d, :d]
    return (xx - r) ** 2 + (yy - r) ** 2 <= r * r


# A tray whose x runs along world -x: a plan at tray yaw 0 turns the object half a turn.
TURNED_TRAY = np.array(
    [[1.37, -0.145, 0.45], [1.0, -0.145, 0.45], [1.37, 0.145, 0.45], [1.0, 0.145, 0.45]]
)


def test_a_footprint_symmetric_about_the_grasp_turns_less_than_a_quarter_turn(packing) -> None:
    """A can grasped at its centre: turned by the planned yaw or half a turn less, its
    footprint (and the fingers' band and palm) is the same; the reply has the smaller turn.
    An L-shaped object keeps the planned turn."""
    disc = _disc(34)
    ell = np.zeros((40, 40), bool)
    ell[:, :10] = ell[30:, :] = True
    for obj, grasp, symmetric in ((disc, (16.5, 16.5), True), (ell, (5.0, 20.0), False)):
        reply = call(
            packing,
            keys.packing_plan(),
            _request(
                np.ones((145, 185), bool),
                obj,
                mm_per_px=2.0,
                grasp_px=grasp,
                gripper_opening_mm=90.0,
                tray_corners_world_m=NDArray.of(TURNED_TRAY),
            ),
            PackReply,
            timeout_s=10,
        )
        assert reply.feasible
        from services.packing import fit_tray_transform, tray_to_world

        t = fit_tray_transform(TURNED_TRAY, width_mm=370, depth_mm=290)
        planned = tray_to_world(t, reply.x_mm, reply.y_mm, reply.yaw_rad).yaw_rad
        turn = np.angle(np.exp(1j * (reply.world_yaw_rad - planned)))
        if symmetric:
            assert abs(reply.world_yaw_rad) <= np.pi / 2 + 1e-9
            assert min(abs(turn), abs(abs(turn) - np.pi)) < 1e-9  # the plan's, or half a turn off
        else:
            assert abs(turn) < 1e-9


def test_half_turn_symmetry_is_about_the_given_point() -> None:
    from services.packing.kernels import half_turn_symmetric

    box = np.ones((10, 20), bool)
    assert half_turn_symmetric(box, (9.5, 4.5))
    assert not half_turn_symmetric(box, (4.5, 4.5))  # off-centre: the turn moves it
    assert half_turn_symmetric(_disc(33), (16.0, 16.0))
    ell = np.zeros((20, 20), bool)
    ell[:, :5] = ell[15:, :] = True
    assert not half_turn_symmetric(ell, (10.0, 10.0))
