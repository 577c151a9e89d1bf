"""mjxdoor: JAX-accelerated, massively parallel training for mobile-manipulator door opening.

Importing the package sets the XLA CPU flag MJX needs (see ``mjxdoor.xla_flags``); it imports
neither JAX nor MuJoCo, so ``mjxdoor.onboard`` runs with numpy alone.
"""
from mjxdoor import xla_flags as _xla_flags

_xla_flags.configure()

__version__ = "0.1.0"
