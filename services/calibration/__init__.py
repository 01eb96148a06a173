"""Camera -> robot calibration (store paper II.B.3, II.C.3).

- :mod:`.rigid`: the rigid transform from point pairs by SVD (reflection-safe), residuals,
  the average of rotations (per-area orientation transforms), and the fit with an unknown
  marker offset on the tool (a target held in the gripper).
- :mod:`.correction`: the stock task's two-stage correction: the oblique-view centre error
  as a regression on the horizontal distance from the camera's centre, then the clamp of
  targets into the container's safe area.
- :mod:`.marker`: the calibration target's marker located in a camera's RGB-D pixels.
- :mod:`.target`: the calibration target (a catalog object), where it stands, the poses the
  arm shows it in.
- :mod:`.file`: the calibration YAML (``calibration/<camera>.yaml``), validated, atomic.
- :mod:`.procedure`: ``stowbot calibrate``'s run over the bus (arm, camera, joint states).
"""
