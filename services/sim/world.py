"""Build a SAPIEN scene from a scene spec: floor, lights, furniture, tray, objects, robot.

Deterministic: the same spec and seed give the same actors at the same poses. Sensors
(cameras, LiDARs) are attached by their own drivers in services/camera and services/lidar.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
import sapien

from services import robots
from services.common.geometry import matrix_to_quat_wxyz, rpy_to_matrix
from services.robots.description import SuctionCup
from services.sim.fixtures import (
    FurnitureInfo,
    build_furniture,
    material,
    rigid_pose,
    support_surfaces,
)
from services.sim.layout import PlacedObject, sample_layout
from services.sim.robot import Robot, ignore_floor_contacts, load_robot
from services.sim.suction import PadSpec, SuctionGrip
from services.world.geometry import local_points, part_mesh
from services.world.products import PrintedMarker, ProductTable, product_table
from services.world.spec import Catalog, ObjectModel, Part, Scene, Shape, load_catalog
from services.world.surfaces import RIGID_PLASTIC_LID, ObjectSurfaces
from services.world.trays import load_trays

# SAPIEN cylinders lie along x; our object frames put cylinder axes along z.
_CYL_TO_Z = sapien.Pose(q=matrix_to_quat_wxyz(np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0.0]])))


@dataclass(kw_only=True)
class World:
    spec: Scene
    seed: int
    scene: sapien.Scene
    catalog: Catalog
    robot: Robot | None
    furniture: dict[str, FurnitureInfo]
    objects: dict[str, tuple[PlacedObject, sapien.Entity]]
    products: ProductTable = field(default_factory=lambda: ProductTable(products=()))
    # The robot's suction cups by tool output (the vacuum valve that switches each).
    suction: dict[int, SuctionGrip] = field(default_factory=dict)

    @property
    def dt_s(self) -> float:
        return 1.0 / self.spec.physics_hz


def _marker_texture(dictionary: str, marker_id: int, px: int = 96) -> sapien.render.RenderTexture2D:
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    inner = cv2.aruco.generateImageMarker(d, marker_id, px)
    border = px // 6  # white quiet zone around the black border
    img = cv2.copyMakeBorder(inner, border, border, border, border, cv2.BORDER_CONSTANT, value=255)
    rgba = np.dstack([img, img, img, np.full_like(img, 255)])
    return sapien.render.RenderTexture2D(rgba, "R8G8B8A8Unorm", filter_mode="nearest")


def _marker_quad(marker: PrintedMarker, tex) -> sapien.render.RenderShapeTriangleMesh:
    """A textured square where the product table puts the marker (with its white quiet zone,
    1/6 of the side each way)."""
    s = marker.side_m * (1 + 2 / 6) / 2
    frame = marker.in_object
    center, r, u, normal = frame[:3, 3], frame[:3, 0], frame[:3, 1], frame[:3, 2]
    corners = [center + s * (dr * r + du * u) for dr, du in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    verts = np.array(corners, np.float32)
    tris = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)
    uvs = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)  # image row 0 at the top
    mat = sapien.render.RenderMaterial(base_color=[1, 1, 1, 1], roughness=0.9)
    mat.base_color_texture = tex
    normals = np.tile(normal.astype(np.float32), (4, 1))
    return sapien.render.RenderShapeTriangleMesh(verts, tris, normals, uvs, mat)


def _convex_collision(part: Part, phys_mat) -> sapien.physx.PhysxCollisionShapeConvexMesh:
    """A prism's, frustum's or convex part's PhysX shape: the convex mesh PhysX cooks from
    its hull points (services/world/geometry.py), posed as the part."""
    shape = sapien.physx.PhysxCollisionShapeConvexMesh(
        vertices=local_points(part).astype(np.float32),
        scale=np.ones(3, np.float32),
        material=phys_mat,
    )
    shape.local_pose = _part_pose(part)
    return shape


def _mesh_visual(part: Part, mat) -> sapien.render.RenderShapeTriangleMesh:
    mesh = part_mesh(part)
    uvs = np.zeros((len(mesh.vertices), 2), np.float32)
    return sapien.render.RenderShapeTriangleMesh(
        mesh.vertices, mesh.triangles, mesh.normals, uvs, mat
    )


def _part_pose(part: Part) -> sapien.Pose:
    return sapien.Pose(p=part.xyz_m, q=matrix_to_quat_wxyz(rpy_to_matrix(np.deg2rad(part.rpy_deg))))


def _build_object(
    scene, placed: PlacedObject, model: ObjectModel, phys_mat, extra_visuals=()
) -> sapien.Entity:
    b = scene.create_actor_builder()
    meshes, visuals = [], []  # convex parts: attached to the bodies once built
    for part in model.parts:
        pose = _part_pose(part)
        mat = material(part.color)
        if part.shape is Shape.BOX:
            half = np.asarray(part.size_m) / 2
            b.add_box_collision(pose=pose, half_size=half, material=phys_mat)
            b.add_box_visual(pose=pose, half_size=half, material=mat)
        elif part.shape is Shape.CYLINDER:
            p = pose * _CYL_TO_Z
            b.add_cylinder_collision(
                pose=p, radius=part.radius_m, half_length=part.height_m / 2, material=phys_mat
            )
            b.add_cylinder_visual(
                pose=p, radius=part.radius_m, half_length=part.height_m / 2, material=mat
            )
        else:
            meshes.append(_convex_collision(part, phys_mat))
            visuals.append(_mesh_visual(part, mat))
    # As ActorBuilder.build_entity, but meshes and textured marker quads join the render body
    # before it is added to the entity (SAPIEN cannot add shapes to a body already on one).
    entity = sapien.Entity()
    entity.name = placed.name
    render_body = b.build_render_component()
    for shape in (*visuals, *extra_visuals):
        render_body.attach(shape)
    entity.add_component(render_body)
    body = b.build_physx_component()
    for shape in meshes:
        body.attach(shape)  # (its mass and inertia follow, at the default density)
    # set_mass keeps the inertia computed at the default density (1000 kg/m^3): scale it too.
    inertia_per_kg = np.asarray(body.inertia) / body.mass
    body.set_mass(model.mass_kg)
    body.set_inertia(inertia_per_kg * model.mass_kg)
    entity.add_component(body)
    entity.set_pose(rigid_pose(placed.rotation, placed.position_m))
    scene.add_entity(entity)
    return entity


def _new_scene() -> sapien.Scene:
    """A scene without PhysX's persistent contact manifolds (PCM). With them, a cylinder
    standing on a flat face rocks itself over: a chips can left 1.7 deg off vertical on a
    table tips over within 4 s (tilt 1.7, 3.4, 9.5, 90 deg at 1 s steps; a box the same size
    settles flat). That was on a PhysX box table; on the furniture's cut meshes
    (:func:`_build_static_boxes`) with them, cans let go off vertical stand but wobble 3-6 deg
    without settling; without them they settle upright. tests/test_sim_world.py keeps this."""
    config = sapien.physx.get_scene_config()
    config.enable_pcm = False
    sapien.physx.set_scene_config(config)
    return sapien.Scene()


def build_world(spec: Scene, seed: int | None = None, with_robot: bool = True) -> World:
    seed = spec.seed if seed is None else seed
    catalog = load_catalog()
    scene = _new_scene()
    scene.set_timestep(1.0 / spec.physics_hz)
    scene.set_ambient_light([0.45, 0.45, 0.45])
    scene.add_directional_light([0.3, 0.5, -1.0], [0.9, 0.9, 0.85], shadow=True, shadow_scale=4.0)
    scene.add_point_light([0.0, 0.0, 2.6], [1.2, 1.2, 1.2])
    floor_mat = scene.create_physical_material(1.0, 1.0, 0.0)
    ground = scene.add_ground(0.0, render_material=material(spec.floor_color), material=floor_mat)
    ignore_floor_contacts(ground.find_component_by_type(sapien.physx.PhysxRigidStaticComponent))
    static_mat = scene.create_physical_material(0.8, 0.8, 0.0)
    furniture = build_furniture(scene, spec.furniture, load_trays(), static_mat)
    placed = sample_layout(spec, catalog.objects, seed, support_surfaces(furniture))
    products = product_table(spec, catalog.objects)
    printed = {p.name: p.markers for p in products.products}
    objects: dict[str, tuple[PlacedObject, sapien.Entity]] = {}
    for p in placed:
        model = catalog.objects[p.type]
        mat = scene.create_physical_material(model.friction, model.friction, 0.0)
        quads = [
            _marker_quad(m, _marker_texture(m.dictionary, m.marker_id)) for m in printed[p.name]
        ]
        objects[p.name] = (p, _build_object(scene, p, model, mat, quads))
    robot = None
    if with_robot:
        b = spec.robot.base
        robot = load_robot(
            scene,
            robots.by_name(spec.robot.model),
            (b.x_m, b.y_m, np.deg2rad(b.yaw_deg)),
            spec.robot.gripper_opening_m,
        )
    surfaces = {n: catalog.objects[p.type].surfaces() for n, (p, _) in objects.items()}
    return World(
        spec=spec,
        seed=seed,
        scene=scene,
        catalog=catalog,
        robot=robot,
        furniture=furniture,
        objects=objects,
        products=products,
        suction=_suction_grips(scene, robot, surfaces) if robot is not None else {},
    )


# A suction pad link's frame: its origin the pad face's centre, its +x the outward normal; the
# grip's lip frame has the suction axis on +z (a turn of 90 deg about y).
_PAD_LIP = sapien.Pose(q=[math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])


def _suction_grips(
    scene: sapien.Scene, robot: Robot, surfaces: dict[str, ObjectSurfaces]
) -> dict[int, SuctionGrip]:
    """One grip per suction cup of the robot, on its pad link (furniture: rigid)."""
    grips = {}
    for cup in robot.description.effectors:
        if isinstance(cup, SuctionCup) and cup.pad_link is not None:
            grips[cup.tool_output] = SuctionGrip(
                scene,
                robot.links[cup.pad_link],
                _PAD_LIP,
                PadSpec.from_cup(cup),
                surfaces,
                ObjectSurfaces(default=RIGID_PLASTIC_LID),
            )
    return grips


def settle(world: World, seconds: float = 0.5) -> None:
    """Step physics so dropped objects come to rest (robot holding its pose)."""
    n = int(round(seconds * world.spec.physics_hz))
    for i in range(n):
        if world.robot is not None:
            world.robot.update(i * world.dt_s, world.dt_s)
        world.scene.step()
