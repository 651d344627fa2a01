"""Tasks the learning loop can act in."""

from .feeding import FeedingTask
from .interactive import InteractiveTask
from .point_reach import PointReachTask

__all__ = ["FeedingTask", "InteractiveTask", "PointReachTask"]
