# Convenience store (store paper, FCSC 2025): the stock-and-disposal layout. A three-tier
# display shelf faces the robot; each of its boards slides out towards it (up to 25 cm, on a
# slide whose friction holds it where it is left) by a bar handle on its front edge. On the
# boards stand 18 products, two of each of nine types (rice balls up top; sandwiches, drinks
# and stick salads in the middle; lunch boxes, coleslaw and pudding cups below). A container
# on a side table holds one of each type for restocking, with an RGB-D camera above it; a
# disposal bin stands on the robot's other side. Behind the robot (x < -0.4 m) the floor is
# clear for people to walk through (the LiDAR's customers). Products carry small ArUco markers
# (6x6 and 4x4, 8 and 6 mm; one or two per product, at most 228 mm^2 with their quiet zones of
# the 400 mm^2 allowed: scenes/catalog.yaml). Each seed moves every
# product by up to 8 mm and turns it by up to 4 deg (jitter).
# The robot is the paper's: a UR5e on a mobile base with a gripper and a suction pad on its
# wrist. The wrist carries the marker camera `wrist` (1440 x 1080, 8 mm lens ~ 26.5 deg vertical field
# of view); the body a forward camera looking down 30 deg.
name: store
description: Sliding three-tier shelf with 18 products, a restock container of 9, a disposal bin.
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
jitter: {xy_m: 0.008, yaw_deg: 4}
furniture:
  - kind: shelf
    name: shelf
    pose: {x_m: 0.95, y_m: 0.0, yaw_deg: -90}
    size_m: [0.9, 0.4, 1.25]
    tiers_m: [0.40, 0.75, 1.10]
    color: [0.85, 0.85, 0.88]
    sliding:
      slide_m: 0.25
      friction: 0.3
      damping_n_s_m: 20
      board_mass_kg: 2.0
      handle: {width_m: 0.20, standoff_m: 0.035, bar_m: 0.012}
  - kind: table
    name: side_table
    pose: {x_m: 0.25, y_m: 0.85, yaw_deg: 0}
    size_m: [0.7, 0.5, 0.40]
    color: [0.55, 0.55, 0.58]
  - kind: container
    name: container
    support: side_table
    size_m: [0.5, 0.36, 0.10]
    wall_m: 0.01
    color: [0.20, 0.45, 0.30]
  - kind: bin
    name: bin
    pose: {x_m: 0.25, y_m: -0.85, yaw_deg: 0}
    size_m: [0.40, 0.32, 0.45]
    wall_m: 0.01
    color: [0.35, 0.38, 0.45]
# Expiry: each item's (store paper: disposal takes the expired ones, face-up puts the one that
# expires first in front). At the store's clock one of each type's two on the shelf is past
# it; the container's are the freshest.
clock: 2026-12-18T09:00
# Shelf products: poses in the shelf's frame (x along the boards, -y towards the front); their
# fronts (-y: a rice ball's label, a sandwich's cut face) face the aisle. Lunch boxes stand
# turned (their 15 cm side along the board, their -x end and its marker to the front).
objects:
  - {type: lunch_box, support: "shelf:0", pose: {x_m: -0.33, y_m: -0.05, yaw_deg: 90}, posture: default, expiry: 2026-12-18T03:00}
  - {type: lunch_box, support: "shelf:0", pose: {x_m: -0.16, y_m: -0.05, yaw_deg: 90}, posture: default, expiry: 2026-12-18T22:00}
  - {type: coleslaw, support: "shelf:0", pose: {x_m: -0.01, y_m: -0.10}, posture: default, expiry: 2026-12-25}
  - {type: coleslaw, support: "shelf:0", pose: {x_m: 0.11, y_m: -0.10}, posture: default, expiry: 2026-12-17}
  - {type: pudding_cup, support: "shelf:0", pose: {x_m: 0.23, y_m: -0.10}, posture: default, expiry: 2026-12-17}
  - {type: pudding_cup, support: "shelf:0", pose: {x_m: 0.34, y_m: -0.10}, posture: default, expiry: 2026-12-25}
  - {type: sandwich, support: "shelf:1", pose: {x_m: -0.32, y_m: -0.10}, posture: default, expiry: 2026-12-18T22:00}
  - {type: sandwich, support: "shelf:1", pose: {x_m: -0.18, y_m: -0.10}, posture: default, expiry: 2026-12-18T03:00}
  - {type: juice, support: "shelf:1", pose: {x_m: -0.04, y_m: -0.10}, posture: default, expiry: 2026-12-17}
  - {type: juice, support: "shelf:1", pose: {x_m: 0.06, y_m: -0.10}, posture: default, expiry: 2026-12-25}
  - {type: stick_salad, support: "shelf:1", pose: {x_m: 0.18, y_m: -0.10}, posture: default, expiry: 2026-12-18T22:00}
  - {type: stick_salad, support: "shelf:1", pose: {x_m: 0.30, y_m: -0.10}, posture: default, expiry: 2026-12-18T03:00}
  - {type: rice_ball, support: "shelf:2", pose: {x_m: -0.33, y_m: -0.10}, posture: default, expiry: 2026-12-18T03:00}
  - {type: rice_ball, support: "shelf:2", pose: {x_m: -0.20, y_m: -0.10}, posture: default, expiry: 2026-12-18T22:00}
  - {type: rice_ball_tuna, support: "shelf:2", pose: {x_m: -0.07, y_m: -0.10}, posture: default, expiry: 2026-12-18T22:00}
  - {type: rice_ball_tuna, support: "shelf:2", pose: {x_m: 0.06, y_m: -0.10}, posture: default, expiry: 2026-12-18T03:00}
  - {type: rice_ball_kelp, support: "shelf:2", pose: {x_m: 0.19, y_m: -0.10}, posture: default, expiry: 2026-12-18T03:00}
  - {type: rice_ball_kelp, support: "shelf:2", pose: {x_m: 0.32, y_m: -0.10}, posture: default, expiry: 2026-12-18T22:00}
  # The restock container: one of each type (poses in the container's frame).
  - {type: lunch_box, support: container, pose: {x_m: -0.12, y_m: 0.075}, posture: default, expiry: 2026-12-19T22:00}
  - {type: coleslaw, support: container, pose: {x_m: -0.17, y_m: -0.10}, posture: default, expiry: 2026-12-30}
  - {type: pudding_cup, support: container, pose: {x_m: -0.055, y_m: -0.10}, posture: default, expiry: 2026-12-30}
  - {type: sandwich, support: container, pose: {x_m: 0.06, y_m: 0.09}, posture: default, expiry: 2026-12-19T22:00}
  - {type: juice, support: container, pose: {x_m: 0.19, y_m: 0.12}, posture: default, expiry: 2026-12-30}
  - {type: stick_salad, support: container, pose: {x_m: 0.19, y_m: 0.03}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball, support: container, pose: {x_m: 0.025, y_m: -0.08, yaw_deg: 90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_tuna, support: container, pose: {x_m: 0.085, y_m: -0.08, yaw_deg: 90}, posture: default, expiry: 2026-12-19T22:00}
  - {type: rice_ball_kelp, support: container, pose: {x_m: 0.145, y_m: -0.08, yaw_deg: 90}, posture: default, expiry: 2026-12-19T22:00}
