"""`stowbot perceive objects|tray --scene SCENE --seed S --out DIR`: run perception on one frame.

The command builds the scene in the sim, puts the robot where its head camera sees the search
area (``objects``) or the tray (``tray``) — the sim's business: the base joints are set to the
viewpoint and the head is aimed — renders one RGB-D frame and hands only that frame to
``services.perception``. It writes PNGs and prints a table. ``--score`` adds the evaluator's
figures against ground truth (read by ``services.evaluator`` only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import cv2
import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from cli.errors import config_errors, err_console
from services.perception.config import MaskConfig, TrayConfig
from services.perception.masks import TopDownMask, dot_mask, object_mask
from services.perception.objects import DetectedObject, detect_objects
from services.perception.tray import CORNER_NAMES, TrayNotFound, TrayState, perceive_tray
from services.world.spec import CameraSpec, FurnitureKind, Scene, load_scene
from services.world.trays import TraySize, load_trays

if TYPE_CHECKING:  # sapien loads slowly: the sim is imported when a command needs it
    from services.camera.driver import RGBD, CameraDriver
    from services.sim.world import World

app = typer.Typer(no_args_is_help=True)
console = Console()

TRAY_STANDOFF_M = 0.7  # base centre to tray centre when looking at the tray
# Base centre to search-area centre: home_tidyup's start pose, from where the head camera sees
# the whole 0.55 x 0.9 m area.
SEARCH_STANDOFF_M = 1.15
SETTLE_S = 0.5  # physics time for dropped objects to come to rest


# --- sim side: viewpoints ----------------------------------------------------------------
def set_robot_joints(world: World, values: dict[str, float]) -> None:
    """Teleport joints (base, head...) and make the drives hold the new positions."""
    robot = world.robot
    q = robot.qpos().copy()
    for name, v in values.items():
        q[robot.index(name)] = v
    robot.articulation.set_qpos(q)
    robot.articulation.set_qvel(np.zeros_like(q))
    robot.targets[:] = q


def aim_head(world: World, target_m: np.ndarray, camera_link: str | None = None) -> None:
    """Pan and tilt the head so the camera's optical axis passes through ``target_m`` (by
    default the robot's head camera)."""
    robot = world.robot
    camera_link = camera_link or robot.description.head_camera_link
    pan_joint, tilt_joint = robot.description.head_joints
    model = robot.articulation.create_pinocchio_model()
    link = [lk.name for lk in robot.articulation.get_links()].index(camera_link)
    pan, tilt = robot.index(pan_joint), robot.index(tilt_joint)
    q = robot.qpos().copy()
    for _ in range(5):  # the camera sits off the pan/tilt axes: a few fixed-point steps
        model.compute_forward_kinematics(q)
        pose = model.get_link_pose(link).to_transformation_matrix()
        forward, to_target = pose[:3, 0], np.asarray(target_m, float) - pose[:3, 3]
        to_target /= np.linalg.norm(to_target)
        azimuth = math.atan2(to_target[1], to_target[0]) - math.atan2(forward[1], forward[0])
        q[pan] += (azimuth + math.pi) % (2 * math.pi) - math.pi
        q[tilt] += math.asin(np.clip(forward[2], -1, 1)) - math.asin(np.clip(to_target[2], -1, 1))
    set_robot_joints(world, {pan_joint: q[pan], tilt_joint: q[tilt]})


def look_at_search_area(world: World, standoff_m: float = SEARCH_STANDOFF_M) -> None:
    """Put the base ``standoff_m`` before the search area on its -x side, facing +x (as
    home_tidyup starts the robot), and aim the head at the area's centre."""
    area = world.spec.search_area
    if area is None:
        raise ValueError(f"scene {world.spec.name!r} has no search area")
    cx, cy = area.center_m
    base = world.robot.description.base_joints
    set_robot_joints(world, dict(zip(base, (cx - standoff_m, cy, 0.0), strict=True)))
    aim_head(world, np.array([cx, cy, 0.0]))


def tray_name(spec: Scene, name: str | None) -> str:
    """``name`` if the scene has such a tray; by default the scene's first tray."""
    trays = [f.name for f in spec.furniture if f.kind is FurnitureKind.TRAY]
    if not trays:
        raise ValueError(f"scene {spec.name!r} has no tray")
    if name is None:
        return trays[0]
    if name not in trays:
        raise ValueError(f"scene {spec.name!r} has no tray {name!r}; trays: {', '.join(trays)}")
    return name


def tray_size(spec: Scene, name: str, sizes: dict[str, TraySize]) -> TraySize:
    """The known size of the scene's tray ``name`` (the robot knows which tray it fills)."""
    kind = next(f.tray for f in spec.furniture if f.name == name)
    if kind not in sizes:
        raise ValueError(f"tray {name!r} is a {kind!r}, which the trays file does not define")
    return sizes[kind]


def look_at_tray(world: World, name: str, standoff_m: float = TRAY_STANDOFF_M) -> None:
    """Put the base ``standoff_m`` from the tray, on the side of its table facing the robot,
    facing it, and aim the head at the tray's centre."""
    tray = world.furniture[name]
    centre = np.asarray(tray.center_m, float)
    base = np.array(world.robot.base_pose()[:2])
    c, s = math.cos(tray.yaw_rad), math.sin(tray.yaw_rad)
    sides = np.array([[c, s], [-s, c], [-c, -s], [s, -c]])
    side = sides[int(np.argmax(sides @ (base - centre)))]
    x, y = centre + standoff_m * side
    yaw = math.atan2(-side[1], -side[0])
    base_joints = world.robot.description.base_joints
    set_robot_joints(world, dict(zip(base_joints, (x, y, yaw), strict=True)))
    aim_head(world, np.array([centre[0], centre[1], tray.top_z_m]))


def head_camera(spec: Scene, width: int | None) -> CameraSpec:
    import msgspec

    from services import robots

    link = robots.by_name(spec.robot.model).head_camera_link
    cams = [c for c in spec.robot.cameras if c.link == link]
    if not cams:
        raise ValueError(f"scene {spec.name!r} has no camera on {link}")
    cam = cams[0]
    if width is not None:
        cam = msgspec.structs.replace(
            cam, width=width, height=max(16, round(width * cam.height / cam.width))
        )
    return cam


@dataclass(kw_only=True)
class Views:
    """A built world and its head camera (one camera per world: SAPIEN cannot remove one)."""

    world: World
    camera: CameraDriver

    def capture_objects(self) -> RGBD:
        look_at_search_area(self.world)
        return self._capture()

    def capture_tray(self, name: str) -> RGBD:
        look_at_tray(self.world, name)
        return self._capture()

    def _capture(self) -> RGBD:
        from services.sim.world import settle

        settle(self.world, 0.1)  # let the head drives hold the new pose
        return self.camera.capture()


def build_views(spec: Scene, seed: int | None, width: int | None) -> Views:
    from services.camera.driver import CameraDriver
    from services.sim.world import build_world, settle

    world = build_world(spec, seed)
    settle(world, SETTLE_S)
    return Views(world=world, camera=CameraDriver(world, head_camera(spec, width)))


# --- pictures -------------------------------------------------------------------------------
PALETTE = [
    (230, 25, 75),
    (60, 180, 75),
    (255, 225, 25),
    (0, 130, 200),
    (245, 130, 48),
    (145, 30, 180),
    (70, 240, 240),
    (240, 50, 230),
    (210, 245, 60),
    (250, 190, 212),
]


def _write_rgb(path: Path, rgb: np.ndarray) -> None:
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def _write_mask(path: Path, mask: np.ndarray) -> None:
    cv2.imwrite(str(path), mask.astype(np.uint8) * 255)


def objects_overlay(rgb: np.ndarray, objects: list[DetectedObject]) -> np.ndarray:
    out = rgb.copy()
    for i, obj in enumerate(objects):
        colour = np.array(PALETTE[i % len(PALETTE)], float)
        out[obj.image_mask] = (0.45 * out[obj.image_mask] + 0.55 * colour).astype(np.uint8)
        x0, y0, x1, y1 = obj.box_px
        cv2.rectangle(out, (x0, y0), (x1, y1), PALETTE[i % len(PALETTE)], 1)
        cv2.putText(
            out, str(i), (x0, max(10, y0 - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1
        )
    return out


def fig4_panel(obj: DetectedObject, mask: TopDownMask) -> np.ndarray:
    """The Fig. 4 steps side by side: sparse dots, filled mask (white on black)."""
    dots = dot_mask(obj.points_world[:, :2], mask)
    return (
        np.hstack([dots.mask, np.ones((mask.mask.shape[0], 2), bool), mask.mask]).astype(np.uint8)
        * 255
    )


def tray_overlay(rgb: np.ndarray, state: TrayState) -> np.ndarray:
    out = rgb.copy()
    seg = state.tray.segmentation
    out[seg] = (0.6 * out[seg] + 0.4 * np.array([0, 255, 255])).astype(np.uint8)
    px = state.tray.corners_px
    outline = np.rint(px[[0, 1, 3, 2]]).astype(np.int32)
    cv2.polylines(out, [outline], True, (255, 0, 0), 1)
    for name, (u, v) in zip(CORNER_NAMES, px, strict=True):
        cv2.circle(out, (int(round(u)), int(round(v))), 3, (255, 0, 0), -1)
        cv2.putText(
            out, name, (int(u) + 4, int(v) - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1
        )
    return out


def tray_mask_overlay(state: TrayState) -> np.ndarray:
    out = state.top_view.copy()
    taken = ~state.free.mask
    out[taken] = (0.4 * out[taken] + 0.6 * np.array([255, 0, 0])).astype(np.uint8)
    return out


# --- commands -------------------------------------------------------------------------------
SceneOpt = Annotated[str, typer.Option(help="Scene name or path to a scene YAML.")]
SeedOpt = Annotated[int | None, typer.Option(help="Layout seed (default: the scene's).")]
OutOpt = Annotated[Path, typer.Option(help="Folder for the PNGs.")]
WidthOpt = Annotated[
    int | None, typer.Option(help="Override the head camera's width (keeps aspect).")
]
MmOpt = Annotated[float, typer.Option(help="Mask resolution, mm per pixel.")]
ScoreOpt = Annotated[bool, typer.Option(help="Also score against ground truth (evaluator).")]


@app.command()
def objects(
    scene: SceneOpt = "home_tidyup",
    seed: SeedOpt = None,
    out: OutOpt = Path("runs/perceive"),
    width: WidthOpt = None,
    mm_per_px: MmOpt = 1.0,
    score: ScoreOpt = False,
) -> None:
    """Detect the objects in the search area and make each one's top-down mask (Fig. 4)."""
    with config_errors():
        spec = load_scene(scene)
    mask_config = MaskConfig(mm_per_px=mm_per_px)
    with console.status(f"building {spec.name} and rendering the search area"):
        views = build_views(spec, seed, width)
        frame = views.capture_objects()
    with console.status("detecting objects"):
        found = detect_objects(frame).objects
        masks = [object_mask(o.points_world, mask_config) for o in found]
    out.mkdir(parents=True, exist_ok=True)
    _write_rgb(out / "objects_rgb.png", frame.rgb)
    _write_rgb(out / "objects_overlay.png", objects_overlay(frame.rgb, found))
    for i, (obj, mask) in enumerate(zip(found, masks, strict=True)):
        _write_mask(out / f"object_{i}_mask.png", mask.mask)
        cv2.imwrite(str(out / f"object_{i}_fig4.png"), fig4_panel(obj, mask))
    ious: dict[int, float] = {}
    if score:
        from services.evaluator.perception import score_objects

        scores, _ = score_objects(views.world, masks)
        ious = {s.detection: s.iou for s in scores if s.detection is not None}
    table = Table(
        "#",
        "pixels",
        "box (px)",
        "centroid x, y (m)",
        "height (mm)",
        "extent x × y (mm)",
        "area (cm²)",
        *(["IoU"] if score else []),
        title=f"{len(found)} objects in {spec.name}",
    )
    for i, (obj, mask) in enumerate(zip(found, masks, strict=True)):
        c = obj.centroid_m
        rows, cols = np.nonzero(mask.mask)
        table.add_row(
            str(i),
            str(int(obj.image_mask.sum())),
            "{} {} {} {}".format(*obj.box_px),
            f"{c[0]:.3f}, {c[1]:.3f}",
            f"{obj.height_m * 1000:.0f}",
            f"{(np.ptp(cols) + 1) * mm_per_px:.0f} x {(np.ptp(rows) + 1) * mm_per_px:.0f}",
            f"{mask.area_mm2 / 100:.1f}",
            *([f"{ious[i]:.3f}" if i in ious else "unmatched"] if score else []),
        )
    console.print(table)
    console.print(f"wrote {out}/objects_overlay.png and {len(found)} object masks")


@app.command()
def tray(
    scene: SceneOpt = "home_tidyup_tray_occupied",
    seed: SeedOpt = None,
    out: OutOpt = Path("runs/perceive"),
    width: WidthOpt = None,
    mm_per_px: MmOpt = 1.0,
    tray_furniture: Annotated[
        str | None, typer.Option("--tray", help="Tray furniture name (default: the first).")
    ] = None,
    score: ScoreOpt = False,
) -> None:
    """Find the tray and its corners, warp it to a top view, build the dynamic tray mask."""
    with config_errors():
        spec = load_scene(scene)
        sizes = load_trays()
    try:
        name = tray_name(spec, tray_furniture)
        size = tray_size(spec, name, sizes)
    except ValueError as exc:
        err_console.print(f"[bold red]error:[/] {exc}", highlight=False)
        raise typer.Exit(2) from None
    config = TrayConfig(mask=MaskConfig(mm_per_px=mm_per_px))
    with console.status(f"building {spec.name} and rendering the tray"):
        views = build_views(spec, seed, width)
        frame = views.capture_tray(name)
    out.mkdir(parents=True, exist_ok=True)
    _write_rgb(out / "tray_rgb.png", frame.rgb)
    with console.status("locating the tray and building its mask"):
        try:
            state = perceive_tray(frame, size, config=config)
        except TrayNotFound as exc:
            console.print(f"[bold red]tray not found:[/] {exc} (frame: {out}/tray_rgb.png)")
            raise typer.Exit(1) from None
    _write_rgb(out / "tray_overlay.png", tray_overlay(frame.rgb, state))
    _write_rgb(out / "tray_top_view.png", state.top_view)
    _write_mask(out / "tray_mask.png", state.free.mask)
    _write_rgb(out / "tray_mask_overlay.png", tray_mask_overlay(state))
    errors = None
    if score:
        from services.evaluator.perception import corner_errors_mm, score_tray_mask, true_tray

        errors = corner_errors_mm(
            state.tray.corners_world_m, true_tray(views.world, name).corners_m()
        )
        mask_score = score_tray_mask(views.world, name, state)
    table = Table(
        "corner",
        "pixel (u, v)",
        "world x, y, z (m)",
        *(["error (mm)"] if score else []),
        title=f"tray {name} ({size.width_mm:g} x {size.depth_mm:g} mm) in {spec.name}",
    )
    for i, (label, px, xyz) in enumerate(
        zip(CORNER_NAMES, state.tray.corners_px, state.tray.corners_world_m, strict=True)
    ):
        table.add_row(
            label,
            f"{px[0]:.1f}, {px[1]:.1f}",
            "{:.4f}, {:.4f}, {:.4f}".format(*xyz),
            *([f"{errors[i]:.1f}"] if errors is not None else []),
        )
    console.print(table)
    ow, od = state.tray.outer_size_mm
    console.print(
        f"outline {ow:.0f} x {od:.0f} mm; free {100 * state.free_fraction:.1f}% of "
        f"{size.width_mm:g} x {size.depth_mm:g} mm at {mm_per_px:g} mm/px"
    )
    if score:
        console.print(
            f"tray mask IoU: occupied {mask_score.occupied_iou:.3f}, free {mask_score.free_iou:.3f}"
        )
    console.print(f"wrote {out}/tray_overlay.png, tray_top_view.png, tray_mask.png")
