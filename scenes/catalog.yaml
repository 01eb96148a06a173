# Object catalog: objects built from convex parts with real-world sizes (YCB where the papers
# use YCB objects). Each object's local frame has z up in its *default posture* (how a person
# would set it down: a can on its bottom, a box standing on its smallest face...). Parts, posed
# in the object frame with xyz_m and rpy_deg (colours RGB(A) in 0..1), are one of
#   box:      size_m, full extents;
#   cylinder: radius_m, height_m (axis = local z);
#   frustum:  radius_bottom_m (at z = -height/2), radius_top_m, height_m: a tapered cup;
#   prism:    profile_m, a convex polygon of [u, v] points, extruded length_m along axis (x, y
#             or z; centred): for axis y the points are [x, z] (the profile seen from the
#             front, -y), for x [y, z], for z [x, y]; corner_radius_m rounds its corners;
#   convex:   vertices_m, whose convex hull is the part.
# A concave object is several parts. The sim collides with each part's hull as PhysX's convex
# mesh of the same points (services/world/geometry.py), and draws it.
#
# non_default_postures: the resting postures other than the default one it is found in, of
#          lying, lying_other, upside_down (all three unless given); one left out rests and
#          looks as the default one does (a can upside down stands; a box upside down too).
#          What CLIP calls it (the tidy-up paper's Table I groups) is the posture service's
#          mapping: prompts/categories.yaml.
# markers: ArUco markers printed on the product (store products): each on the face that looks
#          along `face` (+x -x +y -y +z -z) or `normal: [x, y, z]` (a slanted face), within
#          20 deg, centred there (a cup's curved side: on its tangent plane); an OpenCV
#          dictionary and the side length (its white quiet zone adds 1/6 each way). A product
#          prints at most 400 mm^2, quiet zones included (the FCSC rule). Ids are numbered per
#          scene (services/world/products.py).
# surface, face_surfaces: what a suction pad meets (services/world/surfaces.py SURFACES).
# Soft contact is not modelled: see the rice balls below.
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
  # --- store paper: convenience-store products, shaped as the real ones ------------------
  # Nine product types: three rice balls (the stock task's; triangular film packs, three
  # fillings), a sandwich wedge, a gable-top drink carton, a stick-salad cup, a coleslaw tub, a
  # lunch box and a pudding cup. Sizes and masses of the real packs; friction of their outside
  # (film, coated board, moulded plastic) on a shop's shelf; the front is -y (the marker faces
  # the customer); ArUco markers of OpenCV's 6x6 and 4x4 dictionaries, 8 mm and 6 mm.
  # Soft contact, measured and left out: PhysX 5's compliant contact (SAPIEN 3.0.3 takes a
  # material's negative restitution -k as a contact spring) is real (on a shelf board a rice
  # ball sank 0.37, 0.12, 0.03 mm at k = 1, 3, 10 kN/m), but SAPIEN gives it no damping: at a
  # rice ball's own stiffness (1-3 kN/m) the container's packs bounced without coming to rest
  # (2.6 mm, 1 kN/m) or crept (1.5 mm in 5 s, 3 kN/m); stiff enough to rest (10 kN/m and up) a
  # pack sinks 0.03 mm: no softer than rigid. So the film packs are rigid hulls.
  rice_ball:  # salmon: a rounded triangle 95 x 85 mm, 35 mm thick, standing on its flat side
    mass_kg: 0.110
    friction: 0.5
    surface: film_over_soft_body
    parts:
      - {shape: prism, axis: y, length_m: 0.035, corner_radius_m: 0.012, profile_m: [[-0.0565, -0.0425], [0.0565, -0.0425], [0, 0.0545]], color: [0.95, 0.94, 0.90]}
      # the wrapper's printed band round its lower half (the filling's colour), 0.5 mm proud
      - {shape: prism, axis: y, length_m: 0.036, corner_radius_m: 0.0125, profile_m: [[-0.05737, -0.043], [0.05737, -0.043], [0.03436, -0.0035], [-0.03436, -0.0035]], color: [0.85, 0.30, 0.20]}
    markers:
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
      - {normal: [0.87, 0, 0.5], dictionary: DICT_6X6_250, side_m: 0.008}  # its right slope
  rice_ball_tuna:
    mass_kg: 0.110
    friction: 0.5
    surface: film_over_soft_body
    parts:
      - {shape: prism, axis: y, length_m: 0.035, corner_radius_m: 0.012, profile_m: [[-0.0565, -0.0425], [0.0565, -0.0425], [0, 0.0545]], color: [0.95, 0.94, 0.90]}
      - {shape: prism, axis: y, length_m: 0.036, corner_radius_m: 0.0125, profile_m: [[-0.05737, -0.043], [0.05737, -0.043], [0.03436, -0.0035], [-0.03436, -0.0035]], color: [0.20, 0.35, 0.75]}
    markers:
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.006}
      - {normal: [0.87, 0, 0.5], dictionary: DICT_6X6_250, side_m: 0.006}
  rice_ball_kelp:
    mass_kg: 0.105
    friction: 0.5
    surface: film_over_soft_body
    parts:
      - {shape: prism, axis: y, length_m: 0.035, corner_radius_m: 0.012, profile_m: [[-0.0565, -0.0425], [0.0565, -0.0425], [0, 0.0545]], color: [0.95, 0.94, 0.90]}
      - {shape: prism, axis: y, length_m: 0.036, corner_radius_m: 0.0125, profile_m: [[-0.05737, -0.043], [0.05737, -0.043], [0.03436, -0.0035], [-0.03436, -0.0035]], color: [0.20, 0.55, 0.25]}
    markers:
      - {face: -y, dictionary: DICT_4X4_50, side_m: 0.006}
      - {normal: [0.87, 0, 0.5], dictionary: DICT_4X4_50, side_m: 0.006}
  sandwich:  # a wedge pack: a right triangle seen from the side (legs 120 x 125 mm), 70 mm wide,
    # its cut face slanting up to the back; it stands on its bottom leg, its back upright
    mass_kg: 0.160
    friction: 0.5
    surface: film_over_soft_body
    parts:
      - {shape: prism, axis: x, length_m: 0.070, corner_radius_m: 0.004, profile_m: [[-0.060, -0.0625], [0.060, -0.0625], [0.060, 0.0625]], color: [0.90, 0.82, 0.62]}
    markers:
      - {normal: [0, -1, 0.96], dictionary: DICT_6X6_250, side_m: 0.008}  # the cut face
      - {face: +x, dictionary: DICT_6X6_250, side_m: 0.006}
  juice:  # a 200 ml gable-top carton: 55 x 55 x 80 mm body, its roof and sealed fin on top
    mass_kg: 0.220
    friction: 0.45
    surface: creased_carton
    parts:
      - {shape: prism, axis: x, length_m: 0.055, corner_radius_m: 0.002, profile_m: [[-0.0275, -0.050], [0.0275, -0.050], [0.0275, 0.030], [0, 0.045], [-0.0275, 0.030]], color: [0.95, 0.65, 0.15]}
      - {shape: box, size_m: [0.055, 0.003, 0.010], xyz_m: [0, 0, 0.048], color: [0.95, 0.65, 0.15]}
    markers:
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
  stick_salad:  # a tall tapered cup (58 mm across its foot, 74 mm at its rim) with a lid
    mass_kg: 0.150
    friction: 0.4
    surface: rigid_plastic_lid
    parts:
      - {shape: frustum, radius_bottom_m: 0.029, radius_top_m: 0.037, height_m: 0.105, xyz_m: [0, 0, -0.0025], color: [0.55, 0.80, 0.45]}
      - {shape: cylinder, radius_m: 0.039, height_m: 0.005, xyz_m: [0, 0, 0.0525], color: [0.92, 0.93, 0.95]}
    markers:
      - {face: +z, dictionary: DICT_6X6_250, side_m: 0.008}
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
  coleslaw:  # a low round deli tub (80 mm foot, 98 mm rim) with a flat lid
    mass_kg: 0.180
    friction: 0.4
    surface: rigid_plastic_lid
    parts:
      - {shape: frustum, radius_bottom_m: 0.040, radius_top_m: 0.049, height_m: 0.052, xyz_m: [0, 0, -0.003], color: [0.80, 0.90, 0.70]}
      - {shape: cylinder, radius_m: 0.051, height_m: 0.006, xyz_m: [0, 0, 0.026], color: [0.92, 0.93, 0.95]}
    markers:
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
      - {face: +z, dictionary: DICT_4X4_50, side_m: 0.006}
  lunch_box:  # a flat tray (200 x 150 mm at its rim, 36 mm deep, tapered), the rim's flange, a lid
    non_default_postures: [lying, lying_other]
    mass_kg: 0.450
    friction: 0.4
    surface: rigid_plastic_lid
    parts:
      - shape: convex
        vertices_m: [[-0.092, -0.067, -0.025], [0.092, -0.067, -0.025], [0.092, 0.067, -0.025], [-0.092, 0.067, -0.025], [-0.098, -0.073, 0.011], [0.098, -0.073, 0.011], [0.098, 0.073, 0.011], [-0.098, 0.073, 0.011]]
        color: [0.14, 0.12, 0.11]
      - {shape: box, size_m: [0.204, 0.154, 0.004], xyz_m: [0, 0, 0.013], color: [0.14, 0.12, 0.11]}
      - {shape: box, size_m: [0.192, 0.142, 0.010], xyz_m: [0, 0, 0.020], color: [0.85, 0.62, 0.35]}
    markers:
      - {face: +z, dictionary: DICT_6X6_250, side_m: 0.008}
      - {face: -x, dictionary: DICT_6X6_250, side_m: 0.008}  # the end that faces the aisle
  pudding_cup:  # a tapered cup (58 mm foot, 72 mm rim, 58 mm tall) under a foil lid
    non_default_postures: [lying, upside_down]
    mass_kg: 0.120
    friction: 0.4
    surface: rigid_plastic_lid
    parts:
      - {shape: frustum, radius_bottom_m: 0.029, radius_top_m: 0.036, height_m: 0.058, xyz_m: [0, 0, -0.0015], color: [0.95, 0.85, 0.55]}
      - {shape: cylinder, radius_m: 0.039, height_m: 0.003, xyz_m: [0, 0, 0.0290], color: [0.90, 0.90, 0.92]}
    markers:
      - {face: +z, dictionary: DICT_6X6_250, side_m: 0.006}
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
  # --- marker cards: the store paper's marker accuracy test (Table II) ---------------------
  # A white block 40 x 10 x 40 mm standing on its edge, one marker on its front (-y): 4x4 6 mm, 6x6 6 mm
  # and 6x6 8 mm, the paper's three candidates (`stowbot experiment markers`).
  marker_card_4x4_6mm:
    mass_kg: 0.030
    parts:
      - {shape: box, size_m: [0.040, 0.010, 0.040], color: [0.95, 0.95, 0.95]}
    markers:
      - {face: -y, dictionary: DICT_4X4_50, side_m: 0.006}
  marker_card_6x6_6mm:
    mass_kg: 0.030
    parts:
      - {shape: box, size_m: [0.040, 0.010, 0.040], color: [0.95, 0.95, 0.95]}
    markers:
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.006}
  marker_card_6x6_8mm:
    mass_kg: 0.030
    parts:
      - {shape: box, size_m: [0.040, 0.010, 0.040], color: [0.95, 0.95, 0.95]}
    markers:
      - {face: -y, dictionary: DICT_6X6_250, side_m: 0.008}
  # --- calibration ------------------------------------------------------------------------
  # The calibration bar `stowbot calibrate` shows a fixed camera: a 34 cm bar the gripper
  # holds by one end, a plate across its middle flush with its top carrying a 50 mm 4x4
  # ArUco marker (another dictionary than the products' 6x6 markers). It waits on the
  # container's table with its near end over the table's edge, where the gripper takes it.
  calibration_bar:
    calibration_target: true  # not a product: the 400 mm^2 marker rule does not bind it
    non_default_postures: [lying]
    mass_kg: 0.05
    friction: 1.5
    parts:
      - {shape: box, size_m: [0.34, 0.02, 0.03], color: [0.25, 0.25, 0.28]}
      - {shape: box, size_m: [0.07, 0.07, 0.004], xyz_m: [0, 0, 0.013], color: [0.95, 0.95, 0.95]}
    markers:
      - {face: +z, dictionary: DICT_4X4_250, side_m: 0.05}
