"""A replay buffer that lives on the accelerator: a ring-buffer pytree.

Inserts write only the new rows (``.at[idx].set`` inside jit, the buffer a loop carry, so XLA
updates it in place); sampling gathers a batch. On several devices each device holds its own
ring of its own environments (see ``agents.sac.train``).
"""
from __future__ import annotations

from typing import NamedTuple

import flax.struct
import jax
import jax.numpy as jnp


class Transition(NamedTuple):
  obs: jax.Array
  action: jax.Array
  reward: jax.Array
  next_obs: jax.Array
  terminated: jax.Array  # 1.0 only for a real termination, never for a time-limit truncation


@flax.struct.dataclass
class ReplayBuffer:
  data: Transition
  insert: jax.Array
  size: jax.Array
  capacity: int = flax.struct.field(pytree_node=False)

  @classmethod
  def create(cls, capacity: int, obs_size: int, action_size: int) -> "ReplayBuffer":
    if capacity < 1:
      raise ValueError(f"replay capacity must be >= 1, got {capacity}")
    data = Transition(
        obs=jnp.zeros((capacity, obs_size)), action=jnp.zeros((capacity, action_size)),
        reward=jnp.zeros(capacity), next_obs=jnp.zeros((capacity, obs_size)),
        terminated=jnp.zeros(capacity))
    return cls(data=data, insert=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32),
               capacity=capacity)

  def add(self, batch: Transition) -> "ReplayBuffer":
    n = batch.reward.shape[0]
    idx = (self.insert + jnp.arange(n)) % self.capacity
    data = jax.tree.map(lambda d, x: d.at[idx].set(x.astype(d.dtype)), self.data, batch)
    return self.replace(data=data, insert=(self.insert + n) % self.capacity,
                        size=jnp.minimum(self.size + n, self.capacity))

  def sample(self, key, batch_size: int) -> Transition:
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(self.size, 1))
    return jax.tree.map(lambda d: d[idx], self.data)


def bytes_per_transition(obs_size: int, action_size: int) -> int:
  return 4 * (2 * obs_size + action_size + 2)


def check_fits(capacity: int, obs_size: int, action_size: int, devices) -> None:
  """Raise before training if the buffer would not fit in device memory (with headroom)."""
  need = capacity * bytes_per_transition(obs_size, action_size)
  for dev in devices:
    if dev.process_index != jax.process_index():
      continue  # another host's device: that host checks it
    stats = dev.memory_stats() if hasattr(dev, "memory_stats") else None
    limit = (stats or {}).get("bytes_limit")
    if limit is None:  # CPU: the host's physical memory
      import os
      limit = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    per_device = need / len(devices)
    if per_device > 0.5 * limit:
      raise ValueError(
          f"replay buffer of {capacity:,} transitions needs {per_device / 2**30:.2f} GiB per "
          f"device, over half of {dev}'s {limit / 2**30:.1f} GiB; lower train.replay_capacity")
