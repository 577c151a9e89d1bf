"""Proof the task can be done: the scripted opener succeeds on Push-CCW at 0.75, 1.0, 1.25 m."""
import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs import scripted
from mjxdoor import program_cache

WIDTHS = (0.75, 1.0, 1.25)


def test_scripted_opener_opens_push_ccw_doors():
  env = envs.make("door_push_ccw")
  policy = scripted.make_policy(env)
  n = len(WIDTHS)
  run = program_cache.jit(jax.vmap(lambda k, w, y, p: scripted.rollout(env, policy, k, w, y, p, 80)))
  states = run(jax.random.split(jax.random.PRNGKey(0), n), jnp.asarray(WIDTHS), jnp.zeros(n),
               jnp.tile(jnp.asarray([1.0, 1.0]), (n, 1)))
  success = np.asarray(states.metrics["success"])[:, -1]
  collided = np.asarray(states.metrics["collision"]).max(axis=1)
  clear = np.asarray(states.metrics["clear_width"]).max(axis=1)
  assert collided.tolist() == [0.0] * n, f"collisions: {collided}"
  assert success.tolist() == [1.0] * n, f"clear widths reached: {clear}"
  assert np.all(clear >= env.config.episode.success_width)
  times = np.asarray(states.metrics["time_to_open"])[:, -1]
  assert np.all((times > 0) & (times <= 16.0)), times
