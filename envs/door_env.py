"""ST4 door opening and passing as a brax ``Env`` on MJX (SPEC §4).

One environment instance simulates one world; batch it with ``jax.vmap``. The door width,
its dynamics (``mjxdoor.door_model``: leaf mass, hinge, closer, handle spring), the base's
initial yaw, the door's initial angle and (for ``opening="any"``, ``handle="any"``) the
opening and handle types are drawn at every reset and kept in ``state.info``; the model
fields that depend on them are rebuilt inside ``step`` (``_world_model``), so one batch holds
many different doors at once. Every command passes through the robot's drivers' velocity and
acceleration limits (``onboard.drive_limits``) at each physics step.
"""
from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.envs.base import Env, State
from mujoco import mjx

from envs import rewards, warp_reads, wrist_guard
from envs.config import DoorEnvConfig
from mjxdoor import door_model, kinematics, scene
from mjxdoor import robot_spec as rs
from mjxdoor.door_types import HandleType
from mjxdoor.onboard import drive_limits, hand_action, layout, lidar, spatial
from mjxdoor.onboard.apf.config import APFConfig


BAR_LOCK_DAMPING = 1.0e4
"""Damping (N·m·s/rad) that locks the shared model's handle joint in a world with a bar
handle (mixed handle types): the joint's range alone is a soft limit, scaled to the handle's
tiny inertia, that the arm's load would turn. Integrated implicitly, so stable; 30 N·m turns
it by 3 mrad/s."""


def draw_opening(key, n: int, weights=()):
  """Index of the opening type of one episode: uniform over ``n``, or by relative
  ``weights`` (the uniform draw keeps its random stream when no weights are given)."""
  if not weights:
    return jax.random.randint(key, (), 0, n)
  p = jnp.asarray(weights, jnp.float32)
  return jax.random.choice(key, n, p=p / p.sum())


def _start_posture_tables(config: DoorEnvConfig):
  """``config.doors.start_postures`` as tables over (opening, handle) in the order of
  ``config.openings`` × ``config.handles``: joint angles (…, K, 7), grasp points in the base
  frame (…, K, 3), the door widths they were recorded at (…, K) and the count of recorded
  postures per pair (rows past it repeat)."""
  from mjxdoor.onboard import postures
  path = postures.resolve(config.doors.start_postures)
  rec = postures.load(path)
  rows = []
  for o in config.openings:
    for h in config.handles:
      match = np.nonzero((rec["opening"] == postures.OPENINGS.index(o.value))
                         & (rec["handle"] == postures.HANDLES.index(h.value)))[0]
      if not len(match):
        raise ValueError(f"doors.start_postures {path}: no hand-over posture of a {o.value} door "
                         f"with a {h.value} handle")
      rows.append(match)
  k = max(len(r) for r in rows)
  shape = (len(config.openings), len(config.handles), k)
  q = np.stack([rec["q"][np.resize(r, k)] for r in rows]).reshape(shape + (7,))
  ee = kinematics.ee_in_base(q.reshape(-1, 7)).reshape(shape + (3,))
  widths = np.stack([rec["width"][np.resize(r, k)] for r in rows]).reshape(shape)
  counts = np.array([len(r) for r in rows]).reshape(shape[:2])
  return (jnp.asarray(q, jnp.float32), jnp.asarray(ee, jnp.float32),
          jnp.asarray(widths, jnp.float32), jnp.asarray(counts))


ENVELOPE_TOLERANCE = 1e-3
"""How much deeper (m) than it began a start inside the safety envelope may go before it
collides: slack for the grasp settling while the robot stands still, not room to move
towards the wall."""


def _envelope_judged_not_felt(mx: mjx.Model, mj_model, clearance: float) -> mjx.Model:
  """``mx`` with its safety-envelope contacts judged but not felt: an envelope touching the
  wall counts as a collision, yet pushes only where the true shape would. Both backends
  apply a contact's force only below its margin, so the envelope pairs' margin is
  −clearance (the true shapes touching). MJX-JAX reports every pair's distance always and
  ignores ``pair_gap``; MJX-Warp writes a contact only below margin + gap (MuJoCo's gap: a
  contact reported, no force), so a gap of +clearance reports the envelopes touching. The
  same judged depths and forces either way. A robot started inside the envelope is not
  thrown out of it with hundreds of newtons, and a near miss moves the arm as it would move
  the real one."""
  if clearance <= 0:
    return mx
  names = [(mj_model.geom(int(a)).name, mj_model.geom(int(b)).name)
           for a, b in zip(mj_model.pair_geom1, mj_model.pair_geom2)]
  envelope = np.array([a.endswith(scene.ENVELOPE_SUFFIX) or b.endswith(scene.ENVELOPE_SUFFIX)
                       for a, b in names])
  margin = np.where(envelope, -clearance, np.asarray(mj_model.pair_margin))
  gap = np.where(envelope, clearance, np.asarray(mj_model.pair_gap))
  as_model = lambda x, like: jnp.asarray(x, like.dtype).reshape(like.shape)
  return mx.replace(pair_margin=as_model(margin, mx.pair_margin),
                    pair_gap=as_model(gap, mx.pair_gap))


def _put_model(mj_model, physics) -> tuple[mjx.Model, mjx.Data]:
  """The MJX model of ``mj_model`` on ``physics.impl`` and its data of one world. Warp's
  buffers (one contact pool for the batch, rows per world) are sized by
  ``warp_reads.budgets`` for ``physics.worlds`` worlds from MJX-JAX's layout."""
  mx = mjx.put_model(mj_model)
  if physics.impl == "jax":
    return mx, mjx.make_data(mx)
  naconmax, njmax = warp_reads.budgets(*warp_reads.jax_layout(mx), physics.worlds)
  return (mjx.put_model(mj_model, impl="warp"),
          mjx.make_data(mj_model, impl="warp", naconmax=naconmax, njmax=njmax))


class DoorEnv(Env):
  """Open the door (handle already grasped and unlatched) and pass through it."""

  def __init__(self, config: DoorEnvConfig = DoorEnvConfig()):
    self._cfg = config
    self._handles = config.handles
    self._mixed_handles = len(self._handles) > 1
    # Mixed handles share the lever's model (a body on a hinge); _world_model gives each world
    # its type's grasp point and joint (a bar's is locked at zero: a bar has none).
    first = config.openings[0]
    scene_cfg = scene.SceneConfig(
        width=float(np.mean(config.doors.width_range)), opening=first,
        handle=HandleType.LEVER if self._mixed_handles else self._handles[0],
        latched=False, grasped=True, finger_joints=False, physics=config.physics,
        clearance=config.episode.collision_clearance)
    mj_model = scene.load_model(scene_cfg)
    # Sensors (wrist F/T) are for the C robot; skipping them keeps the MJX step lean.
    mj_model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    self.mj_model = mj_model
    mx, self._data0 = _put_model(mj_model, config.physics)
    self._mjx_model = _envelope_judged_not_felt(mx, mj_model, config.episode.collision_clearance)
    self._ids = _Ids(mj_model)
    # Grasp postures with the hand to the right (ψy = +1) and to the left (ψy = −1).
    postures = [kinematics.grasp_posture(rs.HANDLE_HEIGHT, -s * rs.GRASP_LATERAL_OFFSET)
                for s in (1.0, -1.0)]
    self._grasp_qpos_table = jnp.asarray(np.stack([p[0] for p in postures]), jnp.float32)
    self._ee_in_base_table = jnp.asarray(np.stack([p[1] for p in postures]), jnp.float32)
    self._psi_table = jnp.asarray([[o.psi_x, o.psi_y] for o in config.openings], jnp.float32)
    self._start_postures = _start_posture_tables(config) if config.doors.start_postures else None
    ranges = {HandleType.LEVER: (0.0, rs.LEVER_RANGE), HandleType.KNOB: (-rs.KNOB_RANGE, rs.KNOB_RANGE),
              HandleType.BAR: (0.0, 0.0)}
    self._handle_range_table = jnp.asarray([ranges[h] for h in self._handles], jnp.float32)
    self._is_lever = jnp.asarray([h is HandleType.LEVER for h in self._handles])
    if self._mixed_handles:
      own = float(mj_model.dof_damping[self._ids.handle_dof])
      self._handle_damping_table = jnp.asarray(
          [BAR_LOCK_DAMPING if h is HandleType.BAR else own for h in self._handles], jnp.float32)
      self._handle_body_tables = self._handle_body_fields(scene_cfg)
    self._beam_angles = lidar.beam_angles(config.observation.lidar_rays_per_sector)
    self._footprint = jnp.asarray(
        lidar.sector_min(lidar.footprint_ranges(self._beam_angles)[None],
                         self._beam_angles)[0])
    limited = [j for j in rs.GEN3_JOINTS if j.limit is not None]
    self._limited_idx = jnp.asarray([rs.GEN3_JOINTS.index(j) for j in limited])
    self._limits = jnp.asarray([j.limit for j in limited])
    self._effort_limit = jnp.asarray([j.max_torque for j in rs.GEN3_JOINTS])
    self._action_scale = (jnp.asarray(layout.action_scale(config.action.space))
                          * config.action.speed)
    self._hand_actions = config.action.space == layout.HAND_ACTIONS
    # The guard acts once per control period, as on the robot: its integral, IK horizon and
    # command ramp run on this environment's period. Hand-space actions use its IK numbers.
    ik_params = wrist_guard.GuardParams.of(APFConfig(control_dt=config.control_dt))
    self._guard = ik_params if config.action.wrist_guard else None
    self._ik = ik_params

  # ------------------------------------------------------------------ brax Env API
  @property
  def config(self) -> DoorEnvConfig:
    return self._cfg

  @property
  def observation_size(self) -> int:
    return layout.observation_size(self._cfg.observation.door_signs,
                                   self._cfg.observation.wrench)

  @property
  def action_size(self) -> int:
    return layout.ACTION_SIZE

  @property
  def backend(self) -> str:
    return "mjx"

  @property
  def dt(self) -> float:
    return self._cfg.control_dt

  @property
  def mjx_model(self) -> mjx.Model:
    return self._mjx_model

  def reset(self, rng: jax.Array) -> State:
    draws = self._cfg.doors
    rng, k_w, k_y, k_o, k_a, k_obs = jax.random.split(rng, 6)
    width = jax.random.uniform(k_w, (), minval=draws.width_range[0], maxval=draws.width_range[1])
    door = self.draw_door(jax.random.fold_in(k_w, 1154), width)
    yaw = jax.random.uniform(k_y, (), minval=draws.yaw_range[0], maxval=draws.yaw_range[1])
    k_o, k_h = jax.random.split(k_o)
    psi = self._psi_table[draw_opening(k_o, self._psi_table.shape[0], draws.opening_weights)]
    handle = jax.random.randint(k_h, (), 0, len(self._handles))
    lo, hi = draws.initial_angle_range
    angle = jax.random.uniform(k_a, (), minval=lo, maxval=hi)
    posture = -1
    if self._start_postures is not None:  # (splitting only then keeps other runs' streams)
      k_p, k_s = jax.random.split(k_h)
      posture = jnp.where(jax.random.uniform(k_s) < draws.start_postures_share,
                          jax.random.randint(k_p, (), 0, 1 << 30), -1)
    return self.reset_to(rng, width, yaw, psi, k_obs, angle=angle, handle=handle,
                         posture=posture, door=door)

  def draw_door(self, key, width) -> jax.Array:
    """The dynamics of one world's door (``door_model.FIELDS``, (6,)) for
    ``config.doors.dynamics``: drawn from ``key`` for real doors, today's for fixed ones."""
    if self._cfg.doors.dynamics == "fixed":
      return jnp.asarray(door_model.FIXED.as_tuple(), jnp.float32)
    u = jax.random.uniform(key, (door_model.UNIFORMS,))
    return jnp.stack(door_model.from_uniform(u, width, xp=jnp)).astype(jnp.float32)

  def reset_to(self, rng, width, yaw, psi, obs_key=None, angle=0.0, handle=0,
               posture=-1, door=None) -> State:
    """Reset to a given door ``width`` (m), base ``yaw`` (rad), signs ``psi`` = (ψx, ψy),
    door ``angle`` (rad, 0: closed) and ``handle`` (an index into ``config.handles``).
    ``posture`` ≥ 0 picks (modulo their count) one of ``config.doors.start_postures`` recorded for
    this opening and handle type; −1: the grasp posture. ``door``: its dynamics
    (``door_model.FIELDS``); None draws one from ``rng`` (``draw_door``)."""
    with jax.named_scope("reset"):
      ids = self._ids
      width, yaw = jnp.asarray(width, jnp.float32), jnp.asarray(yaw, jnp.float32)
      psi, angle = jnp.asarray(psi, jnp.float32), jnp.asarray(angle, jnp.float32)
      handle = jnp.asarray(handle, jnp.int32)
      if door is None:
        door = self.draw_door(jax.random.fold_in(rng, 1154), width)
      door = jnp.asarray(door, jnp.float32)
      identity = jnp.asarray([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
      m = self._world_model(width, psi, identity, handle, door)
      # The base stands so that the hand, in its grasp posture, is at the handle of the leaf
      # turned by ``angle`` about its hinge (whose axis is ψx·ψy·z).
      lay = scene.door_layout(width, psi[0], psi[1])
      in_leaf = jnp.stack(lay["handle_pos"]) + self._grasp_point(psi[1], handle)
      turned = spatial.yaw_rotation(psi[0] * psi[1] * angle, jnp) @ in_leaf[:2]
      target = jnp.stack(lay["hinge"])[:2] + turned
      arm_q, ee_in_base = self._start_posture(psi, handle, posture, width)
      base_xy = target - spatial.yaw_rotation(yaw, jnp) @ ee_in_base[:2]
      qpos = (self._data0.qpos.at[ids.base_qpos].set(jnp.stack([base_xy[0], base_xy[1], yaw]))
              .at[ids.arm_qpos].set(arm_q)
              .at[ids.hinge_qpos].set(angle))
      d = self._data0.replace(qpos=qpos)
      d = mjx.kinematics(m, d)
      # "Grasp where the hand is": the weld holds today's relative pose, whatever the yaw.
      relpose = spatial.weld_relpose(
          d.xpos[ids.handle_body], d.xmat[ids.handle_body], d.xquat[ids.handle_body],
          d.xpos[ids.gripper_body], d.xmat[ids.gripper_body], d.xquat[ids.gripper_body],
          jnp.asarray(self.mj_model.eq_data[ids.grasp_eq, 0:3]), jnp)
      m = self._world_model(width, psi, relpose, handle, door)
      d = mjx.forward(m, warp_reads.place_static_geoms(m, d, ids.static_geoms))
    info = {
        "rng": rng,
        "width": width,
        "yaw0": yaw,
        "psi": psi,
        "handle": handle,
        "door": door,
        "relpose": relpose,
        "step": jnp.zeros((), jnp.int32),
        "sent": jnp.zeros(rs.ARM_DOF + 2),
        "prev_angle": angle,
        "prev_potential": rewards.pass_potential(d.qpos[ids.base_qpos], self._cfg.reward),
        # How deep the start already is inside the safety envelope (m): APF hands a knob over
        # with the fingers 7 mm from the latch-side jamb, inside the 1.5 cm envelope.
        "envelope_depth": jnp.maximum(self._contact_depth(d), 0.0),
        "success": jnp.zeros((), bool),
        "hold": jnp.zeros((), jnp.int32),
        "time_to_open": jnp.zeros(()),
        "truncation": jnp.zeros(()),
        "nonfinite": jnp.zeros(()),
    }
    if self._guard is not None:  # the guard's memory: its PI integral and the last command
      info["guard_integral"] = jnp.zeros(6)
      info["arm_sent"] = jnp.zeros(rs.ARM_DOF)
    obs_key = jax.random.fold_in(rng, 1) if obs_key is None else obs_key
    obs, _ = self._observation(m, d, obs_key)
    obs = self._with_extras(obs, d, psi)
    zero = jnp.zeros(())
    metrics = {f"reward/{k}": zero for k in rewards.TERMS}
    metrics.update(self._status_metrics(d, info, jnp.zeros((), bool), width))
    metrics["opened"] = zero
    metrics["handed_over"] = zero
    metrics["grasp_force"] = zero
    metrics["wrist_torque"] = zero
    metrics["force_stop"] = zero
    return State(pipeline_state=d, obs=obs, reward=zero, done=zero, metrics=metrics, info=info)

  def step(self, state: State, action: jax.Array) -> State:
    cfg, ids, info = self._cfg, self._ids, state.info
    m = self._world_model(info["width"], info["psi"], info["relpose"], info["handle"],
                          info["door"])
    action = jnp.clip(action, -1.0, 1.0)
    cmd = action * self._action_scale
    guard_info = {}
    if self._guard is not None:
      with jax.named_scope("wrist_guard"):
        cmd, guard_info = self._guarded(m, state.pipeline_state, cmd, info)
    elif self._hand_actions:
      with jax.named_scope("hand_ik"):
        d0 = state.pipeline_state
        arm = self._hand_to_joints(d0, self._arm_jacobian(m, d0), cmd[:rs.ARM_DOF],
                                   cmd[rs.ARM_DOF:])
        cmd = jnp.concatenate([arm, cmd[rs.ARM_DOF:]])
    # Holding the opened door: the policy's commands have ended; the drivers ramp to rest.
    holding = info["hold"] > 0
    cmd = jnp.where(holding, 0.0, cmd)
    with jax.named_scope("physics"):
      d, sent, depth, grasp_force, wrist_torque = self._simulate(
          m, state.pipeline_state, cmd, info["sent"], info["door"])
    # A collision: a contact deeper than allowed. Only a start inside the envelope allows any
    # depth, and the margin closes behind the robot as it moves out (``envelope_depth``).
    allowed = info["envelope_depth"]
    collided = depth > jnp.where(allowed > 0, allowed + ENVELOPE_TOLERANCE, 0.0)
    finite = jnp.isfinite(d.qpos).all() & jnp.isfinite(d.qvel).all()
    # A world whose physics blew up keeps its last finite state and ends; it is reset by the
    # auto-reset wrapper and counted, so it never poisons the batch.
    d = warp_reads.keep_where(~finite, d, state.pipeline_state)
    rng, k_obs = jax.random.split(info["rng"])
    with jax.named_scope("observation"):
      obs, lidar_clean = self._observation(m, d, k_obs)
      obs = self._with_extras(obs, d, info["psi"])
    angle = d.qpos[ids.hinge_qpos]
    potential = rewards.pass_potential(d.qpos[ids.base_qpos], cfg.reward)
    # The robot's safety monitor would have stopped it here: the episode ends, unopened.
    stopped = jnp.zeros((), bool)
    if cfg.episode.force_stop > 0:
      stopped = stopped | (grasp_force > cfg.episode.force_stop)
    if cfg.episode.torque_stop > 0:
      stopped = stopped | (wrist_torque > cfg.episode.torque_stop)
    stopped = stopped & finite
    with jax.named_scope("reward"):
      terms = rewards.terms(
          angle=angle, prev_angle=info["prev_angle"], potential=potential,
          prev_potential=info["prev_potential"], lidar=lidar_clean, footprint=self._footprint,
          collided=collided, effort=obs[layout.OBS_SLICES["joint_effort"]],
          effort_limit=self._effort_limit, joint_pos=obs[layout.OBS_SLICES["joint_pos"]][self._limited_idx],
          joint_limit=self._limits, action=action, grasp_force=grasp_force,
          wrist_torque=wrist_torque, stopped=stopped,
          joint_acc=(d.qvel[ids.arm_dof] - state.pipeline_state.qvel[ids.arm_dof]) / cfg.control_dt,
          open_angle=cfg.episode.open_angle, cfg=cfg.reward)
      handed_over = jnp.zeros((), bool)
      if cfg.episode.pull_handover_angle > 0:
        handed_over = ((info["psi"][0] < 0) & (angle >= cfg.episode.pull_handover_angle)
                       & ~collided & ~stopped & finite & ~holding)
        terms["opening"] = terms["opening"] + jnp.where(handed_over,
                                                        cfg.episode.open_angle - angle, 0.0)
      reward = rewards.total(terms, cfg.reward)
    step = info["step"] + 1
    clear = rs.clear_width(info["width"], angle, xp=jnp)
    opened_now = (((clear >= cfg.episode.success_width) | handed_over) & ~collided & ~stopped
                  & ~info["success"])
    # Reaching the open angle starts the hold; it ends the episode ``hold_steps`` later.
    reached = ~holding & ((angle >= cfg.episode.open_angle) | handed_over)
    hold = jnp.where(holding, info["hold"] + 1, reached.astype(jnp.int32))
    terminated = (hold > cfg.hold_steps) | collided | stopped | ~finite
    truncated = (step >= cfg.episode.steps) & ~terminated
    reward = jnp.where(finite, reward, 0.0)
    obs = jnp.where(finite, obs, 0.0)
    new_info = {
        **info,
        "rng": rng,
        "step": step,
        "sent": sent,
        "prev_angle": angle,
        "prev_potential": potential,
        "envelope_depth": jnp.minimum(allowed, jnp.maximum(self._contact_depth(d), 0.0)),
        "success": (info["success"] | opened_now) & ~stopped,  # a stop is a fault: failed
        "hold": hold,
        "time_to_open": jnp.where(opened_now, step * cfg.control_dt, info["time_to_open"]),
        "truncation": truncated.astype(jnp.float32),
        "nonfinite": (~finite).astype(jnp.float32),
        **guard_info,
    }
    # (a Python branch: other runs trace the same program)
    if cfg.episode.collision_revokes_success:
      revoked = info["success"] & collided
      new_info["success"] = new_info["success"] & ~revoked
    # Keep keys that wrappers put in (brax's own training adds some); ours overwrite.
    metrics = {**state.metrics, **{f"reward/{k}": v for k, v in terms.items()}}
    metrics.update(self._status_metrics(d, new_info, collided, info["width"]))
    metrics["grasp_force"] = jnp.where(finite, grasp_force, 0.0)
    metrics["wrist_torque"] = jnp.where(finite, wrist_torque, 0.0)
    metrics["force_stop"] = stopped.astype(jnp.float32)
    # 1 on the step the door first counts as open, −1 on the step a collision or a stop takes
    # that back: summed over an episode, its success.
    metrics["opened"] = (opened_now.astype(jnp.float32)
                         - (info["success"] & ~new_info["success"]).astype(jnp.float32))
    metrics["handed_over"] = handed_over.astype(jnp.float32)
    done = (terminated | truncated).astype(jnp.float32)
    return state.replace(pipeline_state=d, obs=obs, reward=reward, done=done, metrics=metrics,
                         info=new_info)

  # ------------------------------------------------------------------ internals
  def _contact_depth(self, d) -> jax.Array:
    """The deepest penetration (m) of any contact of ``d``; negative when none touches."""
    return warp_reads.contact_depth(d, self._cfg.physics.worlds)

  def _status_metrics(self, d, info, collided, width):
    angle = d.qpos[self._ids.hinge_qpos]
    return {
        "door_angle": angle,
        "clear_width": rs.clear_width(width, angle, xp=jnp),
        "success": info["success"].astype(jnp.float32),
        "collision": jnp.asarray(collided, jnp.float32),
        "time_to_open": info["time_to_open"],
        "nonfinite": info["nonfinite"],
    }

  def _handle_body_fields(self, scene_cfg) -> dict:
    """Per handle type, the handle body's mass properties and ``body_invweight0`` as its own
    model has them. The last matters most: MuJoCo scales a constraint's softness by the
    bodies' inverse weights, so a weld to a light, jointed lever yields far more than one to a
    bar fixed on a 30 kg leaf (4 against 12 N·m at the wrist for the same push)."""
    hb = self._ids.handle_body
    fields = ("body_mass", "body_inertia", "body_ipos", "body_invweight0")
    rows = {f: [] for f in fields}
    for h in self._handles:
      own = scene.load_model(dataclasses.replace(scene_cfg, handle=h))
      for f in fields:
        rows[f].append(np.asarray(getattr(own, f)[hb], np.float32))
    return {f: jnp.asarray(np.stack(v)) for f, v in rows.items()}

  def _start_posture(self, psi, handle, posture, width):
    """Arm joint angles and grasp point in the base frame an episode starts from. A recorded
    posture comes from a door of the nearest recorded width: APF's ST1–ST3 leave the base
    near the doorway's centre line whatever the width, so the arm's posture at the handle
    depends on it (a 1.5 m door's posture on a 0.75 m door would start the base 0.2 m off
    the line, where APF never leaves it)."""
    side = (psi[1] < 0).astype(jnp.int32)
    q, ee = self._grasp_qpos_table[side], self._ee_in_base_table[side]
    if self._start_postures is None:
      return q, ee
    table_q, table_ee, table_w, counts = self._start_postures
    opening = jnp.argmin(jnp.abs(self._psi_table - psi).sum(-1))
    recorded = jnp.arange(table_w.shape[-1]) < counts[opening, handle]
    gap = jnp.where(recorded, jnp.abs(table_w[opening, handle] - width), jnp.inf)
    nearest = recorded & (gap <= gap.min() + 1e-4)
    # The (posture mod n)-th of the n postures recorded at the nearest width.
    pick = jnp.maximum(posture, 0) % jnp.sum(nearest)
    k = jnp.argmax(nearest & (jnp.cumsum(nearest) == pick + 1))
    use = jnp.asarray(posture) >= 0
    return (jnp.where(use, table_q[opening, handle, k], q),
            jnp.where(use, table_ee[opening, handle, k], ee))

  def _grasp_point(self, psi_y, handle):
    """Where the fingers hold the world's handle, in the handle body's frame."""
    table = jnp.stack([jnp.stack(scene.grasp_point_in_handle(h, psi_y)) for h in self._handles])
    return table[handle]

  def _world_model(self, width, psi, relpose, handle=0, door=None) -> mjx.Model:
    """The model of one world: its door width, opening type, handle type (an index into
    ``config.handles``), door dynamics (``door_model.FIELDS``) and grasp (see module doc)."""
    ids, m = self._ids, self._mjx_model
    px, py = psi[0], psi[1]
    if door is None:
      door = jnp.asarray(door_model.FIXED.as_tuple(), jnp.float32)
    dyn = dict(zip(door_model.FIELDS, door))
    lay = {k: jnp.stack(v) if isinstance(v, tuple) else v
           for k, v in scene.door_layout(width, px, py, areal_density=dyn["areal_density"]).items()}
    leaf_half = lay["leaf_half"]
    grasp_point = self._grasp_point(py, handle)
    changes = {
        "body_pos": m.body_pos.at[ids.door_body].set(lay["hinge"])
                    .at[ids.handle_body].set(lay["handle_pos"]),
        "body_ipos": m.body_ipos.at[ids.door_body].set(lay["leaf_pos"]),
        "body_mass": m.body_mass.at[ids.door_body].set(lay["leaf_mass"]),
        "body_inertia": m.body_inertia.at[ids.door_body].set(lay["leaf_inertia"]),
        "geom_pos": m.geom_pos.at[ids.leaf_geom].set(lay["leaf_pos"])
                    .at[ids.wall_left_geom].set(lay["wall_left"])
                    .at[ids.wall_right_geom].set(lay["wall_right"]),
        "geom_size": m.geom_size.at[ids.leaf_geom].set(leaf_half),
        "geom_rbound": m.geom_rbound.at[ids.leaf_geom].set(jnp.linalg.norm(leaf_half)),
        # (centre, half sizes): JAX's row of 6, Warp's (2, 3)
        "geom_aabb": m.geom_aabb.at[ids.leaf_geom].set(
            jnp.concatenate([jnp.zeros(3), leaf_half]).reshape(m.geom_aabb.shape[1:])),
        "site_pos": m.site_pos.at[ids.grasp_site].set(grasp_point),
        "jnt_axis": m.jnt_axis.at[ids.hinge_joint].set(jnp.stack([0.0, 0.0, px * py])),
        "eq_data": m.eq_data.at[ids.grasp_eq, 3:10].set(relpose),
        "dof_damping": m.dof_damping.at[ids.hinge_dof].set(dyn["hinge_damping"]),
        # Never 0: the model's friction row exists in every world (MJX's shapes are fixed).
        "dof_frictionloss": m.dof_frictionloss.at[ids.hinge_dof].set(
            jnp.maximum(dyn["hinge_friction"], 1e-3)),
    }
    if ids.handle_joint >= 0:
      changes["jnt_stiffness"] = m.jnt_stiffness.at[ids.handle_joint].set(dyn["handle_spring"])
    if self._mixed_handles:
      # A lever turns about −ψy·x, a knob about −x; a bar's joint is locked by its range.
      axis = jnp.where(self._is_lever[handle], jnp.stack([-py, 0.0, 0.0]),
                       jnp.asarray([-1.0, 0.0, 0.0]))
      changes["jnt_axis"] = changes["jnt_axis"].at[ids.handle_joint].set(axis)
      changes["jnt_range"] = m.jnt_range.at[ids.handle_joint].set(self._handle_range_table[handle])
      changes["dof_damping"] = changes["dof_damping"].at[ids.handle_dof].set(
          self._handle_damping_table[handle])
      for f, table in self._handle_body_tables.items():
        changes[f] = changes.get(f, getattr(m, f)).at[ids.handle_body].set(table[handle])
    elif ids.handle_joint >= 0 and self._handles[0] is HandleType.LEVER:
      changes["jnt_axis"] = changes["jnt_axis"].at[ids.handle_joint].set(
          jnp.stack([-py, 0.0, 0.0]))
    return m.tree_replace(changes)

  def _simulate(self, m, d, cmd, sent, door):
    """Physics substeps of one control period: the drivers ramp the (9,) command ``sent``
    towards ``cmd`` at the acceleration limits, the base's servo keeps it from slipping
    sideways, the door's closer pushes on the hinge.

    Also returns the deepest any contact penetrated (m; negative: none touched), the peak
    force (N) the grasp weld transmitted between hand and handle and the peak torque (N·m)
    it put on the wrist: what the wrist force/torque sensor would feel, less the gripper's
    own weight and inertia."""
    ids, cfg = self._ids, self._cfg
    dt = cfg.physics.timestep
    target = drive_limits.clip_to_limits(cmd, jnp)
    dyn = dict(zip(door_model.FIELDS, door))

    def substep(carry, _):
      d, sent, depth, peak, peak_torque = carry
      # Acceleration-limited commands, then world-frame base velocities with no lateral slip.
      sent = drive_limits.ramp(sent, target, dt, jnp)
      v, omega = sent[rs.ARM_DOF], sent[rs.ARM_DOF + 1]
      yaw = d.qpos[ids.base_qpos[2]]
      base_ctrl = jnp.stack([v * jnp.cos(yaw), v * jnp.sin(yaw), omega])
      ctrl = d.ctrl.at[ids.arm_act].set(sent[:rs.ARM_DOF]).at[ids.base_act].set(base_ctrl)
      closer = door_model.hinge_torque(d.qpos[ids.hinge_qpos], d.qvel[ids.hinge_dof],
                                       dyn["closer_moment"], dyn["closer_damping"], jnp)
      d = mjx.step(m, d.replace(ctrl=ctrl, qfrc_applied=d.qfrc_applied.at[ids.hinge_dof].set(closer)))
      depth = jnp.maximum(depth, self._contact_depth(d))
      force, torque = self._grasp_wrench(d)
      return (d, sent, depth, jnp.maximum(peak, jnp.linalg.norm(force)),
              jnp.maximum(peak_torque, jnp.linalg.norm(torque))), None

    zero = jnp.zeros(())
    (d, sent, depth, peak, peak_torque), _ = jax.lax.scan(
        substep, (d, sent, jnp.full((), -jnp.inf), zero, zero), None, length=cfg.substeps)
    return d, sent, depth, peak, peak_torque

  def _guarded(self, m, d, cmd, info):
    """The command (9,) after the onboard wrist guard, from the wrist reading and posture at
    the start of the period (as the robot reads them), and the guard's new memory."""
    ids = self._ids
    force, torque = self._grasp_wrench(d)
    wrench = self._hand_wrench(d, force, torque)
    jac = self._arm_jacobian(m, d)
    arm_cmd = cmd[:rs.ARM_DOF]
    if self._hand_actions:  # slowed by the guard's share, making up for the base as sent
      hand = arm_cmd
      arm_cmd = lambda share, base: self._hand_to_joints(d, jac, share * hand, base)
    arm, base, integral = wrist_guard.guard(
        wrench, jnp.linalg.norm(force), jnp.linalg.norm(torque), jac, d.qpos[ids.arm_qpos],
        arm_cmd, cmd[rs.ARM_DOF:], info["guard_integral"], info["arm_sent"], self._guard)
    return jnp.concatenate([arm, base]), {"guard_integral": integral, "arm_sent": arm}

  def _arm_jacobian(self, m, d):
    """The grasp point's Jacobian (6, 7) over the arm's joints, in the base frame."""
    ids = self._ids
    rb = d.xmat[ids.base_body]
    jacp, jacr = mjx.jac(m, d, d.site_xpos[ids.ee_site], ids.ee_body)
    return jnp.concatenate([rb.T @ jacp[ids.arm_dof].T, rb.T @ jacr[ids.arm_dof].T])

  def _hand_to_joints(self, d, jac, hand_cmd, base_cmd):
    """Joint velocities (7,) for a hand-space command (7,: door-frame twist, elbow speed)
    with the base commanded ``base_cmd`` (v, ω): ``onboard.hand_action.joint_command``."""
    ids, p = self._ids, self._ik
    rb = d.xmat[ids.base_body]
    ee_in_base = rb.T @ (d.site_xpos[ids.ee_site] - d.xpos[ids.base_body])
    twist = hand_action.arm_twist(hand_cmd[:6], d.qpos[ids.base_qpos[2]], base_cmd[0],
                                  base_cmd[1], ee_in_base, jnp)
    qd = wrist_guard.ik_solve(jac, twist, d.qpos[ids.arm_qpos], p)
    qd = qd + hand_action.elbow_motion(jac, hand_cmd[6], p.ik_damping, jnp)
    return hand_action.within_velocity_limits(qd, p.max_velocity, jnp)

  def _hand_wrench(self, d, force, torque):
    """The external wrench on the hand (6,): base frame, about the grasp point, from the
    grasp's ``force`` and sensor ``torque`` (``_grasp_wrench``), as ``apf.readings``
    derives it from the F/T sensor on the robot."""
    ids = self._ids
    ee = d.site_xpos[ids.ee_site]
    return wrist_guard.external_wrench(force, torque, ee - d.site_xpos[ids.ft_site],
                                       d.xmat[ids.base_body])

  def _grasp_wrench(self, d):
    """Force (N) the grasp weld transmits and the torque (N·m) it puts on the wrist sensor,
    in the world frame, from the weld's constraint rows of the step ``d`` came from.

    MuJoCo's weld has three rows of force and three of rotation, the latter in the gripper's
    frame and at half the torque (its rotational residual is half a quaternion's vector
    part). The sensor also feels the force's moment about it. Checked against MuJoCo C's
    wrist torque sensor in the tests."""
    ids = self._ids
    efc = warp_reads.weld_rows(d, ids.grasp_eq, ids.grasp_rows)
    force = efc[:3]
    rot = d.xmat[ids.gripper_body]
    weld_torque = 0.5 * ids.grasp_torquescale * (rot @ efc[3:])
    anchor = d.xpos[ids.gripper_body] + rot @ ids.grasp_anchor
    return force, weld_torque + jnp.cross(anchor - d.site_xpos[ids.ft_site], force)

  def _observation(self, m, d, key):
    """The 53 numbers of SPEC §4 (layout in ``mjxdoor.onboard.layout``), and clean LiDAR."""
    ids = self._ids
    q = d.qpos[ids.arm_qpos]
    qd = d.qvel[ids.arm_dof]
    effort = d.actuator_force[ids.arm_act] + d.qfrc_gravcomp[ids.arm_dof]
    rb = d.xmat[ids.base_body]
    ee_pos = rb.T @ (d.site_xpos[ids.ee_site] - d.xpos[ids.base_body])
    ee_rpy = spatial.mat_to_rpy(rb.T @ d.site_xmat[ids.ee_site], jnp)
    clean = self._lidar(m, d)
    noise = self._cfg.observation.lidar_noise_std * jax.random.normal(key, clean.shape)
    noisy = jnp.clip(clean + noise, 0.0, rs.LIDAR_MAX_RANGE)
    base = d.qpos[ids.base_qpos]
    base_pose = base.at[2].set(spatial.wrap_angle(base[2], jnp))
    base_vel = d.qvel[ids.base_dof]
    obs = jnp.concatenate(layout.in_order({
        "joint_pos": q, "joint_vel": qd, "joint_effort": effort,
        "ee_pose": jnp.concatenate([ee_pos, ee_rpy]), "lidar": noisy, "base_pose": base_pose,
        "base_vel": base_vel}))
    return obs, clean

  def _with_extras(self, obs, d, psi):
    """The observation with what the policy is told beyond the 53 readings
    (``layout.observation_fields``): the wrist's wrench at the end of the period, then the
    door's (ψx, ψy)."""
    extras = {}
    if self._cfg.observation.wrench:
      extras[layout.WRENCH_FIELD] = self._hand_wrench(d, *self._grasp_wrench(d))
    if self._cfg.observation.door_signs:
      extras[layout.DOOR_SIGNS_FIELD] = psi
    return jnp.concatenate([obs, *layout.in_order(extras)]) if extras else obs

  def _lidar(self, m, d):
    """Closest return per sector from ``mjx.ray`` against walls and door (noise-free)."""
    dist = self._lidar_beams(m, d)
    dist = jnp.where(dist < 0, rs.LIDAR_MAX_RANGE, dist)
    return lidar.sector_min(dist, self._beam_angles, xp=jnp)

  def _lidar_beams(self, m, d):
    """Range of every beam (m), −1 where a beam hits nothing."""
    ids = self._ids
    origin = d.site_xpos[ids.lidar_site]
    yaw = d.qpos[ids.base_qpos[2]]
    a = yaw + jnp.asarray(self._beam_angles)
    dirs = jnp.stack([jnp.cos(a), jnp.sin(a), jnp.zeros_like(a)], axis=-1)
    groups = tuple(int(g == scene.OBSTACLE_GROUP) for g in range(6))
    ray = functools.partial(mjx.ray, m, d, origin, geomgroup=groups)
    dist, _ = jax.vmap(ray)(dirs)
    return dist


class _Ids:
  """Indices into the model, resolved once."""

  def __init__(self, m: mujoco.MjModel):
    jnt = lambda n: m.joint(n).id
    idx = scene.JointIndex.of(m)
    self.base_qpos, self.base_dof = idx.base_qpos, idx.base_dof
    self.arm_qpos, self.arm_dof = idx.arm_qpos, idx.arm_dof
    self.arm_act, self.base_act = idx.arm_act, idx.base_act
    self.hinge_joint, self.hinge_qpos = idx.hinge_joint, idx.hinge_qpos
    self.hinge_dof = int(m.jnt_dofadr[idx.hinge_joint])
    try:
      self.handle_joint = jnt("handle_joint")
    except KeyError:
      self.handle_joint = -1
    self.handle_dof = int(m.jnt_dofadr[self.handle_joint]) if self.handle_joint >= 0 else -1
    self.base_body = m.body("base").id
    self.door_body = m.body("door").id
    self.handle_body = m.body("handle").id
    self.gripper_body = m.body("gripper").id
    self.leaf_geom = m.geom("leaf").id
    self.wall_left_geom = m.geom("wall_left").id
    self.wall_right_geom = m.geom("wall_right").id
    self.grasp_site = m.site("grasp_target").id
    self.ee_site = m.site("ee").id
    self.ee_body = int(m.site_bodyid[self.ee_site])
    self.lidar_site = m.site("lidar").id
    self.grasp_eq = m.eq("grasp").id
    self.grasp_force_rows = grasp_force_rows(m, self.grasp_eq)
    self.grasp_torque_rows = self.grasp_force_rows + 3
    self.grasp_rows = np.concatenate([self.grasp_force_rows, self.grasp_torque_rows])
    self.static_geoms = warp_reads.static_geoms(m)
    self.grasp_anchor = np.asarray(m.eq_data[self.grasp_eq, 0:3], np.float32)
    self.grasp_torquescale = float(m.eq_data[self.grasp_eq, 10])
    self.ft_site = m.site("ft").id


def grasp_force_rows(m: mujoco.MjModel, grasp_eq: int) -> np.ndarray:
  """The constraint rows of the grasp weld's translational force in MJX-JAX's ``efc_force``
  (MJX-Warp compacts its rows: ``warp_reads.weld_rows``).

  MJX lays out equality rows first, connects (3 rows each) then welds (6 each: 3 of force,
  3 of torque), for every equality of the model, active or not."""
  types = list(m.eq_type)
  if types[grasp_eq] != mujoco.mjtEq.mjEQ_WELD:
    raise ValueError("the grasp equality must be a weld")
  offset = 3 * types.count(mujoco.mjtEq.mjEQ_CONNECT)
  offset += 6 * sum(1 for t in types[:grasp_eq] if t == mujoco.mjtEq.mjEQ_WELD)
  return np.arange(offset, offset + 3)
