"""Offscreen pictures of a scene (MuJoCo C renderer; set ``MUJOCO_GL=egl`` without a display)."""
from __future__ import annotations

import mujoco
import numpy as np

from mjxdoor import scene


def snapshot(cfg: scene.SceneConfig, path: str, width: int = 960, height: int = 640,
             door_angle: float = 0.0, distance: float = 3.4, azimuth: float = 35.0,
             elevation: float = -22.0) -> np.ndarray:
  """Render the scene from a free camera looking at the doorway; writes a PNG to ``path``."""
  import matplotlib.image
  m = scene.load_model(cfg)
  d = mujoco.MjData(m)
  mujoco.mj_resetDataKeyframe(m, d, 0)
  d.qpos[m.jnt_qposadr[m.joint("door_hinge").id]] = door_angle
  mujoco.mj_forward(m, d)
  cam = mujoco.MjvCamera()
  cam.lookat[:] = (-0.4, 0.0, 0.8)
  cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
  with mujoco.Renderer(m, height=height, width=width) as renderer:
    option = mujoco.MjvOption()
    option.geomgroup[:] = 1  # decor (floor, wheels) lives in its own group
    renderer.update_scene(d, camera=cam, scene_option=option)
    image = renderer.render()
  matplotlib.image.imsave(path, image)
  return image
