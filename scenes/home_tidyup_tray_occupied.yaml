# Home tidy-up with a tray already in use: as home_tidyup (five YCB objects in the search area,
# two of them in a non-default posture, seeded), plus two objects already on the 37 x 29 cm tray
# (poses in the tray frame: x along its 37 cm side, y along its 29 cm side). The robot starts
# facing the storage table from 0.7 m, where its head camera sees the tray (dynamic tray mask).
name: home_tidyup_tray_occupied
description: As home_tidyup, with a soup can and an L-shaped block already on the tray.
seed: 0
physics_hz: 500
robot:
  model: fetch
  base: {x_m: 0.0, y_m: -0.9, yaw_deg: -90.0}
  gripper_opening_m: 0.14
  cameras:
    - name: head
      link: head_camera_link
      width: 640
      height: 480
      fovy_deg: 45
      near_m: 0.1
      far_m: 6.0
      rate_hz: 2
  lidars:
    - name: base
      link: laser_link
      fov_deg: 220
      resolution_deg: 0.5
      range_max_m: 10.0
      rate_hz: 10
      noise_std_m: 0.01
search_area:
  center_m: [1.15, 0.0]
  size_m: [0.55, 0.9]
  min_separation_m: 0.08
non_default_count: 2
furniture:
  - kind: table
    name: storage_table
    pose: {x_m: 0.0, y_m: -1.6, yaw_deg: 0}
    size_m: [0.8, 0.6, 0.45]
    color: [0.62, 0.47, 0.32]
  - kind: tray
    name: tray
    tray: tray_37x29
    support: storage_table
    pose: {x_m: 0.0, y_m: 0.0, yaw_deg: 0}
objects:
  - {type: tomato_soup_can}
  - {type: coffee_can}
  - {type: chips_can}
  - {type: mustard_bottle}
  - {type: cracker_box}
  - {type: tomato_soup_can, name: tray_can, support: tray, posture: default, pose: {x_m: -0.10, y_m: 0.06, yaw_deg: 0}}
  - {type: l_block, name: tray_block, support: tray, posture: default, pose: {x_m: 0.07, y_m: -0.04, yaw_deg: 30}}
