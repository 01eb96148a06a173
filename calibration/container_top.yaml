# Camera calibration written by `stowbot calibrate` (services/calibration/file.py): per area,
# the camera -> robot rigid transform (robot = R camera + t; R by rows, t in metres) fitted by
# SVD from the point pairs below, their residuals, and the corrections fitted for the area.
camera: container_top
scene: store_stock
robot_frame: ur_base
base_pose: {x_m: 0.25, y_m: 0.22, yaw_deg: 90.0}
camera_to_world:
  rotation:
  - [0.002236812864, -0.999996922827, 0.001072848846]
  - [-0.999992178801, -0.002233300297, 0.003264154806]
  - [-0.003261748768, -0.001080141759, -0.999994097127]
  translation_m: [0.250071174, 0.848415837, 1.449581428]
areas:
  container:
    camera_to_robot:
      rotation:
      - [0.999992092574, 0.002271522648, -0.003264195811]
      - [0.002275035034, -0.999996836734, 0.001072724082]
      - [-0.003261748768, -0.001080141759, -0.999994097127]
      translation_m: [-0.628480304, 6.9951e-05, 0.759581428]
    pairs:
    - camera_m: [-0.006995046, -0.093790646, 0.764460404]
      robot_m: [-0.639311258, 0.094014956, -0.003802808]
      residual_mm: 1.6097
    - camera_m: [0.027159647, 0.004056563, 0.800907203]
      robot_m: [-0.603799898, -0.003716202, -0.040837717]
      residual_mm: 0.8782
    - camera_m: [-0.062252268, 0.113684775, 0.728727157]
      robot_m: [-0.692832428, -0.112448123, 0.031347781]
      residual_mm: 0.6668
    - camera_m: [-0.025850019, 0.0706234, 0.768418353]
      robot_m: [-0.656272605, -0.069163031, -0.009050316]
      residual_mm: 0.7782
    - camera_m: [0.06259422, -0.059545293, 0.736057468]
      robot_m: [-0.567876726, 0.061434372, 0.023203171]
      residual_mm: 1.0591
    - camera_m: [0.010820376, 0.097775734, 0.701960784]
      robot_m: [-0.620145977, -0.096815429, 0.057112901]
      residual_mm: 0.5691
    - camera_m: [-0.042281094, -0.027808763, 0.823508405]
      robot_m: [-0.673494941, 0.02904699, -0.064317963]
      residual_mm: 0.6808
    - camera_m: [0.046248569, 0.034455821, 0.793479149]
      robot_m: [-0.584316295, -0.034661179, -0.034667869]
      residual_mm: 1.4299
    residual_rms_mm: 1.0226
    residual_max_mm: 1.6097
    orientation:
    - [0.999767632538, -0.015526306085, 0.014953753649]
    - [-0.015255674999, -0.999720781838, -0.01804501985]
    - [0.015229750791, 0.017812697169, -0.999725343537]
    oblique:
      center_xy_m: [-0.63183, 0.001138]
      coefficients: [0.007076269]
      grasps: 7
    safe_area:
      center_xy_m: [-0.630064, -1.0e-06]
      yaw_deg: 90.00219
      half_extents_m: [0.167918, 0.097918]
marker_offset_tcp_m: [-0.012588873, -0.001071212, -0.149433686]
version: 1
created: '2026-12-18T08:28:26'
