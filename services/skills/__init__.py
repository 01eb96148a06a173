"""Robot skills over the bus (no simulator): the robot client and generic motions.

They know no task."""
