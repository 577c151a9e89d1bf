"""The jitted, data-parallel SAC learner: collect with thousands of worlds, update in a scan.

``Trainer(env, sac, train)`` builds one training program, compiled once per run:
``run_chunk``, ``iterations_per_chunk`` times one parallel environment step then
``updates_per_batch`` gradient steps (random actions and no updates until the buffer holds
``min_replay`` transitions); evaluation is a second program (``agents.evaluate``). All run under ``shard_map`` over a 1-D mesh of every device (all
hosts after ``jax.distributed.initialize()``): environments and the replay buffer are split
across devices, parameters are replicated, gradients and observation statistics are averaged
with collectives. On one device the same code runs with a mesh of one.
"""
from __future__ import annotations

from functools import partial
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from agents.normalizer import RunningStats
from agents.replay import ReplayBuffer, Transition, check_fits
from agents.sac import losses
from agents.sac.config import SACConfig, TrainConfig
from agents.sac.networks import Policy, QEnsemble, sample_action
from envs.wrappers import VmapAutoReset
from mjxdoor import program_cache

AXIS = "data"


@flax.struct.dataclass
class TrainState:
  """Everything a run needs to continue exactly: changed only through ``.replace``."""

  policy_params: Any
  q_params: Any
  target_q_params: Any
  log_alpha: jax.Array
  policy_opt_state: Any
  q_opt_state: Any
  alpha_opt_state: Any
  normalizer: RunningStats
  env_state: Any
  buffer: ReplayBuffer
  rng: jax.Array
  env_steps: jax.Array
  grad_steps: jax.Array


def _shard_map(f, mesh, in_specs, out_specs):
  try:
    return jax.shard_map(f, mesh=mesh, in_specs=in_specs, out_specs=out_specs, check_vma=False)
  except (AttributeError, TypeError):  # older jax
    from jax.experimental.shard_map import shard_map
    return shard_map(f, mesh=mesh, in_specs=in_specs, out_specs=out_specs, check_rep=False)


class Trainer:
  """Builds the learner for ``env`` (a single-world brax ``Env``)."""

  def __init__(self, env, sac: SACConfig = SACConfig(), train: TrainConfig = TrainConfig(),
               devices=None):
    self.env, self.sac, self.cfg = env, sac, train
    self.devices = list(devices if devices is not None else jax.devices())
    n_dev = len(self.devices)
    for name, value in (("train.num_envs", train.num_envs), ("sac.batch_size", sac.batch_size),
                        ("train.replay_capacity", train.replay_capacity)):
      if value % n_dev:
        raise ValueError(f"{name}={value} must be divisible by the {n_dev} devices")
    check_fits(train.replay_capacity, env.observation_size, env.action_size, self.devices)
    self.mesh = Mesh(np.asarray(self.devices), (AXIS,))
    self.batched_env = VmapAutoReset(env)
    self.policy = Policy(env.action_size, sac.policy_hidden, sac.log_std_min, sac.log_std_max)
    self.q = QEnsemble(sac.q_encoder, sac.q_hidden, sac.num_q, sac.critic_layer_norm)
    clip = [optax.clip_by_global_norm(sac.grad_clip)] if sac.grad_clip else []
    self.policy_opt = optax.chain(*clip, optax.adam(sac.actor_lr))
    self.q_opt = optax.chain(*clip, optax.adam(sac.critic_lr))
    self.alpha_opt = optax.adam(sac.alpha_lr)
    self.target_entropy = (-float(env.action_size) if sac.target_entropy is None
                           else sac.target_entropy)
    self.local_envs = train.num_envs // n_dev
    self.local_batch = sac.batch_size // n_dev
    self.local_capacity = train.replay_capacity // n_dev
    self._chunk = None

  def __program_key__(self):
    """What this trainer's programs depend on (``mjxdoor.program_cache``): the environment,
    SAC's config, the batch layout and the devices. Not the run's schedule (evaluation,
    checkpoints, stopping, the seed), which acts between chunks: a run that changes only
    those loads the programs of the last one."""
    c = self.cfg
    return (self.env, self.sac, c.num_envs, c.updates_per_batch, c.replay_capacity,
            c.min_replay, c.iterations_per_chunk, self.devices)

  # ------------------------------------------------------------------ state and sharding
  def learner_state(self, rng) -> TrainState:
    """The networks, optimisers and normaliser of a fresh run; no environment or buffer."""
    k_pol, k_q = jax.random.split(jax.random.fold_in(rng, 0))
    obs0 = jnp.zeros((1, self.env.observation_size))
    act0 = jnp.zeros((1, self.env.action_size))
    policy_params = self.policy.init(k_pol, obs0)
    q_params = self.q.init(k_q, obs0, act0)
    log_alpha = jnp.asarray(np.log(self.sac.init_alpha), jnp.float32)
    return TrainState(
        policy_params=policy_params, q_params=q_params,
        target_q_params=jax.tree.map(jnp.copy, q_params),
        log_alpha=log_alpha, policy_opt_state=self.policy_opt.init(policy_params),
        q_opt_state=self.q_opt.init(q_params), alpha_opt_state=self.alpha_opt.init(log_alpha),
        normalizer=RunningStats.create(self.env.observation_size), env_state=None,
        buffer=None, rng=None, env_steps=None, grad_steps=None)

  def init(self, rng) -> TrainState:
    k_env, k_run = jax.random.split(jax.random.fold_in(rng, 1))
    env_state = program_cache.jit(self.batched_env.reset)(jax.random.split(k_env, self.cfg.num_envs))
    buffer = ReplayBuffer.create(self.cfg.replay_capacity, self.env.observation_size,
                                 self.env.action_size)
    state = self.learner_state(rng).replace(
        env_state=env_state, buffer=buffer, rng=k_run, env_steps=jnp.zeros((), jnp.int32),
        grad_steps=jnp.zeros((), jnp.int32))
    # Distinct buffers for every leaf: the compiled programs donate their input state.
    return self.place(jax.tree.map(jnp.copy, state))

  def specs(self, state: TrainState):
    """Partition specs: environments and buffer rows split over devices, the rest replicated."""
    rep = jax.tree.map(lambda _: P(), state)
    return rep.replace(env_state=jax.tree.map(lambda _: P(AXIS), state.env_state),
                       buffer=rep.buffer.replace(
                           data=jax.tree.map(lambda _: P(AXIS), state.buffer.data)))

  def place(self, state: TrainState) -> TrainState:
    """Lay ``state`` out over the mesh. Every process holds the same full values (same
    seeds), and each contributes the rows of its own devices: this also works when the
    mesh spans several hosts, where a plain ``device_put`` cannot reach remote devices."""
    shardings = jax.tree.map(lambda s: NamedSharding(self.mesh, s), self.specs(state))
    if jax.process_count() == 1:
      return jax.device_put(state, shardings)

    def to_global(x, sharding):
      host = np.asarray(x)
      return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])

    return jax.tree.map(to_global, state, shardings)

  def _local_buffer(self, buffer: ReplayBuffer) -> ReplayBuffer:
    # Inside shard_map each device sees its own rows: a ring of local capacity.
    return ReplayBuffer(data=buffer.data, insert=buffer.insert, size=buffer.size,
                        capacity=self.local_capacity)

  def _global_buffer(self, local: ReplayBuffer) -> ReplayBuffer:
    return ReplayBuffer(data=local.data, insert=local.insert, size=local.size,
                        capacity=self.cfg.replay_capacity)

  # ------------------------------------------------------------------ one iteration
  def _warm(self, ts: TrainState):
    """Whether the buffer holds ``min_replay`` transitions (over all devices) yet."""
    return ts.buffer.size * len(self.devices) >= self.cfg.min_replay

  def _collect(self, ts: TrainState, key):
    env_state = ts.env_state
    obs = env_state.obs
    key = jax.random.fold_in(key, jax.lax.axis_index(AXIS))
    k_random, k_policy = jax.random.split(key)
    # Uniform random actions until the buffer is warm, the policy's samples after.
    random_action = jax.random.uniform(k_random, (self.local_envs, self.env.action_size),
                                       minval=-1.0, maxval=1.0)
    mean, log_std = self.policy.apply(ts.policy_params, self._norm(ts.normalizer, obs))
    policy_action, _ = sample_action(mean, log_std, k_policy)
    action = jnp.where(self._warm(ts), policy_action, random_action)
    nxt = self.batched_env.step(env_state, action)
    truncated = nxt.info["truncation"]
    terminated = nxt.done * (1.0 - truncated)
    transition = Transition(obs=obs, action=action, reward=nxt.reward,
                            next_obs=nxt.info["final_obs"], terminated=terminated)
    buffer = self._local_buffer(ts.buffer).add(transition)
    normalizer = _merge_stats(ts.normalizer, obs)
    done = nxt.done
    metric = lambda name: nxt.metrics.get(name, jnp.zeros_like(done))
    stats = {
        "episodes": jax.lax.psum(jnp.sum(done), AXIS),
        "successes": jax.lax.psum(jnp.sum(done * metric("success")), AXIS),
        "time_to_open_sum": jax.lax.psum(
            jnp.sum(done * metric("success") * metric("time_to_open")), AXIS),
        "collisions": jax.lax.psum(jnp.sum(done * metric("collision")), AXIS),
        "nonfinite": jax.lax.psum(jnp.sum(metric("nonfinite")), AXIS),
        "reward": jax.lax.pmean(jnp.mean(nxt.reward), AXIS),
    }
    for k, v in nxt.metrics.items():
      if k.startswith("reward/"):
        stats[k] = jax.lax.pmean(jnp.mean(v), AXIS)
    ts = ts.replace(env_state=nxt, buffer=self._global_buffer(buffer), normalizer=normalizer,
                    env_steps=ts.env_steps + self.cfg.num_envs)
    return ts, stats

  def _update(self, ts: TrainState, key):
    sac = self.sac
    buffer = self._local_buffer(ts.buffer)
    dev_key = jax.random.fold_in(key, jax.lax.axis_index(AXIS))
    k_sample, k_critic, k_actor = jax.random.split(dev_key, 3)
    tr = buffer.sample(k_sample, self.local_batch)
    norm = partial(self._norm, ts.normalizer)
    batch = losses.Batch(obs=norm(tr.obs), action=tr.action, reward=tr.reward,
                         next_obs=norm(tr.next_obs), not_terminal=1.0 - tr.terminated)
    alpha = jnp.exp(ts.log_alpha)
    (_, c_info), q_grad = jax.value_and_grad(losses.critic_loss, has_aux=True)(
        ts.q_params, ts.target_q_params, ts.policy_params, alpha, batch, k_critic,
        policy_apply=self.policy.apply, q_apply=self.q.apply, discount=sac.discount,
        reward_scale=sac.reward_scale)
    q_grad = jax.lax.pmean(q_grad, AXIS)
    q_upd, q_opt_state = self.q_opt.update(q_grad, ts.q_opt_state, ts.q_params)
    q_params = optax.apply_updates(ts.q_params, q_upd)
    (_, a_info), p_grad = jax.value_and_grad(losses.actor_loss, has_aux=True)(
        ts.policy_params, q_params, alpha, batch.obs, k_actor, policy_apply=self.policy.apply,
        q_apply=self.q.apply, next_obs=batch.next_obs,
        temporal_smoothness=sac.temporal_smoothness)
    p_grad = jax.lax.pmean(p_grad, AXIS)
    p_upd, policy_opt_state = self.policy_opt.update(p_grad, ts.policy_opt_state,
                                                     ts.policy_params)
    policy_params = optax.apply_updates(ts.policy_params, p_upd)
    log_alpha, alpha_opt_state = ts.log_alpha, ts.alpha_opt_state
    if sac.autotune_alpha:
      (_, al_info), al_grad = jax.value_and_grad(losses.alpha_loss, has_aux=True)(
          ts.log_alpha, a_info["logp"], self.target_entropy)
      al_grad = jax.lax.pmean(al_grad, AXIS)
      al_upd, alpha_opt_state = self.alpha_opt.update(al_grad, ts.alpha_opt_state)
      log_alpha = optax.apply_updates(ts.log_alpha, al_upd)
    target = optax.incremental_update(q_params, ts.target_q_params, sac.tau)
    ts = ts.replace(policy_params=policy_params, q_params=q_params, target_q_params=target,
                    log_alpha=log_alpha, policy_opt_state=policy_opt_state,
                    q_opt_state=q_opt_state, alpha_opt_state=alpha_opt_state,
                    grad_steps=ts.grad_steps + 1)
    info = {k: jax.lax.pmean(v, AXIS) for k, v in {**c_info, **a_info}.items() if k != "logp"}
    info["alpha"] = jnp.exp(log_alpha)
    return ts, info

  def _iteration(self, ts: TrainState, _):
    rng, k_collect, k_update = jax.random.split(ts.rng, 3)
    ts, stats = self._collect(ts.replace(rng=rng), k_collect)
    keys = jax.random.split(k_update, self.cfg.updates_per_batch)

    def learn(ts):
      ts, info = jax.lax.scan(self._update, ts, keys)
      return ts, jax.tree.map(jnp.mean, info)

    def wait(ts):  # still collecting random transitions: no update, zero learner metrics
      shapes = jax.eval_shape(learn, ts)[1]
      return ts, jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), shapes)

    ts, info = jax.lax.cond(self._warm(ts), learn, wait, ts)
    return ts, {**stats, **info}

  # ------------------------------------------------------------------ compiled programs
  def _compile(self, body, ts: TrainState, length: int):
    specs = self.specs(ts)

    def run(ts):
      return jax.lax.scan(body, ts, None, length=length)

    mapped = _shard_map(run, self.mesh, in_specs=(specs,), out_specs=(specs, P()))
    return program_cache.jit(mapped, donate_argnums=0)

  def run_chunk(self, ts: TrainState) -> tuple[TrainState, dict]:
    """``iterations_per_chunk`` collect-and-update iterations; per-iteration stats stacked.

    The same program fills the buffer with random actions first (no updates until
    ``min_replay`` transitions are in), so a run compiles one program.
    """
    if self._chunk is None:
      self._chunk = self._compile(self._iteration, ts, self.cfg.iterations_per_chunk)
    return self._chunk(ts)

  @property
  def chunk_programs(self) -> int:
    """How many training-chunk programs this trainer has compiled (one per run)."""
    return 0 if self._chunk is None else self._chunk.programs

  def _norm(self, stats: RunningStats, obs):
    return stats.normalize(obs) if self.sac.normalize_observations else obs

  def policy_fn(self, ts: TrainState):
    """Deterministic ``obs -> tanh(μ)`` with the state's normaliser and policy (evaluation)."""
    params, stats = ts.policy_params, ts.normalizer

    def act(obs):
      mean, _ = self.policy.apply(params, self._norm(stats, obs))
      return jnp.tanh(mean)

    return act


def _merge_stats(stats: RunningStats, obs) -> RunningStats:
  """Running statistics over the observations of every device."""
  x = obs.reshape(-1, obs.shape[-1])
  n = jax.lax.psum(x.shape[0] * 1.0, AXIS)
  b_mean = jax.lax.psum(x.sum(0), AXIS) / n
  b_m2 = jax.lax.psum(((x - b_mean) ** 2).sum(0), AXIS)
  total = stats.count + n
  delta = b_mean - stats.mean
  return RunningStats(count=total, mean=stats.mean + delta * n / total,
                      m2=stats.m2 + b_m2 + delta ** 2 * stats.count * n / total)


