"""A suction cup in physics: the seal comes from the scene's geometry and the surface it lands
on, the vacuum from the pump against the seal's leaks, the hold from forces each physics step.

Nothing here says whether a product is held. Each step with the vacuum on (``update``):

1. Seal geometry. Rays leave the pad's face along its axis from 19 points of the pad's disc
   (the centre, 6 at half its radius, 12 at 0.9 of it: the rim ring, just inside the lip's seal
   line) and reach as far as the lip's travel. The rays that hit the body most of them hit,
   within the travel, and lie within the lip's flatness of the plane fitted to them, are on
   the patch. The lip closes when every rim ray is on the patch and the patch is tilted no
   more than the lip takes; a pad across an edge or a gap leaves rim rays off it, and its lip
   stands open there.
2. Vacuum. The pump's curve is a line from its free flow at no vacuum to no flow at its
   deepest vacuum P_pump; the leaks (services/world/surfaces.py: texture along the seal line, a
   channel per crease the seal line crosses where the pad landed, air through the sheet, the
   lip's open arcs as gaps the lip's travel high) draw air in. The vacuum P settles where
   Q_free (1 - P / P_pump) = sum_i Q_i(P); the cup's volume fills in milliseconds, so the
   steady state is taken each step.
3. Force budget. The pad's pull on the body is F = m (a - g) - F_other, with a the pad's
   acceleration (from its position over the last 2 x accel_window_s) and F_other the contact
   forces of everything but the pad on the body while it is held (a table it is put down on
   takes its weight). Its moment about the seal point p is
   M = (c - p) x m (a - g) - sum (x_i - p) x f_i (c: the centre of mass; rotational inertia
   neglected). Along the axis n (out of the pad) the pad must pull T = -F.n; the moment
   across the axis, |M_perp|, peels the lip about its far rim, a lever of the pad's radius r
   (from moments about that rim point: P A r >= T r + |M_perp|), so the seal must give

       T + |M_perp| / r <= P A_patch          (A_patch: the disc times the rays' share on it)

   and, on a film, no more than the film passes to the body (its hold per metre times the
   lip's circumference). Across the face the lip's friction holds |F_perp| <= mu (P A - T).
4. Holding. A closed seal on a free body that could carry it hanging (the budget without
   F_other: what it will carry once lifted) ties the body to the pad with a stiff PhysX drive
   at its pose then, pulling no harder than the seal. The budget is checked each step while
   held (the patch is fixed to the pad then, so its vacuum is the one measured at the seal)
   and the drive removed when it fails or the vacuum goes off. What falls, falls in physics.
   A seal too weak to carry the body stays a seal (the reading says so) on a body left where
   it is.

The reading is a vacuum sensor's: off; sealed (the vacuum at or above the switch's setting);
leaking (on, below it; a pad in free air reads this too).
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
import sapien
from scipy.optimize import brentq

from services.robots.description import SuctionCup
from services.world.surfaces import LeakPath, ObjectSurfaces, Surface, crease_crossings, slot

# Ray layout on the pad's disc: (fraction of the radius, count); the last ring is the rim's.
_RINGS = ((0.0, 1), (0.5, 6), (0.9, 12))
_RIM_RAYS = _RINGS[-1][1]
_RAY_START_M = 1e-4  # rays leave this far out of the pad's face (clear of the pad's own shape)
_LOOP_POINTS = 90  # seal-line samples that count crease crossings
# Hits spread less than this (RMS) across their line are a line, not a patch (a rounded ridge's
# top facet under the pad: no plane to fit, nor to seal on).
_LINE_SPREAD_M = 1e-4
# The drive's gains per kg (per kg m^2 turning): 0.1 mm sag at 1 g, critically damped.
_DRIVE_STIFFNESS = 1e5
_DRIVE_DAMPING = 2 * math.sqrt(_DRIVE_STIFFNESS)


@dataclass(frozen=True, kw_only=True)
class PadSpec:
    """A suction pad, its lip and its pump. Defaults: the store paper's 30 mm silicone pad at
    about 10.1 kPa, with a small pump and a flat lip."""

    diameter_m: float = 0.030
    pump_vacuum_kpa: float = 10.1  # the pump's vacuum against a closed, tight seal
    pump_free_flow_l_min: float = 10.0  # its flow open to air (a straight pump curve between)
    sealed_vacuum_kpa: float = 8.0  # the vacuum switch reads 'sealed' at this or deeper
    travel_mm: float = 3.0  # how far out of the pad's face the lip reaches a surface
    flatness_mm: float = 1.0  # how far out of a plane the lip bends along its seal line
    max_tilt_deg: float = 15.0  # the lip's angular give (here the travel binds first: 6 deg)
    lip_width_mm: float = 2.0  # the lip's contact band: a leak's length through the seal
    lip_fill_mm: float = 0.02  # the depth of a narrow groove the pressed lip fills
    accel_window_s: float = 0.01  # the pad's acceleration: over twice this (filters jitter)

    def __post_init__(self) -> None:
        if self.diameter_m <= 0 or self.pump_free_flow_l_min <= 0:
            raise ValueError("pad diameter and pump flow must be > 0")
        if not 0 < self.sealed_vacuum_kpa <= self.pump_vacuum_kpa:
            raise ValueError("need 0 < sealed_vacuum_kpa <= pump_vacuum_kpa")
        if min(self.travel_mm, self.flatness_mm, self.lip_width_mm, self.accel_window_s) <= 0:
            raise ValueError("travel, flatness, lip width and window must be > 0")

    @classmethod
    def from_cup(cls, cup: SuctionCup, **physics: float) -> PadSpec:
        """A pad from a robot description's cup (its vacuum switch set at its hold vacuum)."""
        return cls(
            diameter_m=cup.pad_diameter_m,
            pump_vacuum_kpa=cup.max_vacuum_kpa,
            sealed_vacuum_kpa=cup.hold_vacuum_kpa,
            **physics,
        )

    @property
    def radius_m(self) -> float:
        return self.diameter_m / 2

    @property
    def area_m2(self) -> float:
        return math.pi * self.radius_m**2


def pump_vacuum_pa(spec: PadSpec, leaks: Iterable[LeakPath]) -> float:
    """The steady vacuum (Pa below ambient) where the pump's flow meets the leaks'."""
    p_max = spec.pump_vacuum_kpa * 1000
    q_free = spec.pump_free_flow_l_min / 60000
    paths = list(leaks)

    def surplus(p: float) -> float:
        return q_free * (1 - p / p_max) - sum(path.flow_m3_s(p) for path in paths)

    if surplus(p_max) >= 0:
        return p_max
    return float(brentq(surplus, 0.0, p_max, xtol=0.01))


class VacuumState(enum.Enum):
    OFF = "off"
    SEALED = "sealed"
    LEAKING = "leaking"


@dataclass(frozen=True)
class SuctionReading:
    """What the cup's vacuum sensor says."""

    state: VacuumState
    vacuum_kpa: float


@dataclass(frozen=True, kw_only=True)
class Seal:
    """One seal check: the patch under the pad and the vacuum it lets the pump reach."""

    body: sapien.physx.PhysxRigidBaseComponent | None  # what most rays hit (None: nothing)
    on_fraction: float  # of the rays, on the patch
    closed: bool  # the lip closes all round
    tilt_deg: float  # the patch's plane against the pad's face (nan: no plane)
    crossings: int  # creases the seal line crosses
    vacuum_pa: float
    surface: Surface | None
    point_in_pad: np.ndarray  # where the pad's axis meets the patch, in the pad's frame


@dataclass(frozen=True, kw_only=True)
class Budget:
    """The loads the seal must carry this step against what it gives (N)."""

    pull_n: float  # T + |M_perp| / r
    hold_n: float  # the vacuum force on the patch (or the film's hold, if less)
    shear_n: float
    grip_n: float  # the lip's friction limit across the face

    @property
    def why_not(self) -> str | None:
        """None while held; else what gives way."""
        if self.pull_n > self.hold_n:
            return "pull > seal"
        if self.shear_n > self.grip_n:
            return "shear > friction"
        return None


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs more than the rest of a step's budget)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _ray_offsets(radius_m: float) -> np.ndarray:
    """The rays' start points on the pad's face, in its frame's x-y plane: [19, 2]."""
    pts = []
    for frac, count in _RINGS:
        angles = 2 * np.pi * np.arange(count) / count
        pts.append(frac * radius_m * np.c_[np.cos(angles), np.sin(angles)])
    return np.concatenate(pts)


class SuctionGrip:
    """A suction pad on any rigid body of a scene (a robot's link or a body moved kinematically).

    ``lip`` is the pad's face in the pad body's frame: its origin the disc's centre, on or just
    outside the pad's collision shapes, its +z the suction axis pointing out of the pad.
    ``surfaces`` gives the objects' surfaces by entity name; any other body (furniture) has
    ``default``'s. Call :meth:`update` once after each physics step of ``dt_s``.
    """

    def __init__(
        self,
        scene: sapien.Scene,
        pad: sapien.physx.PhysxRigidBodyComponent,
        lip: sapien.Pose,
        spec: PadSpec,
        surfaces: Mapping[str, ObjectSurfaces],
        default: ObjectSurfaces,
    ) -> None:
        self.spec = spec
        self._scene = scene
        self._physx = scene.physx_system
        self._pad = pad
        self._lip = lip
        self._surfaces = surfaces
        self._default = default
        self._offsets = _ray_offsets(spec.radius_m)
        self._gravity = np.asarray(sapien.physx.get_scene_config().gravity, float)
        self._k = max(1, round(spec.accel_window_s / scene.get_timestep()))
        self._history: deque[np.ndarray] = deque(maxlen=2 * self._k + 1)
        self._on = False
        self._drive: sapien.physx.PhysxDriveComponent | None = None
        self._held: sapien.physx.PhysxRigidDynamicComponent | None = None
        self.seal: Seal | None = None  # the last seal check (while held: the one it holds by)
        self.budget: Budget | None = None  # the last step's force budget
        self.released: str | None = None  # why the last hold ended

    # -- commands and readings -------------------------------------------------------------

    def on(self) -> None:
        self._on = True

    def off(self) -> None:
        self._on = False
        self.seal = None
        if self._held is not None:
            self._release("vacuum off")

    def state(self) -> SuctionReading:
        if not self._on:
            return SuctionReading(VacuumState.OFF, 0.0)
        kpa = 0.0 if self.seal is None else self.seal.vacuum_pa / 1000
        sealed = kpa >= self.spec.sealed_vacuum_kpa
        return SuctionReading(VacuumState.SEALED if sealed else VacuumState.LEAKING, kpa)

    @property
    def held(self) -> sapien.Entity | None:
        """The body attached to the pad (simulator truth, for tests and the evaluator)."""
        return None if self._held is None else self._held.entity

    # -- the physics step ------------------------------------------------------------------

    def update(self, dt_s: float) -> None:
        """Check the seal (free) or the force budget (held); attach or release."""
        lip = self._pad.entity_pose * self._lip
        self._history.append(np.asarray(lip.p, float))
        if not self._on:
            return
        if self._held is not None:
            assert self.seal is not None
            self.budget = self._budget(self.seal, self._held, dt_s)
            if self.budget.why_not is not None:
                self._release(self.budget.why_not)
            return
        self.seal = self._seal_check(lip)
        body = self.seal.body
        if (
            self.seal.closed
            and isinstance(body, sapien.physx.PhysxRigidDynamicComponent)
            and not body.kinematic
        ):
            self.budget = self._budget(self.seal, body, dt_s, hanging=True)
            if self.budget.why_not is None:
                self._attach(body, self.budget.hold_n)

    # -- seal ------------------------------------------------------------------------------

    def _seal_check(self, lip: sapien.Pose) -> Seal:
        spec = self.spec
        rot = lip.to_transformation_matrix()[:3, :3]
        axis = rot[:, 2]
        travel = spec.travel_mm / 1000
        starts = lip.p + self._offsets @ rot[:, :2].T + axis * _RAY_START_M
        hits = [self._physx.raycast(s, axis, travel - _RAY_START_M) for s in starts]
        bodies = [h.component if h is not None else None for h in hits]
        target = max(
            (b for b in bodies if b is not None),
            key=lambda b: sum(b == o for o in bodies),
            default=None,
        )
        on = np.array([b is not None and b == target for b in bodies])
        plane = None
        pts = np.array([hits[i].position for i in np.flatnonzero(on)], float).reshape(-1, 3)
        centre = pts.mean(0) if len(pts) else np.zeros(3)
        _, spread, frame = np.linalg.svd(pts - centre) if len(pts) >= 3 else (None, (0, 0), None)
        if spread[1] > _LINE_SPREAD_M * math.sqrt(len(pts)):
            normal = frame[2]
            normal = -normal if normal @ axis > 0 else normal  # facing the pad
            residual = np.zeros(len(hits))
            residual[on] = (pts - centre) @ normal
            on &= np.abs(residual) <= spec.flatness_mm / 1000
            plane = centre, normal
        elif len(pts) >= 3:  # all along one line (a pad on a ridge): no patch to seal on
            on[:] = False
        rim_off = int((~on[-_RIM_RAYS:]).sum())
        on_fraction = float(on.mean())
        arc = 2 * np.pi * spec.radius_m / _RIM_RAYS
        lip_w, fill = spec.lip_width_mm / 1000, spec.lip_fill_mm / 1000
        leaks = [slot(arc * rim_off, travel, lip_w)]  # the lip's open arcs
        tilt, crossings, surface, point = math.nan, 0, None, lip.p + axis * travel
        if plane is not None and target is not None:
            centre, normal = plane
            tilt = math.degrees(math.acos(min(1.0, float(-normal @ axis))))
            point = lip.p + axis * float((centre - lip.p) @ normal) / float(axis @ normal)
            body_pose = target.entity_pose
            to_body = body_pose.inv().to_transformation_matrix()
            normal_body = to_body[:3, :3] @ normal
            surface = self._surfaces.get(target.entity.name, self._default).at(normal_body)
            u = _cross(normal, rot[:, 0])
            u = rot[:, 1] if np.linalg.norm(u) < 1e-6 else u / np.linalg.norm(u)
            v = _cross(normal, u)
            angles = 2 * np.pi * np.arange(_LOOP_POINTS) / _LOOP_POINTS
            loop = point + spec.radius_m * (
                np.outer(np.cos(angles), u) + np.outer(np.sin(angles), v)
            )
            loop_body = loop @ to_body[:3, :3].T + to_body[:3, 3]
            spacing = (
                None if surface.crease_spacing_mm is None else surface.crease_spacing_mm / 1000
            )
            crossings = crease_crossings(loop_body, spacing, int(np.argmax(np.abs(normal_body))))
            seal_length = arc * (_RIM_RAYS - rim_off)
            leaks += surface.leaks(seal_length, lip_w, fill, crossings, spec.area_m2 * on_fraction)
        closed = rim_off == 0 and tilt <= spec.max_tilt_deg
        pad_inv = self._pad.entity_pose.inv().to_transformation_matrix()
        return Seal(
            body=target,
            on_fraction=on_fraction,
            closed=closed,
            tilt_deg=tilt,
            crossings=crossings,
            vacuum_pa=pump_vacuum_pa(spec, leaks),
            surface=surface,
            point_in_pad=pad_inv[:3, :3] @ point + pad_inv[:3, 3],
        )

    # -- forces ----------------------------------------------------------------------------

    def _acceleration(self, dt_s: float) -> np.ndarray:
        """The pad's acceleration: a central second difference over the history's window."""
        if len(self._history) < self._history.maxlen:
            return np.zeros(3)
        k = self._k
        h = self._history
        return (h[-1] - 2 * h[-1 - k] + h[-1 - 2 * k]) / (k * dt_s) ** 2

    def _other_loads(
        self, body: sapien.physx.PhysxRigidBaseComponent, point: np.ndarray, dt_s: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Force on ``body`` from contacts with anything but the pad, and its moment about
        ``point`` (a contact's impulse acts on its first body, the opposite on its second)."""
        force, moment = np.zeros(3), np.zeros(3)
        for contact in self._physx.get_contacts():
            b0, b1 = contact.bodies
            if b0 == body:
                sign, other = 1.0, b1
            elif b1 == body:
                sign, other = -1.0, b0
            else:
                continue
            if other == self._pad:
                continue
            for cp in contact.points:
                f = sign * np.asarray(cp.impulse, float) / dt_s
                force += f
                moment += _cross(np.asarray(cp.position, float) - point, f)
        return force, moment

    def _budget(
        self,
        seal: Seal,
        body: sapien.physx.PhysxRigidDynamicComponent,
        dt_s: float,
        hanging: bool = False,
    ) -> Budget:
        """The seal's load and what it gives; ``hanging``: as if nothing else touched the body
        (before a tie, what it would carry lifted)."""
        spec = self.spec
        pad = self._pad.entity_pose.to_transformation_matrix()
        axis = pad[:3, :3] @ self._lip.to_transformation_matrix()[:3, 2]
        point = pad[:3, :3] @ seal.point_in_pad + pad[:3, 3]
        com = np.asarray((body.entity_pose * body.cmass_local_pose).p, float)
        inertial = body.mass * (self._acceleration(dt_s) - self._gravity)
        f_other, m_other = (
            (np.zeros(3), np.zeros(3)) if hanging else self._other_loads(body, point, dt_s)
        )
        force = inertial - f_other
        moment = _cross(com - point, inertial) - m_other
        tension = -float(force @ axis)
        peel = float(np.linalg.norm(moment - (moment @ axis) * axis))
        shear = float(np.linalg.norm(force - (force @ axis) * axis))
        vacuum_n = seal.vacuum_pa * spec.area_m2 * seal.on_fraction
        hold = vacuum_n
        surface = seal.surface
        assert surface is not None
        if surface.film_hold_n_per_m is not None:
            hold = min(hold, surface.film_hold_n_per_m * math.pi * spec.diameter_m)
        return Budget(
            pull_n=tension + peel / spec.radius_m,
            hold_n=hold,
            shear_n=shear,
            grip_n=surface.lip_friction * max(0.0, vacuum_n - tension),
        )

    # -- attach and release ----------------------------------------------------------------

    def _attach(self, body: sapien.physx.PhysxRigidDynamicComponent, hold_n: float) -> None:
        """Tie the body to the pad where it is. The drive pulls no harder than the seal does
        (per axis: ``hold_n``; turning: ``hold_n`` times the pad's radius), so that a body
        the floor still carries loads the seal as much as a real cup would, not as much as a
        stiff tie could."""
        rel = self._pad.entity_pose.inv() * body.entity_pose
        drive = self._scene.create_drive(self._pad, rel, body, sapien.Pose())
        m = body.mass
        offset = np.asarray(body.cmass_local_pose.p, float)
        turning = float(max(body.inertia)) + m * float(offset @ offset)
        for axis in "xyz":
            getattr(drive, f"set_drive_property_{axis}")(
                _DRIVE_STIFFNESS * m, _DRIVE_DAMPING * m, hold_n, mode="force"
            )
        drive.set_drive_property_slerp(
            _DRIVE_STIFFNESS * turning,
            _DRIVE_DAMPING * turning,
            hold_n * self.spec.radius_m,
            mode="force",
        )
        self._drive, self._held, self.released = drive, body, None

    def _release(self, why: str) -> None:
        assert self._held is not None and self._drive is not None
        self._held.entity.remove_component(self._drive)
        self._drive, self._held, self.released = None, None, why


@dataclass(frozen=True, kw_only=True)
class SuctionTrial:
    """One carry: a product, the pad's offset from its centre, the vacuum reading as the lift
    began (on the product, the vacuum on), whether the pad lifted it and carried it to the
    end, and what gave way."""

    product: str
    offset_mm: float
    held: bool
    lifted: bool = True
    reading: SuctionReading
    why: str | None = None


def suction_table(trials: Iterable[SuctionTrial]) -> list[list[str]]:
    """Rows (a header first) of product x pad offset: held, dropped (lifted, then let go) or
    left (never lifted), the vacuum state and kPa as the lift began, and what gave way."""
    trials = list(trials)
    offsets = sorted({t.offset_mm for t in trials})
    products = list(dict.fromkeys(t.product for t in trials))
    by = {(t.product, t.offset_mm): t for t in trials}
    rows = [["product", *("centred" if o == 0 else f"{o:g} mm off" for o in offsets)]]
    for p in products:
        row = [p]
        for o in offsets:
            t = by.get((p, o))
            if t is None:
                row.append("")
                continue
            word = "held" if t.held else "dropped" if t.lifted else "left"
            cell = f"{word} {t.reading.state.value}"
            cell += f" {t.reading.vacuum_kpa:.1f} kPa"
            row.append(cell if t.why is None else f"{cell} ({t.why})")
        rows.append(row)
    return rows
