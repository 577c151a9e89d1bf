"""mjxdoor: JAX-accelerated, massively parallel training for mobile-manipulator door opening.

Importing the package sets the XLA CPU flag MJX needs (see ``mjxdoor.xla_flags``) and, on a
machine with no display, ``MUJOCO_GL=egl`` (the wrist camera then renders offscreen instead of
failing to open a window). It imports neither JAX nor MuJoCo, so ``mjxdoor.onboard`` runs with
numpy alone.
"""
import os as _os

from mjxdoor import xla_flags as _xla_flags

_xla_flags.configure()
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
  _os.environ["MUJOCO_GL"] = "egl"  # read by mujoco at import: set before it

__version__ = "0.1.0"
