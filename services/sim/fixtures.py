"""Furniture: tables, shelves (fixed boards, or boards that slide out), containers, bins and
trays, built as SAPIEN bodies from a scene's furniture specs.

Fixed parts are static triangle meshes of boxes (their top faces finely cut: see
:func:`_build_static_boxes`); a sliding shelf adds an articulation whose links are its boards,
each on a prismatic joint held by friction and damping (no spring: a board stays where it is
left).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sapien

from services.common.geometry import matrix_to_quat_wxyz, rot_z
from services.world.shelf import SHELF_SIDE_M, board_half_m, handle_center_m
from services.world.spec import Furniture, FurnitureKind, SlidingSpec
from services.world.trays import TraySize

__all__ = ["handle_center_m"]  # (the handle's geometry: services/world/shelf.py)

TRAY_FLOOR_M = 0.008
# A prismatic joint slides along its frame's x axis; a shelf's boards slide out along -y.
_SLIDE_AXIS = sapien.Pose(q=matrix_to_quat_wxyz(rot_z(-math.pi / 2)))


@dataclass(kw_only=True)
class FurnitureInfo:
    spec: Furniture
    center_m: np.ndarray  # x, y
    yaw_rad: float
    base_z_m: float  # height it stands at (the floor, or the top of what it rests on)
    top_z_m: float  # height of the surface objects rest on (tables, tray floor, container floor)
    size_m: np.ndarray  # outer extents
    entity: sapien.Entity
    # A sliding shelf's boards, one link per tier on a prismatic joint (in ``tiers_m`` order).
    boards: sapien.physx.PhysxArticulation | None = None

    def slide_m(self) -> list[float]:
        """How far each board is pulled out (m, per tier); empty for fixed boards."""
        return [] if self.boards is None else [float(q) for q in self.boards.get_qpos()]

    def board_links(self) -> list[sapien.physx.PhysxArticulationLinkComponent]:
        """The boards' links, per tier (empty for fixed boards)."""
        return [] if self.boards is None else list(self.boards.get_links()[1:])


def material(color) -> sapien.render.RenderMaterial:
    """A matte render material of an RGB(A) colour."""
    rgba = list(color) + [1.0] * (4 - len(color))
    return sapien.render.RenderMaterial(base_color=rgba, roughness=0.8)


def rigid_pose(rotation: np.ndarray, position) -> sapien.Pose:
    """A SAPIEN pose of a 3x3 rotation and a position."""
    return sapien.Pose(p=np.asarray(position, float), q=matrix_to_quat_wxyz(rotation))


# A box's outward-facing triangles from its 8 corners (corner i: bit 0 x, 1 y, 2 z), less the
# top face (+z), which box_mesh tessellates.
_BOX_SIDES_AND_BOTTOM = np.array(
    [
        [0, 2, 1],
        [1, 2, 3],  # -z
        [0, 1, 4],
        [1, 5, 4],  # -y
        [2, 6, 3],
        [3, 6, 7],  # +y
        [0, 4, 2],
        [2, 4, 6],  # -x
        [1, 3, 5],
        [3, 7, 5],  # +x
    ],
    np.uint32,
)
SUPPORT_CELL_M = 0.04  # the largest triangle leg on a top face (smaller than any object's base)


def box_mesh(boxes, cell_m: float = SUPPORT_CELL_M) -> tuple[np.ndarray, np.ndarray]:
    """One triangle mesh (vertices, triangles) of axis-aligned boxes (center, half_size),
    each box's top face a grid of cells no larger than ``cell_m``."""
    signs = np.array([[(i >> k & 1) * 2 - 1 for k in range(3)] for i in range(8)], float)
    verts: list[np.ndarray] = []
    tris: list[np.ndarray] = []
    count = 0
    for c, h in boxes:
        c, h = np.asarray(c, float), np.asarray(h, float)
        verts.append(c + signs * h)
        tris.append(_BOX_SIDES_AND_BOTTOM + count)
        count += 8
        nx, ny = (max(1, math.ceil(2 * h[k] / cell_m)) for k in (0, 1))
        xs = np.linspace(c[0] - h[0], c[0] + h[0], nx + 1)
        ys = np.linspace(c[1] - h[1], c[1] + h[1], ny + 1)
        gx, gy = np.meshgrid(xs, ys)  # row j: y = ys[j]
        verts.append(np.c_[gx.ravel(), gy.ravel(), np.full(gx.size, c[2] + h[2])])
        a = (np.arange(ny)[:, None] * (nx + 1) + np.arange(nx)[None, :]).ravel() + count
        b, d = a + 1, a + nx + 2
        tris.append(np.r_[np.c_[a, b, d], np.c_[a, d, a + nx + 1]])
        count += gx.size
    return np.concatenate(verts).astype(np.float32), np.concatenate(tris).astype(np.uint32)


def _build_static_boxes(scene, name, boxes, color, center_xy, yaw, phys_mat) -> sapien.Entity:
    """A static body made of boxes given in its local frame as (center, half_size).

    Its collision shape is one triangle mesh of the boxes with finely cut top faces, not PhysX
    boxes. On a PhysX box table a chips can let go 3-12 deg off vertical (still or spinning)
    stood in 5 of 16 releases: its tilt grew by itself, 3 to 90 deg in 8 s (a 32-sided convex
    prism was no better, nor were persistent contact manifolds, more solver iterations or
    angular damping); on a mesh with two triangles per face, 0-2 of 16 stood away from the
    face's diagonal; with the top cut into 3-10 cm cells, 16 of 16 settle upright within
    10 s, as on the ground plane. tests/test_sim_world.py keeps this."""
    b = scene.create_actor_builder()
    for c, h in boxes:
        b.add_box_visual(pose=rigid_pose(np.eye(3), c), half_size=h, material=material(color))
    entity = sapien.Entity()
    entity.name = name
    entity.add_component(b.build_render_component())
    body = sapien.physx.PhysxRigidStaticComponent()
    verts, tris = box_mesh(boxes)
    body.attach(
        sapien.physx.PhysxCollisionShapeTriangleMesh(verts, tris, np.ones(3, np.float32), phys_mat)
    )
    entity.add_component(body)
    entity.set_pose(rigid_pose(rot_z(yaw), [center_xy[0], center_xy[1], 0.0]))
    scene.add_entity(entity)
    return entity


def _table_boxes(w, d, h, top=0.03, leg=0.04):
    boxes = [((0, 0, h - top / 2), (w / 2, d / 2, top / 2))]
    for sx in (-1, 1):
        for sy in (-1, 1):
            boxes.append(
                (
                    (sx * (w / 2 - leg), sy * (d / 2 - leg), (h - top) / 2),
                    (leg / 2, leg / 2, (h - top) / 2),
                )
            )
    return boxes


def _shelf_frame_boxes(w, d, h):
    side = SHELF_SIDE_M
    return [
        ((-(w / 2 - side / 2), 0, h / 2), (side / 2, d / 2, h / 2)),
        (((w / 2 - side / 2), 0, h / 2), (side / 2, d / 2, h / 2)),
        ((0, d / 2 - side / 2, h / 2), (w / 2, side / 2, h / 2)),  # back panel at +y
    ]


def _shelf_boxes(w, d, h, tiers, t):
    side = SHELF_SIDE_M
    boards = [((0, -side / 2, z - t / 2), (w / 2 - side, d / 2 - side / 2, t / 2)) for z in tiers]
    return _shelf_frame_boxes(w, d, h) + boards


def _board_parts(f: Furniture) -> list[tuple[tuple, tuple, tuple]]:
    """A sliding board's boxes (center, half size, colour) in its frame (its centre): the
    board, clear of the side and back panels by BOARD_GAP_M, and its handle, a bar along the
    front edge on a post at each end."""
    t, handle = f.board_thickness_m, f.sliding.handle
    hx, hy = board_half_m(f)
    bar, post = handle.bar_m / 2, (handle.standoff_m - handle.bar_m) / 2
    dark = (0.25, 0.25, 0.27)
    return [
        ((0.0, 0.0, 0.0), (hx, hy, t / 2), f.color),
        (tuple(handle_center_m(f)), (handle.width_m / 2, bar, bar), dark),
        *(
            ((sx * (handle.width_m / 2 - bar), -hy - post, 0.0), (bar, post, bar), dark)
            for sx in (-1, 1)
        ),
    ]


def _build_sliding_boards(
    scene: sapien.Scene, f: Furniture, frame: sapien.Pose, phys_mat
) -> sapien.physx.PhysxArticulation:
    """One articulation per sliding shelf: a root fixed at the shelf's frame (no shape: the
    panels are the static frame's) and per tier a board on a prismatic joint along -y, from 0
    to ``slide_m``. The joint's friction is Coulomb friction in proportion to the load across
    it (board and products), the drive of zero stiffness a damper: nothing springs it back and
    nothing but a push moves it; products ride along on their own friction with the board."""
    sliding: SlidingSpec = f.sliding
    parts = _board_parts(f)
    density = sliding.board_mass_kg / sum(8 * float(np.prod(h)) for _, h, _ in parts)
    builder = scene.create_articulation_builder()
    root = builder.create_link_builder()
    root.set_name(f"{f.name}_frame")
    root.set_mass_and_inertia(1.0, sapien.Pose(), [1e-3, 1e-3, 1e-3])
    for i, z in enumerate(f.tiers_m):
        link = builder.create_link_builder(root)
        link.set_name(f"{f.name}_board{i}")
        for c, h, color in parts:
            link.add_box_collision(
                pose=sapien.Pose(c), half_size=h, material=phys_mat, density=density
            )
            link.add_box_visual(pose=sapien.Pose(c), half_size=h, material=material(color))
        link.set_joint_name(f"{f.name}_slide{i}")
        at_rest = sapien.Pose([0.0, -SHELF_SIDE_M / 2, z - f.board_thickness_m / 2])
        link.set_joint_properties(
            "prismatic", [[0.0, sliding.slide_m]], at_rest * _SLIDE_AXIS, _SLIDE_AXIS
        )
    builder.set_initial_pose(frame)
    boards = builder.build(fix_root_link=True)
    for joint in boards.get_active_joints():  # the builder sets neither friction nor force mode
        joint.set_friction(sliding.friction)
        joint.set_drive_properties(0.0, sliding.damping_n_s_m)
    return boards


def _bin_boxes(w, d, h, wall, floor):
    return [
        ((0, 0, floor / 2), (w / 2, d / 2, floor / 2)),
        ((-(w / 2 - wall / 2), 0, h / 2), (wall / 2, d / 2, h / 2)),
        (((w / 2 - wall / 2), 0, h / 2), (wall / 2, d / 2, h / 2)),
        ((0, -(d / 2 - wall / 2), h / 2), (w / 2 - wall, wall / 2, h / 2)),
        ((0, (d / 2 - wall / 2), h / 2), (w / 2 - wall, wall / 2, h / 2)),
    ]


def build_furniture(
    scene: sapien.Scene, specs: list[Furniture], trays: dict[str, TraySize], phys_mat
) -> dict[str, FurnitureInfo]:
    """Furniture on the floor first, then what rests on it (a tray or a container on a table)."""
    out: dict[str, FurnitureInfo] = {}
    for f in sorted(specs, key=lambda f: f.support is not None):
        base_z, center, yaw = 0.0, np.array([f.pose.x_m, f.pose.y_m]), np.deg2rad(f.pose.yaw_deg)
        if f.support is not None:
            if f.support not in out:
                raise ValueError(f"{f.name!r} rests on unknown furniture {f.support!r}")
            below = out[f.support]
            base_z = below.top_z_m
            center = below.center_m + rot_z(below.yaw_rad)[:2, :2] @ center
            yaw += below.yaw_rad
        if f.kind is FurnitureKind.TRAY:
            if f.tray not in trays:
                raise ValueError(
                    f"tray {f.name!r}: no tray size named {f.tray!r} in layouts/trays.yaml"
                )
            size = trays[f.tray]
            w, d = size.width_mm / 1000 + 2 * f.wall_m, size.depth_mm / 1000 + 2 * f.wall_m
            h = size.rim_height_mm / 1000 + TRAY_FLOOR_M
            boxes, top, color = (
                _bin_boxes(w, d, h, f.wall_m, TRAY_FLOOR_M),
                TRAY_FLOOR_M,
                size.color,
            )
        else:
            w, d, h = f.size_m
            color = f.color
            if f.kind is FurnitureKind.TABLE:
                boxes, top = _table_boxes(w, d, h), h
            elif f.kind is FurnitureKind.SHELF and f.sliding is not None:
                boxes, top = _shelf_frame_boxes(w, d, h), f.tiers_m[0]
            elif f.kind is FurnitureKind.SHELF:
                boxes, top = _shelf_boxes(w, d, h, f.tiers_m, f.board_thickness_m), f.tiers_m[0]
            else:  # a container or a bin: an open box
                boxes, top = _bin_boxes(w, d, h, f.wall_m, f.wall_m), f.wall_m
        boxes = [((x, y, base_z + z), half) for (x, y, z), half in boxes]
        entity = _build_static_boxes(scene, f.name, boxes, color, center, yaw, phys_mat)
        boards = None
        if f.sliding is not None:
            frame = rigid_pose(rot_z(yaw), [center[0], center[1], base_z])
            boards = _build_sliding_boards(scene, f, frame, phys_mat)
        out[f.name] = FurnitureInfo(
            spec=f,
            center_m=center,
            yaw_rad=yaw,
            base_z_m=base_z,
            top_z_m=base_z + top,
            size_m=np.array([w, d, h]),
            entity=entity,
            boards=boards,
        )
    return out


def support_surfaces(
    furniture: dict[str, FurnitureInfo],
) -> dict[str, tuple[float, float, float, float]]:
    """Surface frames objects can rest on: (x, y, yaw, z) per furniture and per shelf tier."""
    out = {}
    for name, f in furniture.items():
        x, y = float(f.center_m[0]), float(f.center_m[1])
        out[name] = (x, y, f.yaw_rad, f.top_z_m)
        for i, z in enumerate(f.spec.tiers_m):
            out[f"{name}:{i}"] = (x, y, f.yaw_rad, z)
    return out
