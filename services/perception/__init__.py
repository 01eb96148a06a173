"""Tidy-up perception from RGB-D frames only (the tidy-up paper's Sec. III.A, III.B, III.E).

* :mod:`.pointcloud` — back-projection to world points, RANSAC planes.
* :mod:`.objects` — objects in the search area: :func:`~.objects.detect_objects` behind an
  :class:`~.objects.InstanceSegmenter` (default: DBSCAN of the points above the floor).
* :mod:`.masks` — Fig. 4 dynamic object masks: :func:`~.masks.object_mask` -> a
  :class:`~.masks.TopDownMask` at ``mm_per_px``.
* :mod:`.tray` — the tray behind a text-prompted :class:`~.tray.TraySegmenter`, its corners
  (:func:`~.tray.locate_tray`), the top view and the dynamic tray mask
  (:func:`~.tray.tray_state`, :func:`~.tray.perceive_tray`).

Nothing here imports the simulator: input is a frame's arrays (rgb, depth_m, intrinsics,
camera_to_world); :mod:`services.evaluator` scores the output against ground truth.
"""
