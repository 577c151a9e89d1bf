"""Trace and compile seconds of the door env's reset and step on this machine, and the run
time of 20 steps, under the XLA flags in ``XLA_FLAGS`` (docs/TESTING.md's table).

  XLA_FLAGS=--xla_backend_optimization_level=0 python experiments/compile_times.py

No compilation cache is used, so each run measures a cold compile.
"""
import time

import mjxdoor  # noqa: F401  (the CPU flag before JAX starts)
import jax
import jax.numpy as jnp

import envs


def main(num_envs: int = 4, steps: int = 20) -> None:
  jax.config.update("jax_platforms", "cpu")
  env = envs.make("door_push_ccw")
  keys = jax.random.split(jax.random.PRNGKey(0), num_envs)
  t0 = time.perf_counter()
  lowered = jax.jit(jax.vmap(env.reset)).lower(keys)
  t1 = time.perf_counter()
  reset = lowered.compile()
  t2 = time.perf_counter()
  print(f"reset: trace {t1 - t0:.1f} s, compile {t2 - t1:.1f} s")
  state, action = reset(keys), jnp.zeros((num_envs, env.action_size))
  t0 = time.perf_counter()
  lowered = jax.jit(jax.vmap(env.step)).lower(state, action)
  t1 = time.perf_counter()
  step = lowered.compile()
  t2 = time.perf_counter()
  print(f"step: trace {t1 - t0:.1f} s, compile {t2 - t1:.1f} s")
  state = jax.block_until_ready(step(state, action))
  t0 = time.perf_counter()
  for _ in range(steps):
    state = step(state, action)
  jax.block_until_ready(state)
  print(f"{steps} steps of {num_envs} worlds: {time.perf_counter() - t0:.2f} s")


if __name__ == "__main__":
  main()
