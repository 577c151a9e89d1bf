"""Labelled wrist-camera images of doors and their handles, rendered by MuJoCo; seeded.

A split draws scenes in groups: one door (handle type, opening type, width, handle height)
per group, compiled and rendered ``views_per_group`` times. Every view randomises the leaf,
wall and floor appearance (colour, one of a few procedural textures and its scale), the
handle's finish, the lights (intensity, colour, direction, shadows, headlight), and the
camera: the robot's base is placed so that the wrist camera is at a drawn distance
(``SplitConfig.distance_bands``) and horizontal angle from the handle, looking near it, with
the arm's joints 2, 4, 6 and 7 perturbed (camera height, pitch, roll). A share of views looks
away from the handle (class ``none``), and a few are broken frames (black, saturated,
no depth), labelled ``none``.

Labels come from the renderer's segmentation (geom ids of the ``handle`` body): the mask, and
the class of the scene's handle when at least ``MIN_MASK_PIXELS`` of it are visible, else
``none`` with an empty mask. Depth carries the stereo noise model of
``handle_detection.depth_noise``.

``TRAIN`` and ``HELDOUT`` draw from disjoint ranges: the held-out split's leaf and wall hues
(blue-green, 0.45–0.70) and its camera distance band 1.6–1.9 m never occur in training.
"""
from __future__ import annotations

import colorsys
import dataclasses
import hashlib
import inspect
import math
import pathlib
import time
from dataclasses import dataclass

import numpy as np

from mjxdoor import robot_spec as rs
from mjxdoor import scene
from mjxdoor.door_types import HandleType, OpeningType
from mjxdoor.onboard import handle_detection as hd
from mjxdoor.onboard import segmentation as seg

CAMERA = "wrist_rgbd"
TEXTURES = ("plain", "grain", "checker", "gradient", "panel")
"""Surface textures a leaf or wall can wear (``plain`` = the material colour alone)."""
_ARM_JITTER = {1: 0.25, 3: 0.25, 5: 0.3, 6: 0.25}
"""Arm joint index → half-range (rad) of its perturbation from the home posture."""


@dataclass(frozen=True)
class SplitConfig:
  """The ranges one split draws from."""

  distance_bands: tuple[tuple[float, float], ...] = ((0.5, 1.6), (1.9, 2.5))
  """Camera → handle distance (m), uniform over the union of the bands."""
  hue_bands: tuple[tuple[float, float], ...] = ((0.0, 0.45), (0.7, 1.0))
  """Hues (0..1) of the leaf and wall colours."""
  max_view_angle: float = 0.7
  """Largest horizontal angle (rad) between the camera's line to the handle and the door
  normal."""
  widths: tuple[float, float] = (0.7, 1.5)
  """Door widths (m)."""
  handle_heights: tuple[float, float] = (0.85, 1.15)
  none_fraction: float = 0.12
  """Views aimed away from the handle."""
  broken_fraction: float = 0.03
  """Broken frames (black, saturated, no depth), labelled ``none``."""
  shadow_fraction: float = 0.3
  """Views rendered with shadows (costly in software rendering)."""
  views_per_group: int = 24
  """Views of one compiled door."""

  def __post_init__(self):
    for lo, hi in self.distance_bands:
      if not 0.3 <= lo < hi <= 3.0:
        raise ValueError(f"distance band {(lo, hi)} outside [0.3, 3.0] m")
    for lo, hi in self.hue_bands:
      if not 0.0 <= lo < hi <= 1.0:
        raise ValueError(f"hue band {(lo, hi)} outside [0, 1]")
    if not self.widths[0] <= self.widths[1]:
      raise ValueError(f"door widths {self.widths}: need min <= max")
    for w in self.widths:
      rs.check_door_width(w, "segmentation door width")
    if not all(0.0 <= f < 1.0 for f in (self.none_fraction, self.broken_fraction,
                                         self.shadow_fraction)):
      raise ValueError("fractions must lie in [0, 1)")
    if self.views_per_group < 1:
      raise ValueError("views_per_group must be positive")

  def replace(self, **changes) -> "SplitConfig":
    return dataclasses.replace(self, **changes)


HELDOUT_SEED_OFFSET = 1_000_003
"""The held-out split of a run with data seed s is drawn with seed s + this."""
TRAIN = SplitConfig()
HELDOUT = SplitConfig(distance_bands=((0.5, 2.5),), hue_bands=((0.45, 0.7),))


def _uniform_bands(rng, bands) -> float:
  lengths = np.array([hi - lo for lo, hi in bands])
  i = rng.choice(len(bands), p=lengths / lengths.sum())
  return float(rng.uniform(*bands[i]))


def _texture_assets() -> str:
  """Greyscale textures (the material colour tints them) and one material per surface ×
  texture; written into the scene's ``<asset>``."""
  tex = {
      "grain": 'builtin="flat" mark="random" random="0.25" rgb1="1 1 1" markrgb="0.7 0.7 0.7"',
      "checker": 'builtin="checker" rgb1="1 1 1" rgb2="0.8 0.8 0.8"',
      "gradient": 'builtin="gradient" rgb1="1 1 1" rgb2="0.6 0.6 0.6"',
      "panel": 'builtin="flat" mark="edge" rgb1="1 1 1" markrgb="0.55 0.55 0.55"',
  }
  out = [f'<texture name="seg_{n}" type="2d" {a} width="128" height="128"/>' for n, a in tex.items()]
  for surface in ("leaf", "wall", "floor"):
    out.append(f'<material name="seg_{surface}_plain" rgba="1 1 1 1"/>')
    out += [f'<material name="seg_{surface}_{n}" texture="seg_{n}" texrepeat="2 2" rgba="1 1 1 1"/>'
            for n in tex]
  return "\n    ".join(out)


def scene_xml(cfg: scene.SceneConfig) -> str:
  """The full-sequence scene's MJCF with the generator's textures and materials added."""
  xml = scene.build_mjcf(cfg)
  return xml.replace("<asset>", "<asset>\n    " + _texture_assets(), 1)


class _Door:
  """One compiled door and its renderer; draws and renders views of it."""

  def __init__(self, cfg: scene.SceneConfig, width: int, height: int):
    import mujoco
    self.mj = mujoco
    self.cfg = cfg
    self.m = mujoco.MjModel.from_xml_string(scene_xml(cfg))
    self.d = mujoco.MjData(self.m)
    mujoco.mj_resetDataKeyframe(self.m, self.d, 0)
    m = self.m
    self.cam = m.camera(CAMERA).id
    self.base_q = np.array([m.jnt_qposadr[m.joint(n).id] for n in scene.BASE_JOINTS])
    self.arm_q = np.array([m.jnt_qposadr[m.joint(n).id] for n in scene.ARM_JOINTS])
    self.hinge_q = m.jnt_qposadr[m.joint("door_hinge").id]
    handle = m.body("handle").id
    self.handle_geoms = np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] == handle])
    self.surfaces = {"leaf": [m.geom("leaf").id],
                     "wall": [m.geom(n).id for n in ("wall_left", "wall_right", "header")],
                     "floor": [m.geom("floor").id]}
    self.materials = {s: [m.material(f"seg_{s}_{t}").id for t in TEXTURES] for s in self.surfaces}
    self.metal = m.material("metal").id
    self.light0 = (m.light_pos.copy(), m.light_dir.copy())
    self.renderer = mujoco.Renderer(m, height=height, width=width)
    self.k = hd.Intrinsics.from_fovy(float(m.cam_fovy[self.cam]), width, height)

  def close(self):
    self.renderer.close()

  def _kinematics(self):
    mj = self.mj
    mj.mj_kinematics(self.m, self.d)
    mj.mj_comPos(self.m, self.d)
    mj.mj_camlight(self.m, self.d)

  def handle_centre(self) -> np.ndarray:
    return self.d.geom_xpos[self.handle_geoms].mean(0)

  def place_camera(self, rng, distance: float, angle: float, aim: tuple[float, float],
                   toward_handle: bool) -> bool:
    """Arm jitter, then the base pose that puts the camera ``distance`` from the handle at
    horizontal ``angle`` from the door normal, its heading ``aim`` (fractions of the
    half-fields of view) off the handle. Returns whether the handle's centre projects inside
    the image's central 80 % (for views toward it) or outside it (for views away)."""
    d = self.d
    q = np.array(rs.HOME_QPOS)
    for j, r in _ARM_JITTER.items():
      q[j] += rng.uniform(-r, r)
    d.qpos[self.arm_q] = q
    d.qpos[self.base_q] = 0.0
    self._kinematics()
    p_c = d.cam_xpos[self.cam].copy()
    fwd = -d.cam_xmat[self.cam].reshape(3, 3)[:, 2]
    h = self.handle_centre()
    dz = p_c[2] - h[2]
    rho = math.sqrt(max(distance ** 2 - dz ** 2, 0.09))
    cam_xy = h[:2] + rho * np.array([-math.cos(angle), math.sin(angle)])
    half_h = math.atan(self.k.cx / self.k.fx)
    heading = math.atan2(*(h[:2] - cam_xy)[::-1]) + aim[0] * half_h
    yaw = heading - math.atan2(fwd[1], fwd[0])
    c, s = math.cos(yaw), math.sin(yaw)
    base_xy = cam_xy - np.array([c * p_c[0] - s * p_c[1], s * p_c[0] + c * p_c[1]])
    d.qpos[self.base_q] = [base_xy[0], base_xy[1], yaw]
    self._kinematics()
    u, v, z = self.project(h)
    inside = z > 0 and 0.1 * self.k.width < u < 0.9 * self.k.width and \
        0.1 * self.k.height < v < 0.9 * self.k.height
    return inside if toward_handle else not inside

  def project(self, point) -> tuple[float, float, float]:
    """Pixel (u right, v down) and depth of a world point in the camera."""
    rot = self.d.cam_xmat[self.cam].reshape(3, 3)
    p = rot.T @ (np.asarray(point) - self.d.cam_xpos[self.cam])
    z = -p[2]
    if z <= 1e-6:
      return -1.0, -1.0, z
    return self.k.cx + self.k.fx * p[0] / z, self.k.cy - self.k.fy * p[1] / z, z

  def appearance(self, rng, hue_bands, shadows: bool):
    m = self.m
    for surface, geoms in self.surfaces.items():
      mat = self.materials[surface][rng.integers(len(TEXTURES))]
      m.geom_matid[geoms] = mat
      if surface == "leaf":
        hsv = (_uniform_bands(rng, hue_bands), rng.uniform(0.15, 0.8), rng.uniform(0.2, 0.9))
      elif surface == "wall":
        hsv = (_uniform_bands(rng, hue_bands), rng.uniform(0.0, 0.4), rng.uniform(0.45, 0.95))
      else:
        hsv = (rng.uniform(0, 1), rng.uniform(0, 0.3), rng.uniform(0.3, 0.8))
      m.mat_rgba[mat, :3] = colorsys.hsv_to_rgb(*hsv)
      m.mat_texrepeat[mat] = rng.uniform(1, 6, 2) if surface != "floor" else rng.uniform(4, 12, 2)
    # The handle's finish: steel, brass, black or white, more or less shiny.
    finish = [(0.75, 0.75, 0.78), (0.72, 0.58, 0.3), (0.12, 0.12, 0.13), (0.9, 0.9, 0.88)]
    base = np.array(finish[rng.integers(len(finish))])
    m.mat_rgba[self.metal, :3] = np.clip(base * rng.uniform(0.8, 1.15) + rng.normal(0, 0.03, 3), 0, 1)
    m.mat_specular[self.metal] = rng.uniform(0.2, 1.0)
    m.mat_shininess[self.metal] = rng.uniform(0.2, 1.0)
    pos0, dir0 = self.light0
    for i in range(m.nlight):
      tint = 1 + rng.normal(0, 0.08, 3)
      m.light_diffuse[i] = np.clip(rng.uniform(0.15, 0.8) * tint, 0, 1)
      m.light_pos[i] = pos0[i] + rng.uniform(-1.0, 1.0, 3)
      dvec = dir0[i] + rng.normal(0, 0.3, 3)
      m.light_dir[i] = dvec / np.linalg.norm(dvec)
      m.light_castshadow[i] = int(shadows and i == 0)
    m.vis.headlight.ambient[:] = rng.uniform(0.0, 0.35)
    m.vis.headlight.diffuse[:] = rng.uniform(0.0, 0.5)

  def render(self):
    """RGB (H, W, 3) uint8, depth (H, W) m, handle mask (H, W) bool."""
    import mujoco
    r = self.renderer
    r.update_scene(self.d, camera=CAMERA)
    rgb = r.render().copy()
    r.enable_depth_rendering()
    r.update_scene(self.d, camera=CAMERA)
    depth = r.render().copy()
    r.disable_depth_rendering()
    r.enable_segmentation_rendering()
    r.update_scene(self.d, camera=CAMERA)
    ids = r.render()
    r.disable_segmentation_rendering()
    mask = np.isin(ids[..., 0], self.handle_geoms) & (ids[..., 1] == mujoco.mjtObj.mjOBJ_GEOM)
    return rgb, depth, mask


def _broken(rng, shape) -> tuple[np.ndarray, np.ndarray]:
  kind = rng.integers(3)
  h, w = shape
  if kind == 0:  # black (lens covered, lights off)
    rgb = rng.integers(0, 4, (h, w, 3)).astype(np.uint8)
    depth = rng.uniform(0.3, 3.0, (h, w)).astype(np.float32)
  elif kind == 1:  # saturated
    rgb = np.full((h, w, 3), 255, np.uint8)
    depth = rng.uniform(0.3, 3.0, (h, w)).astype(np.float32)
  else:  # no depth
    rgb = rng.integers(0, 256, (h, w, 3)).astype(np.uint8)
    depth = np.full((h, w), np.nan, np.float32)
  return rgb, depth


def generate(split: SplitConfig, count: int, seed: int, width: int = seg.IMAGE_SHAPE[1],
             height: int = seg.IMAGE_SHAPE[0], noise: bool = True, progress=None,
             workers: int = 1) -> dict:
  """``count`` labelled views. Arrays: ``rgb`` (N, H, W, 3) uint8, ``depth`` (N, H, W)
  float32 m (noisy unless ``noise`` is off), ``mask`` (N, H, W) bool, ``label`` (N,) int8
  (index into ``segmentation.CLASSES``); per view ``handle``, ``opening``, ``width_m``,
  ``distance`` (camera → handle centre, m), ``angle`` (rad), ``broken``. The same
  (split, count, seed, size) always gives the same data, whatever ``workers``: each group
  draws from its own generator ``[seed, group]``, so groups render in any order or process."""
  vpg = split.views_per_group
  jobs = [(split, seed, g, min(vpg, count - g * vpg), width, height, noise)
          for g in range(math.ceil(count / vpg))]
  parts, done = [None] * len(jobs), 0
  if workers > 1 and len(jobs) > 1:
    import concurrent.futures as cf
    import multiprocessing as mp
    # spawn, not fork: each worker opens its own GL context.
    with cf.ProcessPoolExecutor(min(workers, len(jobs)), mp_context=mp.get_context("spawn")) as ex:
      futures = {ex.submit(_render_group, *job): i for i, job in enumerate(jobs)}
      for fut in cf.as_completed(futures):
        parts[futures[fut]] = fut.result()
        done += jobs[futures[fut]][3]
        if progress:
          progress(done, count)
  else:
    for i, job in enumerate(jobs):
      parts[i] = _render_group(*job)
      done += job[3]
      if progress:
        progress(done, count)
  out = {k: [x for part in parts for x in part[k]] for k in parts[0]}
  arrays = {k: np.stack(out[k]) for k in ("rgb", "depth", "mask")}
  arrays["label"] = np.array(out["label"], np.int8)
  for k in ("handle", "opening"):
    arrays[k] = np.array(out[k])
  for k in ("width_m", "distance", "angle"):
    arrays[k] = np.array(out[k], np.float32)
  arrays["broken"] = np.array(out["broken"], bool)
  return arrays


def _render_group(split: SplitConfig, seed: int, group: int, views: int, width: int,
                  height: int, noise: bool) -> dict:
  """The ``views`` views of one door: group ``group`` of the split seeded ``seed``."""
  out = {k: [] for k in ("rgb", "depth", "mask", "label", "handle", "opening", "width_m",
                         "distance", "angle", "broken")}
  rng = np.random.default_rng([seed, group])
  handle = HandleType(("lever", "knob", "bar")[group % 3])
  opening = list(OpeningType)[rng.integers(4)]
  cfg = scene.SceneConfig(width=float(rng.uniform(*split.widths)), opening=opening,
                          handle=handle, handle_height=float(rng.uniform(*split.handle_heights)),
                          finger_joints=True, hand_contacts=True)
  door = _Door(cfg, width, height)
  try:
    for _ in range(views):
      _view(door, rng, split, out, noise)
  finally:
    door.close()
  return out


def _view(door: _Door, rng, split: SplitConfig, out: dict, noise: bool):
  broken = rng.uniform() < split.broken_fraction
  toward = rng.uniform() >= split.none_fraction
  distance = _uniform_bands(rng, split.distance_bands)
  angle = float(rng.uniform(-split.max_view_angle, split.max_view_angle))
  for _ in range(30):
    aim = tuple(rng.uniform(-0.7, 0.7, 2)) if toward else tuple(rng.choice([-1, 1], 2) * rng.uniform(1.1, 2.5, 2))
    door.d.qpos[door.hinge_q] = 0.0 if rng.uniform() < 0.8 else rng.uniform(0.0, 0.15)
    if door.place_camera(rng, distance, angle, aim, toward):
      break
  door.appearance(rng, split.hue_bands, shadows=rng.uniform() < split.shadow_fraction)
  rgb, depth, mask = door.render()
  if noise:
    depth = hd.depth_noise(depth, rng).astype(np.float32)
  if broken:
    rgb, depth = _broken(rng, depth.shape)
    mask = np.zeros_like(mask)
  visible = int(mask.sum())
  label = door.cfg.handle.class_id if visible >= seg.MIN_MASK_PIXELS else 0
  if label == 0:
    mask = np.zeros_like(mask)
  out["rgb"].append(rgb)
  out["depth"].append(depth.astype(np.float32))
  out["mask"].append(mask)
  out["label"].append(label)
  out["handle"].append(door.cfg.handle.value)
  out["opening"].append(door.cfg.opening.value)
  out["width_m"].append(door.cfg.width)
  out["distance"].append(float(np.linalg.norm(door.d.cam_xpos[door.cam] - door.handle_centre())))
  out["angle"].append(angle)
  out["broken"].append(broken)


def _cache_key(split: SplitConfig, count: int, seed: int) -> str:
  parts = (SplitConfig, _uniform_bands, _texture_assets, scene_xml, _Door, _broken, _render_group,
           _view)
  src = "".join(inspect.getsource(f) for f in parts) + repr((TEXTURES, _ARM_JITTER, CAMERA))
  h = hashlib.sha256(f"{split!r}|{count}|{seed}|{seg.IMAGE_SHAPE}|{seg.MIN_MASK_PIXELS}".encode()
                     + src.encode())
  return h.hexdigest()[:16]


def load_split(split: SplitConfig, count: int, seed: int, cache_dir, log=print,
               workers: int = 1) -> dict:
  """A rendered split, from ``cache_dir`` when the same parameters and generator code made
  one (depth is cached as float16: ≤ 2 mm rounding at 2.5 m, below the depth noise);
  ``workers`` processes render it when it is not cached."""
  cache = pathlib.Path(cache_dir) / f"split_{_cache_key(split, count, seed)}.npz"
  if cache.exists():
    with np.load(cache, allow_pickle=False) as f:
      data = {k: f[k] for k in f.files}
    data["depth"] = data["depth"].astype(np.float32)
    return data
  start = time.perf_counter()
  data = generate(split, count, seed, workers=workers)
  log(f"rendered {count} views in {time.perf_counter() - start:.0f} s ({workers} processes)")
  cache.parent.mkdir(parents=True, exist_ok=True)
  tmp = cache.with_name(cache.name + ".tmp.npz")
  np.savez(tmp, **{**data, "depth": data["depth"].astype(np.float16)})
  tmp.replace(cache)
  data["depth"] = data["depth"].astype(np.float16).astype(np.float32)  # as from the cache
  return data
