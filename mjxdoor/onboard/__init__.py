"""What runs on the robot's CPU: numpy only (no jax, flax, brax or mujoco).

``Policy`` loads and runs an exported policy; ``build_observation`` turns raw readings into
its 53 inputs, by the same definition the MJX environment uses; ``PolicyContract`` says what
a policy reads and commands.
"""
from mjxdoor.onboard.contract import ContractError, PolicyContract
from mjxdoor.onboard.observation import build_observation
from mjxdoor.onboard.policy import Policy, PolicyFileError

__all__ = ["ContractError", "Policy", "PolicyContract", "PolicyFileError", "build_observation"]
