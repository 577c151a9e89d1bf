"""Kinematics on MuJoCo C models: frames relative to the base and damped-least-squares IK."""
from __future__ import annotations

import functools

import mujoco
import numpy as np

from mjxdoor import robot_spec as rs
from mjxdoor import scene
from mjxdoor.onboard import spatial


def site_in_base(m: mujoco.MjModel, d: mujoco.MjData, site: str = "ee"):
  """Position (3,) and rotation (3, 3) of ``site`` in the mobile base's frame."""
  b = m.body("base").id
  s = m.site(site).id
  rb = d.xmat[b].reshape(3, 3)
  return rb.T @ (d.site_xpos[s] - d.xpos[b]), rb.T @ d.site_xmat[s].reshape(3, 3)


def arm_ik(m: mujoco.MjModel, target_pos, target_mat, q0, site: str = "ee", iters: int = 200,
           damping: float = 1e-2, tol: float = 1e-6) -> np.ndarray:
  """Arm joint angles that put ``site`` at a pose given in the base frame (base at rest).

  Damped least squares on the 7 arm joints; raises if it does not converge, since a start
  posture that misses its target would silently shift every episode.
  """
  d = mujoco.MjData(m)
  qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in scene.ARM_JOINTS])
  dadr = np.array([m.jnt_dofadr[m.joint(j).id] for j in scene.ARM_JOINTS])
  d.qpos[qadr] = q0
  jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
  sid = m.site(site).id
  for _ in range(iters):
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    pos, mat = site_in_base(m, d, site)
    err_p = target_pos - pos
    err_r = 0.5 * sum(np.cross(mat[:, i], target_mat[:, i]) for i in range(3))
    err = np.concatenate([err_p, err_r])
    if np.linalg.norm(err) < tol:
      return d.qpos[qadr].copy()
    mujoco.mj_jacSite(m, d, jacp, jacr, sid)
    rb = d.xmat[m.body("base").id].reshape(3, 3)
    jac = np.vstack([rb.T @ jacp[:, dadr], rb.T @ jacr[:, dadr]])
    dq = jac.T @ np.linalg.solve(jac @ jac.T + damping ** 2 * np.eye(6), err)
    d.qpos[qadr] += dq
  raise RuntimeError(f"arm IK did not converge: residual {np.linalg.norm(err):.2e}")


@functools.lru_cache(maxsize=None)
def grasp_posture(handle_height: float, lateral: float):
  """Arm posture holding the grasp point level, pointing forward, at ``handle_height`` and
  ``lateral`` metres left of the base's centre line, as far ahead as the home posture.
  Returns (7 joint angles, grasp point in the base frame)."""
  m = scene.load_model(scene.SceneConfig(base_pose=(0.0, 0.0, 0.0), finger_joints=False))
  d = mujoco.MjData(m)
  mujoco.mj_resetDataKeyframe(m, d, 0)
  mujoco.mj_kinematics(m, d)
  home_pos, _ = site_in_base(m, d)
  target = np.array([home_pos[0], lateral, handle_height])
  q = arm_ik(m, target, np.eye(3), np.array(rs.HOME_QPOS))
  return q, target


def ee_in_base(arm_qs) -> np.ndarray:
  """Positions (N, 3) in the base frame of the ``ee`` site (the grasp point) for arm postures
  (N, 7)."""
  m = scene.load_model(scene.SceneConfig(base_pose=(0.0, 0.0, 0.0), finger_joints=False))
  d = mujoco.MjData(m)
  qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in scene.ARM_JOINTS])
  out = []
  for q in np.asarray(arm_qs, float).reshape(-1, 7):
    d.qpos[qadr] = q
    mujoco.mj_kinematics(m, d)
    out.append(site_in_base(m, d)[0])
  return np.array(out).reshape(-1, 3)


def place_for_grasp(m: mujoco.MjModel, d: mujoco.MjData, yaw: float, psi_y: int,
                    handle_height: float = rs.HANDLE_HEIGHT) -> None:
  """The ST4 start: arm in its grasp posture (hand on the latch side of the base), base at
  ``yaw`` placed so the grasp point is on the handle, weld holding the hand where it is."""
  q, ee = grasp_posture(handle_height, -psi_y * rs.GRASP_LATERAL_OFFSET)
  base_q, arm_q = ([m.jnt_qposadr[m.joint(j).id] for j in js]
                   for js in (scene.BASE_JOINTS, scene.ARM_JOINTS))
  d.qpos[arm_q] = q
  mujoco.mj_kinematics(m, d)
  target = d.site_xpos[m.site("grasp_target").id]
  c, s = np.cos(yaw), np.sin(yaw)
  d.qpos[base_q] = [target[0] - (c * ee[0] - s * ee[1]), target[1] - (s * ee[0] + c * ee[1]), yaw]
  mujoco.mj_kinematics(m, d)
  h, g, eq = m.body("handle").id, m.body("gripper").id, m.eq("grasp").id
  xq = lambda b: (d.xpos[b], d.xmat[b].reshape(3, 3), d.xquat[b])
  m.eq_data[eq, 3:10] = spatial.weld_relpose(*xq(h), *xq(g), m.eq_data[eq, 0:3])
  mujoco.mj_forward(m, d)
