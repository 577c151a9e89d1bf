"""Learning agents (SAC). Importing sets the XLA CPU flag before JAX initialises."""
import mjxdoor as _mjxdoor  # noqa: F401
