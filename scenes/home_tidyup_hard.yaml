# The harder tidy-up variant (issue 5): ten objects (the five YCB, the four irregular ones and a
# second soup can), three of them not in their default posture, a smaller 30 x 20 cm tray, and
# a soup can already on the tray, off-centre, where no plan put it.
name: home_tidyup_hard
description: Ten objects incl. irregular ones; a 30 x 20 cm tray with a can already on it.
seed: 0
physics_hz: 500
robot:
  model: fetch
  base: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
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
  center_m: [1.2, 0.0]
  size_m: [0.65, 1.0]
  min_separation_m: 0.06  # 0.08 m: 16 of seeds 0-19 lay ten objects out, 0.06 m: 19
non_default_count: 3
furniture:
  - kind: table
    name: storage_table
    pose: {x_m: 0.0, y_m: -1.6, yaw_deg: 0}
    size_m: [0.8, 0.6, 0.45]
    color: [0.62, 0.47, 0.32]
  - kind: tray
    name: tray
    tray: tray_30x20
    support: storage_table
    pose: {x_m: 0.0, y_m: 0.0, yaw_deg: 0}
objects:
  - {type: tomato_soup_can}
  - {type: coffee_can}
  - {type: chips_can}
  - {type: mustard_bottle}
  - {type: cracker_box}
  - {type: l_block}
  - {type: mug}
  - {type: banana}
  - {type: bowl}
  - {type: tomato_soup_can}
  - {type: tomato_soup_can, name: tray_can, support: tray, posture: default, pose: {x_m: 0.06, y_m: 0.04, yaw_deg: 0}}
