# Camera calibration written by `stowbot calibrate` (services/calibration/file.py): per area,
# the camera -> robot rigid transform (robot = R camera + t; R by rows, t in metres) fitted by
# SVD from the point pairs below, their residuals, and the corrections fitted for the area.
camera: container_top
scene: store
robot_frame: ur_base
base_pose: {x_m: 0.25, y_m: 0.22, yaw_deg: 90.0}
camera_to_world:
  rotation:
  - [0.002517616154, -0.999996593077, 0.000689524262]
  - [-0.999993558227, -0.002515843266, 0.002560085567]
  - [-0.00255834211, -0.000695965133, -0.999996485253]
  translation_m: [0.249660433, 0.848315385, 1.44963943]
areas:
  container:
    camera_to_robot:
      rotation:
      - [0.999993460962, 0.002554184813, -0.002560112003]
      - [0.002555957585, -0.99999649588, 0.000689426103]
      - [-0.00255834211, -0.000695965133, -0.999996485253]
      translation_m: [-0.628380924, -0.000332055, 0.75963943]
    pairs:
    - camera_m: [-0.008568989, -0.096476794, 0.764242803]
      robot_m: [-0.640286312, 0.096007522, -0.003557859]
      residual_mm: 1.6144
    - camera_m: [0.02486594, 0.001976272, 0.801376104]
      robot_m: [-0.605450171, -0.002260954, -0.041211148]
      residual_mm: 0.8254
    - camera_m: [-0.064810027, 0.111841251, 0.728530031]
      robot_m: [-0.694742063, -0.111298101, 0.031713295]
      residual_mm: 0.7443
    - camera_m: [-0.028547877, 0.069196024, 0.768633453]
      robot_m: [-0.658353759, -0.068428952, -0.009324298]
      residual_mm: 0.821
    - camera_m: [0.059831903, -0.060985235, 0.736193002]
      robot_m: [-0.569981021, 0.06208079, 0.023062098]
      residual_mm: 1.0178
    - camera_m: [0.008047312, 0.097767524, 0.702107564]
      robot_m: [-0.622252843, -0.097565054, 0.057055079]
      residual_mm: 0.5398
    - camera_m: [-0.045012767, -0.027744968, 0.823403473]
      robot_m: [-0.675523055, 0.02815667, -0.06427817]
      residual_mm: 0.7153
    - camera_m: [0.044202127, 0.035452362, 0.793574557]
      robot_m: [-0.585778734, -0.036181928, -0.034448668]
      residual_mm: 1.1742
    residual_rms_mm: 0.9832
    residual_max_mm: 1.6144
    orientation:
    - [0.999814150797, -0.016398101519, -0.010137363221]
    - [-0.016441962435, -0.999855752865, -0.004258560003]
    - [-0.010066068636, 0.004424446699, -0.99993954744]
    oblique: null
    safe_area:
      center_xy_m: [-0.630066, 7.0e-06]
      yaw_deg: 90.002197
      half_extents_m: [0.167918, 0.097918]
marker_offset_tcp_m: [-0.012681196, -0.001149704, -0.151655347]
version: 1
created: '2026-12-18T06:31:46'
