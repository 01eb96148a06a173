"""Arm control: kinematics from the robot's URDF, IK, trajectories, grasp skills (bus-only)."""
