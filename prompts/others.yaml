# CLIP prompt pairs for the 'others' category (tidy-up paper, III.C and Table I).
# `selected` is the number (from 1) of the pair the posture verifier uses. Edit with
# `stowbot prompts add|remove|select|tune`: every write is validated, atomic, and keeps the
# previous file as others.yaml.bak.
category: others
selected: 1
pairs:
- default: an object placed correctly with its base on the floor
  non_default: an object lying on its side on the floor
  note: tidy-up paper, Table I
- default: a photo of an object standing in its normal upright position
  non_default: a photo of an object knocked over on the floor
  note: candidate
