"""Hand-space actions (``env.action.space = "hand"``): the robot's numpy mapping, its jax twin
in training, the guard around it, and what it does to a door."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import wrist_guard as wg
from mjxdoor import robot_spec as rs
from mjxdoor import scene
from mjxdoor.onboard import hand_action, layout
from mjxdoor.onboard.apf import arm_model, rl_guard, workspace
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.readings import Readings, hand_state
from mjxdoor.onboard.apf.task import limit_acceleration
from mjxdoor import program_cache

CFG = APFConfig()
P = wg.GuardParams.of(CFG)


def _postures(n, seed):
  """Arm postures well inside the limits and away from the wrist's singularity."""
  rng = np.random.default_rng(seed)
  home = np.asarray(rs.HOME_QPOS)
  q = home + rng.uniform(-0.4, 0.4, (n, rs.ARM_DOF))
  return np.clip(q, arm_model.LOWER + 0.4, arm_model.UPPER - 0.4)  # no joint near its limit


def _door_twist(yaw, qd, v, omega, ee_in_base, jac):
  """The hand's twist in the door frame that arm (``qd``) and base (v, ω) give it together."""
  in_base = jac @ qd + workspace.base_twist_at(ee_in_base, v, omega)
  c, s = np.cos(yaw), np.sin(yaw)
  rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
  return np.concatenate([rz @ in_base[:3], rz @ in_base[3:]])


def test_the_hand_moves_as_commanded_while_the_base_moves():
  """The arm makes up for the base's motion: arm and base together give the hand the
  commanded door-frame twist (to within the IK's damping)."""
  rng = np.random.default_rng(0)
  for q in _postures(12, 1):
    f = arm_model.forward(q)
    yaw, v, omega = rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)
    twist = np.concatenate([rng.normal(0, 0.05, 3), rng.normal(0, 0.1, 3)])
    # Exactly what the arm is asked for: the twist less the base's share...
    arm = hand_action.arm_twist(twist, yaw, v, omega, f.ee_pos)
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    both = arm + workspace.base_twist_at(f.ee_pos, v, omega)
    np.testing.assert_allclose(np.concatenate([rz @ both[:3], rz @ both[3:]]), twist, atol=1e-12)
    # ...and, through the damped IK, nearly what the hand then does (APF's damping of 0.05
    # against the arm's smallest singular values, 0.13–0.3, costs up to ~13 % of a twist).
    qd = hand_action.joint_command(np.append(twist, 0.0), q, yaw, v, omega)
    got = _door_twist(yaw, qd, v, omega, f.ee_pos, f.jacobian)
    np.testing.assert_allclose(got, twist, atol=0.15 * np.abs(twist).max() + 2e-3)
    # Without the base's share the hand would be off by the base's own motion.
    alone = hand_action.joint_command(np.append(twist, 0.0), q, yaw, 0.0, 0.0)
    off = _door_twist(yaw, alone, v, omega, f.ee_pos, f.jacobian) - twist
    assert np.abs(off).max() > 0.05


def test_the_elbow_swings_without_moving_the_hand():
  for q in _postures(6, 2):
    f = arm_model.forward(q)
    qd = hand_action.joint_command(np.array([0, 0, 0, 0, 0, 0, 0.5]), q, 0.0, 0.0, 0.0)
    assert np.abs(qd).max() > 0.1  # the arm moves...
    assert np.abs(f.jacobian @ qd).max() < 0.02 * np.abs(qd).max()  # ...the hand does not


def test_a_fast_command_is_scaled_into_the_velocity_limits_not_clipped():
  q = _postures(1, 3)[0]
  slow = hand_action.joint_command(np.array([0.02, 0.01, 0, 0, 0, 0.02, 0]), q, 0.0, 0.0, 0.0)
  fast = hand_action.joint_command(np.array([2.0, 1.0, 0, 0, 0, 2.0, 0]), q, 0.0, 0.0, 0.0)
  limit = arm_model.MAX_VELOCITY * CFG.arm.joint_velocity_scale
  assert np.max(np.abs(fast) / limit) == pytest.approx(1.0)
  cos = fast @ slow / np.linalg.norm(fast) / np.linalg.norm(slow)
  assert cos > 0.99  # the same direction of motion, only slower


def test_bad_hand_commands_are_refused_by_name():
  q = _postures(1, 4)[0]
  with pytest.raises(ValueError, match="hand command must be 7 finite"):
    hand_action.joint_command(np.full(7, np.nan), q, 0.0, 0.0, 0.0)
  with pytest.raises(ValueError, match="hand command must be 7 finite"):
    hand_action.joint_command(np.zeros(9), q, 0.0, 0.0, 0.0)
  with pytest.raises(ValueError, match=r"unknown action\.space 'cartesian'"):
    envs.make("door_push_ccw", action={"space": "cartesian"})


def _jax_joint_command(jac, q, ee, yaw, hand, base):
  """What the training environment computes (``DoorEnv._hand_to_joints``), from arrays."""
  twist = hand_action.arm_twist(hand[:6], yaw, base[0], base[1], ee, jnp)
  qd = wg.ik_solve(jac, twist, q, P) + hand_action.elbow_motion(jac, hand[6], P.ik_damping, jnp)
  return hand_action.within_velocity_limits(qd, P.max_velocity, jnp)


def test_the_guard_around_a_hand_space_policy_matches_the_robots():
  """The guard slows the hand command by its share and the arm makes up for the base as
  the guard sends it (caps included), in training as on the robot."""
  rng = np.random.default_rng(5)
  robot_guard = rl_guard.PolicyGuard(CFG)
  f32 = lambda x: jnp.asarray(x, jnp.float32)
  sent, integral = np.zeros(7), jnp.zeros(6)
  for q in _postures(6, 6):
    force, torque = rng.normal(0, 30, 3), rng.normal(0, 4, 3)
    yaw = rng.uniform(-0.4, 0.4)
    r = Readings(q=q, qd=np.zeros(7), effort=np.zeros(7), force=force, torque=torque,
                 base_pose=np.array([-0.8, 0.1, yaw]), base_vel=np.zeros(3))
    action = np.concatenate([rng.normal(0, 0.1, 6), [rng.uniform(-0.3, 0.3)],
                             [rng.uniform(-1, 1), rng.uniform(-1, 1)]])
    arm = hand_action.policy_arm(layout.HAND_ACTIONS, action, q, yaw, CFG)
    want_qd, want_v, want_w = robot_guard(r, arm, action[7], action[8])
    h = hand_state(r)
    jac = f32(h.frames.jacobian)
    got_qd, got_base, integral = wg.guard(
        f32(h.wrench), f32(np.linalg.norm(force)), f32(np.linalg.norm(torque)), jac, f32(q),
        lambda share, base: _jax_joint_command(jac, f32(q), f32(h.frames.ee_pos), f32(yaw),
                                               share * f32(action[:7]), base),
        f32(action[7:]), integral, f32(sent), P)
    want_qd = limit_acceleration(sent, want_qd, CFG.guard.rl_guard_acceleration * CFG.control_dt)
    np.testing.assert_allclose(np.asarray(got_base), [want_v, want_w], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(got_qd), want_qd, rtol=2e-3, atol=3e-4)
    sent = want_qd
  unguarded = hand_action.sent_unguarded(arm, action[7], action[8])
  np.testing.assert_allclose(
      unguarded, hand_action.joint_command(action[:7], q, yaw, action[7], action[8], CFG))


@pytest.fixture(scope="module")
def hand_env():
  return envs.make("door_pull_ccw", action={"space": "hand"})


def test_the_environment_turns_hand_actions_into_the_robots_joint_velocities(hand_env):
  env = hand_env
  st = program_cache.jit(env.reset)(jax.random.PRNGKey(3))
  d = st.pipeline_state
  m = env._world_model(st.info["width"], st.info["psi"], st.info["relpose"], st.info["handle"])  # pylint: disable=protected-access
  q = np.asarray(d.qpos[env._ids.arm_qpos], float)  # pylint: disable=protected-access
  jac = env._arm_jacobian(m, d)  # pylint: disable=protected-access
  np.testing.assert_allclose(np.asarray(jac), arm_model.forward(q).jacobian, atol=1e-4)
  yaw = float(d.qpos[env._ids.base_qpos[2]])  # pylint: disable=protected-access
  hand, base = np.array([0.1, -0.05, 0.02, 0.1, -0.2, 0.3, 0.4]), np.array([-0.2, 0.3])
  got = env._hand_to_joints(d, jac, jnp.asarray(hand, jnp.float32), jnp.asarray(base, jnp.float32))  # pylint: disable=protected-access
  want = hand_action.joint_command(hand, q, yaw, *base)
  np.testing.assert_allclose(np.asarray(got), want, rtol=1e-3, atol=1e-4)
  np.testing.assert_allclose(np.asarray(env._action_scale), layout.HAND_ACTION_SCALE, rtol=1e-6)  # pylint: disable=protected-access


def test_following_the_leafs_arc_in_hand_space_pulls_a_door_open_gently(hand_env):
  """Why hand space: one constant command — the hand along the leaf's arc, turning with it —
  pulls the door open at the commanded rate with the wrist torque low, whatever the arm's
  posture (in joint space the same motion is a changing mix of seven joint speeds)."""
  env = hand_env
  st = program_cache.jit(lambda k: env.reset_to(k, 1.0, 0.0, env._psi_table[0]))(jax.random.PRNGKey(0))  # pylint: disable=protected-access
  step = program_cache.jit(env.step)
  psi = np.asarray(st.info["psi"])
  hinge = np.asarray(scene.door_layout(1.0, psi[0], psi[1])["hinge"], float)
  rate, periods = 0.25, 6
  spin = np.array([0.0, 0.0, psi[0] * psi[1] * rate])  # the hinge's axis is ψx·ψy·z
  torques = []
  for _ in range(periods):
    hand = np.asarray(st.pipeline_state.site_xpos[env._ids.ee_site])  # pylint: disable=protected-access
    twist = np.concatenate([np.cross(spin, hand - hinge), spin])
    action = np.concatenate([twist, [0.0, 0.0, 0.0]]) / np.asarray(env._action_scale)  # pylint: disable=protected-access
    st = step(st, jnp.asarray(action, jnp.float32))
    torques.append(float(st.metrics["wrist_torque"]))
  angle = float(st.metrics["door_angle"])
  assert 0.7 * rate * periods * env.dt < angle <= 1.05 * rate * periods * env.dt
  assert max(torques) < 3.0  # N·m; the onboard monitor's hard limit is 15
  assert float(st.done) == 0.0
