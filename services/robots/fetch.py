"""Fetch (mani-skill's URDF): planar driven base, torso lift, 7-DoF arm, pan/tilt head, and a
parallel gripper whose two fingers one motor drives through a linkage.

The sim widens the fingers' joint limits at load time (0.05 m each in the URDF) to the scene's
``robot.gripper_opening_m``, so that the tidy-up paper's coffee can (Ø102 mm; the HSR opens
~135 mm) can be held.
"""

from __future__ import annotations

from services.robots.description import (
    Drive,
    JointGroup,
    ParallelGripper,
    RobotDescription,
    SensorMount,
    UrdfSource,
)

# Arm folded beside the body, out of the head camera's view; head tilted to the floor ahead.
_STOW = {
    "torso_lift_joint": 0.30,
    "shoulder_pan_joint": 1.32,
    "shoulder_lift_joint": 1.40,
    "upperarm_roll_joint": -0.20,
    "elbow_flex_joint": 1.72,
    "forearm_roll_joint": 0.0,
    "wrist_flex_joint": 1.66,
    "wrist_roll_joint": 0.0,
    "head_pan_joint": 0.0,
    "head_tilt_joint": 0.85,
    "r_gripper_finger_joint": 0.04,
    "l_gripper_finger_joint": 0.04,
}

GRIPPER = ParallelGripper(
    name="gripper",
    tcp_link="gripper_link",
    finger_joints=("r_gripper_finger_joint", "l_gripper_finger_joint"),
    # At joint 0 each pad's inner face lies 0.3 mm past the TCP plane (finger mesh, URDF
    # origin +-15.4 mm): the gap is the sum of the two joints minus 0.6 mm.
    finger_offset_m=-0.0003,
    max_opening_m=0.14,  # as widened in the sim (the scene's default gripper_opening_m)
    # gripper_link collision mesh: x (approach) -0.154..-0.032, y (closing) +-0.063, z +-0.040.
    palm_size_m=(0.126, 0.080),
    palm_offset_m=0.032,
    drive=Drive(1e4, 3e2, 200.0),
    # Two independently driven finger joints that both press at their force limit leave a
    # held object free to slide along the closing axis (1 cm while carrying, measured; it
    # then lands off the plan, on the tray's rim). The linkage's coupling, stable at 500 Hz
    # for the 80 g fingers:
    finger_coupling=(5e3, 12.0),
)

FETCH = RobotDescription(
    name="fetch",
    urdf=UrdfSource(package="mani_skill", path="assets/robots/fetch/fetch.urdf"),
    root_link="root",
    tcp_link="gripper_link",  # its origin lies between the finger pads
    base_joints=("root_x_axis_joint", "root_y_axis_joint", "root_z_rotation_joint"),
    torso_joint="torso_lift_joint",
    arm_joints=(
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "upperarm_roll_joint",
        "elbow_flex_joint",
        "forearm_roll_joint",
        "wrist_flex_joint",
        "wrist_roll_joint",
    ),
    head_joints=("head_pan_joint", "head_tilt_joint"),
    head_camera_link="head_camera_link",
    effectors=(GRIPPER,),
    sensors=(
        SensorMount(name="head", kind="camera", link="head_camera_link"),
        SensorMount(name="base", kind="lidar", link="laser_link"),
    ),
    base_links=("base_link", "r_wheel_link", "l_wheel_link"),
    # (stiffness, damping, force limit) per joint group; measured to hold a grasp at 500 Hz.
    drives={
        JointGroup.BASE: Drive(1e5, 2e4, 1e5),
        JointGroup.TORSO: Drive(1e4, 1e3, 1000.0),  # lifts the whole upper body
        JointGroup.ARM: Drive(3e3, 3e2, 300.0),
        JointGroup.HEAD: Drive(1e3, 1e2, 100.0),
    },
    stow_pose=_STOW,
    ready_pose={
        "shoulder_pan_joint": 0.0,
        "shoulder_lift_joint": 0.4,
        "upperarm_roll_joint": 0.0,
        "elbow_flex_joint": 0.8,
        "forearm_roll_joint": 0.0,
        "wrist_flex_joint": 0.9,
        "wrist_roll_joint": 0.0,
    },
    tucked_pose={
        n: _STOW[n]
        for n in (
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_flex_joint",
            "wrist_flex_joint",
        )
    },
    untuck_path=(
        {
            "shoulder_lift_joint": -0.6,
            "elbow_flex_joint": _STOW["elbow_flex_joint"],
            "wrist_flex_joint": _STOW["wrist_flex_joint"],
        },
        {
            "shoulder_pan_joint": 0.0,
            "upperarm_roll_joint": 0.0,
            "forearm_roll_joint": 0.0,
            "wrist_roll_joint": 0.0,
        },
    ),
)
