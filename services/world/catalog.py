"""The object catalog's schema (``scenes/catalog.yaml``): object types built from convex parts
(box, cylinder, frustum, prism, convex hull), their masses, friction, surfaces and printed
ArUco markers.

Every Struct checks its own values in ``__post_init__``; :func:`load_catalog` turns any
problem into a :class:`~services.common.yamlio.ConfigError` that names file, line and field.
:mod:`services.world.spec` (the scene schema) re-exports these names.
"""

from __future__ import annotations

import enum
import math
import re
from pathlib import Path

import msgspec

from services.common.yamlio import FieldProblem, load_typed
from services.world.convex import convex_polygon, rounded_polygon, solid_points
from services.world.surfaces import SURFACES, ObjectSurfaces

SCENES_DIR = Path(__file__).resolve().parents[2] / "scenes"
CATALOG_PATH = SCENES_DIR / "catalog.yaml"

Vec3 = tuple[float, float, float]


def _positive(name: str, *values: float) -> None:
    for v in values:
        if not (v > 0 and math.isfinite(v)):
            raise ValueError(f"{name} must be a positive number, got {v}")


def _within(name: str, v: float, lo: float, hi: float) -> None:
    if not (lo <= v <= hi):
        raise ValueError(f"{name} must be within [{lo}, {hi}], got {v}")


class Shape(enum.Enum):
    BOX = "box"
    CYLINDER = "cylinder"
    PRISM = "prism"  # a convex polygon profile extruded along an axis (a rice-ball pack)
    FRUSTUM = "frustum"  # a truncated cone along local z (a tapered cup)
    CONVEX = "convex"  # the convex hull of vertices


class Axis(enum.Enum):
    X = "x"
    Y = "y"
    Z = "z"


class Posture(enum.Enum):
    DEFAULT = "default"
    DEFAULT_ROTATED = "default_rotated"  # default posture, another yaw (Fig. 9's 2nd default)
    LYING = "lying"  # on its side (rotated 90 deg about local x)
    LYING_OTHER = "lying_other"  # on another side (rotated 90 deg about local y)
    UPSIDE_DOWN = "upside_down"

    @property
    def is_default(self) -> bool:
        return self in (Posture.DEFAULT, Posture.DEFAULT_ROTATED)


# The fields each shape takes besides the pose and colour (any other is an error).
_SHAPE_FIELDS = {
    Shape.BOX: ("size_m",),
    Shape.CYLINDER: ("radius_m", "height_m"),
    Shape.PRISM: ("profile_m", "length_m", "axis", "corner_radius_m"),
    Shape.FRUSTUM: ("radius_bottom_m", "radius_top_m", "height_m"),
    Shape.CONVEX: ("vertices_m",),
}
_NEEDED = {Shape.PRISM: ("profile_m", "length_m"), Shape.CONVEX: ("vertices_m",)}
_PART_DEFAULTS = {"axis": Axis.Y, "corner_radius_m": 0.0}


class Part(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """One convex piece of an object, in the object's frame (``xyz_m``, ``rpy_deg``).

    box: ``size_m`` full extents. cylinder: ``radius_m``, ``height_m`` along local z.
    frustum: ``radius_bottom_m`` at z = -height/2, ``radius_top_m`` at +height/2.
    prism: ``profile_m``, a convex polygon of [u, v] points, extruded ``length_m`` along
    ``axis`` (centred on it); for axis y the points are [x, z] (the profile seen from -y, the
    front), for x they are [y, z], for z [x, y]. ``corner_radius_m`` rounds every corner of
    the profile with an arc tangent to its edges. convex: the hull of ``vertices_m``.
    """

    shape: Shape
    size_m: Vec3 | None = None
    radius_m: float | None = None
    height_m: float | None = None
    radius_bottom_m: float | None = None
    radius_top_m: float | None = None
    profile_m: list[tuple[float, float]] | None = None
    length_m: float | None = None
    axis: Axis = Axis.Y
    corner_radius_m: float = 0.0
    vertices_m: list[Vec3] | None = None
    xyz_m: Vec3 = (0.0, 0.0, 0.0)
    rpy_deg: Vec3 = (0.0, 0.0, 0.0)
    color: tuple[float, ...] = (0.7, 0.7, 0.7)

    def __post_init__(self) -> None:
        takes = _SHAPE_FIELDS[self.shape]
        for name in sorted({f for fields in _SHAPE_FIELDS.values() for f in fields} - set(takes)):
            if getattr(self, name) != _PART_DEFAULTS.get(name):
                raise FieldProblem(
                    (name,),
                    f"a {self.shape.value} part takes {', '.join(takes)}, not {name}",
                )
        if self.shape is Shape.BOX:
            if self.size_m is None:
                raise ValueError("a box part needs size_m: [x, y, z]")
            _positive("size_m", *self.size_m)
        elif self.shape is Shape.CYLINDER:
            if self.radius_m is None or self.height_m is None:
                raise ValueError("a cylinder part needs radius_m and height_m")
            _positive("radius_m/height_m", self.radius_m, self.height_m)
        elif self.shape is Shape.FRUSTUM:
            if None in (self.radius_bottom_m, self.radius_top_m, self.height_m):
                raise ValueError("a frustum part needs radius_bottom_m, radius_top_m and height_m")
            _positive("radius_bottom_m/radius_top_m/height_m", *self._frustum())
        else:
            for name in _NEEDED[self.shape]:
                if getattr(self, name) is None:
                    raise FieldProblem(
                        ("shape",), f"a {self.shape.value} part needs {' and '.join(takes[:2])}"
                    )
            self._check_convex()
        if len(self.color) not in (3, 4) or not all(0 <= c <= 1 for c in self.color):
            raise ValueError(f"color must be 3 or 4 numbers in [0, 1], got {list(self.color)}")

    def _frustum(self) -> tuple[float, float, float]:
        return self.radius_bottom_m, self.radius_top_m, self.height_m

    def _check_convex(self) -> None:
        if self.shape is Shape.CONVEX:
            try:
                solid_points(self.vertices_m)
            except ValueError as exc:
                raise FieldProblem(("vertices_m",), f"vertices_m: {exc}") from None
            return
        if not (self.length_m > 0 and math.isfinite(self.length_m)):
            raise FieldProblem(
                ("length_m",), f"length_m must be a positive number, got {self.length_m}"
            )
        try:
            convex_polygon(self.profile_m)
        except ValueError as exc:
            raise FieldProblem(("profile_m",), f"profile_m: {exc}") from None
        try:
            rounded_polygon(self.profile_m, self.corner_radius_m)
        except ValueError as exc:
            raise FieldProblem(("corner_radius_m",), str(exc)) from None


# OpenCV's predefined ArUco dictionaries: DICT_<bits>X<bits>_<how many ids>.
_DICTIONARY = re.compile(r"DICT_([4-7])X\1_(50|100|250|1000)")


def dictionary_size(name: str) -> int:
    """How many marker ids an ArUco dictionary named as OpenCV names it holds."""
    m = _DICTIONARY.fullmatch(name)
    if m is None:
        raise ValueError(
            f"dictionary must be an OpenCV ArUco dictionary DICT_<n>X<n>_<ids> (n 4-7, ids "
            f"50, 100, 250 or 1000), got {name!r}"
        )
    return int(m.group(2))


_FACE_AXES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0)}
_FACE_AXES |= {"+z": (0, 0, 1), "-z": (0, 0, -1)}
QUIET_ZONE = 1 / 6  # the white border printed round a marker, of its side each way
MARKER_AREA_LIMIT_M2 = 400e-6  # the store rule (FCSC): markers of at most 400 mm^2 a product


class MarkerSpec(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """An ArUco marker printed on the object's face that looks along ``face`` (+x -x +y -y +z
    -z of the object's frame) or along ``normal`` (a direction, for a slanted face): the face
    of its outer surface whose outward normal is nearest that direction (within 20 deg),
    centred on it (services/world/faces.py)."""

    face: str | None = None
    normal: Vec3 | None = None
    dictionary: str = "DICT_6X6_250"
    side_m: float = 0.008

    def __post_init__(self) -> None:
        if (self.face is None) == (self.normal is None):
            raise ValueError("a marker takes either face (+x -x +y -y +z -z) or normal: [x, y, z]")
        if self.face is not None and self.face not in _FACE_AXES:
            raise ValueError(f"face must be one of +x -x +y -y +z -z, got {self.face!r}")
        if self.normal is not None and not (
            all(math.isfinite(v) for v in self.normal) and math.hypot(*self.normal) > 1e-6
        ):
            raise FieldProblem(
                ("normal",), f"normal must be a nonzero direction, got {self.normal}"
            )
        _within("side_m", self.side_m, 0.002, 0.2)
        dictionary_size(self.dictionary)

    @property
    def direction(self) -> tuple[float, float, float]:
        """The unit direction its face looks along, in the object's frame."""
        if self.normal is None:
            return tuple(float(v) for v in _FACE_AXES[self.face])
        n = math.hypot(*self.normal)
        return tuple(v / n for v in self.normal)

    @property
    def label(self) -> str:
        """Its face as written: "+z", or "normal [0, -1, 1]"."""
        return self.face or f"normal {[round(v, 3) for v in self.normal]}"

    @property
    def printed_area_m2(self) -> float:
        """The area it takes on the product, its quiet zone included."""
        return (self.side_m * (1 + 2 * QUIET_ZONE)) ** 2


NON_DEFAULT = (Posture.LYING, Posture.LYING_OTHER, Posture.UPSIDE_DOWN)


class ObjectModel(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    mass_kg: float
    friction: float = 1.0
    # What a suction pad meets on it (services/world/surfaces.py SURFACES: physical parameters,
    # not outcomes): everywhere, and per face ("+z": the face whose normal is the body's +z).
    surface: str = "rigid_plastic_lid"
    face_surfaces: dict[str, str] = {}
    parts: list[Part]
    markers: list[MarkerSpec] = []
    # A calibration target (the robot's tool, not for sale): the store rule's marker area per
    # product does not bind it.
    calibration_target: bool = False
    # The resting postures other than its default one that it is found in (a scene's
    # non-default objects are drawn from these, in this order). A posture left out rests and
    # looks as the default one does: a can or a box upside down stands as it should, a can
    # lying on another side lies as it does on the first.
    non_default_postures: list[Posture] = msgspec.field(default_factory=lambda: list(NON_DEFAULT))

    def __post_init__(self) -> None:
        _within("mass_kg", self.mass_kg, 0.001, 50.0)
        _within("friction", self.friction, 0.0, 5.0)
        if not self.parts:
            raise ValueError("an object needs at least one part")
        wrong = [p.value for p in self.non_default_postures if p not in NON_DEFAULT]
        if wrong or not self.non_default_postures:
            raise ValueError(
                "non_default_postures: one or more of "
                f"{', '.join(p.value for p in NON_DEFAULT)}, got {wrong or 'none'}"
            )
        if len(set(self.non_default_postures)) != len(self.non_default_postures):
            raise ValueError("non_default_postures: each posture once")
        for where, name in [("surface", self.surface), *self.face_surfaces.items()]:
            if name not in SURFACES:
                raise ValueError(f"{where}: no surface {name!r} (known: {', '.join(SURFACES)})")
        printed = sum(m.printed_area_m2 for m in self.markers)
        if printed > MARKER_AREA_LIMIT_M2 + 1e-12 and not self.calibration_target:
            raise FieldProblem(
                ("markers",),
                f"markers: {printed * 1e6:.0f} mm^2 printed (quiet zones included) is over the "
                f"store rule's {MARKER_AREA_LIMIT_M2 * 1e6:.0f} mm^2 a product",
            )
        bad = set(self.face_surfaces) - {"+x", "-x", "+y", "-y", "+z", "-z"}
        if bad:
            raise ValueError(f"face_surfaces: faces are +x -x +y -y +z -z, got {sorted(bad)}")
        from services.world.faces import marker_frame  # (it reads this module's types)

        for i, marker in enumerate(self.markers):
            try:
                marker_frame(self, marker, 0.0)
            except ValueError as exc:
                raise FieldProblem(("markers", i), str(exc)) from None

    def surfaces(self) -> ObjectSurfaces:
        """Its surfaces as the suction physics reads them."""
        return ObjectSurfaces(
            default=SURFACES[self.surface],
            faces={f: SURFACES[n] for f, n in self.face_surfaces.items()},
        )

    @property
    def upside_down_is_default(self) -> bool:
        """Upside down it rests and looks as in its default posture (a can, a box)."""
        return Posture.UPSIDE_DOWN not in self.non_default_postures


class Catalog(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    objects: dict[str, ObjectModel]


def load_catalog(path: Path = CATALOG_PATH) -> Catalog:
    return load_typed(path, Catalog)
