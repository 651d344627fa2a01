"""Test material: random MJCF arms and reachable paths (code that must work on any arm), and
driving a method by hand (ask, roll out, tell)."""

from torchlatent.testing.arms import random_arm_xml, random_joint_path, write_random_arm
from torchlatent.testing.driving import drive, reward_of

__all__ = ["drive", "random_arm_xml", "random_joint_path", "reward_of", "write_random_arm"]
