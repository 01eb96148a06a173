# CLIP prompt pairs for the 'box' category (tidy-up paper, III.C and Table I).
# `selected` is the number (from 1) of the pair the posture verifier uses. Edit with
# `stowbot prompts add|remove|select|tune`: every write is validated, atomic, and keeps the
# previous file as box.yaml.bak.
category: box
selected: 1
pairs:
- default: a box standing upright on its bottom on the floor
  non_default: a box lying flat on the floor
  note: tidy-up paper, Table I
- default: a photo of a tall box standing on its narrow end
  non_default: a photo of a box lying on one of its wide sides
  note: candidate
- default: a cereal box standing upright on the floor
  non_default: a cereal box knocked over on the floor
  note: candidate
