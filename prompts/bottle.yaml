# CLIP prompt pairs for the 'bottle' category (tidy-up paper, III.C and Table I).
# `selected` is the number (from 1) of the pair the posture verifier uses. Edit with
# `stowbot prompts add|remove|select|tune`: every write is validated, atomic, and keeps the
# previous file as bottle.yaml.bak.
category: bottle
selected: 1
pairs:
- default: a bottle standing upright on its bottom on the floor
  non_default: a bottle lying on its side on the floor
  note: tidy-up paper, Table I
- default: a photo of an upright bottle with its cap on top
  non_default: a photo of a bottle lying down or upside down
  note: candidate
- default: a bottle standing vertically with the cap pointing up
  non_default: a bottle lying horizontally on the floor
  note: candidate
