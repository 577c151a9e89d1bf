"""SAC losses as pure functions (SPEC §5): twin-Q critic, actor, entropy coefficient.

Each takes the network apply functions, so the math can be checked with hand-made networks.
Truncation is handled by the caller through ``not_terminal``: a transition cut by the time
limit bootstraps from its true next observation; only a real termination zeroes the target.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from agents.sac.networks import sample_action


class Batch(NamedTuple):
  obs: jax.Array          # (B, obs) normalised
  action: jax.Array       # (B, act) in [−1, 1]
  reward: jax.Array       # (B,)
  next_obs: jax.Array     # (B, obs) normalised; the true final observation at episode ends
  not_terminal: jax.Array  # (B,) 0 where the episode terminated (not where it was truncated)


def critic_loss(q_params, target_q_params, policy_params, alpha, batch: Batch, key, *,
                policy_apply: Callable, q_apply: Callable, discount: float,
                reward_scale: float = 1.0):
  """0.5·mean over the batch and ensemble of (Q_i(s, a) − y)², with the soft target
  y = r + γ·(1 − terminal)·(min_i Q̄_i(s', a') − α·log π(a'|s')), a' ~ π(s')."""
  mean, log_std = policy_apply(policy_params, batch.next_obs)
  next_action, next_logp = sample_action(mean, log_std, key)
  next_q = jnp.min(q_apply(target_q_params, batch.next_obs, next_action), axis=0)
  target = reward_scale * batch.reward + discount * batch.not_terminal * (
      next_q - alpha * next_logp)
  target = jax.lax.stop_gradient(target)
  q = q_apply(q_params, batch.obs, batch.action)  # (num_q, B)
  loss = 0.5 * jnp.mean(jnp.sum((q - target[None]) ** 2, axis=0))
  return loss, {"critic_loss": loss, "q_mean": jnp.mean(q), "target_mean": jnp.mean(target)}


def actor_loss(policy_params, q_params, alpha, obs, key, *, policy_apply: Callable,
               q_apply: Callable, next_obs=None, temporal_smoothness: float = 0.0):
  """mean(α·log π(a|s) − min_i Q_i(s, a)), a ~ π(s) reparameterised, plus CAPS's temporal
  term (Mysore et al., 2021) on the deterministic action tanh(μ):
  λ_T·‖tanh μ(s) − tanh μ(s')‖ (``temporal_smoothness``; ``next_obs`` needed). A penalty on
  the sampled actions' change mostly charges the exploration noise, which α keeps up; this
  charges the mean the robot will run."""
  mean, log_std = policy_apply(policy_params, obs)
  action, logp = sample_action(mean, log_std, key)
  q = jnp.min(q_apply(q_params, obs, action), axis=0)
  loss = jnp.mean(alpha * logp - q)
  info = {"actor_loss": loss, "entropy": -jnp.mean(logp), "logp": logp}
  if temporal_smoothness > 0:
    next_mean, _ = policy_apply(policy_params, next_obs)
    info["temporal_change"] = jnp.mean(_distance(jnp.tanh(mean), jnp.tanh(next_mean)))
    loss = loss + temporal_smoothness * info["temporal_change"]
  return loss, info


def _distance(a, b):
  """Euclidean distance over the last axis, with a gradient at 0 (CAPS's penalty is the
  distance, not its square: it keeps pulling when the change is already small)."""
  return jnp.sqrt(jnp.sum(jnp.square(a - b), axis=-1) + 1e-8)


def alpha_loss(log_alpha, logp, target_entropy: float):
  """mean(α·(−log π − H̄)): α grows when the entropy is below the target, shrinks above."""
  alpha = jnp.exp(log_alpha)
  loss = jnp.mean(alpha * jax.lax.stop_gradient(-logp - target_entropy))
  return loss, {"alpha_loss": loss, "alpha": alpha}
