"""Robot descriptions (services/robots/): one per robot, consistent in itself, no simulator."""

from __future__ import annotations

import dataclasses

import pytest

from services import robots
from services.robots.description import (
    Drive,
    EffectorKind,
    JointGroup,
    ParallelGripper,
    SuctionCup,
)
from services.robots.fetch import FETCH


def test_robots_are_found_by_the_scene_files_name() -> None:
    assert robots.by_name("fetch") is FETCH
    with pytest.raises(KeyError, match="no robot description 'hsr'"):
        robots.by_name("hsr")


def test_the_fetch_description_is_consistent() -> None:
    d = FETCH
    joints = [*d.base_joints, d.torso_joint, *d.arm_joints, *d.head_joints, *d.effector_joints]
    assert len(set(joints)) == len(joints)  # each joint in one group
    assert set(d.stow_pose) == set(joints) - set(d.base_joints)  # (the scene places the base)
    assert {n: d.stow_pose[n] for n in d.tucked_pose} == d.tucked_pose
    assert d.is_tucked(d.stow_pose)
    assert set(d.ready_pose) == set(d.arm_joints)
    assert all(set(w) <= set(d.arm_joints) for w in d.untuck_path)
    assert d.group("torso_lift_joint") is JointGroup.TORSO
    assert d.drive("l_gripper_finger_joint") == d.gripper.drive
    assert d.drive("head_tilt_joint") == d.drives[JointGroup.HEAD]
    with pytest.raises(KeyError):
        d.group("bellows_joint")


def test_the_fetch_gripper() -> None:
    g = FETCH.effector()
    assert g is FETCH.gripper is FETCH.effector("gripper")
    assert g.kind is EffectorKind.PARALLEL_GRIPPER and g.joints == g.finger_joints
    assert g.opening(g.finger_targets(0.066)) == pytest.approx(0.066)
    assert g.finger_targets(0.0) == {n: 0.0003 for n in g.finger_joints}
    assert g.empty_closed_m == 0.0
    with pytest.raises(KeyError, match="no effector 'cup'"):
        FETCH.effector("cup")


def test_a_suction_cup_is_described_by_its_pad_and_vacuum() -> None:
    cup = SuctionCup(name="cup", pad_diameter_m=0.03, max_vacuum_kpa=80.0, hold_vacuum_kpa=30.0)
    assert cup.kind is EffectorKind.SUCTION_CUP and cup.joints == () and cup.drive is None
    with pytest.raises(ValueError, match="hold_vacuum_kpa"):
        SuctionCup(name="cup", pad_diameter_m=0.03, max_vacuum_kpa=20.0, hold_vacuum_kpa=30.0)
    with pytest.raises(ValueError, match="pad_diameter_m"):
        SuctionCup(name="cup", pad_diameter_m=0.0, max_vacuum_kpa=80.0, hold_vacuum_kpa=30.0)
    # A robot with both: its gripper is found by kind, the cup by name.
    both = dataclasses.replace(FETCH, effectors=(cup, FETCH.gripper))
    assert both.gripper is FETCH.gripper and both.effector() is cup
    assert both.effector_joints == FETCH.gripper.finger_joints


def test_a_description_is_refused_without_drives_or_with_twin_effectors() -> None:
    with pytest.raises(ValueError, match="distinct names"):
        dataclasses.replace(FETCH, effectors=(FETCH.gripper, FETCH.gripper))
    with pytest.raises(ValueError, match="a drive for every joint group"):
        dataclasses.replace(FETCH, drives={JointGroup.ARM: Drive(1.0, 1.0, 1.0)})
    undriven = dataclasses.replace(FETCH.gripper, drive=None)
    with pytest.raises(ValueError, match="a drive for every joint group"):
        dataclasses.replace(FETCH, effectors=(undriven,))
    with pytest.raises(ValueError, match="no finger joints"):
        ParallelGripper(name="g", finger_joints=(), finger_offset_m=0.0, max_opening_m=0.1)
