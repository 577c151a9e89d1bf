"""Tiny environments with known answers, for testing learners (brax ``Env`` interface).

Registered as ``probe_constant``, ``probe_obs_reward``, ``probe_two_step`` and ``probe_reach``
(see ``envs.registry``); they compile in seconds, so the whole training pipeline can be
tested on them.
"""
import jax
import jax.numpy as jnp
from brax.envs.base import Env, State


class ProbeEnv(Env):
  """``kind``: 'constant' (one step, reward +1: Q = 1), 'obs_reward' (one step, obs ±1,
  reward = obs: Q(s) = s), 'two_step' (reward 0 then +1: Q(s0) = γ), or 'reach' (a 1-D point
  to steer to the origin within 20 steps; reward −|x|, a small continuous-control task)."""

  KINDS = ("constant", "obs_reward", "two_step", "reach")

  def __init__(self, kind: str, episode_steps: int = 20):
    if kind not in self.KINDS:
      raise ValueError(f"unknown probe {kind!r}; choose one of {self.KINDS}")
    self.kind = kind
    self.episode_steps = episode_steps

  @property
  def observation_size(self):
    return 1

  @property
  def action_size(self):
    return 1

  @property
  def backend(self):
    return "jax"

  def reset(self, rng):
    rng, k = jax.random.split(rng)
    if self.kind == "obs_reward":
      obs = jnp.where(jax.random.bernoulli(k), 1.0, -1.0)[None]
    elif self.kind == "reach":
      obs = jax.random.uniform(k, (1,), minval=-1.0, maxval=1.0)
    else:
      obs = jnp.zeros(1)
    info = {"rng": rng, "step": jnp.zeros((), jnp.int32), "truncation": jnp.zeros(())}
    return State(pipeline_state=None, obs=obs, reward=jnp.zeros(()), done=jnp.zeros(()),
                 metrics={}, info=info)

  def step(self, state, action):
    step = state.info["step"] + 1
    truncation = jnp.zeros(())
    if self.kind == "constant":
      reward, done, obs = jnp.ones(()), jnp.ones(()), state.obs
    elif self.kind == "obs_reward":
      reward, done, obs = state.obs[0], jnp.ones(()), state.obs
    elif self.kind == "two_step":
      reward = jnp.where(step >= 2, 1.0, 0.0)
      done = (step >= 2).astype(jnp.float32)
      obs = jnp.ones(1)
    else:  # reach: x' = x + 0.2·a, reward −|x'|, truncated at 20 steps
      obs = jnp.clip(state.obs + 0.2 * action, -2.0, 2.0)
      reward = -jnp.abs(obs[0])
      truncation = (step >= self.episode_steps).astype(jnp.float32)
      done = truncation
    info = {**state.info, "step": step, "truncation": truncation}
    return state.replace(obs=obs, reward=reward, done=done, info=info)
