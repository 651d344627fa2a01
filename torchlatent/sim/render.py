"""Offscreen pictures of the simulated scene (needs a GL backend, e.g. MUJOCO_GL=egl)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np


class RenderingUnavailable(RuntimeError):
    """No OpenGL backend could be opened for offscreen rendering."""


def render_scene(model: mujoco.MjModel, path, q=None, camera: str = "overview", paths=None,
                 width: int = 960, height: int = 720) -> Path:
    """Render the scene to a PNG at ``path``.

    Args:
        q: (7,) joint angles of the arm (default: all zero).
        camera: a camera of the model.
        paths: optional list of (T, 3) ee paths drawn as thin capsules.

    Raises:
        RenderingUnavailable: with the fix to try, when no GL context can be created.
    """
    data = mujoco.MjData(model)
    if q is not None:
        data.qpos[: len(q)] = np.asarray(q, float)
    mujoco.mj_forward(model, data)
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as err:  # mujoco raises several types when GL is missing
        raise RenderingUnavailable(
            f"offscreen rendering is unavailable ({err}); set MUJOCO_GL=egl (or osmesa with libosmesa6 installed)"
        ) from None
    with renderer:
        renderer.update_scene(data, camera=camera)
        for k, path_xyz in enumerate(paths or []):
            _add_path(renderer.scene, np.asarray(path_xyz, float), _colour(k))
        image = renderer.render()
    import matplotlib.pyplot as plt

    plt.imsave(path, image)
    return Path(path)


def _colour(k: int) -> np.ndarray:
    return np.array([0.2 + 0.6 * ((k * 37) % 10) / 10, 0.3, 0.8 - 0.5 * ((k * 53) % 10) / 10, 0.8], dtype=np.float32)


def _add_path(scene: mujoco.MjvScene, points: np.ndarray, rgba: np.ndarray) -> None:
    for a, b in zip(points[:-1:2], points[2::2]):
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.zeros(9), rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.003, a, b)
        scene.ngeom += 1
