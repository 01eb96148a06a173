"""The tidy-up as a registered task (:mod:`services.task.registry`)."""

from services.task.registry import TaskSpec

TASK = TaskSpec(
    name="tidyup",
    summary="Tidy the search area onto the tray (the tidy-up paper's Experiment II).",
    services=("perception", "packing", "arm", "posture"),
    default_scene="home_tidyup",
    cli="cli.tidyup",
)
