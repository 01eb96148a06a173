"""The store's products in PhysX: each convex part's hull is the one PhysX collides with (its
cooking keeps every point), a product's mass is its catalog mass with its centre of mass where
its shape puts it, and every type comes to rest upright, on a shelf board and in the
container, and stays there without creeping or rocking. No rendering, no robot."""

from __future__ import annotations

import numpy as np
import pytest
import sapien
from scipy.spatial import ConvexHull

from services.sim.world import build_world, settle
from services.world.geometry import local_points, part_points
from services.world.spec import Shape, load_catalog, load_scene

CONVEX = (Shape.PRISM, Shape.FRUSTUM, Shape.CONVEX)


def _body(entity) -> sapien.physx.PhysxRigidDynamicComponent:
    return entity.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent)


def _tilt_deg(entity) -> float:
    return float(
        np.degrees(np.arccos(np.clip(entity.pose.to_transformation_matrix()[2, 2], -1, 1)))
    )


def test_physx_collides_with_every_point_of_each_parts_hull() -> None:
    """PhysX's convex cooking drops a hull point within about 0.7 mm of its neighbours' plane
    (a 12 mm arc in 15 deg steps lost half of them, and a rice ball's flat bottom a corner);
    the catalog's parts keep theirs."""
    material = sapien.physx.PhysxMaterial(0.5, 0.5, 0.0)
    checked = 0
    for name, model in load_catalog().objects.items():
        for i, part in enumerate(model.parts):
            if part.shape not in CONVEX:
                continue
            points = local_points(part)
            shape = sapien.physx.PhysxCollisionShapeConvexMesh(
                vertices=points.astype(np.float32),
                scale=np.ones(3, np.float32),
                material=material,
            )
            cooked = np.asarray(shape.get_vertices(), float)
            assert len(cooked) == len(points), (name, i)
            gap = np.min(np.linalg.norm(points[:, None] - cooked[None], axis=2), axis=1)
            assert gap.max() < 1e-6, (name, i)
            checked += 1
    assert checked >= 12


@pytest.fixture(scope="module")
def store():
    world = build_world(load_scene("store"), seed=0, with_robot=False)
    settle(world, 1.0)
    return world


def _solid_centroid(points: np.ndarray) -> np.ndarray:
    """The centroid of the solid convex hull of ``points`` (its tetrahedra from an inner point)."""
    hull = ConvexHull(points)
    inner = points.mean(axis=0)
    a, b, c = (points[hull.simplices[:, k]] - inner for k in range(3))
    volume = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
    return inner + ((a + b + c) / 4 * volume[:, None]).sum(axis=0) / volume.sum()


def test_a_products_mass_is_its_catalogs_and_its_centre_of_mass_its_shapes(store) -> None:
    checked = 0
    for placed, entity in store.objects.values():
        model = store.catalog.objects[placed.type]
        body = _body(entity)
        assert body.mass == pytest.approx(model.mass_kg, rel=1e-5), placed.name
        if len(model.parts) == 1 and model.parts[0].shape in CONVEX:
            centroid = _solid_centroid(part_points(model.parts[0]))
            assert body.cmass_local_pose.p == pytest.approx(centroid, abs=2e-4), placed.name
            checked += 1
    assert checked >= 2
    sandwich = next(e for p, e in store.objects.values() if p.type == "sandwich")
    # A wedge's mass sits low and to the back, over its upright back: a third of the way in.
    y, z = _body(sandwich).cmass_local_pose.p[1:]
    assert y > 0.015 and z < -0.015


def test_every_product_rests_upright_on_a_board_and_in_the_container_without_creeping(
    store,
) -> None:
    types_on = {"shelf": set(), "container": set()}
    before = {n: (e.pose.p.copy(), _tilt_deg(e)) for n, (_, e) in store.objects.items()}
    settle(store, 4.0)
    for name, (placed, entity) in store.objects.items():
        moved = np.linalg.norm(entity.pose.p - before[name][0])
        assert moved < 1e-4, (name, moved)  # no creep: under 0.1 mm in 4 s
        assert _tilt_deg(entity) < 0.5 and abs(_tilt_deg(entity) - before[name][1]) < 0.05, name
        where = "container" if placed.support == "container" else "shelf"
        types_on[where].add(placed.type)
    assert (
        types_on["shelf"]
        == types_on["container"]
        == {o.type for o in store.spec.objects}  # the nine types, each on both
    )
    assert len(types_on["shelf"]) == 9 and all(
        store.catalog.objects[t].markers for t in types_on["shelf"]
    )
