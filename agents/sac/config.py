"""Typed SAC configuration (SPEC §5): every size, rate and schedule in one place."""
from __future__ import annotations

from dataclasses import dataclass

from mjxdoor import paper_results


@dataclass(frozen=True)
class SACConfig:
  """Soft actor-critic with twin Q networks, target networks and automatic entropy tuning."""

  policy_hidden: tuple[int, ...] = (128, 128)
  """Policy MLP (ReLU); two heads of action size follow: mean and log σ."""
  q_encoder: int = 128
  """Q network: a state encoder of this width, then the action is concatenated..."""
  q_hidden: tuple[int, ...] = (128, 128)
  """...then these hidden layers, then one output."""
  num_q: int = 2
  """Q ensemble size; the minimum is used in the target and in the actor loss."""
  critic_layer_norm: bool = False
  """Layer normalisation in every layer of the Q networks (``QNetwork``): the large-batch
  configuration's critics (``experiments/scale_push_ccw.toml``)."""
  actor_lr: float = 3e-4
  critic_lr: float = 3e-4
  alpha_lr: float = 3e-4
  batch_size: int = 1024
  """Transitions per gradient step (over all devices)."""
  discount: float = 0.99
  tau: float = 0.005
  """Polyak rate of the target networks."""
  init_alpha: float = 1.0
  autotune_alpha: bool = True
  target_entropy: float | None = None
  """None: −(action size)."""
  log_std_min: float = -5.0
  log_std_max: float = 2.0
  reward_scale: float = 1.0
  normalize_observations: bool = True
  grad_clip: float | None = None
  """Global gradient-norm clip, or None."""
  temporal_smoothness: float = 0.0
  """λ_T of CAPS: the actor loss also charges the distance between the deterministic actions
  of consecutive states (0: plain SAC). 2 halved the shipped policy's joint acceleration on
  the C robot (docs/FINDINGS.md)."""

  def __post_init__(self):
    for name in ("actor_lr", "critic_lr", "alpha_lr", "init_alpha", "reward_scale"):
      if not getattr(self, name) > 0:
        raise ValueError(f"sac.{name} must be > 0, got {getattr(self, name)}")
    if not 0 < self.tau <= 1:
      raise ValueError(f"sac.tau must lie in (0, 1], got {self.tau}")
    if not 0 <= self.discount < 1:
      raise ValueError(f"sac.discount must lie in [0, 1), got {self.discount}")
    if self.batch_size < 1 or self.num_q < 1 or self.q_encoder < 1:
      raise ValueError("sac.batch_size, num_q and q_encoder must be >= 1")
    if any(h < 1 for h in self.policy_hidden + self.q_hidden):
      raise ValueError("hidden layer sizes must be >= 1")
    if self.log_std_min >= self.log_std_max:
      raise ValueError("sac.log_std_min must be below log_std_max")
    if self.temporal_smoothness < 0:
      raise ValueError(f"sac.temporal_smoothness must be >= 0, got {self.temporal_smoothness}")
    if self.grad_clip is not None and self.grad_clip <= 0:
      raise ValueError("sac.grad_clip must be > 0 or None")


@dataclass(frozen=True)
class TrainConfig:
  """How the trainer collects, updates, evaluates and checkpoints."""

  num_envs: int = 2048
  """Parallel environments (over all devices)."""
  total_env_steps: int = 5_000_000
  updates_per_batch: int = 16
  """Gradient steps per parallel environment step (i.e. per ``num_envs`` transitions)."""
  replay_capacity: int = 1_000_000
  min_replay: int = 16_384
  """Random-action transitions collected before learning starts."""
  iterations_per_chunk: int = 25
  """Collect-and-update iterations per jitted call; the host logs between calls."""
  eval_every: int = 500_000
  """Environment steps between deterministic grid evaluations (0: only at the end)."""
  eval_episodes: int = 2
  """Episodes per grid cell in each evaluation."""
  compile_eval_early: bool = True
  """Compile the grid evaluator in a background thread while the training program compiles,
  rather than at the first evaluation."""
  eval_widths: tuple[float, ...] = paper_results.WIDTHS
  """Door widths (m) of the evaluation grid: the paper's, 0.9 m unseen in its training."""
  eval_yaws: tuple[float, ...] = paper_results.YAWS
  """Initial base yaws (rad) of the evaluation grid."""
  eval_from_start_postures: bool = False
  """Start every evaluation episode where ``env.doors.start_postures`` records APF's ST3 handing
  over (each world another recorded posture of its opening and handle type), not in the
  paper's grasp posture: the success that matters for a policy meant to be the onboard ST4."""
  eval_initial_angle: float = 0.0
  """Door angle (rad) every evaluation episode starts at, the hand on the turned leaf's
  handle (ST3 hands over 0.07–0.15 rad on the robot); 0: closed, the paper's grid."""
  checkpoint_every: int = 1_000_000
  """Environment steps between checkpoints (0: only at the end)."""
  checkpoint_replay_buffer: bool = True
  """Save the replay buffer too, so a resumed run continues exactly."""
  max_checkpoints: int = 3
  max_wall_s: float = 0.0
  """Stop after this much wall-clock time (s, compile included) even if steps remain; 0: none."""
  stop_at_success: float = 0.0
  """End the run at the first evaluation whose mean grid success reaches this for every
  opening type the environment draws (0: never); the time it took is the run's time to target."""
  init_from: str = ""
  """A run directory whose latest checkpoint starts this run's networks, their optimisers,
  α and observation normaliser (a fine-tune: environments, replay buffer and step counts
  start afresh, so the environment may differ, e.g. stops or handle types added); the
  network sizes and the observation must be the same, except that this run may add the
  wrist wrench (``env.observation.wrench``): its inputs start with zero weights, so the
  fine-tune begins as the saved policy. Empty: a fresh start."""
  seed: int = 0

  def __post_init__(self):
    if not 0.0 <= self.stop_at_success <= 1.0:
      raise ValueError(f"train.stop_at_success must lie in [0, 1], got {self.stop_at_success}")
    for name in ("num_envs", "total_env_steps", "updates_per_batch", "replay_capacity",
                 "iterations_per_chunk", "eval_episodes", "max_checkpoints"):
      if getattr(self, name) < 1:
        raise ValueError(f"train.{name} must be >= 1, got {getattr(self, name)}")
    for name in ("min_replay", "eval_every", "checkpoint_every", "max_wall_s",
                 "eval_initial_angle"):
      if getattr(self, name) < 0:
        raise ValueError(f"train.{name} must be >= 0, got {getattr(self, name)}")
    if not self.eval_widths or not self.eval_yaws:
      raise ValueError("train.eval_widths and train.eval_yaws must not be empty")
    if self.min_replay > self.replay_capacity:
      raise ValueError("train.min_replay cannot exceed train.replay_capacity")

  def check_against(self, env_config) -> None:
    """What this training config asks of the environment's config."""
    doors = getattr(env_config, "doors", None)  # None: not a door environment
    if self.eval_from_start_postures and not getattr(doors, "start_postures", ""):
      raise ValueError("train.eval_from_start_postures needs env.doors.start_postures (a file "
                       "of hand-over postures, `python -m mjxdoor.sim.handover`)")
    physics = getattr(env_config, "physics", None)
    # The grid evaluator steps its cells' episodes as one batch, beside training's.
    grid = len(self.eval_widths) * len(self.eval_yaws) * self.eval_episodes
    worlds = max(self.num_envs, grid)
    if getattr(physics, "impl", "jax") == "warp" and physics.worlds < worlds:
      raise ValueError(f"train.num_envs {self.num_envs} (and the grid's {grid} evaluation "
                       f"episodes) need more worlds than Warp's contact pool is sized for "
                       f"(env.physics.worlds {physics.worlds}); set env.physics.worlds >= {worlds}")
