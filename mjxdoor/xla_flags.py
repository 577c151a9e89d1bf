"""XLA flags the project sets for itself, before JAX initialises.

MJX on the XLA CPU backend with jax >= 0.7 hits a regression (mujoco issue 2957, jax issue
33761): step time grows exponentially with the depth of the kinematic chain; the arm on its
base is deep enough to make a step take seconds. Disabling the CPU fusion emitters restores
sub-millisecond kinematics. The flag only concerns the CPU backend, so it is harmless on GPU.
This module imports nothing but ``os`` so that ``mjxdoor`` (and the numpy-only onboard
runtime) stays importable without JAX.
"""
from __future__ import annotations

import os
import sys
import warnings

CPU_FUSION_FLAG = "--xla_cpu_use_fusion_emitters=false"
# XLA aborts on flags it does not know, and jaxlib 0.11 (the GPU image's) no longer has this
# one; its GPU backend never needed it.
LAST_JAXLIB_WITH_FLAG = (0, 10)


def _jaxlib_version() -> tuple[int, int] | None:
  try:
    from importlib import metadata
    major, minor = metadata.version("jaxlib").split(".")[:2]
    return int(major), int(minor)
  except Exception:  # not installed, or an unusual version string
    return None


def flag_supported() -> bool:
  version = _jaxlib_version()
  return version is None or version <= LAST_JAXLIB_WITH_FLAG


def configure() -> bool:
  """Add the CPU flag to ``XLA_FLAGS`` unless already set either way; True if it is in force.

  Must run before JAX creates its CPU backend; if JAX is already initialised it warns.
  """
  flags = os.environ.get("XLA_FLAGS", "")
  if "xla_cpu_use_fusion_emitters" in flags:
    return CPU_FUSION_FLAG in flags
  if not flag_supported():
    return False
  os.environ["XLA_FLAGS"] = f"{flags} {CPU_FUSION_FLAG}".strip()
  jax = sys.modules.get("jax")
  if jax is not None:
    try:
      from jax._src import xla_bridge
      initialised = bool(xla_bridge._backends)  # pylint: disable=protected-access
    except Exception:  # pragma: no cover - private API moved
      initialised = False
    if initialised:
      warnings.warn("mjxdoor imported after JAX initialised its backends: the CPU flag "
                    f"{CPU_FUSION_FLAG} cannot take effect; import mjxdoor first.")
  return True
