"""Tasks the learning loop can act in."""

from torchlatent.tasks.feeding import FeedingTask
from torchlatent.tasks.interactive import InteractiveTask
from torchlatent.tasks.point_reach import PointReachTask

__all__ = ["FeedingTask", "InteractiveTask", "PointReachTask"]
