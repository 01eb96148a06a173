"""The store's product table (services/world/products.py): the markers printed on each item,
numbered per dictionary and the same whatever the seed, where each sits on its item (store
paper eq. 3's offsets), and each item's expiry against the store's clock."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from services.common.yamlio import ConfigError
from services.world.geometry import part_points
from services.world.products import object_name, product_table
from services.world.spec import MarkerSpec, ObjectModel, load_catalog, load_scene


def _table(name: str = "store"):
    return product_table(load_scene(name), load_catalog().objects)


def test_every_marker_of_the_store_has_its_own_id_and_lies_on_its_items_face() -> None:
    table = _table()
    by_marker = table.by_marker()
    catalog = load_catalog().objects
    assert len(by_marker) == sum(len(p.markers) for p in table.products)
    assert len(by_marker) == sum(len(catalog[p.type].markers) for p in table.products)
    for dictionary in table.dictionaries():  # each numbered 0..n-1
        ids = sorted(i for d, i in by_marker if d == dictionary)
        assert ids == list(range(len(ids))), dictionary
    assert {"DICT_6X6_250", "DICT_4X4_50"} <= set(table.dictionaries())
    for product in table.products:
        model = catalog[product.type]
        for marker in product.markers:
            frame = marker.in_object
            assert np.allclose(frame[:3, :3].T @ frame[:3, :3], np.eye(3))
            assert np.linalg.det(frame[:3, :3]) == pytest.approx(1.0)  # a marker reads unmirrored
            normal = frame[:3, 2]
            assert np.dot(normal, marker_spec(model, marker).direction) > np.cos(np.radians(20))
            if abs(normal[2]) < 0.9:  # on a side: its y is up the face
                assert frame[2, 1] > 0
            # Its print (quiet zone included), 0.5 mm in, lies on the object's outer surface:
            # on a part's hull (a cup's curved side: within 1 mm of it) and inside none.
            half = marker.side_m * (1 + 2 / 6) / 2
            corners = [
                frame[:3, 3] - 0.0005 * normal + half * (a * frame[:3, 0] + b * frame[:3, 1])
                for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))
            ]
            for p in [frame[:3, 3] - 0.0005 * normal, *corners]:
                out = [_outside_m(part, p) for part in model.parts]
                assert min(out) == pytest.approx(0.0, abs=0.001), (product.type, marker.face)
                assert min(out) > -1e-6, (product.type, marker.face)


def marker_spec(model: ObjectModel, marker) -> MarkerSpec:
    return next(m for m in model.markers if m.label == marker.face and m.side_m == marker.side_m)


def _outside_m(part, point) -> float:
    """How far ``point`` is outside the part's hull (negative: inside)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(part_points(part))
    return float(np.max(hull.equations[:, :3] @ point + hull.equations[:, 3]))


def test_ids_are_numbered_per_dictionary_in_the_scene_files_order() -> None:
    scene = load_scene("store")
    catalog = dict(load_catalog().objects)
    lunch = catalog["lunch_box"]
    catalog["lunch_box"] = ObjectModel(
        mass_kg=lunch.mass_kg,
        parts=lunch.parts,
        markers=[MarkerSpec(face="+z", dictionary="DICT_5X5_50", side_m=0.006)],
    )  # (a dictionary no other product prints)
    table = product_table(scene, catalog)
    four = [
        (p.name, m.marker_id) for p in table.products for m in p.markers if "5X5" in m.dictionary
    ]
    assert [i for _, i in four] == [0, 1, 2]  # the three lunch boxes, in file order
    assert [n for n, _ in four] == ["lunch_box_0", "lunch_box_1", "lunch_box_18"]
    six = sorted(m.marker_id for p in table.products for m in p.markers if "6X6" in m.dictionary)
    others = [o for o in scene.objects if o.type != "lunch_box"]
    count = sum(m.dictionary == "DICT_6X6_250" for o in others for m in catalog[o.type].markers)
    assert six == list(range(count))


def test_one_of_each_types_two_on_the_shelf_is_past_its_expiry() -> None:
    scene = load_scene("store")
    table = _table()
    shelf = {object_name(o, i) for i, o in enumerate(scene.objects) if "shelf" in (o.support or "")}
    due = [p for p in table.products if p.expiry is not None and p.expiry < scene.clock_time]
    assert all(p.name in shelf for p in due)
    assert sorted(p.type for p in due) == sorted({p.type for p in table.products})
    for product in table.products:  # the container's restock is the freshest of its type
        if product.name not in shelf:
            same = [p.expiry for p in table.products if p.type == product.type]
            assert product.expiry == max(same)


@pytest.mark.parametrize(
    "extra,line,field,problem",
    [
        ("clock: soon\n", 2, "clock", "ISO date"),
        (
            "objects:\n  - type: rice_ball\n    pose: {x_m: 1.0}\n    expiry: tomorrow\n",
            5,
            "objects[0].expiry",
            "expiry must be an ISO date",
        ),
    ],
)
def test_a_bad_date_is_named_with_its_line(tmp_path, extra, line, field, problem) -> None:
    path = tmp_path / "dated.yaml"
    path.write_text("name: dated\n" + textwrap.dedent(extra))
    with pytest.raises(ConfigError) as info:
        load_scene(str(path))
    assert (info.value.line, info.value.field) == (line, field), str(info.value)
    assert problem in info.value.problem


def test_a_scene_printing_more_markers_than_its_dictionary_holds_is_refused(tmp_path) -> None:
    rows = "".join(
        f"  - {{type: rice_ball, pose: {{x_m: {0.2 * i:.1f}}}}}\n" for i in range(126)
    )  # 2 markers each: 252 > 250
    path = tmp_path / "crowded.yaml"
    path.write_text("name: crowded\nobjects:\n" + rows)
    with pytest.raises(ConfigError, match="more markers of DICT_6X6_250 than it has ids"):
        load_scene(str(path))


def test_an_unknown_dictionary_is_refused() -> None:
    with pytest.raises(ValueError, match="OpenCV ArUco dictionary"):
        MarkerSpec(face="+z", dictionary="DICT_6X6_999")
