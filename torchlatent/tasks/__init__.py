"""Tasks the learning loop can act in."""

from .feeding import FeedingTask
from .interactive import InteractiveTask
from .point_reach import PointReachTask
from .via_point import ViaPointTask

__all__ = ["FeedingTask", "InteractiveTask", "PointReachTask", "ViaPointTask"]
