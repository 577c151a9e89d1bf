"""Batched auto-reset that redraws the door at every reset.

brax's ``AutoResetWrapper`` restores each world's *first* state, so a world would keep the
door width of its first episode for the whole run. Here a finished world is reset with a
fresh key, so width, yaw and opening type are drawn anew every episode. The true final
observation is kept in ``info["final_obs"]`` for the critic's truncation bootstrap.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State, Wrapper

from envs import warp_reads


class VmapAutoReset(Wrapper):
  """Vectorises ``env`` over a leading batch axis and resets finished worlds afresh."""

  def __init__(self, env: Env):
    super().__init__(env)
    self._reset = jax.vmap(env.reset)
    self._step = jax.vmap(env.step)

  def reset(self, rng: jax.Array) -> State:
    """``rng``: (num_envs, 2) keys, one per world."""
    state = self._reset(rng)
    state.info["final_obs"] = state.obs
    state.info["episodes"] = jnp.zeros(rng.shape[0], jnp.int32)
    return state

  def step(self, state: State, action: jax.Array) -> State:
    episodes = state.info["episodes"]
    inner = {k: v for k, v in state.info.items() if k not in ("final_obs", "episodes")}
    state = self._step(state.replace(info=inner), action)
    done = state.done > 0
    keys = jax.vmap(lambda k: jax.random.split(k)[0])(state.info["rng"])
    fresh = self._reset(keys)

    def pick(new, old):
      mask = done.reshape(done.shape + (1,) * (new.ndim - 1))
      return jnp.where(mask, new, old)

    info = dict(state.info)
    info.update({k: pick(fresh.info[k], info[k]) for k in fresh.info})
    # Keep the last step's truncation flag: the learner needs it with this transition.
    info["truncation"] = state.info["truncation"]
    info["final_obs"] = state.obs
    info["episodes"] = episodes + done.astype(jnp.int32)
    return state.replace(
        pipeline_state=warp_reads.where_worlds(done, fresh.pipeline_state, state.pipeline_state),
        obs=pick(fresh.obs, state.obs), info=info)
