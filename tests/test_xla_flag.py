"""What importing the package sets: the CPU XLA flag MJX needs (deep chains stay fast) and,
without a display, offscreen rendering."""
import os
import subprocess
import sys
import time

import jax
import mujoco
from mujoco import mjx

from mjxdoor import xla_flags

# Without the flag a 9-body chain took 4.1 s per kinematics call on this CPU; with it 0.56 ms.
DEEP_CHAIN_BODIES = 12
MAX_SECONDS_PER_CALL = 0.05


def _chain_xml(n: int) -> str:
  body = ""
  for i in range(n):
    body += f'<body pos="0 0 0.1"><joint type="hinge" axis="{i % 2} {(i + 1) % 2} 0"/>' \
            f'<geom type="capsule" size="0.02" fromto="0 0 0 0 0 0.1" mass="0.1"/>'
  return f"<mujoco><worldbody>{body}{'</body>' * n}</worldbody></mujoco>"


def test_flag_is_in_force_in_this_process():
  assert xla_flags.CPU_FUSION_FLAG in os.environ["XLA_FLAGS"]


def test_importing_mjxdoor_sets_the_flag_in_a_fresh_process():
  env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
  out = subprocess.run([sys.executable, "-c", "import os, mjxdoor; print(os.environ['XLA_FLAGS'])"],
                       env=env, capture_output=True, text=True, check=True)
  assert xla_flags.CPU_FUSION_FLAG in out.stdout


def test_user_choice_is_respected():
  env = dict(os.environ, XLA_FLAGS="--xla_cpu_use_fusion_emitters=true")
  out = subprocess.run([sys.executable, "-c", "import os, mjxdoor; print(os.environ['XLA_FLAGS'])"],
                       env=env, capture_output=True, text=True, check=True)
  assert out.stdout.strip() == "--xla_cpu_use_fusion_emitters=true"


def test_without_a_display_mujoco_renders_offscreen_unless_told_otherwise():
  code = "import os, mjxdoor; print(os.environ.get('MUJOCO_GL', '<unset>'))"
  base = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
  cases = [({}, "egl"), ({"DISPLAY": ":0"}, "<unset>"), ({"MUJOCO_GL": "osmesa"}, "osmesa")]
  for extra, expected in cases:
    out = subprocess.run([sys.executable, "-c", code], env={**base, **extra},
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == expected, extra


def test_deep_chain_kinematics_is_fast_on_cpu():
  m = mjx.put_model(mujoco.MjModel.from_xml_string(_chain_xml(DEEP_CHAIN_BODIES)))
  d = mjx.make_data(m)
  kin = jax.jit(mjx.kinematics)
  jax.block_until_ready(kin(m, d).xpos)
  # The fastest of five calls: another process on the CPU can slow some calls (one full
  # suite measured 0.37 s on average), but not all five; the regression slows every call by
  # orders of magnitude (seconds).
  times = []
  for i in range(5):
    moved = d.replace(qpos=d.qpos + 0.01 * (i + 1))
    t = time.perf_counter()
    jax.block_until_ready(kin(m, moved).xpos)
    times.append(time.perf_counter() - t)
  per_call = min(times)
  assert per_call < MAX_SECONDS_PER_CALL, (
      f"{DEEP_CHAIN_BODIES}-body chain kinematics took {per_call:.3f} s per call: the XLA CPU "
      f"regression is back ({xla_flags.CPU_FUSION_FLAG} lost?)")
