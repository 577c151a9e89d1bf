"""Running mean and variance of observations; part of the policy and exported with it."""
from __future__ import annotations

import flax.struct
import jax.numpy as jnp

STD_EPS = 1e-6
CLIP = 10.0


@flax.struct.dataclass
class RunningStats:
  count: jnp.ndarray
  mean: jnp.ndarray
  m2: jnp.ndarray  # sum of squared deviations

  @classmethod
  def create(cls, size: int) -> "RunningStats":
    return cls(count=jnp.zeros(()), mean=jnp.zeros(size), m2=jnp.zeros(size))

  def update(self, batch) -> "RunningStats":
    """Merge a batch (..., size) with Chan's parallel formula."""
    x = batch.reshape(-1, batch.shape[-1])
    n = x.shape[0]
    b_mean = x.mean(0)
    b_m2 = ((x - b_mean) ** 2).sum(0)
    total = self.count + n
    delta = b_mean - self.mean
    mean = self.mean + delta * n / total
    m2 = self.m2 + b_m2 + delta ** 2 * self.count * n / total
    return RunningStats(count=total, mean=mean, m2=m2)

  @property
  def std(self):
    var = jnp.where(self.count > 1, self.m2 / jnp.maximum(self.count - 1, 1), 1.0)
    return jnp.sqrt(var) + STD_EPS

  def normalize(self, obs):
    return jnp.clip((obs - self.mean) / self.std, -CLIP, CLIP)
