"""The interaction metrics of the paper's real-world comparison, logged per control period,
for ``run_policy.run_episode`` and ``apf_run.run_st4_apf`` alike (wrist force and torque magnitudes,
mean |joint effort|, mean |Δq̇|/Δt), with an optional video."""
from __future__ import annotations

import dataclasses

import numpy as np

from mjxdoor.sim.robot import SimRobot


@dataclasses.dataclass(frozen=True)
class EpisodeResult:
  success: bool
  time_to_open_s: float | None
  collided: bool
  final_angle: float
  peak_force: float
  mean_force: float
  peak_torque: float
  mean_torque: float
  mean_joint_effort: float
  mean_joint_acc: float
  mean_joint7_acc: float
  steps: int
  stopped: str = ""
  """Why the safety monitor stopped the robot (its hard force or torque limit), or ""."""

  def summary(self) -> str:
    t = f"{self.time_to_open_s:.1f} s" if self.time_to_open_s is not None else "–"
    return (f"success {self.success}, time to open {t}, collision {self.collided}, final door "
            f"angle {np.degrees(self.final_angle):.0f}°\n"
            f"wrist force  peak {self.peak_force:.2f} N, mean {self.mean_force:.2f} N\n"
            f"wrist torque peak {self.peak_torque:.2f} N·m, mean {self.mean_torque:.2f} N·m\n"
            f"mean joint effort {self.mean_joint_effort:.2f} N·m, mean joint acceleration "
            f"{self.mean_joint_acc:.3f} rad/s² (joint 7: {self.mean_joint7_acc:.3f})")


class InteractionLog:
  def __init__(self, robot: SimRobot, video=None):
    self.robot, self.video = robot, video
    self.forces, self.torques, self.efforts, self.accs = [], [], [], []
    self.qd_prev = robot.joint_states()[1]
    self.recorder = None
    if video:
      from mjxdoor.sim.video import Recorder
      self.recorder = Recorder(robot.m)
      self.recorder.capture(robot.d)

  def record(self):
    robot = self.robot
    f, tau = robot.wrist_wrench()
    _, qd, effort = robot.joint_states()
    self.forces.append(np.linalg.norm(f))
    self.torques.append(np.linalg.norm(tau))
    self.efforts.append(np.abs(effort).mean())
    self.accs.append(np.abs(qd - self.qd_prev) / robot.control_dt)
    self.qd_prev = qd
    if self.recorder:
      self.recorder.capture(robot.d)

  def metrics(self) -> dict:
    accs = np.array(self.accs) if self.accs else np.zeros((1, 7))
    f = self.forces or [0.0]
    t = self.torques or [0.0]
    return dict(peak_force=float(max(f)), mean_force=float(np.mean(f)),
                peak_torque=float(max(t)), mean_torque=float(np.mean(t)),
                mean_joint_effort=float(np.mean(self.efforts or [0.0])),
                mean_joint_acc=float(accs.mean()), mean_joint7_acc=float(accs[:, 6].mean()))

  def close(self):
    if self.recorder:
      from mjxdoor.sim.video import write_video
      write_video(self.recorder.frames, self.video, fps=1.0 / self.robot.control_dt)
      self.recorder.close()
      self.recorder = None

  def result(self, *, success: bool, time_to_open_s, steps: int,
             stopped: str = "") -> EpisodeResult:
    self.close()
    return EpisodeResult(success=success, time_to_open_s=time_to_open_s,
                         collided=self.robot.collided, final_angle=self.robot.door_angle(),
                         steps=steps, stopped=stopped, **self.metrics())
