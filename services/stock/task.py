"""The stock task as a registered task (:mod:`services.task.registry`)."""

from services.task.registry import TaskSpec

TASK = TaskSpec(
    name="stock",
    summary="Stock rice balls from the container onto the shelf by its layout (the store "
    "paper's stock task, Table I).",
    services=("perception", "arm"),
    default_scene="store_stock",
    cli="cli.stock",
)
