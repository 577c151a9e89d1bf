"""The adaptive position-force (APF) pipeline of SPEC §6–7, numpy only.

``config.APFConfig`` holds every gain and limit; ``arm_model`` and ``ik`` are the arm's
kinematics; ``controller.step`` is one APF period; ``opener.DoorOpener`` is ST4.
"""
from mjxdoor.onboard.apf.config import APFConfig

__all__ = ["APFConfig"]
