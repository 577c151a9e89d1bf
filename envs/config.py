"""Typed configuration of the door-opening environment: the one home of its numbers."""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from mjxdoor import door_model
from mjxdoor import robot_spec as rs
from mjxdoor.door_types import HandleType, OpeningType
from mjxdoor.onboard import layout
from mjxdoor.onboard.apf.config import ArmConfig, SafetyConfig
from mjxdoor.onboard.contract import PolicyContract
from mjxdoor import scene

_SAFETY = SafetyConfig()
JOINT_ACCELERATION_SCALE = ArmConfig().joint_acceleration_limit
"""Joint acceleration (rad/s²) at which a joint's ``joint_acceleration`` penalty reaches 1:
the rate APF ramps its joint commands at (``APFConfig.arm.joint_acceleration_limit``), the
gentle controller's bound."""

ANY_OPENING = "any"
ANY_HANDLE = "any"
MAX_INITIAL_ANGLE = 0.5
"""Largest door angle (rad) an episode may start from: ST4 still has the opening to do."""


@dataclass(frozen=True)
class RewardConfig:
  """Weights of the named reward terms (SPEC §4); each raw term is logged under its name."""

  opening: float = 10.0
  """w_opn, per radian of door opening this step, up to the environment's
  ``episode.open_angle`` (a door thrown on past it, during the hold, earns nothing more)."""
  passing: float = 5.0
  """w_pss, per unit of progress of the base's passing potential (m, and rad of heading)."""
  obstacle: float = 0.5
  """w_obs, on the obstacle-proximity penalty in [−1, 0]."""
  collision: float = 10.0
  """w_col, on −1 for any self- or robot–obstacle collision (the episode then ends)."""
  effort: float = 0.2
  """w_eff, on the normalised joint-effort penalty in [−1, 0]."""
  joint_limit: float = 0.2
  """w_pos, on the joint-position-near-limit penalty in [−1, 0]."""
  action: float = 0.05
  """w_act, on the action-magnitude penalty in [−1, 0]."""
  joint_acceleration: float = 0.0
  """w_jacc, on the joint-acceleration penalty in [−1, 0]: the mean over the arm's joints of
  (measured acceleration over the period / ``JOINT_ACCELERATION_SCALE``)², each capped at 1
  (not in the paper: 0 reproduces it). What the paper's comparison measures, as a cost."""
  interaction: float = 0.0
  """w_int, on the grasp-force penalty in [−interaction_cap, 0] (not in the paper: 0
  reproduces it)."""
  interaction_force: float = 20.0
  """Force budget (N) through the grasp: the penalty is 0 up to it and −(F/budget − 1)²
  beyond (−1 at twice it). The paper's RL policy averaged 5.75 N at the wrist on its real
  robot; APF's hard limit is 90 N."""
  interaction_torque: float = 0.0
  """Wrist-torque budget (N·m) of the same penalty: with it, the term follows whichever of
  grasp force and wrist torque is further beyond its budget. 0: the force alone. Pull doors
  end at the wrist-torque stop while the force stays within its budget (the torque rises
  steadily as the door swings towards the hand), so without it the policy has no warning
  before the stop."""
  interaction_cap: float = 4.0
  """Largest interaction penalty per step (reached at 3× the budget with the default)."""
  safety_stop: float = 10.0
  """w_stop, on −1 when the grasp force passes the environment's ``episode.force_stop`` or the
  wrist torque its ``episode.torque_stop`` (the episode then ends, as the robot's safety
  monitor would stop it); nothing while both are 0."""
  heading_weight: float = 0.5
  """Metres of passing potential per radian of heading error to the wall normal."""
  obstacle_safe_distance: float = 0.3
  """Clearance (m) between the base footprint and the closest LiDAR return below which the
  obstacle penalty starts."""
  pass_goal_distance: float = 1.0
  """The passing goal lies this far (m) beyond the wall on the doorway's centre line."""
  limit_power: int = 8
  """Power of the joint-limit penalty: flat in mid-range, steep at the limit."""

  def __post_init__(self):
    for f in ("opening", "passing", "obstacle", "collision", "effort", "joint_limit", "action",
              "joint_acceleration", "interaction", "safety_stop"):
      if getattr(self, f) < 0:
        raise ValueError(f"reward weight {f}={getattr(self, f)} must be >= 0")
    if self.obstacle_safe_distance <= 0 or self.pass_goal_distance <= 0:
      raise ValueError("obstacle_safe_distance and pass_goal_distance must be > 0")
    if self.interaction_torque < 0:
      raise ValueError(f"interaction_torque={self.interaction_torque} N·m must be >= 0 "
                       "(0: the grasp force alone)")
    if self.interaction_force <= 0 or self.interaction_cap <= 0:
      raise ValueError(f"interaction_force={self.interaction_force} N and interaction_cap="
                       f"{self.interaction_cap} must be > 0")
    if self.limit_power < 2 or self.limit_power % 2:
      raise ValueError(f"limit_power must be an even integer >= 2, got {self.limit_power}")


@dataclass(frozen=True)
class DoorDrawConfig:
  """What every reset draws: the door, where the robot stands before it, how the episode
  starts."""

  width_range: tuple[float, float] = rs.DOOR_WIDTH_RANGE
  """Door width (m) drawn uniformly at every reset."""
  yaw_range: tuple[float, float] = (-0.3, 0.3)
  """Initial base yaw (rad) drawn uniformly at every reset."""
  initial_angle_range: tuple[float, float] = (0.0, 0.0)
  """Door angle (rad) drawn at every reset, the hand at the handle of the ajar leaf: the
  paper starts ST4 from a closed door; the onboard pipeline hands ST4 a door that ST3 has
  opened a little (its δ_x of hand travel: about 0.07–0.15 rad)."""
  dynamics: str = "real"
  """``"real"``: every reset draws the door's mass, hinge, closer and handle spring from real
  hardware's ranges (``mjxdoor.door_model``); ``"fixed"``: every door the same, no closer
  (as before the door model)."""
  opening_weights: tuple[float, ...] = ()
  """Relative weights of the opening types drawn per training episode, in the order of
  ``DoorEnvConfig.openings`` (push_ccw, push_cw, pull_ccw, pull_cw for ``"any"``); empty:
  uniform. Pull doors are learned far more slowly under the stops than push doors, so a
  generalist may meet them more often. Evaluation grids are not affected."""
  start_postures: str = ""
  """A hand-over postures file (``mjxdoor.sim.handover``: the arm where APF's ST1–ST3 left
  it, per opening and handle type) that training episodes start from, a recorded posture of
  their own door type drawn per episode; empty: the one grasp posture per latch side (the
  paper's start). Evaluation grids keep the grasp posture unless asked for these
  (``make_grid_evaluator(..., start_postures=True)``)."""
  start_postures_share: float = 0.75
  """Share of training episodes that start from ``start_postures`` (the rest from the grasp
  posture, so the paper's start stays in the training distribution)."""

  def __post_init__(self):
    lo, hi = self.width_range
    if not (0 < lo <= hi):
      raise ValueError(f"doors.width_range {self.width_range}: need 0 < min <= max")
    for w in (lo, hi):
      rs.check_door_width(w, f"doors.width_range {self.width_range}:")
    ylo, yhi = self.yaw_range
    if not (ylo <= yhi):
      raise ValueError(f"doors.yaw_range {self.yaw_range}: need min <= max")
    if max(abs(ylo), abs(yhi)) > math.pi:
      raise ValueError(f"doors.yaw_range {self.yaw_range}: |yaw| must be <= pi")
    alo, ahi = self.initial_angle_range
    if not 0.0 <= alo <= ahi <= MAX_INITIAL_ANGLE:
      raise ValueError(f"doors.initial_angle_range {self.initial_angle_range}: need 0 <= min "
                       f"<= max <= {MAX_INITIAL_ANGLE} rad (a door ajar, not yet open)")
    door_model.check_mode(self.dynamics)
    if not 0.0 <= self.start_postures_share <= 1.0:
      raise ValueError(f"doors.start_postures_share {self.start_postures_share} outside "
                       "[0, 1]")
    # opening_weights: one per opening type, so DoorEnvConfig checks them against ``opening``.


@dataclass(frozen=True)
class ObservationConfig:
  """What the policy observes: the LiDAR's sampling and noise, and the optional extras
  appended to the 53 readings (``layout.observation_fields``)."""

  lidar_rays_per_sector: int = 2
  """Beams per 9° sector; the observation keeps each sector's closest return."""
  lidar_noise_std: float = rs.LIDAR_NOISE_STD
  """Standard deviation (m) of the Gaussian noise on each sector's observed range (clipped to
  [0, ``LIDAR_MAX_RANGE``]); the obstacle penalty reads the clean ranges."""
  door_signs: bool = False
  """Append the door's (ψx, ψy) to the observation (``layout.DOOR_SIGNS_FIELD``): the policy
  is told the opening type ST3 found instead of inferring it from what it feels and sees."""
  wrench: bool = False
  """Append the wrist's wrench to the observation (``layout.WRENCH_FIELD``: force and torque
  on the hand, base frame): what the force and torque stops and the wrist guard act on,
  read from the F/T sensor on the robot."""

  def __post_init__(self):
    if self.lidar_rays_per_sector < 1:
      raise ValueError("observation.lidar_rays_per_sector must be >= 1")
    if self.lidar_noise_std < 0:
      raise ValueError("observation.lidar_noise_std must be >= 0")


@dataclass(frozen=True)
class ActionConfig:
  """What the policy's 9 actions command, how fast, and what stands between them and the
  actuators."""

  space: str = layout.JOINT_ACTIONS
  """What the 9 actions command (``layout.ACTION_SPACES``): ``"joint"``, the 7 joint
  velocities and the base (SPEC §4, the paper's); ``"hand"``, the hand's twist in the door
  frame, the elbow's null-space motion and the base, the arm's joint velocities coming from
  APF's IK with the base's own motion made up for (``mjxdoor.onboard.hand_action``)."""
  speed: float = 1.0
  """Fraction of the joint and base velocity limits an action of ±1 commands (the exported
  policy's ``scale_to_physical`` carries it to the robot). Full speed through a welded grasp
  passes the force and torque stops within a period or two; a slower arm and base leave the
  policy room to feel the door before it pulls hard."""
  wrist_guard: bool = False
  """Pass the policy's commands through the onboard wrist guard (``envs.wrist_guard``, the
  numbers of ``APFConfig.guard``'s ``rl_guard_*``), as the robot does in ST4: slowed above
  the soft force/torque limits, the hand complying with the wrench beyond them, the base at
  APF's hold speeds, the joint commands ramped. Off: the policy's commands go straight to the
  actuators (the paper's setup)."""

  def __post_init__(self):
    if self.space not in layout.ACTION_SPACES:
      raise ValueError(f"unknown action.space {self.space!r}; choose one of "
                       f"{list(layout.ACTION_SPACES)}")
    if not 0.0 < self.speed <= 1.0:
      raise ValueError(f"action.speed {self.speed} must lie in (0, 1] (a fraction of the "
                       "velocity limits)")


@dataclass(frozen=True)
class EpisodeConfig:
  """How an episode ends and how it is judged: its length, what counts as open, the hold
  after, the hand-over of a pull, and what fails it (a collision, the safety monitor's
  stops)."""

  steps: int = 100
  """Step limit (truncation)."""
  open_angle: float = math.pi / 2
  """Door angle (rad) at which the policy's commands end (``hold_time``)."""
  success_width: float = rs.ROBOT_WIDTH
  """Clear width (m) that counts as open: the robot's width."""
  hold_time: float = rs.HOLD_TIME
  """After ``open_angle`` (or a pull's hand-over) the robot stops commanding, the drivers
  ramping the joints to rest, and the episode runs this long more (s, whole control
  periods): a stop by the safety monitor or a collision then still fails it, as on the
  robot, where the held door goes to the pass. 0: the episode ends at ``open_angle``.
  Within ``steps``: a door opened in the last periods is judged on what they show."""
  pull_handover_angle: float = 0.0
  """On a pull door, the door angle (rad) at which the episode ends as a success, the door
  handed over: in the onboard pipeline APF takes a pull door from the policy there
  (``APFConfig.st4.pull_release_angle`` with ``guard.rl_pull_handover``), lets go and pushes
  the leaf on from its inner face, so the policy is never asked to pull further. The
  hand-over step's opening term is credited with the rest of the way to ``open_angle``: a
  pull handed over is worth what a pull opened alone is. 0: the policy opens pull doors
  alone (the paper's setup); push doors are never handed over."""
  collision_revokes_success: bool = True
  """A collision after the door counts open takes the episode's success back: a success is
  the door opened with nothing touched until the episode ends, as the paper and the onboard
  pipeline judge a run (any touch before the robot is through fails it). False: the door
  opened before any collision, whatever happens after."""
  collision_clearance: float = 0.0
  """Safety envelope (m) of the collision judgement (``SceneConfig.clearance``): a link or the
  base this close to the wall or the leaf collides. 0: touching collides, as the benchmarks
  judge on the C robot. A few millimetres of room in training are what a policy needs to
  stay clear on the other simulator, whose trajectory drifts from MJX's by that much
  (docs/FINDINGS.md)."""
  force_stop: float = _SAFETY.hard_force_limit
  """Peak grasp force (N) within a control period that ends the episode unopened, as the
  onboard safety monitor stops the robot at its hard force limit (``APFConfig.safety``: 90 N
  at the wrist); a policy trained with it learns to stay below. 0: never."""
  torque_stop: float = _SAFETY.hard_torque_limit
  """Peak wrist torque (N·m) within a control period that ends the episode unopened, as the
  monitor stops the robot at its hard torque limit (``APFConfig.safety``: 15 N·m): the grasp
  weld's torque plus its force's moment about the wrist sensor. 0: never."""

  def __post_init__(self):
    if self.steps < 1:
      raise ValueError(f"episode.steps {self.steps} must be >= 1")
    if not 0 < self.open_angle <= rs.HINGE_RANGE[1]:
      raise ValueError(f"episode.open_angle {self.open_angle} outside "
                       f"(0, {rs.HINGE_RANGE[1]}]")
    if not self.success_width > 0:
      raise ValueError(f"episode.success_width {self.success_width} must be > 0")
    if not 0.0 <= self.pull_handover_angle < self.open_angle:
      raise ValueError(f"episode.pull_handover_angle {self.pull_handover_angle} outside [0, "
                       f"open_angle {self.open_angle}) (0: no hand-over)")
    if not isinstance(self.collision_revokes_success, bool):
      raise ValueError(f"episode.collision_revokes_success {self.collision_revokes_success!r} "
                       "must be true or false")
    if not 0.0 <= self.collision_clearance <= scene.MAX_CLEARANCE:
      raise ValueError(f"episode.collision_clearance {self.collision_clearance} m outside "
                       f"[0, {scene.MAX_CLEARANCE}]")
    if self.force_stop < 0:
      raise ValueError(f"episode.force_stop {self.force_stop} N must be >= 0 (0: no stop)")
    if self.torque_stop < 0:
      raise ValueError(f"episode.torque_stop {self.torque_stop} N·m must be >= 0 (0: no stop)")
    # hold_time: whole control periods of DoorEnvConfig.control_dt, checked there.


IMPLS = ("jax", "warp")
"""MJX's backends an environment may step on (``physics.impl``): ``"jax"``, MJX's own XLA
code; ``"warp"``, MuJoCo Warp's kernels through MJX (the ``warp`` extra: ``pip install -e
".[warp]"``), which the Warp backend runs on a CUDA GPU or on the CPU."""


@dataclass(frozen=True)
class PhysicsConfig(scene.PhysicsConfig):
  """The scene's simulation options (``scene.PhysicsConfig``: step, solver, integrator) and
  the MJX backend that steps them, with the budget Warp's preallocated buffers are sized for
  (``envs.warp_reads.budgets``)."""

  impl: str = "jax"
  """MJX backend (``IMPLS``). ``"warp"`` gives the same rollouts as ``"jax"`` to float32
  round-off while the robot stands holding the handle; where it pushes the door or hits the
  wall the two solvers' contacts and friction part by centimetres within a period
  (tests/test_warp_impl.py). Warp's kernels build once (about 45 s on a CPU, cached in
  ``~/.cache/warp``)."""
  worlds: int = 4096
  """Under ``"warp"``: the most worlds one batch steps together (``jax.vmap`` over
  ``reset``/``step``). Warp holds the contacts of all worlds in one pool allocated up front,
  sized from this and the model; a larger batch is refused when traced. Ignored by ``"jax"``,
  whose buffers are per world."""

  def __post_init__(self):
    super().__post_init__()
    if self.impl not in IMPLS:
      raise ValueError(f"unknown physics.impl {self.impl!r}; choose one of {list(IMPLS)}")
    if self.worlds < 1:
      raise ValueError(f"physics.worlds {self.worlds} must be >= 1")


LEGACY_KEYS: dict[str, str] = {
    # doors
    "width_range": "doors.width_range",
    "yaw_range": "doors.yaw_range",
    "initial_angle_range": "doors.initial_angle_range",
    "door_dynamics": "doors.dynamics",
    "opening_weights": "doors.opening_weights",
    "start_postures": "doors.start_postures",
    "start_postures_share": "doors.start_postures_share",
    # observation
    "lidar_rays_per_sector": "observation.lidar_rays_per_sector",
    "lidar_noise_std": "observation.lidar_noise_std",
    "observe_door_signs": "observation.door_signs",
    "observe_wrench": "observation.wrench",
    # action
    "action_space": "action.space",
    "action_speed": "action.speed",
    "wrist_guard": "action.wrist_guard",
    # episode
    "episode_steps": "episode.steps",
    "open_angle": "episode.open_angle",
    "success_width": "episode.success_width",
    "hold_time": "episode.hold_time",
    "pull_handover_angle": "episode.pull_handover_angle",
    "collision_revokes_success": "episode.collision_revokes_success",
    "collision_clearance": "episode.collision_clearance",
    "force_stop": "episode.force_stop",
    "torque_stop": "episode.torque_stop",
}
"""Each flat key of ``DoorEnvConfig`` before its knobs were grouped (issue 32) → its dotted
name now. Run directories' ``config.toml`` and experiment files written before then hold the
flat names, which ``nest_legacy_keys`` reads where overrides enter; so does the ``env.config``
record of policies exported then (a record for people: the robot reads the contract)."""


def nest_legacy_keys(changes: Mapping[str, Any]) -> dict[str, Any]:
  """``changes`` (overrides of a ``DoorEnvConfig``, as ``envs.make`` and an experiment's
  ``[env]`` table give them) with each flat key of ``LEGACY_KEYS`` moved into its group's
  table: ``{"action_speed": 0.5}`` → ``{"action": {"speed": 0.5}}``, merged with whatever the
  group's table already holds. Every other key is passed on as it is (an unknown one is
  refused by name later, by ``mjxdoor.overrides.apply``). A knob given both ways (the old name
  and ``action.speed``, or the group's table holding ``speed``, or the group given whole) is a
  ValueError naming both."""
  out = {k: v for k, v in changes.items() if k not in LEGACY_KEYS}
  for old, value in changes.items():
    if old not in LEGACY_KEYS:
      continue
    new = LEGACY_KEYS[old]
    group, _, knob = new.partition(".")
    table = out.get(group)
    if new in out or table is not None and (not isinstance(table, Mapping) or knob in table):
      given = (repr(new) if new in out else f"[{group}] {knob}" if isinstance(table, Mapping)
               else f"{group} given whole")
      raise ValueError(f"env key {old!r} is the old name of {new!r}, which is given too (as "
                       f"{given}): give it once, as {new!r}")
    out[group] = {**(table or {}), knob: value}
  return out


@dataclass(frozen=True)
class DoorEnvConfig:
  """The ST4 learning environment: handle grasped and unlatched; open the door and pass.

  The optional behaviours are grouped: ``doors`` (what every reset draws), ``observation``,
  ``action`` and ``episode`` (how an episode ends and is judged), with ``reward`` and
  ``physics``; an override names a knob as ``GROUP.KNOB`` (``envs.make(name,
  **{"action.speed": 0.5})``, ``action={"speed": 0.5}``, ``--set env.action.speed=0.5``, a
  TOML ``[env.action]`` table). Each group checks its own knobs; the rules between groups are
  checked here. The flat names of before (``action_speed``, ``episode_steps``, …:
  ``LEGACY_KEYS``) are still read where overrides enter (``envs.registry.config``, and
  ``mjxdoor.experiment.load``, which keeps them nested from then on), so old experiment files
  and run directories load unchanged; a knob given both ways is refused.
  """

  opening: str = OpeningType.PUSH_CCW.value
  """Opening type, or ``"any"`` to draw one per episode."""
  handle: str = HandleType.LEVER.value
  """Handle type, or ``"any"`` to draw one per episode (lever, knob or bar): the onboard
  pipeline meets all three, and each loads the wrist differently."""
  control_dt: float = 0.2
  """Control period (s); a whole number of physics steps."""
  doors: DoorDrawConfig = field(default_factory=DoorDrawConfig)
  """What every reset draws: width, yaw, the door's angle and dynamics, the opening type's
  weights, the start postures."""
  observation: ObservationConfig = field(default_factory=ObservationConfig)
  """The LiDAR's sampling and noise, and the optional inputs (door signs, wrist wrench)."""
  action: ActionConfig = field(default_factory=ActionConfig)
  """The actions' space and speed, and the wrist guard."""
  episode: EpisodeConfig = field(default_factory=EpisodeConfig)
  """How an episode ends and is judged: length, open angle and width, hold, pull hand-over,
  collisions, the safety stops."""
  reward: RewardConfig = field(default_factory=RewardConfig)
  physics: PhysicsConfig = field(default_factory=PhysicsConfig)
  """The scene's simulation options and the MJX backend (``physics.impl``) that steps them."""

  def __post_init__(self):
    valid = [t.value for t in OpeningType] + [ANY_OPENING]
    if self.opening not in valid:
      raise ValueError(f"unknown opening {self.opening!r}; choose one of {valid}")
    if self.doors.opening_weights:
      names = [o.value for o in self.openings]
      w = self.doors.opening_weights
      if len(w) != len(names) or min(w) < 0 or sum(w) <= 0:
        raise ValueError(f"doors.opening_weights {list(w)}: need one weight >= 0 per opening "
                         f"type {names}, not all 0")
    if self.handle != ANY_HANDLE:
      try:
        HandleType.parse(self.handle)
      except ValueError as e:
        raise ValueError(f"{e}, or {ANY_HANDLE!r}") from None
    n = self.control_dt / self.physics.timestep
    if self.control_dt <= 0 or abs(n - round(n)) > 1e-6 or round(n) < 1:
      raise ValueError(f"control_dt {self.control_dt} must be a positive multiple of the "
                       f"physics timestep {self.physics.timestep}")
    lo = self.doors.width_range[0]
    if not self.episode.success_width < lo:
      raise ValueError(f"episode.success_width {self.episode.success_width} must lie in "
                       f"(0, min width {lo}) (doors.width_range)")
    rs.hold_periods(self.episode.hold_time, self.control_dt)

  @property
  def substeps(self) -> int:
    return int(round(self.control_dt / self.physics.timestep))

  @property
  def hold_steps(self) -> int:
    """Control periods of ``episode.hold_time``."""
    return rs.hold_periods(self.episode.hold_time, self.control_dt)

  @property
  def handles(self) -> tuple[HandleType, ...]:
    if self.handle == ANY_HANDLE:
      return tuple(HandleType)
    return (HandleType.parse(self.handle),)

  @property
  def openings(self) -> tuple[OpeningType, ...]:
    if self.opening == ANY_OPENING:
      return tuple(OpeningType)
    return (OpeningType(self.opening),)

  def policy_contract(self) -> PolicyContract:
    """What a policy trained here reads and commands, as its exported file tells the robot
    (flags as Python's own bools and numbers: a TOML override may have given numpy's)."""
    obs, act, ep = self.observation, self.action, self.episode
    return PolicyContract(observe_wrench=bool(obs.wrench),
                          observe_door_signs=bool(obs.door_signs),
                          action_space=act.space, action_speed=float(act.speed),
                          open_angle=float(ep.open_angle),
                          pull_handover_angle=float(ep.pull_handover_angle),
                          wrist_guard=bool(act.wrist_guard))
