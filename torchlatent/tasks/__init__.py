"""Tasks the learning loop can act in."""

from .feeding import FeedingTask
from .interactive import InteractiveTask
from .point_reach import PointReachTask

__all__ = ["FeedingTask", "GymnasiumTask", "InteractiveTask", "PointReachTask"]


def __getattr__(name: str):
    # GymnasiumTask is imported on first use: the package imports without gymnasium (the [gym] extra)
    if name == "GymnasiumTask":
        from .gymnasium import GymnasiumTask

        return GymnasiumTask
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
