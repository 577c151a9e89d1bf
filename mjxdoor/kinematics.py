"""Kinematics on MuJoCo C models: frames relative to the base and damped-least-squares IK."""
from __future__ import annotations

import mujoco
import numpy as np

from mjxdoor import scene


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
