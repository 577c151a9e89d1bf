"""Every gain, limit and threshold of the APF pipeline, in one typed, validated place.

``APFConfig`` holds the control period and one small frozen group per stage or concern:

* ``st1`` (``ApproachConfig``): ST1, the base's approach to the handle;
* ``st2`` (``UnlatchConfig``): ST2, reach, grasp and unlatch;
* ``st3`` (``ExploreConfig``): ST3, the exploratory push or pull that finds the door's type;
* ``st4`` (``OpenConfig``): ST4's position controller, and when a door counts as open;
* ``arm`` (``ArmConfig``): the hand's pose control and the IK under it, every stage;
* ``base`` (``BaseConfig``): the workspace checker and the base's steering;
* ``feedback`` (``FeedbackConfig``): the wrench limits and the force/torque PI;
* ``passing`` (``PassConfig``): the pass through the doorway and the arm's fold back;
* ``guard`` (``GuardConfig``): the guard on an RL ST4 and its hand-overs to APF;
* ``safety`` (``SafetyConfig``): the hard stops and the sensor's range.

Each group checks its own knobs; ``APFConfig`` checks the rules across groups. Change knobs
by dotted name, ``APFConfig().with_changes({"st1.detection_retries": 5})`` (the benchmark's
``--apf-set st1.detection_retries=5``): an unknown name is refused with the names there are.

Axes: twists and wrenches are ordered (x, y, z, roll, pitch, yaw) in the base frame — x
ahead, y left, z up. The manipulation axes of the door (x, y, yaw) get high force/torque
limits so the hand may push; the passive axes (z, roll, pitch) get low ones so it yields
(SPEC §6). Gains of the force feedback are admittances: velocity per newton of excess.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from mjxdoor import overrides
from mjxdoor.door_types import HandleType
from mjxdoor import robot_spec as rs
from mjxdoor.onboard.apf import arm_model

KNOBS = (float, int, bool)
"""The types a knob may have; any other field of ``APFConfig`` is a group."""


def _check_knobs(group, may_be_zero: tuple[str, ...] = ()) -> None:
  """Each knob of ``group`` of its declared type (``overrides.check``: a group built directly
  is checked as one changed by name), and each number finite and > 0 (or 0 where named in
  ``may_be_zero``: a P-only feedback, a switch turned off). Raises ValueError naming the knob
  as ``Class.knob``."""
  cls = type(group).__name__
  for name, kind in overrides.field_types(type(group)).items():
    if kind not in KNOBS:
      continue  # a group: it checked itself
    value = overrides.check(f"{cls}.{name}", getattr(group, name), kind)
    if kind is not bool and (not np.isfinite(value) or value < 0
                             or (value == 0 and name not in may_be_zero)):
      raise ValueError(f"{cls}.{name} must be finite and > 0, got {value!r}")


def _is_knob(handle) -> bool:
  """Whether ``handle`` (a ``HandleType``, its name, or None: not known) is a knob."""
  return handle is not None and HandleType.parse(handle) is HandleType.KNOB


@dataclass(frozen=True)
class ApproachConfig:
  """ST1 (``st1_approach``): the base drives to stand in front of the handle, facing the door."""

  approach_speed: float = 0.3
  """Base speed while approaching the handle (m/s)."""
  approach_reach: float = 0.75
  """Handle distance ahead of the base origin at which the approach stops (m)."""
  approach_tolerance: float = 0.03
  """Position error of the approach that counts as arrived (m)."""
  approach_heading_tolerance: float = 0.05
  """Yaw error to the door normal that counts as aligned (rad)."""
  detection_retries: int = 75
  """Periods without a handle in view (the base turning to look) before ST1 gives up: 15 s,
  one sweep of ``st1_approach.SEARCH_RATE`` to 0.9 rad either side of the start."""

  def __post_init__(self) -> None:
    _check_knobs(self)


@dataclass(frozen=True)
class UnlatchConfig:
  """ST2 (``st2_unlatch``): reach the handle, grasp it, and turn it until the latch is free."""

  grasp_yaw: float = 0.45
  """The hand grasps turned this far toward the latch side (rad), so that its wrist, which
  swings toward the latch jamb as the leaf turns, starts well clear of it."""
  knob_grasp_yaw: float = 0.6
  """``grasp_yaw`` for a knob (rad). A knob is held nearer the leaf's edge than a lever's
  grip, so the wrist starts nearer the latch jamb: at 0.45 it touched it early in ST4 on 0.75
  and 0.9 m knob doors. Turned further, a lever's grip misses the lever in ST2."""
  pregrasp_distance: float = 0.10
  """Hand stops this far in front of the estimated grasp point before the slow reach (m)."""
  reach_speed: float = 0.04
  """Slow reach along the door normal until contact (m/s)."""
  reach_overshoot: float = 0.06
  """Reach this far past the estimate without contact: report 'no contact' (m)."""
  contact_force: float = 1.0
  """Wrist force magnitude that means the palm touches the handle (N)."""
  unlatch_speed: float = 0.05
  """Lever: speed the grasp point is pressed down (m/s)."""
  unlatch_rate: float = 0.35
  """Knob: twist rate (rad/s); lever: the matching turn of the hand (rad/s per unlatch_speed)."""
  unlatch_force_threshold: float = 10.0
  """Ω on the manipulation axis: the lever's stop is felt (N)."""
  unlatch_torque_threshold: float = 0.9
  """Λ on the manipulation axis: the least counter-torque (N·m) a knob's stop is read at."""
  unlatch_stop_stiffness: float = 6.0
  """A knob's stop is where the counter-torque rises faster than this against the turn
  (N·m/rad), not where it passes Λ alone: a return spring resists with up to 2 N·m at the
  40° unlatch angle (``door_model.HANDLE_MOMENT_RANGE``), so it alone reaches Λ short of it,
  but it stiffens by at most 2.9 N·m/rad; the end stop, felt through the grasp, by about
  12 N·m/rad (the simulated robot, docs/FINDINGS.md)."""
  unlatch_torque_limit: float = 5.0
  """The wrist's torque budget about a knob's axis while it turns (N·m): above the stiffest
  return spring at the 70° end stop (3.5 N·m)."""
  unlatch_min_turn: float = 0.45
  """A handle that stops before turning this far has not unlatched (rad)."""
  unlatch_timeout: float = 6.0
  """Give up unlatching after this long (s)."""

  def grasp_yaw_for(self, handle) -> float:
    """How far toward the latch side the hand grasps ``handle`` (a ``HandleType``; rad)."""
    return self.knob_grasp_yaw if _is_knob(handle) else self.grasp_yaw

  def __post_init__(self) -> None:
    _check_knobs(self)


@dataclass(frozen=True)
class ExploreConfig:
  """ST3 (``st3_explore``): the door's kinematics, found by a small push, then a pull."""

  explore_speed: float = 0.04
  """Exploratory push / pull speed along x (m/s)."""
  explore_force_threshold: float = 35.0
  """Ω_x: a force along x above this means the door does not move that way (N). Above the
  30 N that an accessible door with a closer may take at the handle (``door_model``): at the
  paper's 12 N, ST3 read a closer door (18.6 N to open) as still latched."""
  explore_free_distance: float = 0.02
  """Motion along x without reaching Ω_x that confirms the direction (m)."""
  explore_timeout: float = 4.0
  """Longest exploratory push or pull (s)."""
  delta_x: float = 0.10
  """δ_x: compliant opening until the hand has moved this far along x, then read ψy (m)."""
  grasp_yaw_stiffness: float = 25.0
  """How stiffly the grasp holds the hand's heading to the handle's (N·m/rad). The hand
  follows the leaf about z only as fast as its yaw-torque feedback lets it; the rest of the
  leaf's turn twists the grasp, by the change of that torque over this stiffness. On the
  simulated robot: 22 for a knob, 35–38 for a lever (ST3 traces, 1.1 m doors). Uncounted,
  a door with a closer turned 0.09 rad while the hand's heading did not, or turned back."""

  def __post_init__(self) -> None:
    _check_knobs(self)


@dataclass(frozen=True)
class OpenConfig:
  """ST4's position controller (``opener``, ``pull_then_push``): the hand along the door's
  arc, and when a door counts as open."""

  open_speed: float = 0.15
  """Speed of the hand along the door's arc (m/s)."""
  st4_timeout: float = 40.0
  """ST4 fails if the door is not open after this long (s). A 1.5 m leaf's handle travels
  about 2.3 m at ``open_speed``: the longest such door took 28.6 s (a push-CCW knob), so
  30 s left too little margin. The RL episode has 20 s."""
  open_target_angle: float = 1.62
  """Stop opening at this estimated door angle (rad)."""
  pull_release_angle: float = 0.9
  """A pull door's pull ends at this angle (rad): the block follows, or the push from inside."""
  pull_block: bool = True
  """True: from the pull's end the hand swings the leaf on while the base goes round to hold
  it open, and the base backs through (``leaf_block``), where it can (``can_block``: not on a
  leaf under 0.75 m). A closer's leaf let go at the pull's end is shut before
  the hand is round its edge. False, and where it cannot: the hand lets go there, goes round
  the free edge and pushes the leaf open from its inner face, which passes only doors without
  a closer (docs/FINDINGS.md)."""
  pull_push_toe_in: float = 0.4
  """Pushing a pull door on from its inner face, the fingertips turn this far (rad) toward
  the leaf, the wrist away from it: the wrist behind the gripper is as wide as it, and held
  parallel it grazed the leaf's face near 84° (two knob doors). After an RL pull, the base
  backed off and turned (−0.23 rad on a 1.25 m Pull-CCW lever door), 0.2 rad still let the
  wrist graze the leaf near 61° (0.04 mm); 0.3 cleared those, but not the guard-trained
  policy's 1.25 m Pull-CCW knob doors (base 0.26 m off the centre line: 0.11 mm near 56°);
  0.4 clears them too and keeps APF's own 60 pull doors of 0.75–1.5 m open
  (docs/BENCHMARKS.md)."""
  around_reach: float = 0.6
  """The reach (m, joint 1 to the hand) at which the base keeps the hand's next waypoint
  round a pull door's free edge: the hand is free there, and the waypoints are reachable
  only well inside the band. Pointing along the leaf toward the hinge, the hand stopped
  6 cm short of a waypoint 0.40 m from joint 1, and as short of one 0.79 m from it (RL pulls
  to 1.07 rad of 1.25 m Pull-CW and Pull-CCW lever doors), neither of which moved the base."""
  open_enough_angle: float = 1.2
  """A door stalled beyond this estimated angle counts as open (rad) if its clear width lets
  the robot through (``pass_clearance``): a 1.5 m leaf stalls near 75°, when the base may
  follow no deeper, with 1.1 m clear; a narrow door still has to go to its target."""
  pass_clearance: float = 0.04
  """A stalled door counts as open once its estimated clear width exceeds the robot's
  width by this (m)."""
  radius_prior: float = 0.8
  """Hinge-to-handle radius assumed until the arc measures it (m)."""
  knob_turn_radius: float = 1.3
  """On a knob door the hand turns as if the knob were at least this far from the hinge (m),
  so never faster than the leaf: a knob grasp twists in the hand (21–22 N·m/rad, against
  35–38 for a lever), and the leaf carries a hand that turns behind it round with it. Paced
  by the arc's own radius, which reads 0.58–0.60 m in the first 25° of a 0.75 m door (0.69 m
  true), the hand ran 11° ahead of the leaf and swung the wrist onto the latch-side jamb.
  Issue 34's 60 knob doors: 35 open by the arc's radius, 39 at 0.95 m, 40 at 1.3 m (every
  push door). Levers and bars keep the arc's radius: a bar's rigid grip paced at 0.95 m hit
  the 90 N stop on a 0.75 m door (docs/FINDINGS.md)."""

  def turn_radius(self, radius: float, handle) -> float:
    """The radius (m) the hand's turn is paced by on ``handle`` (a ``HandleType`` or None)
    for the arc's estimate ``radius``."""
    return max(radius, self.knob_turn_radius) if _is_knob(handle) else radius

  def __post_init__(self) -> None:
    _check_knobs(self)


@dataclass(frozen=True)
class ArmConfig:
  """The arm in every stage (``subtask``, ``controller``, ``ik``): the hand's pose error → a
  twist → joint velocities by damped least squares, kept inside the joints' limits."""

  pose_gain: float = 1.5
  """Position-controller gain on the hand's pose error (1/s); joint-space moves use it too."""
  max_linear_speed: float = 0.25
  """Cap of the hand's commanded speed (m/s)."""
  max_angular_speed: float = 0.8
  """Cap of the hand's commanded turn rate (rad/s)."""
  ik_damping: float = 0.05
  """λ of the damped least squares (m or rad)."""
  joint_limit_margin: float = 0.05
  """Joints stay this far inside their position limits (rad)."""
  joint_velocity_scale: float = 0.7
  """Fraction of each joint's velocity limit the IK may use."""
  joint_acceleration_limit: float = 1.5
  """Largest change of a joint's commanded velocity per second (rad/s²), period to period.
  Without it, the velocity step the IK asked for where ST4 took over from ST3 on push-CCW
  knob doors (joints 1 and 3 from rest to ±0.8 rad/s, the wrist nearly straight) saturated
  both joints' torques and set them fighting each other through the grasp: 63–74 N on the
  wrist for two seconds, on every such door (26 N with it). Half as much (0.75) made the arm
  too slow to get round a 1.5 m pull door's leaf in time."""
  joint_move_scale: float = 0.3
  """Fraction of the velocity limits for joint-space moves (the arm back to q_init)."""
  posture_gain: float = 0.3
  """Null-space pull toward the reference posture (1/s)."""

  def __post_init__(self) -> None:
    _check_knobs(self)
    if self.joint_velocity_scale > 1 or self.joint_move_scale > 1:
      raise ValueError("ArmConfig.joint_velocity_scale and joint_move_scale are fractions of "
                       "the limits: (0, 1]")


@dataclass(frozen=True)
class BaseConfig:
  """The workspace checker and the base (``workspace``, ``base_planner``, ``staging``): the
  base keeps the hand within reach and steers clear of the jambs and the leaf."""

  reach_min: float = 0.40
  """μ_min: hand closer than this to joint 1 (horizontally) — the base backs off (m)."""
  reach_max: float = 0.80
  """μ_max: hand farther than this — the base follows (m)."""
  base_gain: float = 1.2
  """Base speed per metre of reach or goal error (1/s)."""
  heading_gain: float = 2.0
  """Base turn rate per radian of heading error (1/s)."""
  base_max_v: float = 0.25
  """Base speed cap while the hand holds the door (m/s)."""
  base_max_omega: float = 0.5
  """Base turn-rate cap (rad/s)."""
  hold_max_omega: float = 0.25
  """Base turn-rate cap while the hand holds the door open (rad/s): the arm must turn the
  hand back as fast about the base, and near q_init, where joints 1 and 3 are nearly
  coaxial, 0.5 rad/s set them oscillating against each other (a 1.5 m knob door, 98 N)."""
  lookahead: float = 0.6
  """Pure-pursuit look-ahead of the base's steering (m)."""
  max_heading: float = 0.35
  """Largest base heading away from the door normal while steering (rad)."""
  side_margin: float = 0.025
  """Clearance kept between the base and a jamb or the leaf (m)."""

  def __post_init__(self) -> None:
    _check_knobs(self)
    if self.reach_min >= self.reach_max:
      raise ValueError(f"BaseConfig.reach_min {self.reach_min} must be < reach_max "
                       f"{self.reach_max}")
    if self.hold_max_omega > self.base_max_omega:
      raise ValueError("BaseConfig.hold_max_omega must not exceed base_max_omega")


@dataclass(frozen=True)
class FeedbackConfig:
  """The wrench limits Ω_ee, Λ_ee and the PI on their excess (``force_feedback``) that makes
  the hand comply."""

  force_limit_manipulation: float = 15.0
  """Ω_ee on x and y (N)."""
  force_limit_passive: float = 4.0
  """Ω_ee on z (N)."""
  torque_limit_manipulation: float = 1.5
  """Λ_ee on yaw (N·m)."""
  torque_limit_passive: float = 0.4
  """Λ_ee on roll and pitch (N·m)."""
  kp_force: float = 0.002
  """K_p on force excess ((m/s)/N)."""
  ki_force: float = 0.001
  """K_i on integrated force excess ((m/s)/(N·s)); 0: P only."""
  kp_torque: float = 0.01
  """K_p on torque excess ((rad/s)/(N·m))."""
  kp_yaw: float = 0.025
  """K_p on yaw-torque excess ((rad/s)/(N·m)): higher than roll/pitch, since the leaf turns
  the hand about z and the hand must follow it there fastest."""
  ki_torque: float = 0.005
  """K_i on integrated torque excess ((rad/s)/(N·m·s)); 0: P only."""
  integral_limit: float = 30.0
  """Anti-windup bound of each integrated excess (N·s or N·m·s)."""

  def __post_init__(self) -> None:
    _check_knobs(self, may_be_zero=("ki_force", "ki_torque"))
    for manip, passive in ((self.force_limit_manipulation, self.force_limit_passive),
                           (self.torque_limit_manipulation, self.torque_limit_passive)):
      if passive > manip:
        raise ValueError("FeedbackConfig: passive-axis limits must not exceed the "
                         "manipulation-axis limits")

  @property
  def wrench_limits(self) -> np.ndarray:
    """(Ω_x, Ω_y, Ω_z, Λ_roll, Λ_pitch, Λ_yaw)."""
    f, fp = self.force_limit_manipulation, self.force_limit_passive
    t, tp = self.torque_limit_manipulation, self.torque_limit_passive
    return np.array([f, f, fp, tp, tp, t])

  @property
  def gains(self) -> tuple[np.ndarray, np.ndarray]:
    """(K_p, K_i), each (6,), per axis."""
    kp = np.array([self.kp_force] * 3 + [self.kp_torque] * 2 + [self.kp_yaw])
    ki = np.array([self.ki_force] * 3 + [self.ki_torque] * 3)
    return kp, ki


@dataclass(frozen=True)
class PassConfig:
  """ST4's pass (``pass_through``, ``staging``): the hand holds the door or lets it go, the
  base drives through the doorway, and the arm folds back to q_init."""

  pass_distance: float = 0.9
  """After release the base drives on until it is this far past the wall plane (m)."""
  home_tolerance: float = 0.05
  """Largest joint error that counts as the arm at q_init (rad)."""
  pass_ready_yaw: float = 0.45
  """Largest base heading off the door normal (rad) from which the pass turns the base square
  in place and moves in while the hand holds the door open. An RL ST4 leaves it 0.2–0.3 rad
  off on most push doors, and a closer shuts a door let go of there before the base has
  backed out and lined up (0.3: 0.75 m Push-CCW door, 0.31 rad). Turned further (an older
  policy left it 0.6–1.1 rad), turning in place swept the base into the jamb (0.7: 0.75–1.0 m
  Push-CW doors, 230 N), so the hand lets go where the base stands."""
  drive_align_offset: float = 0.015
  """On a push door, a base still behind the doorway (axle short of the wall's far face)
  further than this off the doorway's line (m), or turned more than ``drive_align_yaw``,
  lines up before it drives through (``staging``), and does not move in holding the door:
  a 0.75 m doorway leaves the base 0.025 m a side. APF's own ST4 leaves it within 0.01 m."""
  drive_align_yaw: float = 0.1
  """Largest heading off the door normal (rad) of a base that drives straight through."""
  staging_depth: float = 0.85
  """How far behind the wall plane (m) a base that must line up backs out to: far enough that
  it can turn in place, the arm folded at q_init (its fingertips 0.72 m ahead of the axle),
  without touching the wall."""

  def __post_init__(self) -> None:
    _check_knobs(self)


@dataclass(frozen=True)
class GuardConfig:
  """The guard on an RL policy's ST4 (``rl_guard``) and where APF takes the door from it."""

  rl_guard_force: float = 25.0
  """Wrist force above which an RL ST4's command is slowed and the hand complies (N);
  0 turns the guard off. On the 24 doors of the pipeline check (4 types × 3 handles ×
  {0.75, 1.25} m) the lever-trained onboard policy went 1/24 unguarded, 2/24 at 40 N /
  8 N·m / 3 rad/s², 4/24 at these values with the base's hold caps (docs/BENCHMARKS.md)."""
  rl_guard_torque: float = 5.0
  """Wrist torque above which an RL ST4's command is slowed and the hand complies (N·m)."""
  rl_guard_stop: float = 0.85
  """Fraction of the hard limits at which the guard lets none of the policy's command through."""
  rl_guard_acceleration: float = 1.5
  """Largest change of an RL ST4's joint velocity command per second (rad/s²), as APF's own
  ``arm.joint_acceleration_limit``."""
  rl_pull_handover: bool = True
  """True: on a pull door an RL ST4 does what APF's own pull phase does (``PullThenPush``):
  it pulls the door to ``st4.pull_release_angle`` (or until it stalls past 0.6 rad), then APF
  lets go and pushes the leaf open from its inner face. False: the policy opens the door
  alone, to its trained open angle, holding the handle as the handle swings round the leaf."""
  rl_push_handover_angle: float = 0.0
  """On a push door, the estimated door angle (rad) at which APF's opener takes the door
  from an RL ST4 and opens it on, the base kept on its own path into the doorway (APF's
  ``PassThrough`` then starts from a pose it knows). 0: the policy opens push doors alone."""

  def __post_init__(self) -> None:
    _check_knobs(self, may_be_zero=("rl_guard_force", "rl_push_handover_angle"))
    if self.rl_guard_stop > 1:
      raise ValueError("GuardConfig.rl_guard_stop is a fraction of the hard limits: (0, 1]")


@dataclass(frozen=True)
class SafetyConfig:
  """The safety monitor (``readings.fault``): limits that stop the robot at once."""

  hard_force_limit: float = 90.0
  """Wrist force that stops the robot at once (N)."""
  hard_torque_limit: float = 15.0
  """Wrist torque that stops the robot at once (N·m)."""
  sensor_force_range: float = 200.0
  """Force the F/T sensor saturates at; a reading there is a sensor fault (N)."""
  sensor_torque_range: float = 20.0
  """Torque the F/T sensor saturates at (N·m)."""

  def __post_init__(self) -> None:
    _check_knobs(self)
    if self.hard_force_limit >= self.sensor_force_range:
      raise ValueError("SafetyConfig.hard_force_limit must lie inside the sensor's range")
    if self.hard_torque_limit >= self.sensor_torque_range:
      raise ValueError("SafetyConfig.hard_torque_limit must lie inside the sensor's range")


@dataclass(frozen=True)
class APFConfig:
  """The whole pipeline's numbers: the control period and one group per stage or concern."""

  control_dt: float = 0.2
  """Control period (s): one reading → one command, as the RL policy's."""
  st1: ApproachConfig = field(default_factory=ApproachConfig)
  st2: UnlatchConfig = field(default_factory=UnlatchConfig)
  st3: ExploreConfig = field(default_factory=ExploreConfig)
  st4: OpenConfig = field(default_factory=OpenConfig)
  arm: ArmConfig = field(default_factory=ArmConfig)
  base: BaseConfig = field(default_factory=BaseConfig)
  feedback: FeedbackConfig = field(default_factory=FeedbackConfig)
  passing: PassConfig = field(default_factory=PassConfig)
  guard: GuardConfig = field(default_factory=GuardConfig)
  safety: SafetyConfig = field(default_factory=SafetyConfig)

  def __post_init__(self) -> None:
    _check_knobs(self)
    for name, kind in overrides.field_types(APFConfig).items():
      value = getattr(self, name)
      if kind not in KNOBS and not isinstance(value, kind):
        raise ValueError(f"APFConfig.{name} must be a {kind.__name__}, got {value!r}")
    # Rules between groups; each group checked its own.
    base = self.base
    if not base.reach_min <= self.st4.around_reach <= base.reach_max:
      raise ValueError(f"st4.around_reach {self.st4.around_reach} must lie in the reach band "
                       f"[base.reach_min, base.reach_max] = [{base.reach_min}, {base.reach_max}]")
    turn_clear = rs.WALL_THICKNESS / 2 + base.side_margin + max(
        np.hypot(rs.BASE_LENGTH_FRONT, rs.ROBOT_WIDTH / 2), arm_model.HOME_REACH)
    if self.passing.staging_depth < turn_clear:
      raise ValueError(f"passing.staging_depth {self.passing.staging_depth} m is too shallow: "
                       f"a base turning in place there sweeps the folded arm into the wall (at "
                       f"least {turn_clear:.2f} m with base.side_margin {base.side_margin})")

  @classmethod
  def knob_types(cls) -> dict[str, str]:
    """Every knob's dotted name (``"st1.detection_retries"``, ``"control_dt"``) → its type."""
    return {name: kind.__name__ for name, kind in overrides.leaf_types(cls).items()}

  def with_changes(self, changes: Mapping[str, object]) -> APFConfig:
    """This config with ``changes`` made, each by dotted name: ``{"st1.detection_retries": 5,
    "guard.rl_pull_handover": False, "control_dt": 0.1}``; a group's name alone takes a whole
    group or a table of its knobs. An unknown name raises ValueError listing the names there
    are; a bad value, its group's own ValueError (``mjxdoor.overrides.apply``)."""
    return overrides.apply(self, changes)
