"""Scene files: the shipped scenes validate; broken ones fail naming file, line and field."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from services.common.yamlio import ConfigError
from services.world.spec import list_scenes, load_catalog, load_scene


@pytest.mark.parametrize("path", list_scenes(), ids=lambda p: p.stem)
def test_shipped_scene_validates(path: Path) -> None:
    scene = load_scene(str(path))
    assert scene.name == path.stem


def test_catalog_has_the_papers_objects() -> None:
    objects = load_catalog().objects
    for name in (
        "tomato_soup_can",
        "coffee_can",
        "chips_can",
        "mustard_bottle",
        "cracker_box",
        "rice_ball",
        "sandwich",
        "juice",
        "stick_salad",
        "coleslaw",
        "lunch_box",
    ):
        assert name in objects


BROKEN = {
    "wrong_type": (
        """
        name: broken
        physics_hz: fast
        """,
        3,
        "physics_hz",
        "Expected `float`",
    ),
    "out_of_range": (
        """
        name: broken
        physics_hz: 60
        """,
        2,
        None,
        "physics_hz must be within",
    ),
    "unknown_field": (
        """
        name: broken
        robot:
          model: fetch
          wheels: 3
        """,
        5,
        "robot.wheels",
        "unknown field `wheels`",
    ),
    "bad_nested_value": (
        """
        name: broken
        furniture:
          - kind: table
            name: t
            size_m: [0.8, -0.6, 0.45]
        """,
        4,
        "furniture[0]",
        "size_m must be a positive number",
    ),
    "bad_enum": (
        """
        name: broken
        furniture:
          - kind: sofa
            name: s
        """,
        4,
        "furniture[0].kind",
        "Invalid enum value 'sofa'",
    ),
    "unknown_object_type": (
        """
        name: broken
        search_area: {center_m: [1, 0], size_m: [1, 1]}
        objects:
          - {type: teapot}
        """,
        5,
        "objects[0].type",
        "unknown object type 'teapot'",
    ),
    "empty_value": (
        """
        name: broken
        physics_hz:
        """,
        3,
        "physics_hz",
        "has no value (expected float)",
    ),
    "duplicate_key": (
        """
        name: broken
        furniture:
          - kind: table
            name: t
            size_m: [0.8, 0.6, 0.45]
            name: u
        """,
        7,
        "furniture[0].name",
        "duplicate key",
    ),
    "not_yaml": (
        """
        name: broken
        robot: [unclosed
        """,
        4,
        None,
        "not valid YAML",
    ),
}


@pytest.mark.parametrize("text,line,field,problem", BROKEN.values(), ids=BROKEN.keys())
def test_broken_scene_names_file_line_field(tmp_path, text, line, field, problem) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text(textwrap.dedent(text))
    with pytest.raises(ConfigError) as info:
        load_scene(str(path))
    err = info.value
    assert err.path == path
    assert err.line == line, str(err)
    assert err.field == field, str(err)
    assert problem in err.problem, str(err)
    assert str(path) in str(err)


def test_unknown_scene_name_is_clear() -> None:
    with pytest.raises(ConfigError, match="no scene named 'nowhere'"):
        load_scene("nowhere")


TRAYS_BROKEN = {
    "empty_value_at_the_end": (
        "trays:\n  small:\n    width_mm: 300\n    depth_mm:\n",
        4,
        "trays.small.depth_mm",
        "has no value",
    ),
    "unknown_key_in_the_second_tray": (
        "trays:\n  small: {width_mm: 300, depth_mm: 200}\n  big:\n    width_mm: 400\n"
        "    colour: red\n    depth_mm: 300\n",
        5,
        "trays.big.colour",
        "unknown field `colour`",
    ),
    "duplicate_key": (
        "trays:\n  small:\n    width_mm: 300\n    width_mm: 200\n",
        4,
        "trays.small.width_mm",
        "duplicate key",
    ),
}


@pytest.mark.parametrize("text,line,field,problem", TRAYS_BROKEN.values(), ids=TRAYS_BROKEN.keys())
def test_a_broken_trays_file_names_the_key_by_its_own_line_and_full_path(
    tmp_path, text, line, field, problem
) -> None:
    """A mapping's entries (tray names) are found in the error, not left as msgspec's
    ``[...]``: the line is the bad key's own, the field its full path."""
    from services.world.trays import load_trays

    path = tmp_path / "trays.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_trays(path)
    err = info.value
    assert (err.path, err.line, err.field) == (path, line, field), str(err)
    assert problem in err.problem and str(path) in str(err)
