"""The store paper's robot: a UR5e on a planar-driven mobile base, a wrist camera, and two
tools on one wrist (a two-finger parallel gripper and a 30 mm suction pad).

The URDF is composed at first use (``services/robots/compose.py``: airo-models' UR5e on a
box body, the tools built there) into the user's cache. The arm is planned by closed-form
IK (``ur_analytic_ik``) from ``ur_base`` (the UR controller's base frame) to ``ur_tool0``.

The gripper is a two-slider parallel gripper with the Robotiq 2F-85's 85 mm stroke, not the
2F-85's own model: SAPIEN stands for its four-bar linkage by mimic joints only roughly (closed
to 0.662 rad of a 0.7 rad target, measured), while prismatic fingers close exactly where
driven and press with the drive's force, the grasp physics decides alone.
"""

from __future__ import annotations

import math

from services.robots import compose
from services.robots.description import (
    AnalyticIK,
    Drive,
    GeneratedUrdf,
    JointGroup,
    ParallelGripper,
    RobotDescription,
    SensorMount,
    SuctionCup,
)

ARM_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

# (In ur_base's axes the arm at zero points along -x: the mobile base's forward.)
# Folded over the body: upper arm up and back, forearm down ahead, the hand 0.2 m before the
# arm's base and 0.9 m high pointing down (the wrist camera sees the floor before the base;
# no link touches another, measured in the sim).
_STOW = dict(zip(ARM_JOINTS, (0.0, -2.3, 2.4, -1.75, -math.pi / 2, 0.0), strict=True))
# A hand held ahead pointing down: where top-down goals' nearest solutions lie.
_READY = dict(zip(ARM_JOINTS, (0.0, -1.2, 1.6, -1.97, -math.pi / 2, 0.0), strict=True))

GRIPPER = ParallelGripper(
    name="gripper",
    tcp_link="gripper_tcp_link",
    finger_joints=("left_finger_joint", "right_finger_joint"),
    finger_offset_m=compose.FINGER_GAP_AT_ZERO_M,  # the pads 2 mm apart at joint 0
    max_opening_m=2 * compose.FINGER_STROKE_M,  # 85 mm
    # The palm box: 120 mm along the closing axis, 60 mm across, ending 32.5 mm behind the TCP.
    palm_size_m=(compose.PALM[0][1], compose.PALM[0][0]),
    palm_offset_m=compose.TCP_Z - compose.FINGER_BASE_Z,
    drive=Drive(1e4, 3e2, 100.0),  # 100 N per finger (the 2F-85: 20-235 N)
    # One motor drives both fingers of a 2F-85: the same coupling as the Fetch's linkage
    # (its fingers weigh the same 80 g) keeps what they hold centred.
    finger_coupling=(5e3, 12.0),
    pad_links=("left_finger_link", "right_finger_link"),
    pad_friction=1.0,
)

SUCTION = SuctionCup(
    name="suction",
    pad_diameter_m=compose.PAD_DIAMETER_M,
    max_vacuum_kpa=10.1,  # the store paper's pad: about 10.1 kPa
    hold_vacuum_kpa=8.0,  # its vacuum switch: 'sealed' at this or deeper
    pad_link="suction_pad_link",
    tool_output=0,
)

UR5E = RobotDescription(
    name="ur5e",
    urdf=GeneratedUrdf(name="ur5e_mobile", build=compose.ur5e_mobile_urdf),
    root_link="root",
    tcp_link="gripper_tcp_link",
    base_joints=("root_x_axis_joint", "root_y_axis_joint", "root_z_rotation_joint"),
    arm_joints=ARM_JOINTS,
    effectors=(GRIPPER, SUCTION),
    analytic_ik=AnalyticIK(solver="ur5e", mount_link="ur_base", flange_link="ur_tool0"),
    sensors=(
        SensorMount(name="wrist", kind="camera", link="wrist_camera_link"),
        SensorMount(name="body", kind="camera", link="body_camera_link"),
        SensorMount(name="base", kind="lidar", link="laser_link"),
    ),
    base_links=("base_link",),
    # The UR's base sphere sinks into the body's top; the tool plate sits on the flange.
    touching_links=(("base_link", "ur_base_link_inertia"), ("ur_wrist_3_link", "tool_link")),
    drives={
        JointGroup.BASE: Drive(1e5, 2e4, 1e5),  # (as the Fetch's)
        JointGroup.ARM: Drive(3e3, 3e2, 150.0),  # the UR5e's 150 N m (gravity compensated)
    },
    stow_pose={**_STOW, **GRIPPER.finger_targets(GRIPPER.max_opening_m)},
    ready_pose=_READY,
)
