# Container layouts (store paper II.B.2): per scene, its container's columns of products, each
# a type and its baseline (the column's centre line: y in the container's frame, x along its
# length; items are ordered from its -x end), and the thresholds past which a detected item is
# overturned or lying and left out. The container's pose and inner size come from the scene.
containers:
  store_stock:
    furniture: container
    # scenes/store_stock.yaml: salmon, tuna, kelp at y = -0.12, 0, 0.12
    columns:
      - {type: rice_ball, baseline_m: -0.12}
      - {type: rice_ball_tuna, baseline_m: 0.0}
      - {type: rice_ball_kelp, baseline_m: 0.12}
    # An upright rice ball spans 36 mm along its column (its thickness) and ~0.004 m^2 from
    # above (36 x 110 mm); lying on a face it spans 85-113 mm and ~0.008 m^2.
    max_width_m: 0.055
    # A rim or wall seen a few mm inside through a calibrated camera pose: ~10 mm wide.
    min_width_m: 0.02
    # Packed with every label (the items' fronts) towards the container's -x end.
    labels_toward: -x
    max_area_m2: 0.0055
