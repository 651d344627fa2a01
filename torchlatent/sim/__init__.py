"""Simulated arms: MJCF models, kinematics, IK, execution, rendering (``Arm`` ties them together).

MuJoCo chooses its OpenGL backend when it is first imported; unless the user chose one, the
headless EGL backend is selected here, before any import of mujoco by this package.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from torchlatent.sim.arm import Arm  # noqa: E402  (after the GL backend is chosen)

__all__ = ["Arm"]
