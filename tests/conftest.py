"""Test setup: the XLA CPU flag (via mjxdoor) before JAX starts, and a persistent compile cache."""
import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering without a display

import mjxdoor  # noqa: F401  (must precede any jax import)

import jax  # noqa: E402

jax.config.update("jax_platforms", "cpu")
_cache = os.environ.get("JAX_COMPILATION_CACHE_DIR",
                        os.path.join(os.path.expanduser("~"), ".cache", "mjxdoor", "jax"))
jax.config.update("jax_compilation_cache_dir", _cache)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
