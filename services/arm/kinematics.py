"""Forward kinematics and Jacobians of a serial chain read from a URDF (:class:`Chain`).

No simulator: the arm service plans from the URDF and the joint states it reads on the bus,
exactly as it would on a real robot. The chain's forward kinematics and Jacobians are
pinocchio's (the URDF parsed here, the chain's model built from it); IK over a chain is in
:mod:`services.arm.ik`.
"""

from __future__ import annotations

import itertools
import math
import threading
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@dataclass(kw_only=True, frozen=True)
class Joint:
    name: str
    type: str  # revolute | continuous | prismatic | fixed
    origin: np.ndarray  # 4x4 parent -> joint frame at q = 0
    axis: np.ndarray
    lower: float
    upper: float
    velocity: float = math.inf  # the URDF's speed limit (rad/s or m/s)


@dataclass(kw_only=True)
class Chain:
    """The joints from ``root`` to ``tip``; ``active`` are the ones IK may move.

    Forward kinematics and Jacobians by pinocchio, on a model of just this chain built from
    ``joints`` (and ``tip_offset``) when the chain is made: one revolute or prismatic
    pinocchio joint per movable URDF joint, the fixed ones folded into the next placement. A
    continuous joint is a plain revolute one there (one angle, no (cos, sin) pair), so
    configurations are joint angles keyed by name, a joint left out of ``q`` at 0.
    """

    joints: list[Joint]
    active: list[str]
    tip_offset: np.ndarray = field(default_factory=lambda: np.eye(4))
    _model: pin.Model = field(init=False, repr=False, compare=False)
    _tip_frame: int = field(init=False, repr=False, compare=False)
    _names: list[str] = field(init=False, repr=False, compare=False)  # q vector order
    _column: dict[str, int] = field(init=False, repr=False, compare=False)
    _columns: dict[tuple[str, ...], slice | np.ndarray] = field(
        init=False, repr=False, compare=False
    )  # per list of names asked for, its Jacobian columns
    _local: threading.local = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        model = pin.Model()
        parent, placement = 0, np.eye(4)  # the universe joint; fixed transforms since it
        self._names, self._column, self._columns = [], {}, {}
        for j in self.joints:
            placement = placement @ j.origin
            if j.type == "fixed":
                continue
            parent = model.addJoint(parent, _joint_model(j), _se3(placement), j.name)
            self._column[j.name] = model.joints[parent].idx_v
            self._names.append(j.name)
            placement = np.eye(4)
        self._tip_frame = model.addFrame(
            pin.Frame("tip", parent, _se3(placement @ self.tip_offset), pin.FrameType.OP_FRAME)
        )
        self._model = model
        self._local = threading.local()  # a pinocchio Data per thread (it is scratch space)

    @classmethod
    def from_urdf(cls, path: str | Path, root: str, tip: str, active: list[str]) -> Chain:
        tree = ET.parse(str(path)).getroot()
        by_child: dict[str, ET.Element] = {
            j.find("child").get("link"): j for j in tree.iter("joint")
        }
        joints: list[Joint] = []
        link = tip
        while link != root:
            if link not in by_child:
                raise ValueError(
                    f"{path}: no joint chain from {root!r} to {tip!r} (stuck at {link!r})"
                )
            j = by_child[link]
            o = j.find("origin")
            xyz = np.array(
                [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
            )
            rpy = np.array(
                [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
            )
            origin = np.eye(4)
            origin[:3, :3], origin[:3, 3] = _rpy(*rpy), xyz
            ax = j.find("axis")
            axis = np.array(
                [float(v) for v in (ax.get("xyz") if ax is not None else "1 0 0").split()]
            )
            lim = j.find("limit")
            jt = j.get("type")
            if jt not in ("revolute", "continuous", "prismatic", "fixed"):
                raise ValueError(f"{path}: joint {j.get('name')!r} of type {jt!r} on the chain")
            lower, upper = -np.inf, np.inf
            if jt in ("revolute", "prismatic") and lim is not None:
                lower, upper = float(lim.get("lower", "-inf")), float(lim.get("upper", "inf"))
            velocity = float(lim.get("velocity", "inf")) if lim is not None else math.inf
            joints.append(
                Joint(
                    name=j.get("name"),
                    type=jt,
                    origin=origin,
                    axis=axis / (np.linalg.norm(axis) or 1),
                    lower=lower,
                    upper=upper,
                    velocity=velocity if velocity > 0 else math.inf,
                )
            )
            link = j.find("parent").get("link")
        joints.reverse()
        names = [j.name for j in joints]
        missing = [a for a in active if a not in names]
        if missing:
            raise ValueError(f"active joints {missing} are not on the chain {root} -> {tip}")
        return cls(joints=joints, active=list(active))

    @property
    def movable(self) -> list[Joint]:
        return [j for j in self.joints if j.type != "fixed"]

    @property
    def movable_names(self) -> list[str]:
        return [j.name for j in self.movable]

    def limits(self, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
        by = {j.name: j for j in self.joints}
        return np.array([by[n].lower for n in names]), np.array([by[n].upper for n in names])

    def velocity_limits(self, names: list[str]) -> np.ndarray:
        """Per name, the joint's speed limit; infinite for a joint not on the chain."""
        by = {j.name: j.velocity for j in self.joints}
        return np.array([by.get(n, math.inf) for n in names])

    def _data(self) -> pin.Data:
        try:
            return self._local.data
        except AttributeError:
            self._local.data = self._model.createData()
            return self._local.data

    def _q(self, q: dict[str, float]) -> np.ndarray:
        names = self._names
        return np.fromiter(map(q.get, names, itertools.repeat(0.0)), float, len(names))

    def _columns_of(self, names: list[str]) -> slice | np.ndarray:
        key = tuple(names)
        if key not in self._columns:
            cols = [self._column[n] for n in names]  # (KeyError for a joint not movable here)
            contiguous = bool(cols) and cols == list(range(cols[0], cols[-1] + 1))
            self._columns[key] = (
                slice(cols[0], cols[-1] + 1) if contiguous else np.array(cols, dtype=int)
            )
        return self._columns[key]

    def fk(
        self, q: dict[str, float]
    ) -> tuple[np.ndarray, Mapping[str, tuple[np.ndarray, np.ndarray]]]:
        """Tip pose (4x4) and, per movable joint, its world axis and origin (for Jacobians;
        worked out only when read)."""
        qv = self._q(q)
        data = self._data()
        pin.forwardKinematics(self._model, data, qv)
        tip = pin.updateFramePlacement(self._model, data, self._tip_frame).homogeneous
        return tip, _JointFrames(self, qv)

    def jacobian(self, q: dict[str, float], names: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """Tip pose (4x4) and the 6 x len(names) Jacobian of the tip (linear velocity of its
        origin, then angular velocity, in the chain's root frame) for the joints ``names``."""
        columns = self._columns_of(names)
        data = self._data()
        jac = pin.computeFrameJacobian(
            self._model, data, self._q(q), self._tip_frame, pin.LOCAL_WORLD_ALIGNED
        )
        tip = pin.updateFramePlacement(self._model, data, self._tip_frame).homogeneous
        return tip, jac[:, columns]


def fixed_offset(path: str | Path, frame: str, link: str) -> np.ndarray:
    """The pose (4x4) of ``link`` in ``frame``'s frame when only fixed joints join them (e.g.
    a tool's frames on one wrist: the TCP and a suction pad); a ValueError names the joint
    that moves between them, or says they are not in one tree."""
    tree = ET.parse(str(path)).getroot()
    by_child = {j.find("child").get("link"): j for j in tree.iter("joint")}
    links = {el.get("name") for el in tree.iter("link")}
    for name in (frame, link):
        if name not in links:
            raise ValueError(f"{path}: no link {name!r}")

    def ancestry(name: str) -> list[str]:
        out = [name]
        while out[-1] in by_child:
            out.append(by_child[out[-1]].find("parent").get("link"))
        return out

    up_frame, up_link = ancestry(frame), ancestry(link)
    common = next((n for n in up_frame if n in set(up_link)), None)
    if common is None:
        raise ValueError(f"{path}: {frame!r} and {link!r} are not in one tree")
    for up in (up_frame, up_link):
        for child in up[: up.index(common)]:
            if by_child[child].get("type") != "fixed":
                raise ValueError(
                    f"{path}: joint {by_child[child].get('name')!r} moves {link!r} relative"
                    f" to {frame!r} (only fixed joints may join them)"
                )
    to_frame, _ = Chain.from_urdf(path, common, frame, []).fk({})
    to_link, _ = Chain.from_urdf(path, common, link, []).fk({})
    return np.linalg.inv(to_frame) @ to_link


class _JointFrames(Mapping[str, tuple[np.ndarray, np.ndarray]]):
    """Per movable joint, its axis and its origin (before the joint moves) in the root frame."""

    def __init__(self, chain: Chain, qv: np.ndarray) -> None:
        self._chain, self._qv = chain, qv
        self._frames: dict[str, tuple[np.ndarray, np.ndarray]] | None = None

    def _all(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        if self._frames is None:
            chain, data = self._chain, self._chain._model.createData()
            pin.forwardKinematics(chain._model, data, self._qv)
            by = {j.name: j for j in chain.joints}
            self._frames = {}
            for i, name in enumerate(chain._names, start=1):
                pose, joint = data.oMi[i], by[name]
                axis = pose.rotation @ joint.axis
                origin = pose.translation.copy()
                if joint.type == "prismatic":
                    origin -= axis * self._qv[i - 1]
                self._frames[name] = (axis, origin)
        return self._frames

    def __getitem__(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        return self._all()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._chain._names)

    def __len__(self) -> int:
        return len(self._chain._names)


def _se3(t: np.ndarray) -> pin.SE3:
    return pin.SE3(np.ascontiguousarray(t[:3, :3]), np.ascontiguousarray(t[:3, 3]))


def _joint_model(j: Joint) -> pin.JointModel:
    """Pinocchio's joint for a movable URDF one: about (or along) a basis axis when it is one."""
    basis = {0: "X", 1: "Y", 2: "Z"}
    for i, name in basis.items():
        if np.allclose(j.axis, np.eye(3)[i], rtol=0, atol=1e-12):
            return getattr(pin, f"JointModel{'P' if j.type == 'prismatic' else 'R'}{name}")()
    if j.type == "prismatic":
        return pin.JointModelPrismaticUnaligned(j.axis)
    return pin.JointModelRevoluteUnaligned(j.axis)
