"""The store scene's sensor and physics costs on this machine (``stowbot bench camera``).

The store world (scenes/store.yaml, its UR5e) is built as the sim host builds it; its cameras
are rendered by :class:`services.camera.driver.CameraDriver` (a capture: update the render
state, render, read colour and position into numpy, then the noise model), and the time of
each capture is measured, the first of each camera left out (the process's very first one
starts the renderer: tens of seconds on CPU rendering; each camera's first fills its
buffers). The wrist's marker camera (1440 x 1080) is measured without its noise model, with it
on a still frame (shot and read noise) and with it while the arm moves (motion blur too, the
driver told the camera's pose each physics step as the host does); the container's RGB-D
camera (640 x 480) without and with its depth noise; the body's head camera as the scene gives
it. ``scale`` shrinks every camera (for a quick check).

Physics: the real-time factor (sim seconds per wall second) of stepping the world as the sim
host does (the robot's drives, a PhysX step, the suction cup's update; no bus, no sensors)
with the UR5e standing at its stow pose, and swinging between its stow and ready poses.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import msgspec
import numpy as np

from services.world.spec import CameraSpec

if TYPE_CHECKING:  # SAPIEN loads slowly: only the measurement imports it
    from services.camera.driver import CameraDriver
    from services.sim.world import World

PAPER_CAMERA_FPS = 27.0  # the store paper's wrist camera (an industrial 1.6 MP CMOS camera)
SWING_S = 1.0  # one stow <-> ready swing of the arm


@dataclass(frozen=True, kw_only=True)
class CameraCost:
    """One camera's captures: what it is, its size, its noise, each frame's seconds."""

    camera: str
    width: int
    height: int
    noise: str
    frame_s: list[float]
    warmup_s: float  # the capture before them, not counted
    rate_hz: float = 0.0  # its streaming rate in the scene (0: on request)
    as_streamed: bool = False  # with the scene's noise on a still frame: what the host streams

    @property
    def median_s(self) -> float:
        return float(np.median(self.frame_s))


@dataclass(frozen=True, kw_only=True)
class NoiseCost:
    """The noise model alone on one camera's clean frame: what of it, each frame's seconds
    (apart from the render, which on a loaded machine jitters by more than the noise costs)."""

    camera: str
    what: str
    frame_s: list[float]

    @property
    def median_s(self) -> float:
        return float(np.median(self.frame_s))


@dataclass(frozen=True, kw_only=True)
class PhysicsRate:
    """Stepping the store world: sim seconds over the wall seconds they took."""

    arm: str  # "standing" or "moving"
    sim_s: float
    wall_s: float

    @property
    def realtime_factor(self) -> float:
        return self.sim_s / self.wall_s


@dataclass(frozen=True, kw_only=True)
class CameraFigures:
    cameras: list[CameraCost]
    physics: list[PhysicsRate]
    physics_hz: float
    noise: list[NoiseCost] = field(default_factory=list)
    cpus: int = field(default_factory=lambda: os.cpu_count() or 1)
    load: float = field(default_factory=lambda: os.getloadavg()[0])  # 1-min, at the end

    def streaming_realtime_factor(self, arm: str) -> float:
        """The sim host's real-time factor with its streaming cameras too (an estimate: each
        sim second costs the physics' wall time plus each camera's frames at its rate; the
        LiDAR and the bus left out), from the noisy captures as the scene gives them."""
        physics = next(p for p in self.physics if p.arm == arm)
        per_sim_s = physics.wall_s / physics.sim_s
        for c in self.cameras:
            if c.as_streamed:
                per_sim_s += c.rate_hz * c.median_s
        return 1.0 / per_sim_s


def scaled(spec: CameraSpec, scale: float) -> CameraSpec:
    """The camera ``scale`` times as wide and high (at least 16 px; its aspect kept)."""
    width = max(16, round(spec.width * scale))
    height = max(16, round(width * spec.height / spec.width))
    return msgspec.structs.replace(spec, width=width, height=height)


def _noise_label(spec: CameraSpec, moving: bool) -> str:
    """What of its noise model a capture applies (blur only while the camera moves)."""
    noise = spec.noise
    if noise is None:
        return "none"
    parts = ["shot+read"] if noise.touches_rgb else []
    if noise.touches_depth:
        parts.append("depth")
    if moving and noise.exposure_s > 0:
        parts.append("blur")
    return " + ".join(parts)


class _Stepper:
    """Steps the world as the sim host does, the arm optionally swinging stow <-> ready."""

    def __init__(self, world: World) -> None:
        self.world = world
        assert world.robot is not None, "the store scene has its robot"
        self.robot = world.robot
        d = self.robot.description
        self.joints = list(d.arm_joints)
        self.poses = [[d.stow_pose[j] for j in self.joints], [d.ready_pose[j] for j in self.joints]]
        self.step_n = 0
        self.swing_end_s = -1.0
        self.swings = 0

    @property
    def now_s(self) -> float:
        return self.step_n * self.world.dt_s

    def step(self, moving: bool, on_step: Callable[[float], None] = lambda t: None) -> None:
        dt = self.world.dt_s
        if moving and self.now_s >= self.swing_end_s:
            self.swings += 1
            target = self.poses[self.swings % 2]
            self.robot.command(self.joints, target, self.now_s, SWING_S)
            self.swing_end_s = self.now_s + SWING_S
        self.robot.update(self.now_s, dt)
        self.world.scene.step()
        for grip in self.world.suction.values():
            grip.update(dt)
        self.step_n += 1
        on_step(self.now_s)


def _captures(
    driver: CameraDriver,
    frames: int,
    done: Callable[[], None],
    before: Callable[[], float] | None = None,
) -> list[float]:
    """Seconds of a warm-up capture, then of each of ``frames`` more; ``before()`` (physics
    between frames, untimed) returns the stamp to capture at."""
    times = []
    for i in range(frames + 1):
        stamp = None if before is None else before()
        t0 = time.perf_counter()
        driver.capture(stamp)
        times.append(time.perf_counter() - t0)
        if i:
            done()
    return times


CAPTURE_ROWS = 6  # the camera rows measure_camera times (its progress counts frames of each)


def measure_camera(
    frames: int = 3,
    scale: float = 1.0,
    sim_s: float = 2.0,
    done: Callable[[], None] = lambda: None,
) -> CameraFigures:
    """The store scene's camera captures (``frames`` each) and physics rate (``sim_s`` of
    sim time standing, as much moving); ``done()`` after each frame and each physics run."""
    from services.camera.driver import CameraDriver
    from services.sim.world import build_world, settle
    from services.world.spec import load_scene

    spec = load_scene("store")
    world = build_world(spec)
    settle(world, 0.5)
    stepper = _Stepper(world)
    physics = []
    for arm, moving in (("standing", False), ("moving", True)):
        n = max(1, round(sim_s / world.dt_s))
        t0 = time.perf_counter()
        for _ in range(n):
            stepper.step(moving)
        physics.append(PhysicsRate(arm=arm, sim_s=n * world.dt_s, wall_s=time.perf_counter() - t0))
        done()

    cams = {c.name: scaled(c, scale) for c in [*spec.robot.cameras, *spec.cameras]}
    wrist, container = cams["wrist"], cams["container_top"]
    between = max(1, round(0.1 / world.dt_s))  # 0.1 s of the swing between moving frames
    moving_driver = CameraDriver(world, wrist)

    def swing() -> float:
        for _ in range(between):
            stepper.step(True, moving_driver.note_pose)
        return stepper.now_s

    clean = {
        name: CameraDriver(world, msgspec.structs.replace(cams[name], noise=None))
        for name in ("wrist", "container_top")
    }

    def still(cam: CameraSpec, noise: bool = True) -> CameraCost:
        driver = CameraDriver(world, cam) if noise else clean[cam.name]
        return _cost(driver, cam, frames, done, clean=not noise)

    costs = [
        still(wrist, noise=False),
        still(wrist),
        _cost(moving_driver, wrist, frames, done, swing),
        still(container, noise=False),
        still(container),
        still(cams["head"]),
    ]
    noise = [n for c in (wrist, container) for n in _noise_costs(clean[c.name], c, frames)]
    return CameraFigures(cameras=costs, physics=physics, physics_hz=spec.physics_hz, noise=noise)


BLUR_PX = np.array([10.0, 0.0])  # the streak the blur alone is timed with


def _noise_costs(driver: CameraDriver, cam: CameraSpec, frames: int) -> list[NoiseCost]:
    """The parts of ``cam``'s noise model timed alone, ``frames`` times each, on one clean
    frame of ``driver`` (the camera without its noise)."""
    from services.camera.noise import noisy_depth, noisy_rgb

    noise = cam.noise
    if noise is None:
        return []
    frame = driver.capture()
    rng = np.random.default_rng(0)
    parts: list[tuple[str, Callable[[], object]]] = []
    if noise.touches_rgb:
        parts.append(("shot+read", lambda: noisy_rgb(frame.rgb, noise, rng, None)))
        if noise.exposure_s > 0:
            blurred = f"blur {BLUR_PX[0]:g} px + shot+read"
            parts.append((blurred, lambda: noisy_rgb(frame.rgb, noise, rng, BLUR_PX)))
    if noise.touches_depth:
        parts.append(("depth", lambda: noisy_depth(frame.depth_m, noise, rng)))
    costs = []
    for what, apply in parts:
        times = []
        for _ in range(frames):
            t0 = time.perf_counter()
            apply()
            times.append(time.perf_counter() - t0)
        costs.append(NoiseCost(camera=cam.name, what=what, frame_s=times))
    return costs


def _cost(
    driver: CameraDriver,
    cam: CameraSpec,
    frames: int,
    done: Callable[[], None],
    before: Callable[[], float] | None = None,
    clean: bool = False,
) -> CameraCost:
    """``frames`` captures of ``driver`` (of ``cam``; ``clean``: without its noise model)."""
    warmup, *times = _captures(driver, frames, done, before)
    return CameraCost(
        camera=cam.name,
        width=cam.width,
        height=cam.height,
        noise="none" if clean else _noise_label(cam, before is not None),
        frame_s=times,
        warmup_s=warmup,
        rate_hz=cam.rate_hz,
        as_streamed=not clean and before is None and cam.rate_hz > 0,
    )
