# Convenience store, stock task (store paper, FCSC 2025): a container of 27 rice balls, three
# types of nine, on a side table under an RGB-D camera, and an empty three-tier display shelf
# facing the robot to stock them onto (its boards slide out). As the stock task sets them, the
# rice balls stand in three columns along the container's length, each column one type, each ball upright with its
# label (-y, its marker face) towards the container's -x end. Each seed moves every ball by up
# to 3 mm and turns it by up to 3 deg (jitter). The robot and its sensors are store.yaml's.
name: store_stock
description: A container of 27 rice balls (3 types x 9) in columns; an empty display shelf.
seed: 0
physics_hz: 500
robot:
  model: ur5e
  base: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
  gripper_opening_m: 0.085
  cameras:
    - name: head
      link: body_camera_link
      width: 640
      height: 480
      fovy_deg: 45
      near_m: 0.1
      far_m: 6.0
      rate_hz: 2
    - name: wrist
      link: wrist_camera_link
      width: 1440
      height: 1080
      # 2 x 2 samples a pixel, averaged: the sensor integrates light over its pixels, so that
      # marker edges carry sub-pixel information (point-sampled, they fall on pixel edges).
      supersample: 2
      fovy_deg: 26.5
      near_m: 0.05
      far_m: 3.0
      rate_hz: 0
      # An industrial CMOS colour camera (1.6 MP, ~27 fps): ~10k e- full well, ~2.5 DN read
      # noise, a 10 ms exposure that streaks while the arm moves. RGB only: it has no depth
      # sensor (the sim's depth for it stays as rendered).
      noise:
        full_well_e: 10000
        read_noise_dn: 2.5
        exposure_s: 0.010
        blur_min_px: 1.0
  lidars:
    - name: base
      link: laser_link
      fov_deg: 220
      resolution_deg: 0.5
      range_max_m: 10.0
      rate_hz: 10
      noise_std_m: 0.01
cameras:
  - name: container_top
    pose: {xyz_m: [0.25, 0.85, 1.45]}
    look_at_m: [0.25, 0.85, 0.45]
    width: 640
    height: 480
    fovy_deg: 45
    far_m: 3.0
    rate_hz: 1
    # An RGB-D camera (active stereo): a small-pixel colour sensor; depth sigma 1.25 mm at
    # 0.5 m, 3.5 mm at 1 m (the container floor), in 1 mm steps; holes along depth edges
    # (product outlines, the container's walls) and a few scattered ones. Fixed in the world,
    # so no exposure is given: it never moves to blur.
    noise:
      full_well_e: 6000
      read_noise_dn: 2.0
      depth_sigma_m: 0.0005
      depth_sigma_per_m2: 0.003
      depth_quantum_m: 0.001
      edge_jump_m: 0.02
      edge_width_px: 2
      edge_dropout: 0.5
      dropout: 0.005
jitter: {xy_m: 0.003, yaw_deg: 3}
furniture:
  - kind: shelf
    name: shelf
    pose: {x_m: 0.95, y_m: 0.0, yaw_deg: -90}
    size_m: [0.9, 0.4, 1.25]
    tiers_m: [0.40, 0.75, 1.10]
    color: [0.85, 0.85, 0.88]
    # Its boards slide out by their handles, as store.yaml's, and further (35 of their 40 cm):
    # the hand places top-down only where the board above does not overhang it.
    sliding:
      slide_m: 0.35
      friction: 0.3
      damping_n_s_m: 20
      board_mass_kg: 2.0
      handle: {width_m: 0.20, standoff_m: 0.035, bar_m: 0.012}
  - kind: table
    name: side_table
    pose: {x_m: 0.25, y_m: 0.85, yaw_deg: 0}
    # room beside the crate for `stowbot calibrate`'s bar (75 mm)
    size_m: [0.8, 0.6, 0.40]
    color: [0.55, 0.55, 0.58]
  - kind: container
    name: container
    support: side_table
    size_m: [0.6, 0.4, 0.10]
    wall_m: 0.01
    color: [0.20, 0.45, 0.30]
# Delivered this morning: every ball expires the next evening (the store's clock below).
clock: 2026-12-18T09:00
# Columns at y = -0.12 (salmon), 0 (tuna), 0.12 (kelp) of the container's frame (a 600 x 400
# mm crate); nine balls a column, 60 mm apart along x (triangular packs, 36 mm thick at their
# label band, 113 mm wide across the column): the 24 mm between two take a gripper's finger
# (12 mm) with the calibration's and the detection's few mm to spare; at 55 mm a finger landed
# on the next ball now and then, and two left 13 mm apart could not be taken.
objects:
  - {type: rice_ball, support: container, pose: {x_m: -0.24, y_m: -0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball, support: container, pose: {x_m: -0.18, y_m: -0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball, support: container, pose: {x_m: -0.12, y_m: -0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball, support: container, pose: {x_m: -0.06, y_m: -0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball, support: container, pose: {x_m: 0.00, y_m: -0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball, support: container, pose: {x_m: 0.06, y_m: -0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball, support: container, pose: {x_m: 0.12, y_m: -0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball, support: container, pose: {x_m: 0.18, y_m: -0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball, support: container, pose: {x_m: 0.24, y_m: -0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_tuna, support: container, pose: {x_m: -0.24, y_m: 0.00, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_tuna, support: container, pose: {x_m: -0.18, y_m: 0.00, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_tuna, support: container, pose: {x_m: -0.12, y_m: 0.00, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_tuna, support: container, pose: {x_m: -0.06, y_m: 0.00, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_tuna, support: container, pose: {x_m: 0.00, y_m: 0.00, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_tuna, support: container, pose: {x_m: 0.06, y_m: 0.00, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_tuna, support: container, pose: {x_m: 0.12, y_m: 0.00, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_tuna, support: container, pose: {x_m: 0.18, y_m: 0.00, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_tuna, support: container, pose: {x_m: 0.24, y_m: 0.00, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_kelp, support: container, pose: {x_m: -0.24, y_m: 0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_kelp, support: container, pose: {x_m: -0.18, y_m: 0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_kelp, support: container, pose: {x_m: -0.12, y_m: 0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_kelp, support: container, pose: {x_m: -0.06, y_m: 0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_kelp, support: container, pose: {x_m: 0.00, y_m: 0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_kelp, support: container, pose: {x_m: 0.06, y_m: 0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_kelp, support: container, pose: {x_m: 0.12, y_m: 0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_kelp, support: container, pose: {x_m: 0.18, y_m: 0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_kelp, support: container, pose: {x_m: 0.24, y_m: 0.12, yaw_deg: -90}, posture: default, expiry: 2026-12-19T22:00}
