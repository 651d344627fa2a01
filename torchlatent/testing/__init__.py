"""Test material for code that must work on any arm: random MJCF arms and reachable paths."""

from .arms import random_arm_xml, random_joint_path, write_random_arm

__all__ = ["random_arm_xml", "random_joint_path", "write_random_arm"]
