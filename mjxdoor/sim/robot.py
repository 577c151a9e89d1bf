"""The simulated robot: the interface a real robot's driver would implement, on MuJoCo C.

Readings: joint states, wrist force/torque (gravity-compensated), a 360° LiDAR scan, base
odometry in the door frame, the grasp point's pose in the base frame, RGB-D images.
Commands: joint velocities, base (v, ω), gripper opening; ``step()`` advances one control
period with the drivers' velocity and acceleration limits (``onboard.drive_limits``), the
same no-slip base servo and the same door closer (``door_model.hinge_torque``) as the MJX
environment.
"""
from __future__ import annotations

import mujoco
import numpy as np

from mjxdoor import door_model, kinematics, scene
from mjxdoor import robot_spec as rs
from mjxdoor.door_types import HandleType, OpeningType
from mjxdoor.onboard import drive_limits

RELATCH_ANGLE = 0.01
"""A shutting leaf within this (rad) of closed meets the strike: about a latch bolt's 10–13 mm
throw at a 1 m leaf."""
LIDAR_BEAMS = 720  # 0.5° resolution over a full turn
LIDAR_ANGLES = np.linspace(-np.pi, np.pi, LIDAR_BEAMS, endpoint=False)


class SimRobot:
  def __init__(self, cfg: scene.SceneConfig, control_dt: float = 0.2,
               lidar_noise_std: float = rs.LIDAR_NOISE_STD, seed: int = 0,
               mechanisms: bool = False):
    """``mechanisms``: simulate the latch (released once the handle turns past its unlatch
    angle) and the grasp (the weld engages when the fingers close around the grip, and lets
    go when they open) — the full-sequence scene; off, both are set by the scene config."""
    self.cfg = cfg
    self.m = scene.load_model(cfg)
    self.d = mujoco.MjData(self.m)
    mujoco.mj_resetDataKeyframe(self.m, self.d, 0)
    self.substeps = int(round(control_dt / self.m.opt.timestep))
    self.control_dt = control_dt
    self.lidar_noise_std = lidar_noise_std
    self.rng = np.random.default_rng(seed)
    m = self.m
    jid = lambda n: m.joint(n).id
    idx = scene.JointIndex.of(m)
    self.arm_q, self.arm_v, self.base_q, self.base_v = idx.arm_qpos, idx.arm_dof, idx.base_qpos, idx.base_dof
    self.arm_act, self.base_act, self.hinge_q = idx.arm_act, idx.base_act, idx.hinge_qpos
    self.gripper_act = m.actuator("act_gripper").id if cfg.finger_joints else -1
    self._lidar_site = m.site("lidar").id
    self._ft_site = m.site("ft").id
    self._sensor = {n: (m.sensor_adr[m.sensor(n).id], m.sensor_dim[m.sensor(n).id])
                    for n in ("wrist_force", "wrist_torque")}
    self._groups = np.array([int(g == scene.OBSTACLE_GROUP) for g in range(6)], np.uint8)
    self._pair_count = m.npair
    self._target = np.zeros(rs.ARM_DOF + 2)  # joint velocities, base (v, ω): as commanded
    self._sent = np.zeros(rs.ARM_DOF + 2)  # what the drivers hold, ramped towards it
    self._hinge_dof = int(m.jnt_dofadr[idx.hinge_joint])
    self._gripper_mass = self._subtree_mass("gripper")
    self._gripper_body = m.body("gripper").id
    self.collided = False
    self._peaks = (0.0, 0.0)  # the wrist's largest |force|, |torque| in the last period
    self.mechanisms = mechanisms
    self._latch_eq, self._grasp_eq = m.eq("latch").id, m.eq("grasp").id
    self._handle_q = (m.jnt_qposadr[jid("handle_joint")] if cfg.handle is not HandleType.BAR
                      else -1)
    self._unlatch_angle = {HandleType.LEVER: rs.LEVER_UNLATCH_ANGLE,
                           HandleType.KNOB: rs.KNOB_UNLATCH_ANGLE}.get(cfg.handle, 0.0)
    touch = [i for i in range(m.npair)
             if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_PAIR, i) or "").startswith(
                 scene.TOUCH_PAIR_PREFIX)]
    self._touch_geoms = {frozenset((int(m.pair_geom1[i]), int(m.pair_geom2[i]))) for i in touch}
    self._grip_pair = [i for i in touch if m.pair_geom2[i] == m.geom("handle_grip").id]
    self._grip_geom = m.geom("handle_grip").id
    # The base carries a leaf it holds open (``robot_spec.LEAF_ON_BASE_MAX_FORCE``).
    self._leaf_geom = m.geom("leaf").id
    self._base_geoms = {m.geom(n).id for n in ("base_col", "base_col" + scene.ENVELOPE_SUFFIX)
                        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) >= 0}
    self.leaf_on_base_peak = 0.0
    """The largest normal force (N) of the leaf on the base's body so far, a control
    period's mean (``robot_spec.LEAF_ON_BASE_MAX_FORCE``) ..."""
    self.leaf_on_base_transient = 0.0
    """... and within one physics step (``robot_spec.LEAF_ON_BASE_TRANSIENT_FORCE``)."""
    self._finger_q = m.jnt_qposadr[jid("finger_left")] if cfg.finger_joints else -1
    mujoco.mj_forward(m, self.d)

  @classmethod
  def st4(cls, width: float, yaw: float, opening="push_ccw", handle="lever",
          door: door_model.DoorDynamics = door_model.FIXED, **kw) -> "SimRobot":
    """The ST4 start of the learning environment: handle grasped, latch released."""
    opening = OpeningType.parse(opening)
    cfg = scene.SceneConfig(width=width, opening=opening, handle=HandleType.parse(handle),
                            latched=False, grasped=True, finger_joints=False, door=door)
    robot = cls(cfg, **kw)
    kinematics.place_for_grasp(robot.m, robot.d, yaw, opening.psi_y, cfg.handle_height)
    return robot

  def _subtree_mass(self, body: str) -> float:
    return float(self.m.body_subtreemass[self.m.body(body).id])

  # ---------------------------------------------------------------- readings
  def joint_states(self):
    """Arm joint positions (rad), velocities (rad/s), efforts (N·m, incl. gravity comp.)."""
    d = self.d
    effort = d.actuator_force[self.arm_act] + d.qfrc_gravcomp[self.arm_v]
    return d.qpos[self.arm_q].copy(), d.qvel[self.arm_v].copy(), effort.copy()

  def wrist_wrench(self):
    """Force (N) and torque (N·m) the gripper exerts on the sensor, in the sensor frame,
    with the gripper's static weight removed (the reading σ_ee, τ_ee of SPEC §2)."""
    d, m = self.d, self.m
    a, n = self._sensor["wrist_force"]
    force = d.sensordata[a:a + n].copy()
    a, n = self._sensor["wrist_torque"]
    torque = d.sensordata[a:a + n].copy()
    rot = d.site_xmat[self._ft_site].reshape(3, 3)
    g = rot.T @ (m.opt.gravity * self._gripper_mass)
    com = rot.T @ (d.subtree_com[self._gripper_body] - d.site_xpos[self._ft_site])
    # The sensor reads the weight hanging below it as an interaction force: remove it.
    return force + g, torque + np.cross(com, g)

  def ee_pose_base(self):
    return kinematics.site_in_base(self.m, self.d, "ee")

  def odometry(self):
    """Base pose (x, y, yaw) and velocity (vx, vy, ω) in the door frame (the world here)."""
    return self.d.qpos[self.base_q].copy(), self.d.qvel[self.base_v].copy()

  def lidar_scan(self, noise: bool = True):
    """Ranges (m, inf for no return) of a full-turn scan and its beam angles (rad, base)."""
    m, d = self.m, self.d
    origin = d.site_xpos[self._lidar_site].copy()
    yaw = d.qpos[self.base_q[2]]
    ranges = np.empty(LIDAR_BEAMS)
    geomid = np.zeros(1, np.int32)
    for i, a in enumerate(LIDAR_ANGLES):
      vec = np.array([np.cos(yaw + a), np.sin(yaw + a), 0.0])
      dist = mujoco.mj_ray(m, d, origin, vec, self._groups, 1, -1, geomid)
      ranges[i] = dist if 0 <= dist <= rs.LIDAR_MAX_RANGE else np.inf
    if noise and self.lidar_noise_std > 0:
      finite = np.isfinite(ranges)
      ranges[finite] = np.maximum(
          ranges[finite] + self.rng.normal(0, self.lidar_noise_std, finite.sum()), 0.0)
    return ranges, LIDAR_ANGLES.copy()

  def rgbd(self, width: int = 320, height: int = 240, camera: str = "wrist_rgbd"):
    """RGB (h, w, 3) uint8 and depth (h, w) in metres from the wrist camera."""
    with mujoco.Renderer(self.m, height=height, width=width) as r:
      r.update_scene(self.d, camera=camera)
      rgb = r.render()
      r.enable_depth_rendering()
      r.update_scene(self.d, camera=camera)
      depth = r.render()
    return rgb, depth

  def handle_view(self, width: int = 320, height: int = 240, camera: str = "wrist_rgbd"):
    """Wrist RGB, depth (m) and the handle's pixel mask from the renderer's segmentation —
    the stand-in for the paper's segmentation network — plus the camera's intrinsics and
    its pose in the base frame (4×4)."""
    from mjxdoor.onboard.handle_detection import Intrinsics
    m, d = self.m, self.d
    cam = m.camera(camera).id
    handle_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body("handle").id]
    r = self._renderer(width, height)
    r.update_scene(d, camera=camera)
    rgb = r.render()
    r.enable_depth_rendering()
    r.update_scene(d, camera=camera)
    depth = r.render().copy()
    r.disable_depth_rendering()
    r.enable_segmentation_rendering()
    r.update_scene(d, camera=camera)
    seg = r.render()
    r.disable_segmentation_rendering()
    mask = np.isin(seg[..., 0], handle_geoms) & (seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM)
    base = m.body("base").id
    rb = d.xmat[base].reshape(3, 3)
    pose = np.eye(4)
    pose[:3, :3] = rb.T @ d.cam_xmat[cam].reshape(3, 3)
    pose[:3, 3] = rb.T @ (d.cam_xpos[cam] - d.xpos[base])
    return rgb, depth, mask, Intrinsics.from_fovy(float(m.cam_fovy[cam]), width, height), pose

  def _renderer(self, width: int, height: int):
    """One offscreen renderer per image size, kept: making one costs ~0.3 s."""
    cache = self.__dict__.setdefault("_renderers", {})
    if (width, height) not in cache:
      cache[(width, height)] = mujoco.Renderer(self.m, height=height, width=width)
    return cache[(width, height)]

  def close(self):
    for r in self.__dict__.pop("_renderers", {}).values():
      r.close()

  def handle_class(self) -> str:
    """The handle's class, as the segmentation network's class head would report it (here
    from the renderer's segmentation ids, i.e. the scene)."""
    return self.cfg.handle.value

  def door_angle(self) -> float:
    return float(self.d.qpos[self.hinge_q])

  # ---------------------------------------------------------------- commands
  def command(self, joint_vel, v: float, omega: float):
    """Joint velocities (rad/s) and base (m/s, rad/s), clipped to the limits, held until
    the next command."""
    self._target = drive_limits.clip_to_limits(
        np.concatenate([np.asarray(joint_vel, float), [float(v), float(omega)]]))

  @property
  def commanded(self) -> np.ndarray:
    """The last command (9,): joint velocities, base (v, ω), after the velocity limits."""
    return self._target.copy()

  def gripper(self, opening: float):
    """Finger opening (m, 0 closed .. the stroke)."""
    if self.gripper_act < 0:
      raise RuntimeError("this scene has no finger joints (the grasp is a weld)")
    self.d.ctrl[self.gripper_act] = np.clip(opening / 2, 0.0, rs.GRIPPER_STROKE / 2)

  def step(self):
    """One control period; records as a collision any contact of the listed pairs but the
    hand's intended touches, and the leaf pressing the base's body past
    ``robot_spec.LEAF_ON_BASE_MAX_FORCE`` or ``LEAF_ON_BASE_TRANSIENT_FORCE``."""
    m, d = self.m, self.d
    door = self.cfg.door
    peak_force = peak_torque = on_base = 0.0
    for _ in range(self.substeps):
      self._sent = drive_limits.ramp(self._sent, self._target, m.opt.timestep)
      v, omega = self._sent[rs.ARM_DOF:]
      yaw = d.qpos[self.base_q[2]]
      d.ctrl[self.arm_act] = self._sent[:rs.ARM_DOF]
      d.ctrl[self.base_act] = [v * np.cos(yaw), v * np.sin(yaw), omega]
      d.qfrc_applied[self._hinge_dof] = door_model.hinge_torque(
          d.qpos[self.hinge_q], d.qvel[self._hinge_dof], door.closer_moment, door.closer_damping)
      mujoco.mj_step(m, d)
      force, torque = self.wrist_wrench()
      peak_force = max(peak_force, float(np.linalg.norm(force)))
      peak_torque = max(peak_torque, float(np.linalg.norm(torque)))
      if d.ncon and np.any(d.contact.dist[:d.ncon] < 0):
        collision, pressed = self._contacts()
        on_base += pressed
        self.leaf_on_base_transient = max(self.leaf_on_base_transient, pressed)
        self.collided |= collision or pressed > rs.LEAF_ON_BASE_TRANSIENT_FORCE
      if self.mechanisms:
        self._latch()
    if self.mechanisms:
      self._grasp()
    self._peaks = (peak_force, peak_torque)
    self.leaf_on_base_peak = max(self.leaf_on_base_peak, on_base / self.substeps)
    self.collided |= on_base / self.substeps > rs.LEAF_ON_BASE_MAX_FORCE

  def wrist_peaks(self) -> tuple[float, float]:
    """The largest wrist force (N) and torque (N·m) norms of the last period's physics steps:
    what the F/T sensor's 1 kHz stream showed between two readings, which the safety monitor
    watches (a thrown door's jolt at its stop lasts a few milliseconds)."""
    return self._peaks

  def _contacts(self) -> tuple[bool, float]:
    """Whether a penetrating contact is neither one of the hand's intended touches nor the
    leaf on the base's body, and the normal force (N) the leaf presses the base's body with,
    summed over its contact points."""
    c = self.d.contact
    on_base, force = 0.0, np.zeros(6)
    for i in np.nonzero(c.dist[:self.d.ncon] < 0)[0]:
      pair = frozenset((int(c.geom1[i]), int(c.geom2[i])))
      if pair in self._touch_geoms:
        continue
      if self._leaf_geom not in pair or not pair & self._base_geoms:
        return True, on_base
      mujoco.mj_contactForce(self.m, self.d, int(i), force)
      on_base += float(force[0])
    return False, on_base

  # ---------------------------------------------------------------- mechanisms
  @property
  def latched(self) -> bool:
    """Ground truth: whether the latch still holds the leaf (for benchmarks, not control)."""
    return bool(self.d.eq_active[self._latch_eq])

  @property
  def grasped(self) -> bool:
    return bool(self.d.eq_active[self._grasp_eq])

  def handle_angle(self) -> float:
    return float(self.d.qpos[self._handle_q]) if self._handle_q >= 0 else 0.0

  def _latch(self):
    """The latch bolt is retracted while the handle is turned past its unlatch angle, and
    springs back into the strike once a leaf whose handle is at rest shuts: a closer's leaf,
    let go, latches itself again."""
    if self._handle_q < 0:
      return
    turned = abs(self.handle_angle()) >= self._unlatch_angle
    if self.latched and turned:
      self.d.eq_active[self._latch_eq] = 0
    elif not self.latched and not turned and abs(self.door_angle()) < RELATCH_ANGLE:
      self.d.eq_active[self._latch_eq] = 1

  def grip_distance(self) -> float:
    """Distance (m) from the grasp point between the fingers to the grip's surface."""
    m, d = self.m, self.d
    g = self._grip_geom
    p = d.site_xpos[m.site("ee").id]
    c = d.geom_xpos[g]
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
      axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
      half = m.geom_size[g, 1]
      c = c + np.clip((p - c) @ axis, -half, half) * axis
    return float(np.linalg.norm(p - c) - m.geom_size[g, 0])

  def _grasp(self):
    """Closed fingers around the grip engage the weld where the hand is; opening lets go."""
    if self._finger_q < 0:
      return
    m, d = self.m, self.d
    opening = 2 * d.qpos[self._finger_q]
    if not self.grasped and opening < 0.03 and self.grip_distance() < 0.02:
      h, gr = m.body("handle").id, m.body("gripper").id
      xq = lambda b: (d.xpos[b], d.xmat[b].reshape(3, 3), d.xquat[b])
      from mjxdoor.onboard import spatial
      m.eq_data[self._grasp_eq, 3:10] = spatial.weld_relpose(*xq(h), *xq(gr),
                                                             m.eq_data[self._grasp_eq, 0:3])
      d.eq_active[self._grasp_eq] = 1
      m.pair_margin[self._grip_pair] = -10.0  # held: the palm no longer pushes on the grip
    elif self.grasped and opening > 0.04:
      d.eq_active[self._grasp_eq] = 0
      m.pair_margin[self._grip_pair] = 0.0
