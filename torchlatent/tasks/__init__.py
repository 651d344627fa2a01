"""Tasks the learning loop can act in."""

from torchlatent.tasks.feeding import FeedingTask
from torchlatent.tasks.interactive import InteractiveTask
from torchlatent.tasks.point_reach import PointReachTask
from torchlatent.tasks.via_point import ViaPointTask

__all__ = ["FeedingTask", "GymnasiumTask", "InteractiveTask", "PointReachTask", "ViaPointTask"]


def __getattr__(name: str):
    # GymnasiumTask is imported on first use: the package imports without gymnasium (the [gym] extra)
    if name == "GymnasiumTask":
        from torchlatent.tasks.gymnasium import GymnasiumTask

        return GymnasiumTask
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
