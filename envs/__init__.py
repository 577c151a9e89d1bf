"""Batched MJX door environments and their registry."""
import mjxdoor as _mjxdoor  # noqa: F401  (sets the XLA CPU flag before JAX initialises)

from envs.registry import make, names  # noqa: E402

__all__ = ["make", "names"]
