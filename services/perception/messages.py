"""Requests and replies of the perception service (``keys.perception("objects"|"tray")``)."""

from __future__ import annotations

import msgspec
import numpy as np

from services.bus.codec import Message, NDArray, check_transforms, register
from services.perception.container_layout import ContainerLayout
from services.world.products import Product
from services.world.spec import dictionary_size


@register
class ObjectsRequest(Message):
    camera: str = "head"  # the perception service asks this camera for a fresh frame
    mm_per_px: float = 1.0
    # Look only here: world x, y and radius (m); the support is the plane there.
    roi: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.roi is not None and not self.roi[2] > 0:
            raise ValueError(f"roi radius must be > 0, got {self.roi[2]}")


class PerceivedObject(msgspec.Struct, kw_only=True):
    image_mask: NDArray  # bool [H, W] in the frame it was seen in
    box_px: tuple[int, int, int, int]  # column_min, row_min, column_max, row_max
    points_world: NDArray  # float32 [N, 3]
    centroid_m: tuple[float, float, float]
    height_m: float
    top_mask: NDArray  # bool [h, w] Fig. 4 top-down mask (column = +x, row = -y)
    top_mask_origin_xy_m: tuple[float, float]  # world x, y of the top mask's pixel (0, 0)


@register
class ObjectsReply(Message):
    stamp_s: float  # sim time of the frame
    support_normal: tuple[float, float, float]
    support_offset_m: float
    objects: list[PerceivedObject]
    mm_per_px: float
    rgb: NDArray | None = None  # uint8 [H, W, 3]: the picture the image masks were cut from


@register
class TrayRequest(Message):
    tray: str = "tray_37x29"  # a size in layouts/trays.yaml
    camera: str = "head"
    mm_per_px: float = 1.0


@register
class TrayReply(Message):
    stamp_s: float
    corners_world_m: NDArray  # float64 [4, 3]: TL, TR, BL, BR inner corners on the tray floor
    free_mask: NDArray  # bool [H, W] tray frame, True = free (the dynamic tray mask)
    mm_per_px: float
    free_fraction: float
    height_mm: NDArray | None = None  # float32 [H, W]: how high each occupied cell reaches


class MarkerOnProduct(msgspec.Struct, kw_only=True):
    """A marker a product carries (the store's product table: services/world/products.py)."""

    dictionary: str  # DICT_6X6_250, DICT_4X4_50...
    marker_id: int
    side_m: float
    in_object: NDArray  # float64 [4, 4]: the marker's frame in the product's frame

    def __post_init__(self) -> None:
        if self.in_object.shape != (4, 4) or self.in_object.dtype != "float64":
            raise ValueError("in_object must be float64 [4, 4]")
        check_transforms("in_object", self.in_object.numpy()[None])
        if not (0.001 <= self.side_m <= 0.5):
            raise ValueError(f"side_m must be within [0.001, 0.5] m, got {self.side_m}")
        dictionary_size(self.dictionary)


class ProductMarkers(msgspec.Struct, kw_only=True):
    name: str
    type: str
    markers: list[MarkerOnProduct]

    @classmethod
    def of(cls, product: Product) -> ProductMarkers:
        """A product of the store's product table, as a request names it."""
        return cls(
            name=product.name,
            type=product.type,
            markers=[
                MarkerOnProduct(
                    dictionary=m.dictionary,
                    marker_id=m.marker_id,
                    side_m=m.side_m,
                    in_object=NDArray.of(np.asarray(m.in_object, np.float64)),
                )
                for m in product.markers
            ],
        )


MAX_MARKER_FRAMES = 200


@register
class MarkersRequest(Message):
    """Locate products by their markers: the camera's frames over ``window_s`` of sim time
    (at most ``max_frames``), the paper's filters, one pose per product found."""

    products: list[ProductMarkers]
    camera: str = "wrist"
    window_s: float = 3.0  # paper: 3 s
    max_frames: int = 30
    # Look only here (column_min, row_min, column_max, row_max) of the frame.
    roi_px: tuple[int, int, int, int] | None = None
    # The horizontal world direction the products' fronts face (a shelf's front, from the
    # store's map): they stand upright that way, give or take, which tells apart the two
    # poses a small marker's corners fit alike. None: upright only.
    facing_xy: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not self.products:
            raise ValueError("products: name at least one product to look for")
        if not (0.0 <= self.window_s <= 30.0):
            raise ValueError(f"window_s must be within [0, 30], got {self.window_s}")
        if not (1 <= self.max_frames <= MAX_MARKER_FRAMES):
            raise ValueError(f"max_frames must be within [1, {MAX_MARKER_FRAMES}]")
        keys = [(m.dictionary, m.marker_id) for p in self.products for m in p.markers]
        if len(set(keys)) != len(keys):
            raise ValueError("products: a marker (dictionary, id) is given twice")
        if self.facing_xy is not None and not (
            np.isfinite(self.facing_xy).all() and np.hypot(*self.facing_xy) > 1e-6
        ):
            raise ValueError(f"facing_xy must be a finite non-zero direction, got {self.facing_xy}")
        if self.roi_px is not None:
            x0, y0, x1, y1 = self.roi_px
            if not (0 <= x0 < x1 and 0 <= y0 < y1):
                raise ValueError("roi_px must be column_min < column_max, row_min < row_max")


class LocatedProduct(msgspec.Struct, kw_only=True):
    name: str
    type: str
    product_to_world: NDArray  # float64 [4, 4]
    dictionary: str  # the marker it was located by (the most frontal one)
    marker_id: int
    sightings: int  # of that marker in the window
    kept: int  # of them, after DBSCAN and the 2-sigma filter
    frames: int  # frames the product was seen in, by any of its markers
    position_std_mm: float
    angle_std_deg: float


@register
class MarkersReply(Message):
    stamp_s: float  # sim time of the window's last frame
    frames: int
    window_s: float  # sim time from the first frame to the last
    products: list[LocatedProduct]
    missing: dict[str, str]  # product -> why it has no pose (never seen, scattered...)
    unknown_detections: int  # markers found that no product asked for carries
    detect_ms: float  # median per frame: preprocessing, detection, PnP


@register
class ContainerRequest(Message):
    """The items in a container from its fixed RGB-D camera (one frame rendered now), in the
    layout's columns (services/perception/container_layout.py)."""

    layout: ContainerLayout
    camera: str = "container_top"
    # The camera's pose from its calibration (stowbot calibrate: camera -> UR base, composed
    # with where the robot's base stands); without it, the pose the camera's frames carry
    # (the installed pose, from the scene file).
    camera_to_world: NDArray | None = None

    def __post_init__(self) -> None:
        if not self.camera:
            raise ValueError("camera: name the container's camera")
        if self.camera_to_world is not None:
            t = self.camera_to_world.numpy()
            if t.shape != (4, 4):
                raise ValueError(f"camera_to_world must be 4 x 4, got {list(t.shape)}")
            check_transforms("camera_to_world", t[None], tol=1e-5)


class ContainerItem(msgspec.Struct, kw_only=True):
    index: int  # its label in ContainerReply.labels
    centre_m: tuple[float, float, float]  # world: its region's box centre, half its height
    along_m: tuple[float, float]  # its region's edges along the columns (container frame x)
    across_m: tuple[float, float]  # and across them (container frame y)
    width_m: float  # along the columns: what the gripper closes on
    height_m: float  # its top above the floor
    area_m2: float  # from above
    box_px: tuple[int, int, int, int]  # column_min, row_min, column_max, row_max


class ItemGroup(msgspec.Struct, kw_only=True):
    """n consecutive items of a column from its -x end, taken together."""

    items: list[int]  # their indices, in order
    centroid_m: tuple[float, float, float]  # eq. 1: the mean of their centres
    width_m: float  # their regions' outer edges along the columns, apart


class ColumnItems(msgspec.Struct, kw_only=True):
    type: str
    baseline_m: float
    items: list[ContainerItem]  # ordered from the column's -x end
    groups: list[ItemGroup]  # n = 1, 2, 3 (as many as it holds)


class LeftOutItem(msgspec.Struct, kw_only=True):
    item: ContainerItem
    reason: str  # overturned: its width or area past the layout's threshold


@register
class ContainerReply(Message):
    stamp_s: float  # sim time of the frame
    columns: list[ColumnItems]  # in the layout's order
    left_out: list[LeftOutItem]
    labels: NDArray  # uint16 [H, W]: 0 nothing, k the item with index k
    floor_height_m: float  # the container floor's height under its centre
    segment_ms: float  # segmentation, measuring and clustering, rendering apart
