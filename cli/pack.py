"""`stowbot pack`: perceive an object and the tray in a rendered scene, plan a placement, draw it.

The tidy-up paper's III.B + III.E + packing in one picture: the object's Fig. 4 mask from the
search-area view, the dynamic tray mask from the tray view, and the placement planned by
non-overlapping convolution, drawn on the tray's top view (``--out``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import cv2
import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from cli.errors import err_console
from cli.perceive import scene_with_tray
from services.packing import (
    GripperSpec,
    PackingConfig,
    draw_plan,
    fit_tray_transform,
    plan_placement,
    tray_to_world,
)
from services.perception.config import MaskConfig, TrayConfig
from services.perception.masks import object_mask
from services.perception.objects import detect_objects
from services.perception.tray import TrayNotFound, perceive_tray
from services.sim.staging import build_views

console = Console()


def plan_beside_top_view(top_view_rgb: np.ndarray, plan_bgr: np.ndarray, scale: int) -> np.ndarray:
    """The tray's top view (a homography of its floor: tall objects lean in it) beside the plan
    drawn on the dynamic tray mask (free white, occupied grey, footprint green, fingers orange)."""
    view = cv2.cvtColor(top_view_rgb, cv2.COLOR_RGB2BGR)
    view = cv2.resize(
        view, (view.shape[1] * scale, view.shape[0] * scale), interpolation=cv2.INTER_NEAREST
    )
    view = np.vstack(
        [view, np.full((plan_bgr.shape[0] - view.shape[0], view.shape[1], 3), 255, np.uint8)]
    )
    gap = np.full((plan_bgr.shape[0], 8, 3), 255, np.uint8)
    return np.hstack([view, gap, plan_bgr])


def pack(
    scene: Annotated[
        str, typer.Option(help="Scene name or YAML path.")
    ] = "home_tidyup_tray_occupied",
    seed: Annotated[int | None, typer.Option(help="Layout seed (default: the scene's).")] = None,
    object_index: Annotated[
        int, typer.Option("--object", min=0, help="Which detected object (left to right).")
    ] = 0,
    out: Annotated[Path, typer.Option(help="The plan PNG.")] = Path("runs/pack/plan.png"),
    width: Annotated[int | None, typer.Option(help="Head camera width (keeps aspect).")] = None,
    mm_per_px: Annotated[float, typer.Option(help="Mask resolution, mm per pixel.")] = 1.0,
    gripper: Annotated[
        bool, typer.Option(help="Keep the gripper's fingers clear of other objects.")
    ] = True,
) -> None:
    """Plan where one detected object goes on the tray, and draw the plan on the tray's top view."""
    spec, name, size = scene_with_tray(scene, None)
    with console.status(f"building {spec.name} and looking at the search area"):
        views = build_views(spec, seed, width)
        found = detect_objects(views.capture_objects()).objects
    if object_index >= len(found):
        err_console.print(
            f"[bold red]error:[/] --object {object_index}: {len(found)} objects detected"
        )
        raise typer.Exit(1)
    obj = sorted(found, key=lambda o: o.box_px[0])[object_index]
    mask = object_mask(obj.points_world, MaskConfig(mm_per_px=mm_per_px))
    with console.status("looking at the tray"):
        frame = views.capture_tray(name)
        try:
            state = perceive_tray(
                frame, size, config=TrayConfig(mask=MaskConfig(mm_per_px=mm_per_px))
            )
        except TrayNotFound as exc:
            err_console.print(f"[bold red]tray not found:[/] {escape(str(exc))}")
            raise typer.Exit(1) from None
    spec_gripper = GripperSpec(opening_mm=spec.robot.gripper_opening_m * 1000) if gripper else None
    placement = plan_placement(
        state.free.mask, mask.mask, gripper=spec_gripper, config=PackingConfig(mm_per_px=mm_per_px)
    )
    scale = 2
    image = plan_beside_top_view(
        state.top_view, draw_plan(state.free.mask, placement, scale=scale), scale
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), image)
    ys, xs = np.nonzero(mask.mask)
    table = Table(
        "", "value", title=f"plan for object {object_index} of {len(found)} in {spec.name}"
    )
    table.add_row(
        "object footprint",
        f"{(np.ptp(xs) + 1) * mm_per_px:.0f} x {(np.ptp(ys) + 1) * mm_per_px:.0f} mm, "
        f"{mask.area_mm2 / 100:.1f} cm²",
    )
    table.add_row(
        "tray free", f"{100 * state.free_fraction:.1f}% of {size.width_mm:g} x {size.depth_mm:g} mm"
    )
    if placement.feasible:
        transform = fit_tray_transform(
            state.tray.corners_world_m, width_mm=size.width_mm, depth_mm=size.depth_mm
        )
        pose = tray_to_world(transform, placement.x_mm, placement.y_mm, placement.yaw_rad)
        table.add_row(
            "tray frame",
            f"x {placement.x_mm:.1f} mm, y {placement.y_mm:.1f} mm, "
            f"yaw {math.degrees(placement.yaw_rad):.1f}°",
        )
        table.add_row(
            "world",
            f"x {pose.x_m:.3f} m, y {pose.y_m:.3f} m, z {pose.z_m:.3f} m, "
            f"yaw {math.degrees(pose.yaw_rad):.1f}°",
        )
        table.add_row(
            "rotations searched", f"{placement.rotations_searched} ({placement.symmetry})"
        )
        table.add_row("score", f"{placement.score:.3f}")
    else:
        table.add_row("result", f"[red]{placement.reason}[/]")
    console.print(table)
    console.print(f"wrote {out}")
    if not placement.feasible:
        raise typer.Exit(1)
