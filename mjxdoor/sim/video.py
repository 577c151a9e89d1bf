"""Episode videos: animated GIF with Pillow (always there, via matplotlib), MP4 with the
optional ``imageio-ffmpeg`` (``pip install mjxdoor[video]``)."""
from __future__ import annotations

import pathlib

import numpy as np


def write_video(frames: list[np.ndarray], path, fps: float = 10.0) -> pathlib.Path:
  if not frames:
    raise ValueError("no frames to write")
  path = pathlib.Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  suffix = path.suffix.lower()
  if suffix == ".gif":
    from PIL import Image
    images = [Image.fromarray(np.asarray(f, np.uint8)) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return path
  if suffix == ".mp4":
    try:
      import imageio_ffmpeg
    except ImportError:
      raise ValueError("writing .mp4 needs imageio-ffmpeg (pip install 'mjxdoor[video]'); "
                       "or ask for a .gif") from None
    h, w = frames[0].shape[:2]
    writer = imageio_ffmpeg.write_frames(str(path), (w, h), fps=fps, macro_block_size=1)
    writer.send(None)
    for f in frames:
      writer.send(np.ascontiguousarray(f, np.uint8))
    writer.close()
    return path
  raise ValueError(f"unknown video format {suffix!r}: use .gif or .mp4")


class Recorder:
  """Renders a free camera over the doorway once per control step."""

  def __init__(self, m, width: int = 640, height: int = 480):
    import mujoco
    self._mujoco = mujoco
    self.renderer = mujoco.Renderer(m, height=height, width=width)
    self.camera = mujoco.MjvCamera()
    self.camera.lookat[:] = (-0.3, 0.0, 0.8)
    self.camera.distance, self.camera.azimuth, self.camera.elevation = 3.6, 35.0, -25.0
    self.option = mujoco.MjvOption()
    self.option.geomgroup[:] = 1
    self.frames: list[np.ndarray] = []

  def capture(self, d):
    self.renderer.update_scene(d, camera=self.camera, scene_option=self.option)
    self.frames.append(self.renderer.render().copy())

  def close(self):
    self.renderer.close()
