"""Convex part shapes of the catalog (prism, frustum, convex; services/world/convex.py,
geometry.py, faces.py): profiles checked and rounded, meshes that close outward round the hull
PhysX is given, markers placed on slanted and curved faces, and catalog errors that name file,
line and field. No SAPIEN."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from services.common.yamlio import ConfigError
from services.world.convex import HULL_DETAIL_M, rounded_polygon
from services.world.faces import marker_frame
from services.world.geometry import local_points, part_mesh, part_points
from services.world.spec import Axis, MarkerSpec, ObjectModel, Part, Shape, load_catalog

TRIANGLE = [[-0.0565, -0.0425], [0.0565, -0.0425], [0.0, 0.0545]]


def test_a_rounded_corner_is_an_arc_tangent_to_both_edges() -> None:
    sharp = np.array(TRIANGLE)
    r = 0.012
    pts = rounded_polygon(TRIANGLE, r)
    assert pts[:, 1].min() == pytest.approx(-0.0425)  # the flat bottom stays where it was
    # Every point lies inside the sharp triangle, on or in the inset by r's Minkowski sum:
    # at most r from the triangle shrunk by r, and exactly r for the arcs' points.
    hull = ConvexHull(sharp)
    normals, offsets = hull.equations[:, :2], -hull.equations[:, 2]
    assert np.all(pts @ normals.T <= offsets + 1e-9)
    # The bottom edge's straight run: its two ends are the arcs' tangent points.
    bottom = pts[np.abs(pts[:, 1] + 0.0425) < 1e-9]
    assert len(bottom) == 2
    t = r / math.tan(math.atan2(0.097, 0.0565) / 2)  # (the bottom corners' inner angle)
    assert sorted(bottom[:, 0]) == pytest.approx([-0.0565 + t, 0.0565 - t])
    # Every point stands off its neighbours' chord by about the hull detail (PhysX's cooking
    # drops a point under about 0.7 mm off: a finer arc would lose points).
    for i in range(len(pts)):
        a, p, b = pts[i - 1], pts[i], pts[(i + 1) % len(pts)]
        (cx, cy), (dx, dy) = b - a, p - a
        off = abs(cx * dy - cy * dx) / math.hypot(cx, cy)
        assert off > 0.8 * HULL_DETAIL_M, (i, off)


def test_a_clockwise_profile_is_the_same_polygon() -> None:
    assert np.allclose(rounded_polygon(TRIANGLE[::-1], 0.01), rounded_polygon(TRIANGLE, 0.01))


@pytest.mark.parametrize(
    "profile,radius,problem",
    [
        ([[0, 0], [0.1, 0], [0.05, 0.02], [0.1, 0.1], [0, 0.1]], 0.0, "not convex at point 2"),
        ([[0, 0], [0.1, 0]], 0.0, "three or more"),
        ([[0, 0], [0.1, 0], [0.1, 0], [0, 0.1]], 0.0, "repeats a point"),
        ([[0, 0], [0.1, 0], [0.2, 0], [0.1, 0.1]], 0.0, "not convex at point 1"),
        (TRIANGLE, 0.04, "too large for the profile"),
    ],
    ids=["concave", "two_points", "repeated", "collinear", "radius_too_large"],
)
def test_a_bad_profile_is_refused_saying_why(profile, radius, problem) -> None:
    with pytest.raises(ValueError, match=problem):
        rounded_polygon(profile, radius)


def _volume(mesh) -> float:
    v, t = mesh.vertices.astype(float), mesh.triangles
    return float(np.einsum("ij,ij->i", v[t[:, 0]], np.cross(v[t[:, 1]], v[t[:, 2]])).sum() / 6)


PARTS = {
    "prism_y": Part(shape=Shape.PRISM, profile_m=TRIANGLE, length_m=0.035, corner_radius_m=0.012),
    "prism_x": Part(
        shape=Shape.PRISM,
        axis=Axis.X,
        profile_m=[[-0.06, -0.06], [0.06, -0.06], [0.06, 0.06]],
        length_m=0.07,
        xyz_m=(0.01, 0.02, 0.03),
        rpy_deg=(0, 0, 30),
    ),
    "frustum": Part(shape=Shape.FRUSTUM, radius_bottom_m=0.029, radius_top_m=0.037, height_m=0.1),
    "convex": Part(
        shape=Shape.CONVEX,
        vertices_m=[
            (x * (0.092 + 0.006 * t), y * (0.067 + 0.006 * t), -0.025 + 0.036 * t)
            for t in (0, 1)
            for x in (-1, 1)
            for y in (-1, 1)
        ],
    ),
}


@pytest.mark.parametrize("part", PARTS.values(), ids=PARTS.keys())
def test_a_parts_mesh_closes_outward_round_its_hull(part: Part) -> None:
    mesh = part_mesh(part)
    hull = ConvexHull(part_points(part))
    if part.shape is Shape.FRUSTUM:  # drawn rounder than its hull: the true frustum's volume
        rb, rt, h = part.radius_bottom_m, part.radius_top_m, part.height_m
        want = math.pi * h / 3 * (rb * rb + rb * rt + rt * rt)
        assert _volume(mesh) == pytest.approx(want, rel=0.01)
        assert hull.volume == pytest.approx(want, rel=0.03)
    else:
        assert _volume(mesh) == pytest.approx(hull.volume, rel=1e-6)
    v, t = mesh.vertices.astype(float), mesh.triangles
    geometric = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    drawn = mesh.normals[t].sum(axis=1)
    assert np.all(np.einsum("ij,ij->i", geometric, drawn) > 0)  # shading normals face out
    assert np.allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-6)


def test_a_prism_is_its_profile_along_its_axis() -> None:
    part = PARTS["prism_y"]
    pts = local_points(part)
    assert np.ptp(pts[:, 1]) == pytest.approx(0.035)  # y: the extrusion
    assert np.ptp(pts[:, 0]) == pytest.approx(0.0952, abs=0.0005)  # x, z: the rounded profile
    assert pts[:, 2].min() == pytest.approx(-0.0425)


def _model(*parts: Part) -> ObjectModel:
    return ObjectModel(mass_kg=0.1, parts=list(parts))


def test_a_marker_lies_on_the_slanted_or_curved_face_it_asks_for() -> None:
    rice = _model(PARTS["prism_y"])
    slope = marker_frame(rice, MarkerSpec(normal=(1, 0, 0.6)), 0.0)
    edge = np.array([0.097, 0.0565]) / math.hypot(0.097, 0.0565)  # the right side's normal
    assert slope[:3, 2] == pytest.approx([edge[0], 0, edge[1]], abs=1e-6)
    assert slope[:3, 0] == pytest.approx([0, 1, 0], abs=1e-6)  # x right seen from outside
    assert slope[2, 1] > 0  # y up the slope
    # Its centre is on that face's plane.
    on = slope[:3, 3] @ slope[:3, 2]
    assert on == pytest.approx(np.max(part_points(PARTS["prism_y"]) @ slope[:3, 2]), abs=1e-9)
    cup = _model(PARTS["frustum"])
    side = marker_frame(cup, MarkerSpec(face="-y"), 0.0005)
    lean = math.atan2(0.029 - 0.037, 0.1)  # a cup wider at the top: its side looks down
    assert side[:3, 2] == pytest.approx([0, -math.cos(lean), math.sin(lean)], abs=1e-9)
    assert side[:3, 3] == pytest.approx(
        [0, -0.033 - 0.0005 * math.cos(lean), 0.0005 * math.sin(lean)], abs=1e-9
    )


def test_a_marker_that_fits_no_face_that_way_is_refused() -> None:
    rice = _model(PARTS["prism_y"])
    with pytest.raises(ValueError, match="no face within 20 deg"):  # the rounded apex
        marker_frame(rice, MarkerSpec(face="+z"), 0.0)
    with pytest.raises(ValueError, match="no face within 20 deg"):
        marker_frame(rice, MarkerSpec(face="-y", side_m=0.05), 0.0)


PART = "{shape: prism, length_m: 0.035, profile_m: [[-0.05, -0.04], [0.05, -0.04], [0, 0.05]]}"
CATALOG_BROKEN = {
    "concave_profile": (
        "  x:\n    mass_kg: 0.1\n    parts:\n"
        "      - shape: prism\n        length_m: 0.03\n"
        "        profile_m: [[0, 0], [0.1, 0], [0.05, 0.02], [0.1, 0.1], [0, 0.1]]\n",
        7,
        "objects.x.parts[0].profile_m",
        "not convex at point 2",
    ),
    "radius_too_large": (
        "  x:\n    mass_kg: 0.1\n    parts:\n"
        "      - shape: prism\n        length_m: 0.03\n        corner_radius_m: 0.05\n"
        "        profile_m: [[-0.05, -0.04], [0.05, -0.04], [0, 0.05]]\n",
        7,
        "objects.x.parts[0].corner_radius_m",
        "too large for the profile",
    ),
    "a_frustum_given_a_cylinders_radius": (
        "  x:\n    mass_kg: 0.1\n    parts:\n      - shape: frustum\n        radius_m: 0.03\n"
        "        radius_bottom_m: 0.03\n        radius_top_m: 0.04\n        height_m: 0.1\n",
        6,
        "objects.x.parts[0].radius_m",
        "a frustum part takes radius_bottom_m, radius_top_m, height_m, not radius_m",
    ),
    "prism_without_length": (
        "  x:\n    mass_kg: 0.1\n    parts:\n      - shape: prism\n"
        "        profile_m: [[-0.05, -0.04], [0.05, -0.04], [0, 0.05]]\n",
        5,
        "objects.x.parts[0].shape",
        "a prism part needs profile_m and length_m",
    ),
    "flat_convex": (
        "  x:\n    mass_kg: 0.1\n    parts:\n      - shape: convex\n"
        "        vertices_m: [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]]\n",
        6,
        "objects.x.parts[0].vertices_m",
        "lie in one plane",
    ),
    "marker_off_every_face": (
        f"  x:\n    mass_kg: 0.1\n    parts:\n      - {PART}\n    markers:\n"
        "      - {face: -y}\n      - {face: +z}\n",
        8,
        "objects.x.markers[1]",
        "marker on +z: no face within 20 deg",
    ),
    "markers_over_the_store_rule": (
        f"  x:\n    mass_kg: 0.1\n    parts:\n      - {PART}\n    markers:\n"
        "      - {face: -y, side_m: 0.012}\n      - {face: +y, side_m: 0.012}\n",
        6,
        "objects.x.markers",
        "512 mm^2 printed (quiet zones included) is over the store rule's 400 mm^2",
    ),
}


@pytest.mark.parametrize(
    "text,line,field,problem", CATALOG_BROKEN.values(), ids=CATALOG_BROKEN.keys()
)
def test_a_broken_catalog_part_or_marker_names_file_line_field(
    tmp_path, text, line, field, problem
) -> None:
    path = tmp_path / "catalog.yaml"
    path.write_text("objects:\n" + text)
    with pytest.raises(ConfigError) as info:
        load_catalog(path)
    err = info.value
    assert (err.path, err.line, err.field) == (path, line, field), str(err)
    assert problem in err.problem, str(err)


def test_the_store_products_are_shaped_as_the_real_ones() -> None:
    """Triangular rice balls and sandwich wedges, a gable-top carton, tapered cups, a flat
    lunch box: what the catalog says, in sizes a hand would measure."""
    objects = load_catalog().objects
    shapes = {n: [p.shape for p in m.parts] for n, m in objects.items()}
    for rice in ("rice_ball", "rice_ball_tuna", "rice_ball_kelp"):
        assert shapes[rice] == [Shape.PRISM, Shape.PRISM]
    assert shapes["sandwich"] == [Shape.PRISM]
    assert shapes["juice"][0] is Shape.PRISM and len(objects["juice"].parts[0].profile_m) == 5
    for cup in ("stick_salad", "coleslaw", "pudding_cup"):
        assert shapes[cup][0] is Shape.FRUSTUM
        assert objects[cup].parts[0].radius_top_m > objects[cup].parts[0].radius_bottom_m
    assert Shape.CONVEX in shapes["lunch_box"]
    for name, model in objects.items():
        printed = sum(m.printed_area_m2 for m in model.markers)
        assert printed <= 400e-6 or model.calibration_target, name
    dictionaries = {(m.dictionary, m.side_m) for model in objects.values() for m in model.markers}
    assert {("DICT_6X6_250", 0.008), ("DICT_6X6_250", 0.006), ("DICT_4X4_50", 0.006)} <= (
        dictionaries
    )


def test_the_marker_rule_binds_products_not_a_calibration_target() -> None:
    bar = load_catalog().objects["calibration_bar"]
    assert bar.calibration_target and sum(m.printed_area_m2 for m in bar.markers) > 400e-6
    spec = msgspec.to_builtins(bar)
    spec.pop("calibration_target")
    with pytest.raises(msgspec.ValidationError, match="400 mm"):
        msgspec.convert(spec, type(bar))
