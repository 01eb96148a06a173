"""The tidy-up evaluator on hand-made ground truth: on tray, posture, overlap, fell."""

from __future__ import annotations

import math

import numpy as np

from services.bus.messages import SimTruth, TrueFurniture, TrueObject
from services.common.geometry import rpy_to_matrix
from services.world.trays import load_trays
from services.evaluator.tidyup import fell, score
from services.posture.shape import model_surface
from services.world.spec import load_catalog

CATALOG = load_catalog().objects
SIZES = load_trays()
TRAY = TrueFurniture(
    name="tray", kind="tray", center_xy_m=(0.0, -1.6), yaw_rad=0.0, top_z_m=0.47, tray="tray_37x29"
)


def obj(name, type_, xy, z_bottom=0.47, rpy=(0.0, 0.0, 0.0)) -> TrueObject:
    model = CATALOG[type_]
    rot = rpy_to_matrix(rpy)
    pts, _ = model_surface(model, 0.005)
    lowest = float((pts @ rot.T)[:, 2].min())
    return TrueObject(
        name=name,
        type=type_,
        position_m=(xy[0], xy[1], z_bottom - lowest),
        rotation=rot.tolist(),
        speed_m_s=0.0,
    )


def truth(*objects) -> SimTruth:
    return SimTruth(sim_time_s=1.0, seed=0, objects=list(objects), furniture=[TRAY])


def test_an_upright_can_on_the_tray_succeeds_and_one_on_the_floor_does_not() -> None:
    s = score(
        truth(
            obj("can", "tomato_soup_can", (0.05, -1.6)),
            obj("away", "coffee_can", (1.0, 0.0), z_bottom=0.0),
        ),
        CATALOG,
        SIZES,
    )
    assert s["can"].success
    assert not s["away"].on_tray and not s["away"].success


def test_a_lying_can_is_not_default_and_upside_down_is() -> None:
    s = score(
        truth(
            obj("lying", "chips_can", (0.0, -1.6), rpy=(math.pi / 2, 0, 0)),
            obj("flipped", "tomato_soup_can", (0.12, -1.55), rpy=(math.pi, 0, 0)),
        ),
        CATALOG,
        SIZES,
    )
    assert not s["lying"].default_posture and s["lying"].tilt_deg > 80
    assert s["flipped"].default_posture


def test_overlapping_objects_are_both_marked() -> None:
    s = score(
        truth(
            obj("a", "cracker_box", (0.0, -1.6)),
            obj("b", "tomato_soup_can", (0.04, -1.6)),
            obj("c", "coffee_can", (-0.12, -1.5)),
        ),
        CATALOG,
        SIZES,
    )
    assert s["a"].overlaps == ["b"] and s["b"].overlaps == ["a"] and not s["c"].overlaps
    assert not s["a"].success and s["c"].success


def test_an_object_knocked_over_counts_as_fallen() -> None:
    before = score(truth(obj("a", "chips_can", (0.0, -1.6))), CATALOG, SIZES)
    knocked = obj("a", "chips_can", (0.05, -1.6), rpy=(math.pi / 2, 0, 0))
    after = score(truth(knocked), CATALOG, SIZES)
    assert fell(before, after) == ["a"]
    assert fell(before, before) == []
    assert np.isfinite(after["a"].tilt_deg)
