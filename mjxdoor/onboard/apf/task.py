"""The task state machine: ST1 → ST2 → ST3 → ST4 → PASS → DRIVE, each entry and exit
explicit and logged, and the safety check before every command.

``run_task`` drives any robot interface with ``joint_states``, ``wrist_wrench``,
``odometry`` (door frame), ``handle_view``, ``handle_class``, ``lidar_scan`` (an RL ST4, and
DRIVE watching its lane), ``command``, ``gripper``, ``step`` and ``control_dt`` — the simulated
robot or a real driver.
A fault (non-finite or saturated reading, hard force/torque limit) stops the robot at once:
zero joint and base velocities, state ``STOPPED``.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from mjxdoor.door_types import HandleType
from mjxdoor.onboard.apf import arm_model, readings as rd
from mjxdoor.onboard.apf.config import APFConfig
from mjxdoor.onboard.apf.opener import DoorOpener
from mjxdoor.onboard.apf.leaf_block import ReverseThrough
from mjxdoor.onboard.apf.pass_through import Drive, PassThrough
from mjxdoor.onboard.apf.pull_then_push import PullThenPush
from mjxdoor.onboard.apf.rl_guard import PolicyGuard
from mjxdoor.onboard.apf.st1_approach import Approach
from mjxdoor.onboard.apf.st2_unlatch import GraspAndUnlatch
from mjxdoor.onboard.apf.st3_explore import ExploreDoor, opening_type
from mjxdoor.onboard.apf.subtask import DONE, FAILED, Step
from mjxdoor.onboard.hand_action import policy_arm
from mjxdoor.onboard.spatial import wrap_angle

log = logging.getLogger("mjxdoor.apf")

SUBTASKS = ("ST1", "ST2", "ST3", "ST4", "PASS", "DRIVE")


@dataclass
class Record:
  name: str
  entered_s: float
  exited_s: float | None = None
  outcome: str = ""
  note: str = ""

  @property
  def duration_s(self) -> float:
    return (self.exited_s or self.entered_s) - self.entered_s


@dataclass
class TaskResult:
  state: str  # "DONE", "FAILED", "STOPPED" (a fault) or "PAUSED" (``stop_before``)
  records: list[Record] = field(default_factory=list)
  handle_class: str = ""
  grasp_door: np.ndarray | None = None    # estimated grasp point, door frame (m)
  normal_door: np.ndarray | None = None   # estimated door normal, door frame
  psi_x: int = 0
  psi_y: int = 0
  opening: str = ""
  reason: str = ""
  guard_interventions: int = 0
  """ST4 periods in which the wrist guard slowed an RL policy or complied for it."""
  apf_took_over_at: float | None = None
  """The door angle (rad, estimated) at which APF's opener took ST4 over from an RL policy:
  ``guard.rl_push_handover_angle``, or a pull too slow (``PullThenPush.policy_slow``). None: it
  did not (APF letting go of a pull at ``st4.pull_release_angle`` is the plan, not a takeover)."""

  @property
  def passed(self) -> bool:
    return self.state == "DONE"


class TaskMachine:
  """Which subtask runs; each transition is logged and kept."""

  def __init__(self):
    self.records: list[Record] = []
    self.state = "IDLE"

  def enter(self, name: str, t: float):
    self.state = name
    self.records.append(Record(name, t))
    log.info("%6.1f s  enter %s", t, name)

  def exit(self, outcome: str, note: str, t: float):
    rec = self.records[-1]
    rec.exited_s, rec.outcome, rec.note = t, outcome, note
    log.info("%6.1f s  exit  %s: %s %s", t, rec.name, outcome, note)

  def finish(self, state: str):
    self.state = state
    log.info("task %s", state)


def _handle_class(robot) -> HandleType | None:
  """The class of the handle in view, or None while the robot has seen none (a segmentation
  network that finds no handle in the first views: ST1 turns and looks on)."""
  try:
    return HandleType.parse(robot.handle_class())
  except ValueError:
    return None


def _rl_st4(policy, robot, r: rd.Readings, door_signs, cfg: APFConfig = APFConfig()):
  """One period of an exported RL policy on the same readings (and the LiDAR); a policy
  trained with the door signs gets the (ψx, ψy) ST3 found, one that observes the wrist's
  wrench gets the F/T sensor's, as APF's force feedback reads it."""
  from mjxdoor.onboard import build_observation
  f = arm_model.forward(r.q)
  ranges, angles = robot.lidar_scan()
  obs = build_observation(joint_pos=r.q, joint_vel=r.qd, joint_effort=r.effort,
                          ee_pos_base=f.ee_pos, ee_rot_base=f.ee_rot, lidar_ranges=ranges,
                          lidar_angles=angles, base_pose_door=r.base_pose, base_vel_door=r.base_vel)
  told = {"wrench": rd.hand_state(r).wrench} if policy.contract.observe_wrench else {}
  a = policy.to_physical(policy.act(obs, door_signs, **told))
  return (policy_arm(policy.contract.action_space, a, r.q, r.base_pose[2], cfg), float(a[7]),
          float(a[8]))


def _policy_pulls(opener) -> bool:
  """Whether an RL ST4 still commands: on a pull door that APF finishes
  (``guard.rl_pull_handover``) only until APF's pull phase would let go; on a push door until APF
  takes it over (``guard.rl_push_handover_angle``), if it does; on either, until APF's pull takes
  over a policy's that is too slow (``PullThenPush.policy_slow``)."""
  if isinstance(opener, PullThenPush):
    return opener.phase == "pull" and not opener.taken_over
  return not opener.taken_over


def check_policy_fits(policy, cfg: APFConfig) -> None:
  """Refuse a policy whose training never covered the pull this configuration would ask of
  it: one trained to hand pull doors over (its environment's ``episode.pull_handover_angle``) pulls
  only that far, so APF must take over (``guard.rl_pull_handover``) no later than there."""
  handover = policy.contract.pull_handover_angle
  if not handover:
    return
  if not cfg.guard.rl_pull_handover:
    raise ValueError(f"the policy was trained to hand pull doors over at {handover:.2f} rad "
                     "and never pulled further: run it with guard.rl_pull_handover = True")
  if cfg.st4.pull_release_angle > handover + 1e-6:
    raise ValueError(f"st4.pull_release_angle {cfg.st4.pull_release_angle:.2f} rad lies beyond "
                     f"the {handover:.2f} rad the policy was trained to pull doors to")


def run_task(robot, cfg: APFConfig = APFConfig(), policy=None, max_time: float = 180.0,
             on_step=None, seed: int = 0, stop_before: str | None = None) -> TaskResult:
  """Run the whole task on ``robot``; ``policy`` (an ``onboard.Policy``) runs ST4 instead of
  the APF opener. ``on_step()`` is called after every period (logging, video).
  ``stop_before`` (a subtask name) ends the run, state ``PAUSED``, where that subtask would
  begin, the robot stopped as it is (to record what one subtask hands the next)."""
  if stop_before is not None and stop_before not in SUBTASKS[1:]:
    raise ValueError(f"stop_before must be one of {SUBTASKS[1:]}, got {stop_before!r}")
  if policy is not None:
    check_policy_fits(policy, cfg)
  m = TaskMachine()
  handle = _handle_class(robot)  # None while no handle has been seen: ST1 looks for one
  result = TaskResult("FAILED", m.records, handle_class=handle.value if handle else "")
  t = 0.0
  st1 = Approach(cfg, handle, seed=seed)
  current = st1
  m.enter("ST1", t)
  opener = st3 = None
  st4_t = 0.0
  sent = np.zeros(7)  # the joint velocities last commanded (the arm starts at rest)
  guard = PolicyGuard(cfg)
  while True:
    r = rd.Readings.from_robot(robot)
    why = rd.fault(r, cfg)
    if why:
      robot.command(np.zeros(7), 0.0, 0.0)
      robot.step()
      m.exit("stopped", why, t)
      m.finish("STOPPED")
      result.state, result.reason = "STOPPED", why
      return result
    name = m.state
    rl_now = name == "ST4" and policy is not None and _policy_pulls(opener)
    if name == "ST1":
      view = robot.handle_view()
      st1.vote_class(_handle_class(robot), r.base_pose)
      step = current(r, view)
    elif rl_now:
      qd, v, w = guard(r, *_rl_st4(policy, robot, r, (result.psi_x, result.psi_y), cfg))
      result.guard_interventions = guard.interventions
      h = rd.hand_state(r)
      if isinstance(opener, PullThenPush):  # the policy is the pull phase; APF goes on
        opener.pull.observe(h)
        why = opener.track_pull(r)
        note = why or f"pulled to {np.degrees(opener.angle):.0f}° (estimated)"
        if not why and opener.phase == "pull" and opener.policy_slow(cfg.control_dt):
          opener.taken_over = True  # APF pulls on from the next period
          result.apf_took_over_at = opener.angle
          note = f"the policy's pull is too slow: APF pulls on from {np.degrees(opener.angle):.0f}°"
          log.info("%6.1f s  %s", t, note)
        step = Step(_raw(qd, v, w), FAILED if why else "running", note)
      else:
        opener.observe_policy(h)
        # APF opens on from the next period.
        if 0 < cfg.guard.rl_push_handover_angle <= opener.angle:
          opener.taken_over = True
          result.apf_took_over_at = opener.angle
        # The policy's training episodes ended at its open angle: past it, it would go on
        # pushing a door already at its stop (the wrist force then spikes past the limit).
        trained = policy.contract.open_angle
        done = opener.opened or (trained is not None and opener.angle >= trained)
        if done:  # the policy's episode is over: it does not command this period
          qd, v, w = np.zeros(7), 0.0, 0.0
        step = Step(_raw(qd, v, w), DONE if done else "running",
                    f"door at {np.degrees(opener.angle):.0f}° (estimated)")
    elif name == "ST4":
      # A pull's released leaf is watched with the LiDAR (scans cost rays: only then).
      step = opener.step(r, robot.lidar_scan()) if opener.watches_leaf else opener.step(r)
    elif name == "DRIVE":
      step = current(r, robot.lidar_scan())
    else:
      step = current(r)
    if step.gripper is not None:
      robot.gripper(step.gripper)
    c = step.command
    qd = c.joint_velocity
    if not rl_now:
      qd = limit_acceleration(sent, qd, cfg.arm.joint_acceleration_limit * cfg.control_dt,
                              *_limit_velocities(r.q, cfg))
    elif guard.enabled:  # off, the policy's raw actions go out, as in its training
      qd = limit_acceleration(sent, qd, cfg.guard.rl_guard_acceleration * cfg.control_dt)
    robot.command(qd, c.v, c.omega)
    sent = qd
    robot.step()
    t += cfg.control_dt
    if name == "ST4":
      st4_t += cfg.control_dt
      if step.status != DONE and st4_t >= cfg.st4.st4_timeout:
        step = Step(c, FAILED, f"door not open after {cfg.st4.st4_timeout:.0f} s "
                               f"({np.degrees(opener.angle):.0f}° estimated)")
    if on_step:
      on_step()
    if step.status == FAILED or t > max_time:
      note = step.note if step.status == FAILED else f"time limit {max_time} s"
      m.exit("failed", note, t)
      m.finish("FAILED")
      result.reason = f"{name}: {note}"
      robot.command(np.zeros(7), 0.0, 0.0)
      return result
    if step.status != DONE:
      continue
    m.exit("done", step.note, t)
    r = rd.Readings.from_robot(robot)
    if name == "ST1":
      g = st1.grasp_door
      result.grasp_door, result.normal_door = g.position.copy(), g.normal.copy()
      gb = st1.grasp_in_base(r.base_pose)
      # The handle is on the latch side of the doorway's centre line (door frame y = 0).
      latch_side = float(np.sign(g.position[1]) or 1.0)
      handle = st1.handle
      hand_yaw = st1.door_yaw() - r.base_pose[2] + latch_side * cfg.st2.grasp_yaw_for(handle)
      result.handle_class = handle.value
      current = GraspAndUnlatch(cfg, handle, gb, float(wrap_angle(hand_yaw)))
    elif name == "ST2":
      current = st3 = ExploreDoor(cfg, r, normal=_horizontal(result.normal_door))
    elif name == "ST3":
      result.psi_x, result.psi_y = st3.psi_x, st3.psi_y
      result.opening = opening_type(st3.psi_x, st3.psi_y).value
      pull = st3.psi_x < 0 and (policy is None or cfg.guard.rl_pull_handover)
      opener = (PullThenPush if pull else DoorOpener)(cfg, st3.psi_x, st3.psi_y, handle)
      opener.begin(r, st3.start_pos_door, st3.start_rot_door, _horizontal(result.normal_door))
      current = opener
    elif name == "ST4":
      if opener.blocked:  # the base holds a pull door open: back through
        current = ReverseThrough(cfg, result.psi_y)
      else:
        current = PassThrough(cfg, r, psi_x=result.psi_x, psi_y=result.psi_y,
                              **opener.handoff()._asdict())
    elif name == "PASS":
      current = Drive(cfg, r, result.psi_x, result.psi_y, until=current.drive_until)
    elif name == "DRIVE":
      m.finish("DONE")
      result.state = "DONE"
      robot.command(np.zeros(7), 0.0, 0.0)
      return result
    following = SUBTASKS[SUBTASKS.index(name) + 1]
    if following == stop_before:
      m.finish("PAUSED")
      result.state, result.reason = "PAUSED", f"stopped before {following}"
      robot.command(np.zeros(7), 0.0, 0.0)
      return result
    m.enter(following, t)


def limit_acceleration(previous: np.ndarray, wanted: np.ndarray, max_change: float,
                       lowest=-np.inf, highest=np.inf) -> np.ndarray:
  """``wanted`` joint velocities (7,), each moved at most ``max_change`` (rad/s) from the
  ``previous`` command, then kept within [``lowest``, ``highest``]: a joint that must stop
  at its position limit stops, however fast it was going (the limit wins over the ramp)."""
  ramped = previous + np.clip(np.asarray(wanted, float) - previous, -max_change, max_change)
  return np.clip(ramped, lowest, highest)


def _limit_velocities(q, cfg: APFConfig) -> tuple[np.ndarray, np.ndarray]:
  """Per joint, the velocities (rad/s) that keep it within the position limits less
  ``arm.joint_limit_margin`` (as ``ik.solve`` bounds them): toward a limit, no faster than the
  ramp of ``arm.joint_acceleration_limit`` can still stop it short of the margin, one period's
  travel included. Bounded by the period alone, a joint ran at full speed onto its margin and
  stopped there in one period: a step of 0.39 rad/s where the ramp allows 0.30 (joint 4 in a
  0.9 m knob door's pass)."""
  lo = arm_model.LOWER + cfg.arm.joint_limit_margin
  hi = arm_model.UPPER - cfg.arm.joint_limit_margin
  dt, a = cfg.control_dt, cfg.arm.joint_acceleration_limit
  return -_stoppable(q - lo, dt, a), _stoppable(hi - q, dt, a)


def _stoppable(room, dt: float, a: float) -> np.ndarray:
  """The largest speed v toward a limit ``room`` (rad) away that one period at v and then a
  stop at ``a`` (rad/s²) keep short of it: v·dt + v²/(2a) = room. Past the limit (room < 0),
  the speed that brings the joint back within one period."""
  room = np.asarray(room, float)
  braking = a * (np.sqrt(dt * dt + 2.0 * np.maximum(room, 0.0) / a) - dt)
  return np.where(room >= 0.0, braking, room / dt)


def _horizontal(v) -> np.ndarray:
  v = np.array([v[0], v[1], 0.0])
  return v / np.linalg.norm(v)


def _raw(qd, v, w):
  from mjxdoor.onboard.apf.controller import Command
  return Command(np.asarray(qd, float), v, w, np.zeros(6), np.zeros(6))
