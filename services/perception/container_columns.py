"""From item masks to what the robot asks of the container (store paper II.B.2).

Each item's region is measured in the container's frame (x along the columns, y across):
its extent, its top-view area (the convex hull of its points), its centre. Items whose width
along the columns (the gripper's closing axis) or area exceed the layout's thresholds are
overturned or lying and left out; the rest are clustered to the nearest column baseline,
labelled with the column's type and ordered along it. For n = 1, 2, 3 consecutive items of a
column (from its -x end) the centre of gravity is the mean of their centres (eq. 1), and the
grasp width the distance between the outer edges of their regions along the closing axis.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from services.bus.codec import NDArray
from services.perception.container import (
    ContainerView,
    SegmenterConfig,
    container_view,
    item_masks,
)
from services.perception.container_layout import ContainerLayout
from services.perception.messages import (
    ColumnItems,
    ContainerItem,
    ContainerReply,
    ItemGroup,
    LeftOutItem,
)
from services.perception.objects import InstanceSegmenter

EDGE_PERCENTILE = 1.0  # a region's edge: its points' 1st / 99th percentile (noise, strays)
MAX_GROUP = 3  # the paper grasps up to three of a type at once


@dataclass(kw_only=True)
class Item:
    index: int  # its label in the reply's label image (1-based)
    mask: np.ndarray  # bool [H, W]
    centre_m: np.ndarray  # [3] world: the region's box centre (x, y) and half its height (z)
    along_m: tuple[float, float]  # region's edges along the container's x (container frame)
    across_m: tuple[float, float]  # and along its y
    height_m: float  # its top above the floor
    area_m2: float  # top-view area: the convex hull of its points' x, y
    pixels: int

    @property
    def width_m(self) -> float:
        """Extent along the columns: the gripper closes along this."""
        return self.along_m[1] - self.along_m[0]


@dataclass(kw_only=True)
class Group:
    items: list[Item]  # n consecutive items of one column, in order

    @property
    def centroid_m(self) -> np.ndarray:
        """Eq. 1: the mean of the items' centres."""
        return np.mean([i.centre_m for i in self.items], axis=0)

    @property
    def width_m(self) -> float:
        """The outer edges of the regions along the closing axis, apart."""
        return max(i.along_m[1] for i in self.items) - min(i.along_m[0] for i in self.items)


@dataclass(kw_only=True)
class Column:
    type: str
    baseline_m: float
    items: list[Item] = field(default_factory=list)  # ordered from the column's -x end
    groups: list[Group] = field(default_factory=list)  # n = 1..3 from its first item


@dataclass(kw_only=True)
class LeftOut:
    item: Item
    reason: str


@dataclass(kw_only=True)
class ContainerResult:
    columns: list[Column]
    left_out: list[LeftOut]
    floor_height_m: float  # the floor plane's height under the container's centre
    items: list[Item]  # every item found, by index
    image_shape: tuple[int, int]  # the frame's rows, columns


def _hull_area(xy: np.ndarray) -> float:
    """Area (m^2) of the convex hull of points [N, 2] (0 when they span no area)."""
    try:
        return float(ConvexHull(xy).volume)
    except QhullError:
        return 0.0


def measure(
    view: ContainerView,
    masks: list[np.ndarray],
    layout: ContainerLayout,
    frame,
    config: SegmenterConfig | None = None,
) -> list[Item]:
    """Each mask's region measured in the container's frame (module docstring). Its extent
    is taken over the points that stand above the floor themselves and whose height agrees
    with the filtered one (within ``stray_m``): the median filter smears a height jump over
    two pixels, so a neighbour's edge can fall into a region's mask, and its points would
    stretch the region towards that neighbour."""
    config = config or SegmenterConfig()
    fx = float(np.asarray(frame.intrinsics)[0, 0])
    items = []
    for index, mask in enumerate(masks, start=1):
        rows, cols = np.nonzero(mask)
        measured = view.valid[rows, cols]
        raw = view.floor.height_m(view.points[rows[measured], cols[measured]])
        filtered = view.height_m[rows[measured], cols[measured]]
        measured[measured] = (raw > config.above_m) & (np.abs(raw - filtered) <= config.stray_m)
        if measured.sum() < 3:
            continue
        rows_m, cols_m = rows[measured], cols[measured]
        pts = view.points[rows_m, cols_m]
        depth = np.asarray(frame.depth_m)[rows_m, cols_m].astype(np.float64)
        local = layout.container.to_local(pts[:, :2])
        # The outermost pixels' centres lie half a pixel inside the region's edges.
        half_px = 0.5 * float(np.median(depth)) / fx
        lo = np.percentile(local, EDGE_PERCENTILE, axis=0) - half_px
        hi = np.percentile(local, 100.0 - EDGE_PERCENTILE, axis=0) + half_px
        top = float(np.percentile(view.height_m[rows, cols], 100.0 - EDGE_PERCENTILE))
        xy = layout.container.to_world(0.5 * (lo + hi))
        items.append(
            Item(
                index=index,
                mask=mask,
                centre_m=np.array([xy[0], xy[1], _floor_z(view, xy) + top / 2]),
                along_m=(float(lo[0]), float(hi[0])),
                across_m=(float(lo[1]), float(hi[1])),
                height_m=top,
                area_m2=_hull_area(local),
                pixels=len(rows),
            )
        )
    return items


def _floor_z(view: ContainerView, xy: np.ndarray) -> float:
    """The floor plane's height (world z) at world ``xy``."""
    n, d = view.floor.normal, view.floor.offset_m
    return float(-(n[0] * xy[0] + n[1] * xy[1] + d) / n[2])


def _left_out_because(item: Item, layout: ContainerLayout) -> str | None:
    """Why ``item`` is no product to take (a sliver, or overturned past a threshold)."""
    width_mm = item.width_m * 1e3
    if item.width_m < layout.min_width_m:
        return (
            f"{width_mm:.0f} mm along the columns (under {layout.min_width_m * 1e3:.0f} mm): "
            "a rim or wall, no product"
        )
    if item.width_m > layout.max_width_m:
        return (
            f"{width_mm:.0f} mm along the columns (over {layout.max_width_m * 1e3:.0f} mm): "
            "overturned"
        )
    if item.area_m2 > layout.max_area_m2:
        return (
            f"{item.area_m2 * 1e4:.0f} cm^2 from above (over {layout.max_area_m2 * 1e4:.0f} "
            "cm^2): overturned"
        )
    return None


def columns(items: list[Item], layout: ContainerLayout) -> tuple[list[Column], list[LeftOut]]:
    """Items clustered to the nearest baseline, ordered along their column, grouped; the
    overturned (past a threshold) and slivers narrower than any product left out."""
    out = [Column(type=c.type, baseline_m=c.baseline_m) for c in layout.columns]
    baselines = np.array([c.baseline_m for c in layout.columns])
    left_out = []
    for item in items:
        reason = _left_out_because(item, layout)
        if reason is not None:
            left_out.append(LeftOut(item=item, reason=reason))
            continue
        across = 0.5 * (item.across_m[0] + item.across_m[1])
        out[int(np.argmin(np.abs(baselines - across)))].items.append(item)
    for column in out:
        column.items.sort(key=lambda i: i.along_m[0] + i.along_m[1])
        column.groups = [
            Group(items=column.items[:n]) for n in range(1, min(MAX_GROUP, len(column.items)) + 1)
        ]
    return out, left_out


def locate_items(
    frame,
    layout: ContainerLayout,
    *,
    segmenter: InstanceSegmenter | None = None,
    config: SegmenterConfig | None = None,
) -> ContainerResult:
    """The container's items from one RGB-D frame: segmented (by ``segmenter``, default the
    depth segmenter), measured, left out when overturned, clustered into the layout's columns
    and grouped (module docstring). A learned segmenter's masks are cut to the pixels inside
    the container and above its floor, so a mask that spills onto the floor or a wall does
    not widen an item."""
    config = config or SegmenterConfig()
    view = container_view(frame, layout.container, config)
    if segmenter is None:
        masks = item_masks(view, config)
    else:
        above = view.inside & (view.height_m > config.above_m)
        masks = [m & above for m in segmenter.segment(frame)]
        masks = [m for m in masks if m.sum() >= config.min_item_px]
    items = measure(view, masks, layout, frame, config)
    cols, left_out = columns(items, layout)
    c = layout.container.centre_xy_m
    return ContainerResult(
        columns=cols,
        left_out=left_out,
        floor_height_m=_floor_z(view, np.asarray(c)),
        items=items,
        image_shape=view.valid.shape,
    )


def _item_msg(item: Item) -> ContainerItem:
    rows, cols = np.nonzero(item.mask)
    return ContainerItem(
        index=item.index,
        centre_m=tuple(float(v) for v in item.centre_m),
        along_m=item.along_m,
        across_m=item.across_m,
        width_m=item.width_m,
        height_m=item.height_m,
        area_m2=item.area_m2,
        box_px=(int(cols.min()), int(rows.min()), int(cols.max()), int(rows.max())),
    )


def to_reply(result: ContainerResult, stamp_s: float, segment_ms: float) -> ContainerReply:
    """The bus reply of a :func:`locate_items` result."""
    labels = np.zeros(result.image_shape, np.uint16)
    for item in result.items:
        labels[item.mask] = item.index
    return ContainerReply(
        stamp_s=stamp_s,
        columns=[
            ColumnItems(
                type=c.type,
                baseline_m=c.baseline_m,
                items=[_item_msg(i) for i in c.items],
                groups=[
                    ItemGroup(
                        items=[i.index for i in g.items],
                        centroid_m=tuple(float(v) for v in g.centroid_m),
                        width_m=g.width_m,
                    )
                    for g in c.groups
                ],
            )
            for c in result.columns
        ],
        left_out=[LeftOutItem(item=_item_msg(o.item), reason=o.reason) for o in result.left_out],
        labels=NDArray.of(labels),
        floor_height_m=result.floor_height_m,
        segment_ms=segment_ms,
    )
