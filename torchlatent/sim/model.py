"""The shipped MJCF models and their joint data."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

ASSETS = Path(__file__).resolve().parents[2] / "assets"
WAM_XML = ASSETS / "wam" / "wam.xml"
FEEDING_SCENE_XML = ASSETS / "feeding" / "scene.xml"
JOINT_NAMES = tuple(f"j{i}" for i in range(1, 8))
EE_SITE = "ee"


def load_model(path=FEEDING_SCENE_XML) -> mujoco.MjModel:
    """Compile an MJCF file (default: the feeding scene)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"path {path} is not an MJCF file")
    return mujoco.MjModel.from_xml_path(str(path))


def joint_limits(model: mujoco.MjModel) -> np.ndarray:
    """(2, 7) lower and upper limits of the WAM joints, radians."""
    ids = [model.joint(name).id for name in JOINT_NAMES]
    return model.jnt_range[ids].T.copy()
