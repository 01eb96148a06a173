"""Posture verification and adjustment (tidy-up paper, III.C and III.D).

- :mod:`.prompts`: CLIP prompt pairs per category (``prompts/*.yaml``), validated, atomic saves.
- :mod:`.clip_verifier`: open_clip on the object's mask crop, softmax over a prompt pair.
- :mod:`.geometric`: the object's cloud against its type's resting postures (catalog sizes).
- :mod:`.fusion`: combine what is available; abstain (ask for another view) on a low margin.
- :mod:`.base_face`: the face to put on the floor, and the rotation that puts it there.
- :mod:`.dataset`, :mod:`.evaluation`: labelled image sets and their scoring.
- :mod:`.service`: the bus service (``perception/posture``, ``perception/base_face``).

Nothing here reads simulator state; torch and open_clip load only when CLIP is first used.
"""
