"""The simulated Barrett WAM: MJCF model, kinematics, IK, execution, rendering.

MuJoCo chooses its OpenGL backend when it is first imported; unless the user chose one, the
headless EGL backend is selected here, before any import of mujoco by this package.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
