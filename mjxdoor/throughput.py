"""Environment throughput with random actions, the full observation and reward.

``mjxdoor throughput --env door_push_ccw --num-envs 4096 --steps 200`` prints control
steps/s (each 0.2 s of simulated time), physics steps/s and compile time; ``--impl jax warp``
measures both MJX backends (``physics.impl``) at each batch size and their ratio.
"""
from __future__ import annotations

import dataclasses
import json
import platform
import time

import jax
import jax.numpy as jnp
from tqdm import tqdm

import envs
from envs.wrappers import VmapAutoReset
from mjxdoor import program_cache


@dataclasses.dataclass(frozen=True)
class ThroughputResult:
  env: str
  num_envs: int
  steps: int
  substeps: int
  compile_s: float
  run_s: float
  control_steps_per_s: float
  physics_steps_per_s: float
  device: str
  episodes_finished: int
  impl: str = "jax"

  def summary(self) -> str:
    return (f"{self.env} ({self.impl}) on {self.device}: {self.num_envs} worlds x {self.steps} steps: "
            f"{self.control_steps_per_s:,.0f} control steps/s, "
            f"{self.physics_steps_per_s:,.0f} physics steps/s, compile {self.compile_s:.1f} s")


def measure(env_name: str = "door_push_ccw", num_envs: int = 64, steps: int = 100,
            chunk: int = 10, seed: int = 0, progress: bool = True, impl: str = "jax",
            **overrides):
  """Step ``num_envs`` worlds for ``steps`` control steps (in jitted chunks of ``chunk``) on
  MJX's ``impl`` backend (Warp's contact pool sized for exactly ``num_envs`` worlds)."""
  if num_envs < 1 or steps < 1 or chunk < 1:
    raise ValueError("num_envs, steps and chunk must all be >= 1")
  physics = {"physics.impl": impl} | ({"physics.worlds": num_envs} if impl == "warp" else {})
  env = envs.make(env_name, **physics, **overrides)
  batched = VmapAutoReset(env)
  chunk = min(chunk, steps)

  def run_chunk(state, key):
    def body(carry, _):
      s, k = carry
      k, ka = jax.random.split(k)
      a = jax.random.uniform(ka, (num_envs, env.action_size), minval=-1.0, maxval=1.0)
      s = batched.step(s, a)
      return (s, k), s.reward.mean()
    (state, key), _ = jax.lax.scan(body, (state, key), None, length=chunk)
    return state, key

  key = jax.random.PRNGKey(seed)
  state = program_cache.jit(batched.reset)(jax.random.split(key, num_envs))
  t0 = time.perf_counter()
  compiled = program_cache.jit(run_chunk).lower(state, key).compile()
  compile_s = time.perf_counter() - t0
  state, key = compiled(state, key)  # warm-up chunk, not timed
  jax.block_until_ready(state.obs)
  n_chunks = max(1, steps // chunk)
  t1 = time.perf_counter()
  for _ in tqdm(range(n_chunks), desc=f"{num_envs} worlds", unit="chunk", disable=not progress):
    state, key = compiled(state, key)
  jax.block_until_ready(state.obs)
  run_s = time.perf_counter() - t1
  total = n_chunks * chunk * num_envs
  dev = jax.devices()[0]
  device = dev.device_kind if dev.platform != "cpu" else f"cpu ({platform.processor() or platform.machine()})"
  return ThroughputResult(
      env=env_name, num_envs=num_envs, steps=n_chunks * chunk, substeps=env.config.substeps,
      compile_s=compile_s, run_s=run_s, control_steps_per_s=total / run_s,
      physics_steps_per_s=total * env.config.substeps / run_s, device=device,
      episodes_finished=int(jnp.sum(state.info["episodes"])), impl=impl)


def ratios(results: list[ThroughputResult]) -> list[str]:
  """Each other backend's control steps/s over ``jax``'s, per batch size measured by both."""
  jax_rate = {r.num_envs: r.control_steps_per_s for r in results if r.impl == "jax"}
  return [f"{r.num_envs} worlds: {r.impl}/jax {r.control_steps_per_s / jax_rate[r.num_envs]:.2f}"
          for r in results if r.impl != "jax" and r.num_envs in jax_rate]


def to_json(result: ThroughputResult) -> str:
  return json.dumps(dataclasses.asdict(result))
