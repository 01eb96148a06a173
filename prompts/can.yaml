# CLIP prompt pairs for the 'can' category (tidy-up paper, III.C and Table I).
# `selected` is the number (from 1) of the pair the posture verifier uses. Edit with
# `stowbot prompts add|remove|select|tune`: every write is validated, atomic, and keeps the
# previous file as can.yaml.bak.
category: can
selected: 1
pairs:
- default: a can standing upright on its bottom on the floor
  non_default: a can rolling on the floor, not standing
  note: tidy-up paper, Table I
- default: a photo of an upright can on the floor
  non_default: a photo of a can lying on its side on the floor
  note: candidate
- default: a cylindrical can standing vertically on the floor
  non_default: a cylindrical can lying horizontally on the floor
  note: candidate
