# Home tidy-up (tidy-up paper, Experiment II): five YCB objects in a search area on the floor,
# three in their default posture and two not (seeded), and a storage table with a 37 x 29 cm tray.
name: home_tidyup
description: Search area with five YCB objects; storage table with a 37 x 29 cm tray.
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
