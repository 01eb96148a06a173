"""``stowbot calibrate CAMERA``: the camera -> robot transform of a fixed camera (store paper
II.B.3), measured on the sim robot and written to ``calibration/<camera>.yaml``.

It starts a stack (router, sim host with its cameras, arm service) on the scene with the
calibration bar added beside the camera's container, runs
:func:`services.calibration.procedure.run_calibration` over the bus, prints the pairs'
residuals and writes the calibration file (validated, atomic). Logs go to
``runs/calibrate-<camera>-<time>/``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
import yaml
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from cli.errors import config_errors, err_console
from cli.stack import Stack
from services.calibration.correction import ObliqueCorrection
from services.calibration.file import (
    AreaCalibration,
    BasePose,
    CalibrationFile,
    ObliqueSpec,
    PointPair,
    SafeAreaSpec,
    Transform,
    calibration_path,
    save_calibration,
)
from services.calibration.oblique import (
    OBLIQUE_SET,
    ObliqueRun,
    fit_run,
    run_oblique,
    with_oblique_set,
)
from services.calibration.procedure import (
    CalibrationConfig,
    CalibrationResult,
    run_calibration,
    wait_ready,
)
from services.calibration.rigid import MIN_PAIRS, CalibrationError
from services.calibration.robot import BusRobot, MoveFailed
from services.calibration.target import Site, calibration_site, scene_with_target
from services.perception.container_layout import ContainerLayout, container_layout
from services.robots import by_name
from services.robots.description import RobotDescription
from services.world.spec import Scene, load_scene

console = Console()


def to_file(
    result: CalibrationResult,
    camera: str,
    scene: str,
    model,
    oblique: tuple[ObliqueCorrection, int] | None = None,
) -> CalibrationFile:
    """The calibration file of a run; ``oblique``: the correction fitted from its calibration
    grasps and how many."""
    fit = result.fit.fit
    spec = None
    if oblique is not None:
        corr, n = oblique
        spec = ObliqueSpec(
            center_xy_m=tuple(round(float(v), 6) for v in corr.center_xy_m),
            coefficients=[round(float(c), 9) for c in corr.coefficients],
            grasps=n,
        )
    area = result.safe_area(model)
    pairs = [
        PointPair(
            camera_m=tuple(round(float(v), 9) for v in m.marker_camera_m),
            robot_m=tuple(round(float(v), 9) for v in p),
            residual_mm=round(float(r) * 1000, 4),
        )
        for m, p, r in zip(result.measurements, result.robot_points_m, fit.residuals_m, strict=True)
    ]
    res = np.array([p.residual_mm for p in pairs])
    x, y, yaw = result.site.base_pose
    return CalibrationFile(
        camera=camera,
        scene=scene,
        robot_frame="ur_base",
        base_pose=BasePose(x_m=round(x, 6), y_m=round(y, 6), yaw_deg=round(math.degrees(yaw), 6)),
        camera_to_world=Transform.of(result.camera_to_world),
        marker_offset_tcp_m=tuple(round(float(v), 9) for v in result.fit.offset_m),
        areas={
            result.site.container.name: AreaCalibration(
                camera_to_robot=Transform.of(fit.matrix),
                pairs=pairs,
                residual_rms_mm=round(float(np.sqrt(np.mean(res**2))), 4),
                residual_max_mm=round(float(res.max()), 4),
                orientation=Transform.of(_with_rotation(result.orientation)).rotation,
                oblique=spec,
                safe_area=SafeAreaSpec(
                    center_xy_m=tuple(round(v, 6) for v in area.center_xy_m),
                    yaw_deg=round(math.degrees(area.yaw_rad), 6),
                    half_extents_m=tuple(round(v, 6) for v in area.half_extents_m),
                ),
            )
        },
        created=datetime.now().isoformat(timespec="seconds"),
    )


def _with_rotation(r: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = r
    return m


def summary(result: CalibrationResult, path: Path | None) -> dict:
    fit = result.fit.fit
    c2w = result.camera_to_world
    return {
        "camera_to_arm_base": fit.matrix.tolist(),
        "camera_to_world": c2w.tolist(),
        "residual_rms_mm": fit.rms_m * 1000,
        "residual_max_mm": fit.max_m * 1000,
        "residuals_mm": (fit.residuals_m * 1000).tolist(),
        "poses": len(result.measurements) + len(result.missed),
        "poses_missed": result.missed,
        "marker_offset_tcp_m": result.fit.offset_m.tolist(),
        "marker_offset_design_m": result.design.marker_in_tcp().tolist(),
        "offset_observability": result.fit.observability,
        "offset_found": list(result.offset_free),
        "orientation_vs_svd_deg": result.orientation_vs_svd_deg,
        "jackknife_camera_mm": _opt_mm(result.spread_camera_m),
        "jackknife_floor_mm": _opt_mm(result.spread_floor_m),
        "timings_s": result.timings_s,
        "file": str(path) if path else None,
    }


def _opt_mm(v: float | None) -> float | None:
    return None if v is None else v * 1000


def _mm(v) -> str:
    return " ".join(f"{x * 1000:7.1f}" for x in v)


def print_result(result: CalibrationResult, path: Path | None) -> None:
    fit = result.fit.fit
    table = Table(title="Point pairs (mm)", title_justify="left")
    table.add_column("pose", justify="right")
    table.add_column("camera x y z", justify="right")
    table.add_column("robot x y z", justify="right")
    table.add_column("resid.", justify="right")
    for m, p, r in zip(result.measurements, result.robot_points_m, fit.residuals_m, strict=True):
        table.add_row(str(m.index + 1), _mm(m.marker_camera_m), _mm(p), f"{r * 1000:.2f}")
    console.print(table)
    if result.missed:
        console.print(f"[yellow]marker not seen in poses[/] {[i + 1 for i in result.missed]}")
    console.print(
        f"residual RMS {fit.rms_m * 1000:.2f} mm, max {fit.max_m * 1000:.2f} mm "
        f"({len(result.measurements)} pairs)",
        highlight=False,
    )
    off, design = result.fit.offset_m, result.design.marker_in_tcp()
    how = "" if result.offset_free[0] else "; its height from the grasp"
    console.print(
        f"marker on the tool: {_mm(off)} mm (design {_mm(design)}), "
        f"observability {result.fit.observability:.2f}{how}",
        highlight=False,
    )
    c2w = result.camera_to_world
    console.print(f"camera in the world: {_mm(c2w[:3, 3])} mm", highlight=False)
    if result.spread_camera_m is not None:
        console.print(
            f"standard error (jackknife): camera {result.spread_camera_m * 1000:.1f} mm, "
            f"container floor {result.spread_floor_m * 1000:.1f} mm",
            highlight=False,
        )
    console.print(
        f"averaged orientation transform {result.orientation_vs_svd_deg:.2f} deg from the "
        "SVD's rotation",
        highlight=False,
    )
    if path is not None:
        console.print(f"wrote {path}", soft_wrap=True, highlight=False)


def _radius_mm(p: np.ndarray, center: np.ndarray) -> float:
    return float(np.linalg.norm(p[:2] - center)) * 1000


def oblique_json(run: ObliqueRun, corr: ObliqueCorrection) -> dict:
    c = run.center_xy_m
    return {
        "grasps": [
            {
                "measured_before_m": g.before_m.tolist(),
                "measured_after_m": g.measured_m.tolist(),
                "tcp_m": g.tcp_m.tolist(),
                "axis": g.axis.tolist(),
                "distance_from_centre_mm": _radius_mm(g.measured_m, c),
                "error_along_axis_mm": g.error_m * 1000,
            }
            for g in run.grasps
        ],
        "skipped": run.skipped,
        "center_xy_m": c.tolist(),
        "coefficients": list(corr.coefficients),
        "rms_before_mm": corr.rms_before_m * 1000,
        "rms_after_mm": corr.rms_after_m * 1000,
    }


def print_oblique(run: ObliqueRun, corr: ObliqueCorrection) -> None:
    c = run.center_xy_m
    table = Table(
        title="Calibration grasps: along the closing axis (mm)",
        title_justify="left",
        caption="from centre: the ball's distance from the camera's axis; ball moved: "
        "measured after the grasp minus before; error: measured minus the TCP, before and "
        "after the correction.",
        caption_justify="left",
    )
    table.add_column("grasp", justify="right")
    table.add_column("from centre", justify="right")
    table.add_column("ball moved", justify="right")
    table.add_column("error", justify="right")
    table.add_column("corrected", justify="right")
    for i, g in enumerate(run.grasps):
        moved = (g.measured_m[:2] - g.before_m[:2]) @ g.axis * 1000
        fixed = (corr.apply(g.measured_m[:2]) - g.tcp_m[:2]) @ g.axis * 1000
        table.add_row(
            str(i + 1),
            f"{_radius_mm(g.measured_m, c):.0f}",
            f"{moved:+.1f}",
            f"{g.error_m * 1000:+.1f}",
            f"{fixed:+.1f}",
        )
    console.print(table)
    for why in run.skipped:
        console.print(f"[yellow]skipped[/] {why}", highlight=False)
    coeffs = ", ".join(
        f"{v * 1000:.2f} mm/m" if k == 0 else f"{v:.4f}" for k, v in enumerate(corr.coefficients)
    )
    console.print(
        f"oblique correction: shift {coeffs} of the distance from the camera's centre; "
        f"RMS {corr.rms_before_m * 1000:.2f} -> {corr.rms_after_m * 1000:.2f} mm "
        f"({len(run.grasps)} grasps)",
        highlight=False,
    )


@dataclass(frozen=True, kw_only=True)
class Setup:
    """What a calibration needs before anything starts: checked from the scene file."""

    scene: str  # the scene's name or YAML path, as given
    spec: Scene
    cfg: CalibrationConfig
    site: Site
    model: RobotDescription
    grasps: int = 0  # calibration grasps for the oblique-view correction
    layout: ContainerLayout | None = None  # the container's columns (with grasps)


def prepare(scene: str, camera: str, poses: int, frames: int, grasps: int = 0) -> Setup:
    """The calibration's configuration, site and robot. Raises ConfigError (the scene),
    CalibrationError or ValueError (bad input: a scene without a container layout for
    calibration grasps)."""
    spec = load_scene(scene)
    cfg = CalibrationConfig(camera=camera, poses=poses, frames_per_pose=frames)
    return Setup(
        scene=scene,
        spec=spec,
        cfg=cfg,
        site=calibration_site(spec, camera),
        model=by_name(spec.robot.model),
        grasps=grasps,
        layout=container_layout(spec) if grasps else None,
    )


@dataclass(frozen=True, kw_only=True)
class Outcome:
    result: CalibrationResult
    oblique: tuple[ObliqueRun, ObliqueCorrection] | None = None  # with calibration grasps


def run_on_stack(
    setup: Setup,
    run_dir: Path,
    *,
    seed: int | None = None,
    realtime_factor: float = 0.0,
    say: Callable[[str], None] = lambda message: None,
) -> Outcome:
    """The scene with the bar (and, with grasps, the calibration set in the container:
    ``run_dir/scene.yaml``), a stack on it (logs in ``run_dir/logs``), :func:`run_calibration`
    over its bus, then the calibration grasps. Writes no calibration file. Raises
    ConfigError (the scene with the bar), CalibrationError or MoveFailed."""
    scene_file = run_dir / "scene.yaml"
    scene_file.parent.mkdir(parents=True, exist_ok=True)
    text = scene_with_target(setup.scene, setup.site)
    if setup.layout is not None:  # the calibration set in the container instead of its stock
        data = with_oblique_set(yaml.safe_load(text), setup.layout, setup.site.container.name)
        text = yaml.safe_dump(data, sort_keys=False)
    scene_file.write_text(text, encoding="utf-8")
    load_scene(str(scene_file))
    with Stack(
        ("arm", "perception") if setup.layout is not None else ("arm",),
        scene=str(scene_file),
        seed=seed,
        realtime_factor=realtime_factor,
        log_dir=run_dir / "logs",
    ) as stack:
        say(f"starting the sim and the arm service (logs: {run_dir / 'logs'})")
        wait_ready(stack.session, setup.cfg.camera)
        result = run_calibration(stack.session, setup.model, setup.site, setup.cfg, say)
        if setup.layout is None:
            return Outcome(result=result)
        robot = BusRobot(stack.session, setup.model)
        try:
            run = run_oblique(
                stack.session,
                robot,
                setup.site,
                setup.layout,
                result.camera_to_world,
                grasps=setup.grasps,
                say=say,
            )
        finally:
            robot.close()
        return Outcome(result=result, oblique=(run, fit_run(run)))


def calibrate(
    camera: Annotated[str, typer.Argument(help="A fixed camera of the scene (container_top).")],
    scene: Annotated[str, typer.Option(help="Scene name or YAML path.")] = "store",
    poses: Annotated[
        int, typer.Option(help=f"Poses to show the marker in (at least {MIN_PAIRS}).")
    ] = 8,
    frames: Annotated[int, typer.Option(help="Frames measured per pose.")] = 3,
    grasps: Annotated[
        int,
        typer.Option(
            min=0,
            max=len(OBLIQUE_SET),
            help="Calibration grasps on rice balls for the oblique-view correction (0: none; "
            "needs the scene's container layout).",
        ),
    ] = 0,
    out: Annotated[
        Path | None,
        typer.Option(help="Calibration file (default calibration/<camera>.yaml)."),
    ] = None,
    seed: Annotated[int | None, typer.Option(help="Layout seed (default: the scene's).")] = None,
    realtime_factor: Annotated[
        float, typer.Option(help="Sim speed target (1 = real time; 0 = as fast as it goes).")
    ] = 0.0,
    as_json: Annotated[bool, typer.Option("--json", help="The result as JSON.")] = False,
) -> None:
    """Move a marker the robot holds through poses the camera sees, fit the camera -> robot
    transform by SVD, print the residuals and write the calibration file; with --grasps,
    also fit the oblique-view correction from calibration grasps on rice balls."""
    try:
        with config_errors():
            setup = prepare(scene, camera, poses, frames, grasps)
    except (CalibrationError, ValueError) as exc:
        err_console.print(
            f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True
        )
        raise typer.Exit(2) from None
    run_dir = Path("runs") / f"calibrate-{camera}-{datetime.now():%Y%m%d-%H%M%S}"
    say = (lambda m: None) if as_json else (lambda m: console.print(f"[dim]{m}[/]"))
    try:
        with config_errors():
            outcome = run_on_stack(
                setup, run_dir, seed=seed, realtime_factor=realtime_factor, say=say
            )
    except (CalibrationError, MoveFailed) as exc:
        err_console.print(f"[bold red]calibration failed:[/] {escape(str(exc))}", highlight=False)
        raise typer.Exit(1) from None
    result, oblique = outcome.result, outcome.oblique
    path = out or calibration_path(camera)
    fitted = None if oblique is None else (oblique[1], len(oblique[0].grasps))
    save_calibration(to_file(result, camera, setup.spec.name, setup.model, fitted), path)
    if as_json:
        got = summary(result, path)
        if oblique is not None:
            got["oblique"] = oblique_json(*oblique)
        typer.echo(json.dumps(got, indent=2))
    else:
        print_result(result, None)
        if oblique is not None:
            print_oblique(*oblique)
        console.print(f"wrote {path}", soft_wrap=True, highlight=False)
