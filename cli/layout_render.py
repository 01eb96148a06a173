"""`stowbot layout render`: a shelf layout drawn over its shelf (matplotlib, off screen).

Left, the shelf seen from the front (x along the boards, z up): its sides, every tier's board
and each item's outline standing on its board (the items of a row running to the back are
drawn behind each other, the front one on top). Right, one top view per tier in use (x along
the board, y to the back, the front edge at the bottom): the board's outline, each item's
footprint and each row's reference item. Colours are the products' (their wrapper's band).
"""

from __future__ import annotations

import colorsys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Patch, Polygon, Rectangle  # noqa: E402

from services.world.catalog import load_catalog  # noqa: E402
from services.world.display import display_positions  # noqa: E402
from services.world.shelf import SHELF_SIDE_M, board_half_m  # noqa: E402
from services.world.shelf_layouts import ShelfLayout, product_footprint, shelf_furniture  # noqa: E402
from services.world.spec import Scene  # noqa: E402

SIZE_IN = (16.0, 7.5)
DPI = 100  # 1600 x 750 px
PANEL = "#f4f4f6"


def product_colour(type_: str) -> tuple[float, float, float]:
    """The most saturated colour among the product's parts (a rice ball's band)."""
    model = load_catalog().objects[type_]
    colours = [tuple(p.color[:3]) for p in model.parts]
    return max(colours, key=lambda c: colorsys.rgb_to_hsv(*c)[1])


def _front(ax, lay: ShelfLayout, scene: Scene, slots, colours) -> None:
    shelf = shelf_furniture(scene, lay.shelf)
    w, _, h = shelf.size_m
    hx, _ = board_half_m(shelf)
    t = shelf.board_thickness_m
    for sx in (-w / 2, w / 2 - SHELF_SIDE_M):
        ax.add_patch(Rectangle((sx, 0), SHELF_SIDE_M, h, fc="#b9b9c0", ec="#555"))
    for k, z in enumerate(shelf.tiers_m):
        ax.add_patch(Rectangle((-hx, z - t), 2 * hx, t, fc="#d8d8de", ec="#555", lw=1))
        ax.text(
            -w / 2 - 0.02, z - t / 2, f"tier {k}\n{z:.2f} m", ha="right", va="center", fontsize=9
        )
    # back to front: the front item of a row running to the back is drawn last, on top
    for s in sorted(slots, key=lambda s: -s.board_xyz_m[1]):
        fp = product_footprint(s.type)
        c = fp.corners(s.board_xyz_m[0], s.board_xyz_m[1], s.yaw_deg)
        z0 = shelf.tiers_m[s.tier]
        ax.add_patch(
            Rectangle(
                (c[:, 0].min(), z0),
                c[:, 0].max() - c[:, 0].min(),
                fp.height_m,
                fc=colours[s.type],
                ec="black",
                lw=0.8,
                alpha=0.9,
            )
        )
    for i, row in enumerate(lay.rows):
        first = next(s for s in slots if s.row == i and s.index == 0)
        z = shelf.tiers_m[row.tier] + product_footprint(row.type).height_m
        deep = f"{row.count} deep" if row.along.value == "y" else f"{row.count} across"
        ax.text(
            first.board_xyz_m[0], z + 0.01, f"row {i}\n{deep}", ha="center", va="bottom", fontsize=8
        )
    ax.set_xlim(-w / 2 - 0.13, w / 2 + 0.03)
    ax.set_ylim(-0.02, h + 0.05)
    ax.set_aspect("equal")
    ax.set_xlabel("x along the boards (m)")
    ax.set_ylabel("height (m)")
    ax.set_title("front view")
    ax.set_facecolor(PANEL)


def _top(ax, lay: ShelfLayout, scene: Scene, tier: int, slots, colours) -> None:
    shelf = shelf_furniture(scene, lay.shelf)
    hx, hy = board_half_m(shelf)
    ax.add_patch(Rectangle((-hx, -hy), 2 * hx, 2 * hy, fc="#d8d8de", ec="#555", lw=1.2))
    if shelf.sliding is not None:
        hw = shelf.sliding.handle.width_m / 2
        y = -hy - shelf.sliding.handle.standoff_m
        ax.add_patch(Rectangle((-hw, y), 2 * hw, shelf.sliding.handle.bar_m, fc="#888", ec="#444"))
    for s in slots:
        if s.tier != tier:
            continue
        fp = product_footprint(s.type)
        c = fp.corners(s.board_xyz_m[0], s.board_xyz_m[1], s.yaw_deg)
        ax.add_patch(Polygon(c, closed=True, fc=colours[s.type], ec="black", lw=0.7))
        if s.index == 0:
            ax.plot(*s.board_xyz_m[:2], marker="x", color="black", ms=7, mew=1.6)
            ax.annotate(
                f"row {s.row} ref\n({s.board_xyz_m[0]:.3f}, {s.board_xyz_m[1]:.3f})",
                s.board_xyz_m[:2],
                xytext=(0, -14),
                textcoords="offset points",
                ha="center",
                va="top",
                fontsize=8,
            )
    ax.text(0, -hy - 0.075, "front", ha="center", va="top", fontsize=9, style="italic")
    ax.set_xlim(-hx - 0.03, hx + 0.03)
    ax.set_ylim(-hy - 0.1, hy + 0.02)
    ax.set_aspect("equal")
    ax.set_xlabel("x along the board (m)", fontsize=9)
    ax.set_ylabel("y, to the back (m)", fontsize=9)
    ax.set_title(f"top view, tier {tier} ({shelf.tiers_m[tier]:.2f} m)", fontsize=11)
    ax.set_facecolor(PANEL)
    ax.tick_params(labelsize=8)


def render_layout(name: str, lay: ShelfLayout, scene: Scene, out: Path) -> tuple[int, int]:
    """Write the layout's drawing as a PNG; its size in pixels."""
    slots = display_positions(lay, scene)
    types = list(dict.fromkeys(r.type for r in lay.rows))
    colours = {t: product_colour(t) for t in types}
    tiers = sorted({r.tier for r in lay.rows}, reverse=True)
    fig = plt.figure(figsize=SIZE_IN, dpi=DPI)
    grid = fig.add_gridspec(
        len(tiers),
        2,
        width_ratios=[1.0, 1.1],
        left=0.07,
        right=0.98,
        top=0.92,
        bottom=0.17,
        wspace=0.12,
        hspace=0.35,
    )
    _front(fig.add_subplot(grid[:, 0]), lay, scene, slots, colours)
    for k, tier in enumerate(tiers):
        _top(fig.add_subplot(grid[k, 1]), lay, scene, tier, slots, colours)
    counts = {t: sum(r.count for r in lay.rows if r.type == t) for t in types}
    fig.legend(
        handles=[Patch(fc=colours[t], ec="black", label=f"{t} ({counts[t]})") for t in types],
        loc="lower center",
        ncol=len(types),
        bbox_to_anchor=(0.5, 0.05),
        frameon=False,
        fontsize=10,
    )
    fig.suptitle(
        f"shelf layout {name!r} (scene {lay.scene}, shelf {lay.shelf!r}): "
        f"{len(slots)} items in {len(lay.rows)} rows",
        fontsize=14,
    )
    fig.text(
        0.5,
        0.015,
        "x: each row's reference item (its centre); the row's next items follow one every "
        "spacing_m along +x or +y. Top views in the board's frame (its centre; y to the back).",
        ha="center",
        fontsize=9,
        color="#333",
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI)
    size = tuple(int(v) for v in fig.canvas.get_width_height())
    plt.close(fig)
    return size
