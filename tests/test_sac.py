"""SAC's math and learner: probe environments with known Q values, hand-checked losses."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents.sac import losses
from agents.sac.config import SACConfig, TrainConfig
from agents.sac.networks import sample_action
from agents.sac.train import Trainer
from envs.probes import ProbeEnv

SMALL_SAC = SACConfig(policy_hidden=(32, 32), q_encoder=32, q_hidden=(32, 32), batch_size=64,
                      actor_lr=1e-3, critic_lr=1e-3, alpha_lr=1e-3,
                      normalize_observations=False)
SMALL_TRAIN = TrainConfig(num_envs=16, updates_per_batch=4, replay_capacity=4096, min_replay=64,
                          iterations_per_chunk=50, eval_every=0, checkpoint_every=0)


def _train(env, sac=SMALL_SAC, train=SMALL_TRAIN, chunks=8, seed=0):
  trainer = Trainer(env, sac, train)
  ts = trainer.init(jax.random.PRNGKey(seed))
  history = []
  for _ in range(chunks):
    ts, stats = trainer.run_chunk(ts)
    history.append(jax.tree.map(np.asarray, stats))
  return trainer, ts, history


def _q(trainer, ts, obs, n=32, seed=1):
  actions = jax.random.uniform(jax.random.PRNGKey(seed), (n, 1), minval=-1, maxval=1)
  obs = jnp.broadcast_to(jnp.asarray(obs, jnp.float32), (n, 1))
  return np.asarray(trainer.q.apply(ts.q_params, obs, actions))  # (num_q, n)


def test_probe_constant_reward_learns_q_equal_one():
  trainer, ts, _ = _train(ProbeEnv("constant"))
  np.testing.assert_allclose(_q(trainer, ts, 0.0), 1.0, atol=0.05)


def test_probe_reward_equal_to_observation():
  trainer, ts, _ = _train(ProbeEnv("obs_reward"))
  np.testing.assert_allclose(_q(trainer, ts, 1.0), 1.0, atol=0.1)
  np.testing.assert_allclose(_q(trainer, ts, -1.0), -1.0, atol=0.1)


def test_probe_two_step_discount():
  sac = dataclasses.replace(SMALL_SAC, autotune_alpha=False, init_alpha=1e-4, discount=0.9)
  trainer, ts, _ = _train(ProbeEnv("two_step"), sac=sac, chunks=10)
  np.testing.assert_allclose(_q(trainer, ts, 0.0), 0.9, atol=0.07)
  np.testing.assert_allclose(_q(trainer, ts, 1.0), 1.0, atol=0.07)


def test_trainer_compiles_once():
  trainer, _, _ = _train(ProbeEnv("constant"), chunks=3)
  assert trainer.chunk_programs == 1  # one program: random warm-up and learning alike


def test_alpha_moves_toward_the_target_entropy():
  up = dataclasses.replace(SMALL_SAC, target_entropy=5.0, init_alpha=0.1)
  down = dataclasses.replace(SMALL_SAC, target_entropy=-20.0, init_alpha=0.1)
  _, ts_up, _ = _train(ProbeEnv("constant"), sac=up, chunks=2)
  _, ts_down, _ = _train(ProbeEnv("constant"), sac=down, chunks=2)
  assert float(jnp.exp(ts_up.log_alpha)) > 0.1 > float(jnp.exp(ts_down.log_alpha))


def test_losses_match_a_hand_computed_batch():
  """Two samples, linear 'networks' whose outputs are easy to compute by hand."""
  w_pol, w_q = 0.5, jnp.asarray([1.0, 2.0])  # policy mean = w·obs, log σ fixed; Q_i = w_i·(obs + a)
  policy_apply = lambda p, obs: (p * obs, jnp.full_like(obs, -1.0))
  q_apply = lambda p, obs, a: p[:, None] * (obs + a)[None, :, 0]
  batch = losses.Batch(obs=jnp.asarray([[1.0], [-1.0]]), action=jnp.asarray([[0.5], [0.2]]),
                       reward=jnp.asarray([1.0, 0.0]), next_obs=jnp.asarray([[2.0], [0.0]]),
                       not_terminal=jnp.asarray([1.0, 0.0]))
  key, alpha, gamma = jax.random.PRNGKey(0), 0.2, 0.9
  loss, _ = losses.critic_loss(w_q, w_q * 0.5, w_pol, alpha, batch, key,
                               policy_apply=policy_apply, q_apply=q_apply, discount=gamma)
  # By hand: sample a' the way the loss does, then the soft target and the squared errors.
  a_next, logp_next = sample_action(*policy_apply(w_pol, batch.next_obs), key)
  a_next, logp_next = np.asarray(a_next)[:, 0], np.asarray(logp_next)
  nobs = np.array([2.0, 0.0])
  target_q = np.minimum(0.5 * (nobs + a_next), 1.0 * (nobs + a_next))
  y = np.array([1.0, 0.0]) + gamma * np.array([1.0, 0.0]) * (target_q - alpha * logp_next)
  q = np.array([[1.0 * 1.5, 1.0 * -0.8], [2.0 * 1.5, 2.0 * -0.8]])
  expected = 0.5 * np.mean(np.sum((q - y[None]) ** 2, axis=0))
  assert float(loss) == pytest.approx(expected, rel=1e-5)
  # Actor: mean(α·log π − min Q) at reparameterised actions.
  a_loss, _ = losses.actor_loss(w_pol, w_q, alpha, batch.obs, key, policy_apply=policy_apply,
                                q_apply=q_apply)
  a, logp = sample_action(*policy_apply(w_pol, batch.obs), key)
  a, logp = np.asarray(a)[:, 0], np.asarray(logp)
  obs = np.array([1.0, -1.0])
  min_q = np.minimum(1.0 * (obs + a), 2.0 * (obs + a))
  assert float(a_loss) == pytest.approx(np.mean(alpha * logp - min_q), rel=1e-5)
  # α: the gradient raises log α when the entropy is below target.
  grad = jax.grad(lambda la: losses.alpha_loss(la, jnp.asarray([3.0, 3.0]), -1.0)[0])(0.0)
  assert float(grad) < 0


def test_caps_term_charges_the_deterministic_actions_change_and_pulls_it_smaller():
  """λ_T·‖tanh μ(s) − tanh μ(s')‖ on a linear policy."""
  policy_apply = lambda p, obs: (p * obs, jnp.full_like(obs, -1.0))
  q_apply = lambda p, obs, a: jnp.zeros((2, obs.shape[0]))
  obs, next_obs = jnp.asarray([[1.0], [-1.0]]), jnp.asarray([[2.0], [0.0]])
  key, w = jax.random.PRNGKey(0), 0.5
  base, _ = losses.actor_loss(w, None, 0.2, obs, key, policy_apply=policy_apply, q_apply=q_apply)
  loss, info = losses.actor_loss(w, None, 0.2, obs, key, policy_apply=policy_apply,
                                 q_apply=q_apply, next_obs=next_obs, temporal_smoothness=3.0)
  change = np.mean(np.abs(np.tanh(0.5 * np.array([1.0, -1.0])) - np.tanh(0.5 * np.array([2.0, 0.0]))))
  assert float(info["temporal_change"]) == pytest.approx(change, rel=1e-4)
  assert float(loss - base) == pytest.approx(3.0 * change, rel=1e-4)
  # Its gradient shrinks the policy's gain here: a smaller w moves the action less per step.
  grad = jax.grad(lambda p: losses.actor_loss(
      p, None, 0.2, obs, key, policy_apply=policy_apply, q_apply=q_apply, next_obs=next_obs,
      temporal_smoothness=3.0)[0] - losses.actor_loss(
      p, None, 0.2, obs, key, policy_apply=policy_apply, q_apply=q_apply)[0])(w)
  assert float(grad) > 0
  with pytest.raises(ValueError, match="temporal_smoothness"):
    SACConfig(temporal_smoothness=-1.0)


def test_squashed_gaussian_log_prob_matches_change_of_variables():
  mean, log_std = jnp.asarray([[0.3]]), jnp.asarray([[-0.5]])
  a, logp = sample_action(mean, log_std, jax.random.PRNGKey(3))
  u = np.arctanh(float(a[0, 0]))
  std = np.exp(-0.5)
  gauss = -0.5 * ((u - 0.3) / std) ** 2 - np.log(std) - 0.5 * np.log(2 * np.pi)
  assert float(logp[0]) == pytest.approx(gauss - np.log(1 - np.tanh(u) ** 2), rel=1e-4)


def test_layer_normed_critics_are_blind_to_a_layers_scale_and_still_learn_a_probe():
  """``sac.critic_layer_norm``: every Q layer's pre-activation is normalised, so scaling the
  encoder's weights and bias leaves Q unchanged (without it, Q changes); and the normalised
  critic still learns the constant-reward probe's Q = 1."""
  from agents.sac.networks import QEnsemble
  obs, act = jnp.linspace(-1, 1, 12).reshape(4, 3), jnp.linspace(-1, 1, 8).reshape(4, 2)
  for layer_norm, unchanged in ((True, True), (False, False)):
    q = QEnsemble(16, (16, 16), 2, layer_norm)
    params = q.init(jax.random.PRNGKey(0), obs, act)
    scaled = jax.tree_util.tree_map_with_path(
        lambda path, x: 3.0 * x if "encoder" == getattr(path[2], "key", None) else x, params)
    same = np.allclose(q.apply(params, obs, act), q.apply(scaled, obs, act), atol=1e-5)
    assert same == unchanged, layer_norm
  trainer, ts, _ = _train(ProbeEnv("constant"),
                          sac=dataclasses.replace(SMALL_SAC, critic_layer_norm=True), chunks=5)
  assert {"encoder_norm", "LayerNorm_0", "LayerNorm_1"} <= set(ts.q_params["params"]["q"])
  np.testing.assert_allclose(_q(trainer, ts, 0.0), 1.0, atol=0.05)
