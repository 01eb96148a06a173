# Object catalog: objects built from primitives with real-world sizes (YCB where the papers use
# YCB objects). Each object's local frame has z up in its *default posture* (how a person would
# set it down: a can on its bottom, a box standing on its smallest face...). Parts are boxes
# (size_m = full extents) or cylinders (radius_m, height_m; axis = local z), posed in the object
# frame with xyz_m and rpy_deg. Colours are RGB(A) in 0..1.
#
# non_default_postures: the resting postures other than the default one it is found in, of
#          lying, lying_other, upside_down (all three unless given); one left out rests and
#          looks as the default one does (a can upside down stands; a box upside down too).
#          What CLIP calls it (the tidy-up paper's Table I groups) is the posture service's
#          mapping: prompts/categories.yaml.
# markers: faces that carry an ArUco marker (store products), by face name (+x -x +y -y +z -z),
#          with marker id and side length.
objects:
  # --- tidy-up paper: the five YCB objects ------------------------------------------------
  tomato_soup_can:
    non_default_postures: [lying]
    mass_kg: 0.349
    friction: 1.5
    parts:
      - {shape: cylinder, radius_m: 0.033, height_m: 0.101, color: [0.80, 0.12, 0.10]}
  coffee_can:
    non_default_postures: [lying]
    mass_kg: 0.414
    friction: 1.5
    parts:
      - {shape: cylinder, radius_m: 0.051, height_m: 0.139, color: [0.12, 0.22, 0.55]}
  chips_can:
    non_default_postures: [lying]
    mass_kg: 0.205
    friction: 1.5
    parts:
      - {shape: cylinder, radius_m: 0.0375, height_m: 0.250, color: [0.95, 0.55, 0.10]}
  mustard_bottle:
    mass_kg: 0.431
    friction: 1.5
    parts:
      - {shape: box, size_m: [0.095, 0.058, 0.150], xyz_m: [0, 0, -0.020], color: [0.98, 0.85, 0.10]}
      - {shape: cylinder, radius_m: 0.016, height_m: 0.040, xyz_m: [0.020, 0, 0.075], color: [0.98, 0.85, 0.10]}
  cracker_box:
    non_default_postures: [lying, lying_other]
    mass_kg: 0.411
    friction: 1.5
    parts:
      - {shape: box, size_m: [0.160, 0.060, 0.210], color: [0.75, 0.10, 0.10]}
  # --- irregular objects (packing beyond rectangles and discs) -----------------------------
  l_block:
    mass_kg: 0.250
    friction: 1.5
    parts:
      - {shape: box, size_m: [0.140, 0.050, 0.060], xyz_m: [0.0, -0.045, 0.0], color: [0.20, 0.60, 0.30]}
      - {shape: box, size_m: [0.050, 0.090, 0.060], xyz_m: [-0.045, 0.025, 0.0], color: [0.20, 0.60, 0.30]}
  mug:
    mass_kg: 0.300
    friction: 1.5
    parts:
      - {shape: cylinder, radius_m: 0.040, height_m: 0.095, color: [0.90, 0.90, 0.85]}
      - {shape: box, size_m: [0.030, 0.012, 0.060], xyz_m: [0.053, 0, 0.0], color: [0.90, 0.90, 0.85]}
  banana:
    mass_kg: 0.120
    friction: 1.5
    parts:
      - {shape: box, size_m: [0.070, 0.032, 0.035], xyz_m: [-0.060, 0.012, 0], rpy_deg: [0, 0, -25], color: [0.95, 0.85, 0.20]}
      - {shape: box, size_m: [0.060, 0.034, 0.036], xyz_m: [0.0, 0.0, 0], color: [0.95, 0.85, 0.20]}
      - {shape: box, size_m: [0.070, 0.032, 0.035], xyz_m: [0.060, 0.012, 0], rpy_deg: [0, 0, 25], color: [0.95, 0.85, 0.20]}
  bowl:
    mass_kg: 0.200
    friction: 1.5
    parts:
      - {shape: cylinder, radius_m: 0.040, height_m: 0.010, xyz_m: [0, 0, -0.0225], color: [0.30, 0.55, 0.85]}
      - {shape: cylinder, radius_m: 0.075, height_m: 0.012, xyz_m: [0, 0, 0.0215], color: [0.30, 0.55, 0.85]}
      - {shape: cylinder, radius_m: 0.058, height_m: 0.035, xyz_m: [0, 0, -0.002], color: [0.30, 0.55, 0.85]}
  # --- store paper: convenience-store products with ArUco markers (6x6, 8 mm) ---------------
  # Nine product types: three rice balls (the stock task's; one film, three fillings), a
  # sandwich, a drink carton, a stick salad cup, a coleslaw tub, a lunch box and a pudding cup.
  rice_ball:  # salmon
    mass_kg: 0.110
    friction: 0.8
    surface: film_over_soft_body
    parts:
      - {shape: box, size_m: [0.095, 0.035, 0.085], color: [0.92, 0.92, 0.90]}
    markers:
      - {face: +z, dictionary: DICT_6X6_250, side_m: 0.008}
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
  rice_ball_tuna:
    mass_kg: 0.110
    friction: 0.8
    surface: film_over_soft_body
    parts:
      - {shape: box, size_m: [0.095, 0.035, 0.085], color: [0.86, 0.90, 0.95]}
    markers:
      - {face: +z, dictionary: DICT_6X6_250, side_m: 0.008}
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
  rice_ball_kelp:
    mass_kg: 0.105
    friction: 0.8
    surface: film_over_soft_body
    parts:
      - {shape: box, size_m: [0.095, 0.035, 0.085], color: [0.80, 0.88, 0.78]}
    markers:
      - {face: +z, dictionary: DICT_6X6_250, side_m: 0.008}
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
  sandwich:
    mass_kg: 0.160
    friction: 0.8
    surface: film_over_soft_body
    parts:
      - {shape: box, size_m: [0.120, 0.060, 0.110], color: [0.85, 0.80, 0.65]}
    markers:
      - {face: +z, dictionary: DICT_6X6_250, side_m: 0.008}
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
  juice:
    mass_kg: 0.220
    friction: 0.8
    surface: creased_carton
    parts:
      - {shape: box, size_m: [0.060, 0.040, 0.120], color: [0.95, 0.65, 0.15]}
    markers:
      - {face: +z, dictionary: DICT_6X6_250, side_m: 0.008}
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
  stick_salad:
    mass_kg: 0.150
    friction: 1.0
    surface: rigid_plastic_lid
    parts:
      - {shape: cylinder, radius_m: 0.035, height_m: 0.110, color: [0.55, 0.80, 0.45]}
    markers:
      - {face: +z, dictionary: DICT_6X6_250, side_m: 0.008}
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
  coleslaw:
    mass_kg: 0.180
    friction: 1.0
    surface: rigid_plastic_lid
    parts:
      - {shape: box, size_m: [0.100, 0.100, 0.060], color: [0.80, 0.90, 0.70]}
    markers:
      - {face: +z, dictionary: DICT_6X6_250, side_m: 0.008}
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
  lunch_box:
    non_default_postures: [lying, lying_other]
    mass_kg: 0.450
    friction: 1.0
    surface: rigid_plastic_lid
    parts:
      - {shape: box, size_m: [0.200, 0.150, 0.050], color: [0.30, 0.25, 0.20]}
    markers:
      - {face: +z, dictionary: DICT_6X6_250, side_m: 0.008}
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
  pudding_cup:
    non_default_postures: [lying, upside_down]
    mass_kg: 0.120
    friction: 1.0
    surface: rigid_plastic_lid
    parts:
      - {shape: cylinder, radius_m: 0.036, height_m: 0.060, color: [0.95, 0.85, 0.55]}
      - {shape: cylinder, radius_m: 0.041, height_m: 0.004, xyz_m: [0, 0, 0.032], color: [0.90, 0.90, 0.92]}
    markers:
      - {face: +z, dictionary: DICT_6X6_250, side_m: 0.008}
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
  # --- calibration ------------------------------------------------------------------------
  # The calibration bar `stowbot calibrate` shows a fixed camera: a 34 cm bar the gripper
  # holds by one end, a plate across its middle flush with its top carrying a 50 mm 4x4
  # ArUco marker (another dictionary than the products' 6x6 markers). It waits on the
  # container's table with its near end over the table's edge, where the gripper takes it.
  calibration_bar:
    non_default_postures: [lying]
    mass_kg: 0.05
    friction: 1.5
    parts:
      - {shape: box, size_m: [0.34, 0.02, 0.03], color: [0.25, 0.25, 0.28]}
      - {shape: box, size_m: [0.07, 0.07, 0.004], xyz_m: [0, 0, 0.013], color: [0.95, 0.95, 0.95]}
    markers:
      - {face: +z, dictionary: DICT_4X4_250, side_m: 0.05}
