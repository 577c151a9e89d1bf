"""Behaviour cloning of the scripted opener into the SAC policy network.

A policy of exactly the exported shape that already opens doors, without a GPU: it exercises
export → onboard runtime → MuJoCo C robot → sim-to-sim with real successes, and can seed SAC.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax

from agents.normalizer import RunningStats
from agents.sac.config import SACConfig
from agents.sac.networks import Policy
from envs import scripted, warp_reads
from mjxdoor import program_cache


def collect(env, worlds: int, key, steps: int | None = None):
  """Scripted episodes on freshly drawn doors: observations, actions, and a mask of the
  steps before each episode ended."""
  policy = scripted.make_policy(env)
  steps = steps or env.config.episode.steps

  def episode(k):
    state = env.reset(k)

    def body(s, _):
      a = policy(s)
      nxt = env.step(s, a)
      alive = s.done == 0
      nxt = warp_reads.merge_states(~alive, s, nxt, batched=False)
      return nxt, (s.obs, a, alive, nxt.info["success"])

    _, (obs, act, alive, success) = jax.lax.scan(body, state, None, length=steps)
    return obs, act, alive, success[-1]

  obs, act, alive, success = program_cache.jit(jax.vmap(episode))(jax.random.split(key, worlds))
  keep = np.asarray(alive).reshape(-1)
  return (np.asarray(obs).reshape(-1, obs.shape[-1])[keep],
          np.asarray(act).reshape(-1, act.shape[-1])[keep], float(np.mean(success)))


def train(obs, actions, sac: SACConfig = SACConfig(), steps: int = 3000, batch: int = 512,
          lr: float = 1e-3, seed: int = 0):
  """Fit tanh(μ(normalise(obs))) to the actions; returns (policy params, normaliser, loss)."""
  net = Policy(actions.shape[-1], sac.policy_hidden, sac.log_std_min, sac.log_std_max)
  stats = RunningStats.create(obs.shape[-1]).update(jnp.asarray(obs))
  key = jax.random.PRNGKey(seed)
  params = net.init(key, jnp.zeros((1, obs.shape[-1])))
  opt = optax.adam(lr)
  opt_state = opt.init(params)
  data_obs, data_act = jnp.asarray(stats.normalize(obs)), jnp.asarray(actions)

  def loss_fn(p, o, a):
    mean, _ = net.apply(p, o)
    return jnp.mean((jnp.tanh(mean) - a) ** 2)

  @jax.jit
  def run(params, opt_state, key):
    def step(carry, k):
      params, opt_state = carry
      idx = jax.random.randint(k, (batch,), 0, data_obs.shape[0])
      loss, grad = jax.value_and_grad(loss_fn)(params, data_obs[idx], data_act[idx])
      upd, opt_state = opt.update(grad, opt_state)
      return (optax.apply_updates(params, upd), opt_state), loss
    (params, opt_state), losses = jax.lax.scan(step, (params, opt_state),
                                               jax.random.split(key, steps))
    return params, opt_state, losses

  params, _, losses = run(params, opt_state, key)
  return params, stats, float(losses[-100:].mean())


def main(argv=None) -> int:
  """``python -m agents.bc --worlds 96 --out policy.npz``: clone the scripted opener."""
  import argparse
  import mjxdoor  # noqa: F401
  import envs
  from mjxdoor import export
  p = argparse.ArgumentParser(description=main.__doc__)
  p.add_argument("--env", default="door_push_ccw")
  p.add_argument("--worlds", type=int, default=96)
  p.add_argument("--steps", type=int, default=6000)
  p.add_argument("--out", default="bc_policy.npz")
  args = p.parse_args(argv)
  env = envs.make(args.env)
  obs, act, success = collect(env, args.worlds, jax.random.PRNGKey(0))
  params, stats, loss = train(obs, act, steps=args.steps)
  arrays, names = export.policy_arrays(params, stats, True)
  export.write_policy(args.out, arrays, names, env.config.policy_contract(), {
      "source": f"behaviour cloning of envs.scripted ({args.worlds} episodes, "
                f"{obs.shape[0]} samples, scripted success {success:.2f}, fit MSE {loss:.4f})"},
      args.env, env.config)
  print(f"{obs.shape[0]} samples (scripted success {success:.2f}), fit MSE {loss:.4f}: wrote {args.out}")
  return 0


if __name__ == "__main__":
  raise SystemExit(main())
