# Object type -> prompt category (tidy-up paper, Table I: can, bottle, box, others).
# A catalog type not listed here uses its catalog category (scenes/catalog.yaml).
types:
  tomato_soup_can: can
  coffee_can: can
  chips_can: can
  mustard_bottle: bottle
  cracker_box: box
  l_block: others
  mug: others
  banana: others
  bowl: others
  juice: bottle
  lunch_box: others  # its default posture lies flat: the box pair ("standing upright") would call it wrong
