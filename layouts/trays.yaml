# Tray sizes (inner usable area). Edit with `stowbot tray add|edit|remove`.
trays:
  tray_37x29:
    width_mm: 370
    depth_mm: 290
    rim_height_mm: 15
    color: [0.15, 0.35, 0.75]
  tray_30x20:
    width_mm: 300
    depth_mm: 200
    rim_height_mm: 15
    color: [0.15, 0.35, 0.75]
