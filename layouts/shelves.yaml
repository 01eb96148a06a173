# Shelf layouts (static display planning): per layout, the scene's shelf it is for and its
# rows. A row: `count` items of product `type` standing on tier `tier`'s board at
# `yaw_deg`, the first one's centre at `reference_m` [x, y] (the board's frame: its centre,
# x along it, y its depth, front edge at -y), each next `spacing_m` further along `along`
# (x or y). Edit with `stowbot layout add|edit|remove`.
layouts:
  store_stock:
    scene: store_stock
    shelf: shelf
    rows:
      - {tier: 1, type: rice_ball, count: 4, reference_m: [-0.3, -0.162], spacing_m: 0.055, along: y, yaw_deg: 0}
      - {tier: 1, type: rice_ball, count: 4, reference_m: [-0.18, -0.162], spacing_m: 0.055, along: y, yaw_deg: 0}
      - {tier: 1, type: rice_ball_tuna, count: 4, reference_m: [-0.06, -0.162], spacing_m: 0.055, along: y, yaw_deg: 0}
      - {tier: 1, type: rice_ball_tuna, count: 4, reference_m: [0.06, -0.162], spacing_m: 0.055, along: y, yaw_deg: 0}
      - {tier: 1, type: rice_ball_kelp, count: 4, reference_m: [0.18, -0.162], spacing_m: 0.055, along: y, yaw_deg: 0}
      - {tier: 1, type: rice_ball_kelp, count: 4, reference_m: [0.3, -0.162], spacing_m: 0.055, along: y, yaw_deg: 0}
