"""The suction cup in physics: held or dropped comes out of the surfaces, the masses and where the
pad lands (services/sim/suction.py), on small real SAPIEN scenes: a product on the floor and a
kinematic 30 mm pad above it that seals, lifts 20 cm, carries 0.5 m at 0.5 m/s and holds 3 s.

The products are simple bodies with the store paper's kinds of surface. Nothing in them says
whether suction holds them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pytest
import sapien

from bench.suction import ACCEL_M_S2, GAP_M, LIP, MOVE_M, PAD_HALF_M, Carry, add_pad, pick
from services.sim.suction import (
    PadSpec,
    SuctionGrip,
    SuctionReading,
    SuctionTrial,
    VacuumState,
    pump_vacuum_pa,
    suction_table,
)
from services.world.surfaces import (
    CARDBOARD,
    CREASED_CARTON,
    FILM_OVER_SOFT_BODY,
    RIGID_PLASTIC_LID,
    LeakPath,
    ObjectSurfaces,
    Surface,
    crease_crossings,
)

DT = 1.0 / 500.0


@dataclass(frozen=True, kw_only=True)
class Product:
    """A product as a body: a box (size: x, y, z), a cylinder (radius, height), a triangular
    prism lying on a face (side, thickness) or standing on one, its top an edge (a ridge:
    width, thickness, height); resting on the floor."""

    name: str
    mass_kg: float
    shape: str
    size_m: tuple[float, ...]
    surface: Surface

    @property
    def height_m(self) -> float:
        return self.size_m[-1]


PRODUCTS = [
    Product(
        name="lunch box", mass_kg=0.35, shape="box", size_m=(0.20, 0.15, 0.06),
        surface=RIGID_PLASTIC_LID,
    ),
    Product(
        name="coleslaw cup", mass_kg=0.12, shape="cylinder", size_m=(0.045, 0.06),
        surface=RIGID_PLASTIC_LID,
    ),
    Product(
        name="stick salad cup", mass_kg=0.20, shape="cylinder", size_m=(0.04, 0.12),
        surface=RIGID_PLASTIC_LID,
    ),
    Product(
        name="rice ball", mass_kg=0.11, shape="triangle", size_m=(0.10, 0.035),
        surface=FILM_OVER_SOFT_BODY,
    ),
    Product(
        name="sandwich", mass_kg=0.18, shape="triangle", size_m=(0.13, 0.04),
        surface=FILM_OVER_SOFT_BODY,
    ),
    Product(
        name="drink pouch", mass_kg=0.20, shape="box", size_m=(0.10, 0.15, 0.03),
        surface=CREASED_CARTON,
    ),
]  # fmt: skip
BY_NAME = {p.name: p for p in PRODUCTS}


def _body(scene: sapien.Scene, product: Product) -> sapien.Entity:
    """The product's rigid body on the floor at the origin (its frame at its centre)."""
    mat = scene.create_physical_material(0.8, 0.8, 0.0)
    body = sapien.physx.PhysxRigidDynamicComponent()
    if product.shape == "box":
        half = np.asarray(product.size_m) / 2
        body.attach(sapien.physx.PhysxCollisionShapeBox(half, mat))
    elif product.shape == "cylinder":
        r, h = product.size_m
        shape = sapien.physx.PhysxCollisionShapeCylinder(r, h / 2, mat)
        shape.local_pose = sapien.Pose(q=[math.sqrt(0.5), 0, math.sqrt(0.5), 0])  # x -> z
        body.attach(shape)
    elif product.shape == "ridge":  # a prism standing on a face, its top a sharp edge along y
        w, t, h = product.size_m
        verts = [(x, y, -h / 2) for x in (-w / 2, w / 2) for y in (-t / 2, t / 2)]
        verts += [(0.0, y, h / 2) for y in (-t / 2, t / 2)]
        body.attach(
            sapien.physx.PhysxCollisionShapeConvexMesh(np.array(verts, np.float32), [1, 1, 1], mat)
        )
    else:
        s, h = product.size_m
        corners = [(s / math.sqrt(3), 0.0), (-s / (2 * math.sqrt(3)), s / 2)]
        corners.append((corners[1][0], -s / 2))
        verts = np.array([[x, y, z] for x, y in corners for z in (-h / 2, h / 2)], np.float32)
        body.attach(sapien.physx.PhysxCollisionShapeConvexMesh(verts, [1, 1, 1], mat))
    inertia_per_kg = np.asarray(body.inertia) / body.mass
    body.set_mass(product.mass_kg)
    body.set_inertia(inertia_per_kg * product.mass_kg)
    entity = sapien.Entity()
    entity.name = product.name
    entity.add_component(body)
    entity.set_pose(sapien.Pose([0, 0, product.height_m / 2]))
    scene.add_entity(entity)
    return entity


def setup(
    product: Product, offset_m: tuple[float, float] = (0.0, 0.0), spec: PadSpec | None = None
) -> Carry:
    spec = spec or PadSpec()
    scene = sapien.Scene()
    scene.set_timestep(DT)
    scene.add_ground(0.0, material=scene.create_physical_material(0.8, 0.8, 0.0))
    body = _body(scene, product)
    pad = add_pad(scene, spec)
    start = np.array([*offset_m, product.height_m + GAP_M + PAD_HALF_M])
    pad.entity.set_pose(sapien.Pose(start))
    surfaces = {product.name: ObjectSurfaces(product.surface)}
    grip = SuctionGrip(scene, pad, LIP, spec, surfaces, ObjectSurfaces(RIGID_PLASTIC_LID))
    return Carry(
        scene=scene, body=body, pad=pad, grip=grip, start=start, rest_z_m=product.height_m / 2
    )


def carry(
    product: Product, offset_m: tuple[float, float] = (0.0, 0.0), accel_m_s2: float = ACCEL_M_S2
) -> Carry:
    """The bench's standard pick (settle, vacuum on, lift 20 cm, carry 0.5 m along +x at
    0.5 m/s, speeding up and slowing down at ``accel_m_s2``, hold 3 s) on the floor's product."""
    return pick(setup(product, offset_m), accel_m_s2)


# -- the model's parts ---------------------------------------------------------------------


def test_the_pump_reaches_its_vacuum_on_a_tight_seal_and_none_through_a_hole() -> None:
    spec = PadSpec()
    assert pump_vacuum_pa(spec, []) == pytest.approx(10100)
    assert pump_vacuum_pa(spec, [LeakPath(0.0, 0.0)]) == pytest.approx(10100)
    # A 2 mm hole: inertial flow, Cd A sqrt(2 P / rho), meets the pump's 10 L/min line at
    # 2.6 kPa, far below the switch's 8 kPa.
    hole = LeakPath(1.0, math.pi * 0.001**2)
    p = pump_vacuum_pa(spec, [hole])
    q = 0.6 * math.pi * 0.001**2 * math.sqrt(2 * p / 1.2)
    assert q == pytest.approx(10 / 60000 * (1 - p / 10100), rel=1e-3) and 2000 < p < 3000
    # A linear leak of the pump's own conductance halves the vacuum.
    g_pump = spec.pump_free_flow_l_min / 60000 / 10100
    assert pump_vacuum_pa(spec, [LeakPath(g_pump)]) == pytest.approx(5050, rel=1e-3)


def test_an_object_can_give_a_face_its_own_surface() -> None:
    carton = ObjectSurfaces(RIGID_PLASTIC_LID, {"+z": CREASED_CARTON})
    assert carton.at(np.array([0.1, 0.0, 0.99])) is CREASED_CARTON
    assert carton.at(np.array([0.0, -1.0, 0.2])) is RIGID_PLASTIC_LID
    with pytest.raises(ValueError, match="faces"):
        ObjectSurfaces(RIGID_PLASTIC_LID, {"top": CARDBOARD})


def test_a_seal_line_crosses_more_creases_where_they_lie_closer() -> None:
    a = 2 * np.pi * np.arange(360) / 360
    loop = np.c_[0.015 * np.cos(a), 0.015 * np.sin(a), np.full(360, 0.03)]
    assert crease_crossings(loop, None, 2) == 0
    assert crease_crossings(loop, 0.05, 2) == 0  # a wide lattice: the disc between creases
    # Creases 7 mm apart, at +-3.5 and +-10.5 mm: 4 each way, each crossed twice; 3 mm to +x
    # the seal line reaches the one at 17.5 mm too.
    assert crease_crossings(loop, 0.007, 2) == 16
    assert crease_crossings(loop + [0.003, 0, 0], 0.007, 2) == 18


# -- the store paper's pattern -------------------------------------------------------------


@pytest.mark.parametrize("name", ["lunch box", "coleslaw cup", "stick salad cup"])
def test_a_rigid_lid_is_held_through_lift_move_and_hold_sealed(name: str) -> None:
    c = carry(BY_NAME[name])
    reading = c.grip.state()
    assert c.carried(), c.grip.released
    assert reading.state is VacuumState.SEALED and reading.vacuum_kpa == pytest.approx(10.1)
    assert c.body.pose.p[0] == pytest.approx(MOVE_M, abs=0.002)
    assert c.grip.budget is not None and c.grip.budget.pull_n < c.grip.budget.hold_n


@pytest.mark.parametrize("name", ["rice ball", "sandwich", "drink pouch"])
def test_a_film_or_a_creased_pack_leaks_and_drops(name: str) -> None:
    """Wrinkles of a loose film and a pack's creases are channels under the lip: the pump
    gets a fraction of a kPa, too little to lift them."""
    c = carry(BY_NAME[name])
    assert c.at_lift is not None and c.at_lift.state is VacuumState.LEAKING
    assert c.at_lift.vacuum_kpa < 1.0
    assert c.grip.seal is None or c.grip.seal.crossings > 0 or not c.grip.seal.closed
    assert not c.carried() and c.body.pose.p[2] < 0.05
    assert c.grip.state().state is VacuumState.LEAKING


def test_a_tight_film_seals_but_lets_go_of_what_it_wraps() -> None:
    """Without wrinkles the film seals; the load goes through the film, and the film's hold
    on the rice ball (5 N/m round a 30 mm lip: 0.47 N) is less than its weight (1.08 N)."""
    film = replace(FILM_OVER_SOFT_BODY, crease_spacing_mm=None)
    c = carry(replace(BY_NAME["rice ball"], surface=film))
    assert c.at_lift is not None and c.at_lift.state is VacuumState.SEALED
    assert not c.carried() and c.grip.held is None and c.body.pose.p[2] < 0.05
    budget = c.grip.budget  # (the last one, as the pad lifted off: it never tied the body)
    assert budget is not None and budget.why_not == "pull > seal"
    assert budget.hold_n == pytest.approx(0.47, abs=0.01) and budget.pull_n > 1.0


def test_a_pad_across_a_box_edge_does_not_seal() -> None:
    box = BY_NAME["lunch box"]
    c = setup(box, (box.size_m[0] / 2, 0.0))  # the pad's centre over the +x edge
    c.grip.on()
    c.run(0.2)
    seal = c.grip.seal
    assert seal is not None and not seal.closed and 0.3 < seal.on_fraction < 0.7
    assert c.grip.state().state is VacuumState.LEAKING and c.grip.state().vacuum_kpa < 0.5
    c.run(0.5, lambda t: np.array([0.0, 0.0, 0.2 * t]))
    assert c.grip.held is None and c.body.pose.p[2] == pytest.approx(box.height_m / 2, abs=0.001)


def test_a_pad_on_a_ridge_finds_no_patch_to_seal_on() -> None:
    """On a pack's top edge only the rays along the edge reach it, in a line: no plane, no
    patch (they once made a plane at random, edge-on to the pad, and a division by zero)."""
    ridge = Product(
        name="ridge", mass_kg=0.11, shape="ridge", size_m=(0.1, 0.035, 0.085),
        surface=RIGID_PLASTIC_LID,
    )  # fmt: skip
    c = setup(ridge)
    c.grip.on()
    c.run(0.2)
    seal = c.grip.seal
    assert seal is not None and not seal.closed and seal.on_fraction == 0.0
    assert c.grip.state().state is VacuumState.LEAKING and c.grip.state().vacuum_kpa < 0.5
    c.run(0.5, lambda t: np.array([0.0, 0.0, 0.2 * t]))
    assert c.grip.held is None


@pytest.mark.parametrize(("tilt_deg", "closes"), [(3.0, True), (10.0, False)])
def test_a_tilted_pad_seals_while_its_lip_reaches_the_lid(tilt_deg: float, closes: bool) -> None:
    """The lip reaches 3 mm out of the pad's face: across the rim rays (27 mm) it takes about
    6 deg of tilt; tilted further, its low side stands open."""
    box = BY_NAME["lunch box"]
    c = setup(box)
    t = math.radians(tilt_deg)
    z = box.height_m + (GAP_M + 0.015 * math.sin(t)) + PAD_HALF_M * math.cos(t)
    c.pad.entity.set_pose(sapien.Pose([0, 0, z], [math.cos(t / 2), 0, math.sin(t / 2), 0]))
    c.grip.on()
    for _ in range(5):
        c.scene.step()
        c.grip.update(DT)
    reading = c.grip.state()
    assert (c.grip.held is c.body) is closes
    assert (reading.state is VacuumState.SEALED) is closes


def test_off_centre_on_a_heavy_box_the_moment_pulls_the_pad_off() -> None:
    """0.5 kg: centred it needs m (g + a) = 5.5 N of the seal's 7.1 N; 20 mm off, the moment
    would peel the lip (m g (1 + 20/15) = 11.4 N): sealed, it is left on the floor."""
    heavy = Product(
        name="heavy box", mass_kg=0.5, shape="box", size_m=(0.2, 0.15, 0.08),
        surface=RIGID_PLASTIC_LID,
    )  # fmt: skip
    centred, off = carry(heavy), carry(heavy, (0.02, 0.0))
    assert centred.carried()
    assert off.at_lift is not None and off.at_lift.state is VacuumState.SEALED
    assert not off.carried() and off.grip.budget is not None
    assert off.grip.budget.why_not == "pull > seal" and off.grip.budget.pull_n > 11.0
    assert off.body.pose.p[2] < 0.05 and off.grip.state().state is VacuumState.LEAKING


def test_a_hard_start_swings_an_off_centre_lunch_box_off_the_pad() -> None:
    """Speeding up at 4 m/s^2, the box's inertia 3 cm below the lid adds a moment: 10 mm off
    centre the seal needs 3.4 N + 5.1 N of peel (> 7.1 N) and lets go mid-move; centred,
    3.4 N + 2.8 N, it holds."""
    centred, off = (
        carry(BY_NAME["lunch box"], accel_m_s2=4.0),
        carry(BY_NAME["lunch box"], (0.01, 0.0), accel_m_s2=4.0),
    )
    assert centred.carried()
    assert off.lifted and not off.carried() and off.grip.released == "pull > seal"
    assert off.body.pose.p[2] < 0.05  # it fell to the floor


def test_vacuum_off_lets_the_box_fall() -> None:
    box = BY_NAME["lunch box"]
    c = setup(box)
    c.grip.on()
    c.run(0.5, lambda t: np.array([0.0, 0.0, 0.2 * t]))
    assert c.grip.held is c.body and c.body.pose.p[2] > 0.1
    c.grip.off()
    c.run(1.0, lambda t: np.array([0.0, 0.0, 0.1]))
    assert c.grip.held is None and c.grip.released == "vacuum off"
    assert c.grip.state() == SuctionReading(VacuumState.OFF, 0.0)
    assert c.body.pose.p[2] == pytest.approx(box.height_m / 2, abs=0.005)


def test_cardboard_seals_at_a_vacuum_its_porosity_lowers() -> None:
    box = Product(
        name="carton", mass_kg=0.3, shape="box", size_m=(0.3, 0.2, 0.2), surface=CARDBOARD
    )
    c = setup(box)
    c.grip.on()
    c.run(0.1)
    reading = c.grip.state()
    assert reading.state is VacuumState.SEALED and 8.0 < reading.vacuum_kpa < 10.0
    assert c.grip.held is c.body


def test_the_same_carry_twice_ends_the_same() -> None:
    a, b = carry(BY_NAME["coleslaw cup"], (0.01, 0.0)), carry(BY_NAME["coleslaw cup"], (0.01, 0.0))
    np.testing.assert_array_equal(a.body.pose.p, b.body.pose.p)
    np.testing.assert_array_equal(a.body.pose.q, b.body.pose.q)
    assert a.grip.state() == b.grip.state() and a.grip.released == b.grip.released


def test_the_table_has_a_row_per_product_and_a_column_per_offset() -> None:
    sealed = SuctionReading(VacuumState.SEALED, 10.1)
    trials = [
        SuctionTrial(product="cup", offset_mm=0.0, held=True, reading=sealed),
        SuctionTrial(product="cup", offset_mm=10.0, held=False, reading=sealed, why="pull > seal"),
        SuctionTrial(product="pouch", offset_mm=0.0, held=False, lifted=False, reading=sealed),
    ]
    assert suction_table(trials) == [
        ["product", "centred", "10 mm off"],
        ["cup", "held sealed 10.1 kPa", "dropped sealed 10.1 kPa (pull > seal)"],
        ["pouch", "left sealed 10.1 kPa", ""],
    ]
