"""A scripted ST4 controller (no learning) that opens a push door: proof the task can be done.

Structure of SPEC §6, in jax: a base planner picks (v, ω) — centre on the doorway, advance
only as far as the opening leaf allows; the hand's desired twist is the handle's twist for a
chosen door opening rate; the arm takes what the base does not,
Ẋ_ee,ws = Ẋ_ee,pos − Ẋ_mb, through damped least squares on the arm Jacobian, with a
null-space pull toward the grasp posture.
"""
from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from mujoco.mjx._src import support

from envs import warp_reads
from mjxdoor import robot_spec as rs
from mjxdoor import scene
from mjxdoor.onboard import layout, spatial


@dataclass(frozen=True)
class ScriptedConfig:
  open_rate: float = 0.35
  """Door opening rate asked of the hand (rad/s)."""
  target_angle: float = 1.62
  """Stop opening here (rad); the episode ends at π/2."""
  first_push: float = 0.5
  """Door angle (rad) opened before the base moves onto the doorway's centre line."""
  side_margin: float = 0.05
  """Lateral clearance (m) kept between the base and a jamb or the leaf."""
  lookahead: float = 0.35
  """Pure-pursuit look-ahead (m) for centring the base on the doorway."""
  base_gain: float = 1.2
  heading_gain: float = 2.0
  posture_gain: float = 0.5
  damping: float = 0.05


def make_policy(env, cfg: ScriptedConfig = ScriptedConfig()):
  """Returns ``policy(state) -> action`` for one world (vmap it for a batch)."""
  ids = env._ids  # pylint: disable=protected-access
  scale = jnp.asarray(layout.ACTION_SCALE)
  postures = env._grasp_qpos_table  # pylint: disable=protected-access
  half = rs.ROBOT_WIDTH / 2

  def base_command(width, angle, base):
    """Turn, drive, turn to a goal on the doorway's centre line, as far as the leaf allows."""
    x, y, yaw = base[0], base[1], base[2]
    # The leaf, hinged at a jamb, swings into the strip the base needs at x ≈ c·tan θ.
    c = width / 2 - half - cfg.side_margin - rs.DOOR_THICKNESS
    front_open = jnp.where(c > 0, c * jnp.tan(jnp.clip(angle, 0.0, 1.5)) - 0.05, -1.0)
    wall_face = -rs.WALL_THICKNESS / 2 - cfg.side_margin
    centred = (jnp.abs(y) < jnp.maximum(c, 0.0) + 0.02) & (jnp.abs(yaw) < 0.1)
    # A narrow door leaves the base no room beside the leaf: once it is nearly open, the
    # centred base may put its front between the jambs to lend the arm reach.
    between_jambs = jnp.where(angle > 1.35, -0.01, wall_face)
    front_max = jnp.where(centred, jnp.clip(front_open, between_jambs, 0.6), wall_face)
    # While turning, the base's front corners reach ahead of its front edge.
    x_goal = front_max - rs.BASE_LENGTH_FRONT - jnp.where(centred, 0.0, 0.12)
    e = jnp.stack([x_goal - x, -y])
    dist = jnp.linalg.norm(e)
    bearing = jnp.arctan2(e[1], e[0])
    backwards = e[0] < 0
    bearing = jnp.where(backwards, spatial.wrap_angle(bearing + jnp.pi, jnp), bearing)
    far = dist > 0.03
    heading = jnp.where(far & (jnp.abs(e[1]) > 0.02), bearing, 0.0)
    err = spatial.wrap_angle(heading - yaw, jnp)
    omega = jnp.clip(cfg.heading_gain * err, -0.8, 0.8)
    speed = cfg.base_gain * dist * jnp.clip(jnp.cos(err), 0.0, 1.0) * (jnp.abs(err) < 0.25)
    v = jnp.clip(jnp.where(backwards, -speed, speed), -0.25, 0.25) * far
    return jnp.stack([v, omega]), centred

  def policy(state):
    d = state.pipeline_state
    width, psi = state.info["width"], state.info["psi"]
    m = env._world_model(width, psi, state.info["relpose"])  # pylint: disable=protected-access
    angle = d.qpos[ids.hinge_qpos]
    base = d.qpos[ids.base_qpos]
    hinge = jnp.stack(scene.door_layout(width, psi[0], psi[1])["hinge"])
    rot = psi[0] * psi[1]
    u_base, centred = base_command(width, angle, base)
    # Open a little from where the robot stands, then only once the base is centred.
    opening = (angle < cfg.target_angle) & (centred | (angle < cfg.first_push))
    rate = jnp.where(opening, cfg.open_rate, 0.0)
    p = d.site_xpos[ids.ee_site]
    r = p - hinge
    twist = jnp.concatenate([rate * rot * jnp.stack([-r[1], r[0], 0.0]),
                             jnp.stack([0.0, 0.0, rate * rot])])
    jacp, jacr = support.jac(m, d, p, ids.gripper_body)
    jac = jnp.concatenate([jacp.T, jacr.T])  # (6, nv)
    yaw = base[2]
    diff_drive = jnp.asarray([[0.0, 0.0], [0.0, 0.0], [0.0, 1.0]]).at[0, 0].set(
        jnp.cos(yaw)).at[1, 0].set(jnp.sin(yaw))
    base_twist = jac[:, ids.base_dof] @ diff_drive @ u_base
    j_arm = jac[:, ids.arm_dof]
    lam = cfg.damping ** 2 * jnp.eye(6)
    pinv = j_arm.T @ jnp.linalg.inv(j_arm @ j_arm.T + lam)
    q = d.qpos[ids.arm_qpos]
    q_home = postures[(psi[1] < 0).astype(jnp.int32)]
    posture = -cfg.posture_gain * spatial.wrap_angle(q - q_home, jnp)
    qd = pinv @ (twist - base_twist) + (jnp.eye(rs.ARM_DOF) - pinv @ j_arm) @ posture
    return jnp.clip(jnp.concatenate([qd, u_base]) / scale, -1.0, 1.0)

  return policy


def rollout(env, policy, rng, width, yaw, psi, steps: int):
  """Run ``policy`` from ``reset_to(width, yaw, psi)`` for ``steps``; returns the states."""
  state = env.reset_to(rng, width, yaw, psi)

  def body(s, _):
    nxt = env.step(s, policy(s))
    # Freeze once done so the trajectory's last entries show how the episode ended.
    nxt = warp_reads.merge_states(s.done > 0, s, nxt, batched=False)
    return nxt, nxt

  _, states = jax.lax.scan(body, state, None, length=steps)
  return states
