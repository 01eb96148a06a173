"""The store's product table: every item of a scene with its printed ArUco markers and its expiry.

What a store's own system knows about its stock (a product database, not a pose): each item's
name and type, the markers printed on it (dictionary, id, side, and where each sits on the
item: the offset of store paper eq. 3, by which a product is found through any of its visible
markers) and its expiry date. The sim draws the markers from it and perception reads the
offsets from it; both compute it from the scene file, so it needs no bus. Numpy only.

A marker's frame is OpenCV's ArUco frame: origin at the marker's centre, x to the right and y
up as the marker reads, z the face's outward normal (a pose from ``cv2.solvePnP`` with
``SOLVEPNP_IPPE_SQUARE`` is this frame in the camera's).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

import numpy as np

from services.world.faces import marker_frame
from services.world.spec import MarkerSpec, ObjectModel, ObjectPlacement, Scene

# How far a marker's print stands proud of its face (drawn there; its pose is the print's).
PRINT_PROUD_M = 0.0005


def object_name(placement: ObjectPlacement, index: int) -> str:
    """An object's name in the world: its own, or its type and its place in the scene file."""
    return placement.name or f"{placement.type}_{index}"


def marker_in_object(model: ObjectModel, marker: MarkerSpec) -> np.ndarray:
    """The marker's frame in the object's frame (4 x 4): on the face of the object that looks
    its way, flat or slanted or a cup's curved side (services/world/faces.py), centred there
    and :data:`PRINT_PROUD_M` out."""
    return marker_frame(model, marker, PRINT_PROUD_M)


@dataclass(frozen=True, kw_only=True)
class PrintedMarker:
    """One ArUco marker printed on an item."""

    dictionary: str  # an OpenCV predefined dictionary: DICT_6X6_250, DICT_4X4_50...
    marker_id: int  # unique within its dictionary in the scene
    side_m: float  # the black square's side (the white quiet zone around it is 1/6 more)
    face: str  # the face it is printed on as the catalog names it: "+z", "normal [...]"
    in_object: np.ndarray  # 4 x 4: the marker's frame in the item's frame (eq. 3's offset)

    @property
    def key(self) -> tuple[str, int]:
        return self.dictionary, self.marker_id


@dataclass(frozen=True, kw_only=True)
class Product:
    name: str
    type: str
    expiry: datetime | None
    markers: tuple[PrintedMarker, ...]


@dataclass(frozen=True, kw_only=True)
class ProductTable:
    products: tuple[Product, ...]

    def by_marker(self) -> dict[tuple[str, int], tuple[Product, PrintedMarker]]:
        """(dictionary, id) -> the item it is printed on, and the marker."""
        return {m.key: (p, m) for p in self.products for m in p.markers}

    def by_name(self) -> dict[str, Product]:
        return {p.name: p for p in self.products}

    def dictionaries(self) -> list[str]:
        return sorted({m.dictionary for p in self.products for m in p.markers})


def product_table(scene: Scene, catalog: dict[str, ObjectModel]) -> ProductTable:
    """Every object of ``scene`` with its markers, ids numbered per dictionary in the order
    of the scene file (the same file gives the same ids, whatever the seed)."""
    next_id: dict[str, int] = {}
    products = []
    for i, placement in enumerate(scene.objects):
        model = catalog[placement.type]
        printed = []
        for spec in model.markers:
            marker_id = next_id.get(spec.dictionary, 0)
            next_id[spec.dictionary] = marker_id + 1
            printed.append(
                PrintedMarker(
                    dictionary=spec.dictionary,
                    marker_id=marker_id,
                    side_m=spec.side_m,
                    face=spec.label,
                    in_object=marker_in_object(model, spec),
                )
            )
        products.append(
            Product(
                name=object_name(placement, i),
                type=placement.type,
                expiry=placement.expiry_time,
                markers=tuple(printed),
            )
        )
    return ProductTable(products=tuple(products))
