"""The chain's forward kinematics and Jacobians (pinocchio) against the numpy code they replaced.

``_reference_fk`` / ``_reference_jacobian`` are that code as it was (the product of the joint
transforms along the URDF chain, the Jacobian from each joint's world axis and origin), kept
here only as the reference.
"""

from __future__ import annotations

import math
import sys
import threading

import numpy as np
import pytest

from services.arm.ik import solve_ik
from services.arm.kinematics import Chain
from services.robots.fetch import FETCH

ARM = Chain.from_urdf(FETCH.urdf_path(), FETCH.root_link, FETCH.tcp_link, list(FETCH.arm_joints))
HEAD = Chain.from_urdf(FETCH.urdf_path(), FETCH.root_link, FETCH.head_camera_link, [])


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def _reference_fk(chain: Chain, q: dict[str, float]):
    t = np.eye(4)
    frames = {}
    for j in chain.joints:
        t = t @ j.origin
        if j.type == "fixed":
            continue
        axis_w = t[:3, :3] @ j.axis
        frames[j.name] = (axis_w, t[:3, 3].copy())
        m = np.eye(4)
        v = q.get(j.name, 0.0)
        if j.type == "prismatic":
            m[:3, 3] = j.axis * v
        else:
            m[:3, :3] = _axis_angle(j.axis, v)
        t = t @ m
    return t @ chain.tip_offset, frames


def _reference_jacobian(chain: Chain, q: dict[str, float], names: list[str]):
    tip, frames = _reference_fk(chain, q)
    by = {j.name: j for j in chain.joints}
    jac = np.zeros((6, len(names)))
    for c, n in enumerate(names):
        axis, origin = frames[n]
        if by[n].type == "prismatic":
            jac[:3, c] = axis
        else:
            jac[:3, c] = np.cross(axis, tip[:3, 3] - origin)
            jac[3:, c] = axis
    return tip, jac


class _ReferenceChain(Chain):
    def fk(self, q):
        return _reference_fk(self, q)

    def jacobian(self, q, names):
        return _reference_jacobian(self, q, names)


def _random_q(chain: Chain, rng: np.random.Generator) -> dict[str, float]:
    """Within limits; the continuous joints (base yaw, rolls) anywhere in +-3 turns."""
    q = {}
    for j in chain.movable:
        lo = j.lower if math.isfinite(j.lower) else -6 * math.pi
        hi = j.upper if math.isfinite(j.upper) else 6 * math.pi
        if j.type == "prismatic" and not (math.isfinite(j.lower) and math.isfinite(j.upper)):
            lo, hi = -3.0, 3.0  # the planar base's x and y
        q[j.name] = float(rng.uniform(lo, hi))
    return q


@pytest.mark.parametrize("chain", [ARM, HEAD], ids=["arm", "head"])
def test_fk_and_jacobian_equal_the_numpy_chain_on_random_configurations(chain: Chain) -> None:
    rng = np.random.default_rng(0)
    everything = chain.movable_names
    assert len(everything) == (11 if chain is ARM else 6)
    for _ in range(200):
        q = _random_q(chain, rng)
        tip, frames = chain.fk(q)
        ref_tip, ref_frames = _reference_fk(chain, q)
        assert np.allclose(tip, ref_tip, rtol=0, atol=1e-9)
        assert list(frames) == list(ref_frames)
        for n, (axis, origin) in ref_frames.items():
            assert np.allclose(frames[n][0], axis, rtol=0, atol=1e-9)
            assert np.allclose(frames[n][1], origin, rtol=0, atol=1e-9)
        for names in (chain.active, everything, everything[::-1], everything[1::3]):
            tip_j, jac = chain.jacobian(q, names)
            ref_tip_j, ref_jac = _reference_jacobian(chain, q, names)
            assert jac.shape == (6, len(names))
            assert np.allclose(tip_j, ref_tip_j, rtol=0, atol=1e-9)
            assert np.allclose(jac, ref_jac, rtol=0, atol=1e-9)


def test_joints_left_out_of_q_are_at_zero_and_other_keys_are_ignored() -> None:
    q = _random_q(ARM, np.random.default_rng(1))
    part = {n: v for n, v in q.items() if n in ARM.active} | {"head_pan_joint": 1.0}
    zeros = {n: 0.0 for n in ARM.movable_names} | {n: q[n] for n in ARM.active}
    assert np.allclose(ARM.fk(part)[0], ARM.fk(zeros)[0], rtol=0, atol=1e-12)
    assert np.allclose(ARM.fk(part)[0], _reference_fk(ARM, part)[0], rtol=0, atol=1e-9)


def test_a_continuous_joint_is_one_angle_not_wrapped() -> None:
    """Fetch's roll joints are continuous: an angle a whole turn on gives the same pose, and
    the chain takes it as it is (no (cos, sin) pair, no wrapping of the input)."""
    q = _random_q(ARM, np.random.default_rng(2))
    turned = {**q, "wrist_roll_joint": q["wrist_roll_joint"] + 2 * math.pi}
    assert np.allclose(ARM.fk(q)[0], ARM.fk(turned)[0], rtol=0, atol=1e-9)
    lo, hi = ARM.limits(["wrist_roll_joint", "elbow_flex_joint"])
    assert not np.isfinite(lo[0]) and not np.isfinite(hi[0]) and np.isfinite(lo[1])


def test_a_joint_not_movable_on_the_chain_has_no_jacobian_column() -> None:
    q = _random_q(ARM, np.random.default_rng(3))
    for name in ("gripper_axis", "head_pan_joint"):
        with pytest.raises(KeyError):
            ARM.jacobian(q, [name])


def test_unaligned_and_negative_axes_and_a_tip_offset(tmp_path) -> None:
    """Axes off the basis, a negative one, a prismatic joint, fixed joints between, a root
    that is not the URDF's and a tip offset: still the numpy chain's pose and Jacobian."""
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        """<robot name="t">
  <link name="world"/><link name="a"/><link name="b"/><link name="c"/><link name="d"/>
  <link name="e"/><link name="f"/>
  <joint name="j0" type="revolute"><parent link="world"/><child link="a"/>
    <origin xyz="0.1 0 0.2" rpy="0.1 0.2 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1"/></joint>
  <joint name="j1" type="continuous"><parent link="a"/><child link="b"/>
    <origin xyz="0 0.3 0" rpy="0 0.5 0"/><axis xyz="1 1 0"/></joint>
  <joint name="f1" type="fixed"><parent link="b"/><child link="c"/>
    <origin xyz="0.2 0 0" rpy="0.3 0 -0.4"/></joint>
  <joint name="j2" type="prismatic"><parent link="c"/><child link="d"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 -1 0"/><limit lower="0" upper="0.5" velocity="1"/></joint>
  <joint name="j3" type="revolute"><parent link="d"/><child link="e"/>
    <origin xyz="0.05 0.05 0" rpy="-0.2 0.1 0.7"/><axis xyz="0.2 -0.5 0.8"/>
    <limit lower="-2" upper="2" velocity="1"/></joint>
  <joint name="f2" type="fixed"><parent link="e"/><child link="f"/>
    <origin xyz="0.1 0 0.02" rpy="0 0 1.0"/></joint>
</robot>"""
    )
    offset = np.eye(4)
    offset[:3, :3] = _axis_angle(np.array([0.0, 0.6, 0.8]), 0.7)
    offset[:3, 3] = 0.01, -0.02, 0.15
    for root, offset_ in (("world", np.eye(4)), ("a", offset)):
        base = Chain.from_urdf(urdf, root, "f", ["j1", "j3"])
        chain = Chain(joints=base.joints, active=base.active, tip_offset=offset_)
        names = chain.movable_names
        rng = np.random.default_rng(4)
        for _ in range(50):
            q = {n: float(rng.uniform(-3, 3)) for n in names}
            tip, jac = chain.jacobian(q, names)
            ref_tip, ref_jac = _reference_jacobian(chain, q, names)
            assert np.allclose(tip, ref_tip, rtol=0, atol=1e-9)
            assert np.allclose(chain.fk(q)[0], ref_tip, rtol=0, atol=1e-9)
            assert np.allclose(jac, ref_jac, rtol=0, atol=1e-9)


def test_ik_takes_the_same_steps_as_with_the_numpy_chain() -> None:
    """Only the kinematics engine changed: solve_ik (its policy untouched) walks the same
    iterations to the same solution, rolls wound past a turn included."""
    reference = _ReferenceChain(joints=ARM.joints, active=ARM.active)
    rng = np.random.default_rng(5)
    base = {n: 0.0 for n in ARM.movable_names} | {FETCH.torso_joint: 0.3}
    lo, hi = ARM.limits(ARM.active)
    solved = 0
    for _ in range(6):
        goal = base | {
            n: float(rng.uniform(max(a, -2), min(b, 2)))
            for n, a, b in zip(ARM.active, lo, hi, strict=True)
        }
        q_now = base | FETCH.ready_pose | {"wrist_roll_joint": 7.0, "forearm_roll_joint": -5.0}
        target, _ = ARM.fk(goal)
        ours = solve_ik(ARM, target, q_now, rest=FETCH.ready_pose)
        theirs = solve_ik(reference, target, q_now, rest=FETCH.ready_pose)
        assert (ours.ok, ours.iterations) == (theirs.ok, theirs.iterations)
        assert all(abs(ours.q[n] - theirs.q[n]) < 1e-6 for n in ARM.active)
        solved += ours.ok
    assert solved >= 3


def test_threads_each_get_their_own_scratch_data() -> None:
    """(One pinocchio Data shared by the threads fails this: another thread's configuration
    between the Jacobian and the tip placement.)"""
    rng = np.random.default_rng(6)
    configurations = [_random_q(ARM, rng) for _ in range(4)]
    tips, expected = zip(
        *(_reference_jacobian(ARM, q, ARM.active) for q in configurations), strict=True
    )
    bad: list[int] = []

    def work(i: int) -> None:
        for _ in range(300):
            tip, jac = ARM.jacobian(configurations[i], ARM.active)
            if not (np.allclose(jac, expected[i]) and np.allclose(tip, tips[i])):
                bad.append(i)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads often: between any two pinocchio calls
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    assert not bad


def test_the_kinematics_bench_prints_its_figures(capsys) -> None:
    from cli.bench.kinematics import kinematics

    figures = kinematics(configurations=3, repeat=2, goals=2, seed=0)
    assert 0 < figures.jacobian_us < 1e5 and 0 < figures.ik_iteration_us < 1e5
    out = capsys.readouterr().out
    assert "FK + Jacobian" in out and "IK iteration" in out and "390" in out


def test_the_pad_in_the_tcps_frame_is_the_product_of_the_fixed_joints() -> None:
    """The suction pad's pose in the gripper TCP's frame from the URDF: both hang off the
    tool plate (the composed tool: pad 90 mm off the palm's -x side, 110 mm out, turned
    45 deg), so it is TCP->tool times tool->pad whatever the arm's joints."""
    from services.arm.kinematics import fixed_offset
    from services.robots import compose
    from services.robots.ur5e import UR5E

    path = UR5E.urdf_path()
    pad = fixed_offset(path, UR5E.tcp_link, UR5E.frame_link("suction"))
    tool_to_tcp, _ = Chain.from_urdf(path, "tool_link", UR5E.tcp_link, []).fk({})
    tool_to_pad, _ = Chain.from_urdf(path, "tool_link", UR5E.suction_cup.pad_link, []).fk({})
    np.testing.assert_allclose(pad, np.linalg.inv(tool_to_tcp) @ tool_to_pad, atol=1e-12)
    # In the tool's axes the pad face sits at PAD_AT, its normal tilted 45 deg toward -x.
    at_tool = tool_to_tcp @ pad
    np.testing.assert_allclose(at_tool[:3, 3], compose.PAD_AT, atol=1e-9)
    tilt = math.radians(45.0)
    np.testing.assert_allclose(at_tool[:3, 0], [-math.sin(tilt), 0, math.cos(tilt)], atol=1e-9)
    np.testing.assert_allclose(fixed_offset(path, UR5E.tcp_link, UR5E.tcp_link), np.eye(4))
    assert UR5E.frame_link("gripper") == UR5E.tcp_link
    assert FETCH.frame_link("gripper") == FETCH.tcp_link


def test_a_frame_joined_by_a_moving_joint_or_unknown_is_refused() -> None:
    from services.arm.kinematics import fixed_offset
    from services.robots.ur5e import UR5E

    path = UR5E.urdf_path()
    with pytest.raises(ValueError, match="left_finger_joint"):
        fixed_offset(path, UR5E.tcp_link, "left_finger_link")
    with pytest.raises(ValueError, match="wrist_3_joint"):
        fixed_offset(path, UR5E.tcp_link, "ur_wrist_2_link")
    with pytest.raises(ValueError, match="no link 'nope'"):
        fixed_offset(path, UR5E.tcp_link, "nope")
    with pytest.raises(KeyError, match="no effector 'suction'"):
        FETCH.frame_link("suction")
