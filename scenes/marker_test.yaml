# The store paper's marker accuracy test (its Table II): three marker cards, one of each
# candidate (4x4 6 mm, 6x6 6 mm, 6x6 8 mm), stand 6 cm apart on a table; a camera with the
# wrist camera's optics and sensor (1440 x 1080, 8 mm lens, 2 x 2 samples a pixel, its shot
# and read noise) looks at the middle one from 600 mm, 40 deg off its face's normal. Each
# seed moves every card by up to 5 mm and turns it by up to 3 deg (one measurement a seed).
# `stowbot experiment markers` runs it; no robot.
name: marker_test
description: Three ArUco marker cards (4x4 6 mm, 6x6 6 mm, 6x6 8 mm) 600 mm from a camera at 40 deg.
seed: 0
physics_hz: 500
robot:
  model: ur5e
  base: {x_m: -1.5, y_m: 0.0, yaw_deg: 0.0}
cameras:
  - name: marker_test
    pose: {xyz_m: [0.3857, -0.4596, 0.47]}
    look_at_m: [0.0, 0.0, 0.47]
    width: 1440
    height: 1080
    supersample: 2
    fovy_deg: 26.5
    near_m: 0.05
    far_m: 3.0
    rate_hz: 0
    noise:
      full_well_e: 10000
      read_noise_dn: 2.5
jitter: {xy_m: 0.005, yaw_deg: 3}
furniture:
  - kind: table
    name: table
    pose: {x_m: 0.0, y_m: 0.05, yaw_deg: 0}
    size_m: [0.5, 0.3, 0.45]
    color: [0.55, 0.45, 0.35]
objects:
  - {type: marker_card_4x4_6mm, support: table, pose: {x_m: -0.06, y_m: -0.05}, posture: default}
  - {type: marker_card_6x6_6mm, support: table, pose: {x_m: 0.0, y_m: -0.05}, posture: default}
  - {type: marker_card_6x6_8mm, support: table, pose: {x_m: 0.06, y_m: -0.05}, posture: default}
