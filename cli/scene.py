"""`stowbot scene list | show SCENE | render SCENE --camera NAME --out frame.png`."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Column, Table

from cli.errors import config_errors
from services.common.yamlio import ConfigError, load_typed
from services.world.spec import Scene, list_scenes, load_scene

app = typer.Typer(no_args_is_help=True)
console = Console()


@app.command("list")
def list_() -> None:
    """List the scenes in scenes/."""
    table = Table(Column("scene", no_wrap=True), "objects", "furniture", "cameras", "description")
    for path in list_scenes():
        try:
            s = load_typed(path, Scene)
        except ConfigError as exc:
            table.add_row(path.stem, "", "", "", f"[red]invalid: {exc.problem}[/]")
            continue
        cams = ", ".join(c.name for c in [*s.robot.cameras, *s.cameras])
        table.add_row(s.name, str(len(s.objects)), str(len(s.furniture)), cams, s.description)
    console.print(table)


@app.command()
def show(scene: str = typer.Argument(..., help="Scene name or path to a scene YAML.")) -> None:
    """Show a scene's robot, sensors, furniture and objects (validated)."""
    with config_errors():
        s = load_scene(scene)
    console.print(
        f"[bold]{s.name}[/] — {s.description}  (seed {s.seed}, physics {s.physics_hz:g} Hz)"
    )
    b = s.robot.base
    console.print(
        f"robot: {s.robot.model} at ({b.x_m:.2f}, {b.y_m:.2f}) m, yaw {b.yaw_deg:g}°, "
        f"gripper opening {s.robot.gripper_opening_m * 1000:.0f} mm"
    )
    sensors = Table("sensor", "kind", "mount", "resolution / rays", "rate")
    for c in [*s.robot.cameras, *s.cameras]:
        sensors.add_row(
            c.name,
            "RGB-D camera",
            c.link or "world",
            f"{c.width}x{c.height}, fovy {c.fovy_deg:g}°",
            f"{c.rate_hz:g} Hz" if c.rate_hz else "on request",
        )
    for lid in [*s.robot.lidars, *s.lidars]:
        sensors.add_row(
            lid.name,
            "2D LiDAR",
            lid.link or "world",
            f"{lid.fov_deg:g}° @ {lid.resolution_deg:g}°, {lid.range_max_m:g} m",
            f"{lid.rate_hz:g} Hz",
        )
    console.print(sensors)
    furn = Table("furniture", "kind", "pose (x, y, yaw)", "size / tray")
    for f in s.furniture:
        size = f.tray if f.tray else " x ".join(f"{v:g}" for v in f.size_m or ())
        furn.add_row(
            f.name,
            f.kind.value,
            f"{f.pose.x_m:g}, {f.pose.y_m:g}, {f.pose.yaw_deg:g}°"
            + (f" on {f.support}" if f.support else ""),
            size,
        )
    console.print(furn)
    objs = Table("object", "type", "placement", "posture")
    for i, o in enumerate(s.objects):
        where = f"{o.pose.x_m:g}, {o.pose.y_m:g}" if o.pose else "random in search area"
        objs.add_row(
            o.name or f"{o.type}_{i}",
            o.type,
            where + (f" on {o.support}" if o.support else ""),
            o.posture.value if o.posture else "seeded",
        )
    console.print(objs)
    if s.non_default_count:
        console.print(f"{s.non_default_count} of the seeded postures are non-default")


@app.command()
def render(
    scene: str = typer.Argument(..., help="Scene name or path to a scene YAML."),
    camera: str = typer.Option("head", help="Camera name (see `stowbot scene show`)."),
    out: Path = typer.Option(
        Path("frame.png"), help="RGB PNG; the depth colour map goes beside it."
    ),
    seed: int | None = typer.Option(None, help="Layout seed (default: the scene's)."),
    width: int | None = typer.Option(
        None, help="Override the camera's width (height keeps aspect)."
    ),
    no_noise: bool = typer.Option(
        False, "--no-noise", help="Render as the scene is, without the camera's noise model."
    ),
    look_at: str | None = typer.Option(
        None,
        "--look-at",
        metavar="X,Y,Z",
        help="An arm-mounted camera: move the arm (by its IK) to look at this world point "
        "level from --standoff-m (e.g. a shelf product's front).",
    ),
    standoff_m: float = typer.Option(0.25, help="With --look-at: the camera's distance."),
) -> None:
    """Render one camera of a scene to PNG (RGB, plus a depth colour map), with the camera's
    noise when the scene gives it one (a still frame: no motion blur)."""
    import cv2
    import msgspec
    import numpy as np

    from services.camera.driver import CameraDriver
    from services.sim.world import build_world, settle

    with config_errors():
        s = load_scene(scene)
    cams = {c.name: c for c in [*s.robot.cameras, *s.cameras]}
    if camera not in cams:
        console.print(
            f"[red]error:[/] scene {s.name!r} has no camera {camera!r}; cameras: {', '.join(cams)}"
        )
        raise typer.Exit(2)
    spec = cams[camera]
    if no_noise:
        spec = msgspec.structs.replace(spec, noise=None)
    if width is not None:
        spec = msgspec.structs.replace(
            spec, width=width, height=max(16, round(width * spec.height / spec.width))
        )
    with console.status(
        f"building {s.name} (seed {s.seed if seed is None else seed}) and rendering {camera}"
    ):
        world = build_world(s, seed)
        if look_at is not None:
            _aim(world, spec, look_at, standoff_m)
        settle(world, 0.5)
        frame = CameraDriver(world, spec).capture()
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    depth_png = out.with_name(out.stem + "_depth.png")
    d = frame.depth_m
    valid = d > 0
    norm = np.zeros(d.shape, np.uint8)
    if valid.any():
        lo, hi = np.percentile(d[valid], [1, 99])
        norm[valid] = np.clip(255 * (1 - (d[valid] - lo) / max(hi - lo, 1e-6)), 0, 255).astype(
            np.uint8
        )
    colored = cv2.applyColorMap(norm, cv2.COLORMAP_TURBO)
    colored[~valid] = 0
    cv2.imwrite(str(depth_png), colored)
    console.print(
        f"wrote {out} and {depth_png} ({spec.width}x{spec.height}; depth "
        f"{d[valid].min():.2f}–{d[valid].max():.2f} m)"
        if valid.any()
        else f"wrote {out}"
    )


def _aim(world, spec, look_at: str, standoff_m: float) -> None:
    """Set the robot's arm so the camera looks at the point (before the world settles)."""
    import numpy as np

    from services.arm.aim import aim_camera

    try:
        target = np.array([float(v) for v in look_at.split(",")])
        if target.shape != (3,) or not np.isfinite(target).all():
            raise ValueError
    except ValueError:
        raise typer.BadParameter(
            f"{look_at!r} is not three numbers X,Y,Z (m)", param_hint="--look-at"
        ) from None
    robot = world.robot
    q = dict(zip(robot.joint_names, robot.qpos().tolist(), strict=True))
    try:
        aimed = aim_camera(robot.description, spec, q, target, standoff_m)
    except ValueError as exc:
        console.print(f"[red]error:[/] {escape(str(exc))}", highlight=False)
        raise typer.Exit(2) from None
    qpos = np.array([aimed[n] for n in robot.joint_names])
    robot.articulation.set_qpos(qpos)
    robot.targets[:] = qpos
