"""SAC networks (SPEC §5): squashed-Gaussian policy and a vmapped twin-Q ensemble."""
from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


class Policy(nn.Module):
  """MLP trunk, then mean and log σ heads; actions are tanh(μ + σ·ε)."""

  action_size: int
  hidden: Sequence[int]
  log_std_min: float
  log_std_max: float

  @nn.compact
  def __call__(self, obs):
    x = obs
    for width in self.hidden:
      x = nn.relu(nn.Dense(width)(x))
    mean = nn.Dense(self.action_size, name="mean")(x)
    log_std = nn.Dense(self.action_size, name="log_std")(x)
    return mean, jnp.clip(log_std, self.log_std_min, self.log_std_max)


class QNetwork(nn.Module):
  """A state encoder, the action concatenated, hidden layers, one output. ``layer_norm``
  normalises every layer's pre-activation (encoder included), as large-batch off-policy
  critics do (FastTD3, BRO, SimBa): it keeps the critic's scale in check when many updates
  follow fast-changing targets."""

  encoder: int
  hidden: Sequence[int]
  layer_norm: bool = False

  def _layer(self, x, width, name=None):
    x = nn.Dense(width, name=name)(x)
    if self.layer_norm:
      x = nn.LayerNorm(name=None if name is None else f"{name}_norm")(x)
    return nn.relu(x)

  @nn.compact
  def __call__(self, obs, action):
    x = self._layer(obs, self.encoder, name="encoder")
    x = jnp.concatenate([x, action], axis=-1)
    for width in self.hidden:
      x = self._layer(x, width)
    return nn.Dense(1, name="out")(x)[..., 0]


class QEnsemble(nn.Module):
  """``num_q`` independent Q networks as one module: params stacked on axis 0 (sbx style)."""

  encoder: int
  hidden: Sequence[int]
  num_q: int = 2
  layer_norm: bool = False

  @nn.compact
  def __call__(self, obs, action):
    ensemble = nn.vmap(QNetwork, variable_axes={"params": 0}, split_rngs={"params": True},
                       in_axes=None, out_axes=0, axis_size=self.num_q)
    return ensemble(self.encoder, self.hidden, self.layer_norm, name="q")(obs, action)


def sample_action(mean, log_std, key):
  """Squashed-Gaussian sample and its log-probability (with the tanh correction)."""
  std = jnp.exp(log_std)
  pre = mean + std * jax.random.normal(key, mean.shape)
  action = jnp.tanh(pre)
  gauss = -0.5 * (((pre - mean) / std) ** 2 + 2 * log_std + jnp.log(2 * jnp.pi))
  # log(1 − tanh(u)²) written stably: 2·(log 2 − u − softplus(−2u)).
  correction = 2.0 * (jnp.log(2.0) - pre - jax.nn.softplus(-2.0 * pre))
  return action, jnp.sum(gauss - correction, axis=-1)


def deterministic_action(mean):
  """Evaluation action: tanh(μ)."""
  return jnp.tanh(mean)
