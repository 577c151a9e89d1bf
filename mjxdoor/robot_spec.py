"""Physical figures of the robot and the door: the one home of every such number.

Pure Python (no numpy): the MJCF builder, the MJX environment and the numpy onboard runtime
all import these. Sources are listed in ``../shared/ROBOT.md``; units are SI (m, kg, rad, s,
N, N·m) throughout.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

PI = math.pi


@dataclass(frozen=True)
class ArmJoint:
  """One revolute joint of the Kinova Gen3 (7 DoF), about its body's local +z."""

  name: str
  parent_to_child_xyz: tuple[float, float, float]
  parent_to_child_roll: float  # every rpy of the official description is a pure roll
  limit: float | None  # symmetric position limit, None for continuous joints
  max_velocity: float
  max_torque: float
  link_mass: float  # mass of the child link
  capsule_radius: float  # collision capsule radius of the child link


# Kinova `ros_kortex` gen3 7-DoF description: origin of each joint in its parent's frame.
GEN3_JOINTS: tuple[ArmJoint, ...] = (
    ArmJoint("joint_1", (0.0, 0.0, 0.15643), PI, None, 1.3963, 39.0, 1.377, 0.050),
    ArmJoint("joint_2", (0.0, 0.005375, -0.12838), PI / 2, 2.24, 1.3963, 39.0, 1.164, 0.050),
    ArmJoint("joint_3", (0.0, -0.21038, -0.006375), -PI / 2, None, 1.3963, 39.0, 1.164, 0.048),
    ArmJoint("joint_4", (0.0, 0.006375, -0.21038), PI / 2, 2.57, 1.3963, 39.0, 0.930, 0.048),
    ArmJoint("joint_5", (0.0, -0.20843, -0.006375), -PI / 2, None, 1.2218, 9.0, 0.678, 0.045),
    ArmJoint("joint_6", (0.0, 0.00017505, -0.10593), PI / 2, 2.09, 1.2218, 9.0, 0.678, 0.045),
    ArmJoint("joint_7", (0.0, -0.10593, -0.00017505), -PI / 2, None, 1.2218, 9.0, 0.500, 0.040),
)
ARM_DOF = len(GEN3_JOINTS)
ARM_MAX_ACCELERATION: tuple[float, ...] = (5.2, 5.2, 5.2, 5.2, 10.0, 10.0, 10.0)
"""Joint acceleration limits (rad/s²) of the Gen3's low-level velocity control: 297.9°/s² for
the large actuators, 573°/s² for the small ones (ROBOT.md). The driver ramps every commanded
joint velocity at these rates (``mjxdoor.onboard.drive_limits``)."""
# The Gen3's Cartesian speed limits (user guide: 0.5 m/s translation; rotation limited here
# to 1 rad/s, below what its wrist joints allow): what a hand-space action of ±1 commands.
HAND_MAX_V = 0.5
HAND_MAX_OMEGA = 1.0
ELBOW_JOINT = 2
"""Index of the joint (joint_3, the upper arm's roll) whose motion, projected into the hand
twist's null space, is a hand-space policy's redundancy input: it swings the elbow about
the shoulder-wrist line while the hand stays where it is."""
ARM_BASE_MASS = 1.697
# Fixed bracelet -> tool flange transform (xyz, roll).
TOOL_OFFSET_Z = -0.061525
TOOL_ROLL = PI
# "Home" posture of the user guide: tool ~(0.457, 0, 0.434) m from the arm base, pointing forward.
HOME_QPOS: tuple[float, ...] = (0.0, 0.262, PI, -2.269, 0.0, 0.960, PI / 2)
# Reflected rotor inertia per joint; stabilises velocity control at a 10 ms step.
ARM_ARMATURE = 0.1
ARM_JOINT_DAMPING = 0.1
# Gain of the joint velocity servo (N·m per rad/s), large and small actuators.
ARM_VELOCITY_GAIN_LARGE = 60.0
ARM_VELOCITY_GAIN_SMALL = 15.0

# RH-P12-RN two-finger gripper with the wrist F/T sensor and RGB-D camera in front of the flange.
GRIPPER_MASS = 0.5
FT_SENSOR_MASS = 0.1
GRIPPER_STROKE = 0.106
GRIPPER_FORCE = 170.0
GRIPPER_LENGTH = 0.14  # flange to fingertip
GRASP_DEPTH = 0.115  # flange to the point held between the fingers
# Rotation from the tool flange frame (z = approach) to the "ee" frame (x = approach, z =
# up at the home posture), as a quaternion (w, x, y, z): x_ee = z_tool, y_ee = −y_tool...
# worked out from the Gen3 chain; tests/test_scene.py pins it against forward kinematics.
EE_FROM_TOOL_QUAT = (0.5, -0.5, -0.5, -0.5)
GRIPPER_HALF_WIDTH = 0.045

# Omo R1 differential-drive base. Base link = wheel-axle centre on the floor.
BASE_MASS = 25.0  # body, batteries and computers
BASE_YAW_INERTIA = 2.5
BASE_LENGTH_FRONT = 0.20  # axle to front edge
BASE_LENGTH_REAR = 0.475  # axle to rear edge
ROBOT_WIDTH = 0.66  # the paper's success threshold is the robot's width
HOLD_TIME = 0.6
"""After the door reaches its open angle the robot stops commanding and must keep hold of
the door this long (s), the safety monitor on, for the opening to count: on the robot, ST4
hands the held door to the pass there. A door thrown open yanks the stopped hand (a policy
that opened in 1 s: 109–121 N within one period, the monitor's 90 N stop)."""
LEAF_ON_BASE_MAX_FORCE = 90.0
"""The base's body may carry a leaf it holds open (the paper's block) up to this contact
force (N, normal, averaged over a control period): softer is a door resting on a robot, harder
is a collision. The same bound as the wrist's safety monitor. The arm and the gripper may not
touch the leaf at all."""
LEAF_ON_BASE_TRANSIENT_FORCE = 2.0 * LEAF_ON_BASE_MAX_FORCE
"""The same contact's bound (N) within one physics step. ISO/TS 15066 lets a transient contact
press twice as hard as a lasting one. The simulator's 13 ms step makes a knock an impulse:
the leaf's edge sliding along the base's side at 0.3 m/s read 139 N for one step and 11.5 N
over the control period (docs/FINDINGS.md)."""


def hold_periods(hold_time: float, control_dt: float) -> int:
  """Control periods of a hold of ``hold_time`` (s); ``ValueError`` unless it is ≥ 0 and a
  whole number of periods."""
  periods = hold_time / control_dt
  if not (math.isfinite(periods) and hold_time >= 0 and abs(periods - round(periods)) < 1e-6):
    raise ValueError(f"hold_time {hold_time} s must be >= 0 and a whole number of control "
                     f"periods ({control_dt} s)")
  return int(round(periods))
BASE_BOTTOM = 0.05
BASE_TOP = 0.30
WHEEL_RADIUS = 0.107
WHEEL_TRACK = 0.59
BASE_MAX_V = 1.2
BASE_MAX_OMEGA = 2.75
BASE_MAX_ACC = 2.5
BASE_MAX_ALPHA = 3.2
BASE_VELOCITY_GAIN = 4000.0  # N per m/s of the planar velocity servo
BASE_YAW_GAIN = 400.0  # N·m per rad/s
# What the two driven wheels can push with. Omo R1's motor torque is not published, so the
# limit is traction: rubber on a dry indoor floor (μ ≈ 0.8, the top of rubber-on-tile's
# 0.6–0.8) under the share of the robot's weight its drive wheels carry (the axle sits near
# the front, under the arm: ≈ 0.75 of it). At μ = 0.6 (150 N) the welded arm's random pushes
# saturate the base hard enough to tear the grasp weld in 2 of 8 stability seeds
# (``mjxdoor.stability``); at 0.8 none does.
ROBOT_MASS = (BASE_MASS + ARM_BASE_MASS + sum(j.link_mass for j in GEN3_JOINTS) + GRIPPER_MASS
              + FT_SENSOR_MASS)  # ≈ 34 kg
WHEEL_TRACTION = 0.8
DRIVE_WHEEL_LOAD_SHARE = 0.75
GRAVITY = 9.81
BASE_MAX_FORCE = WHEEL_TRACTION * DRIVE_WHEEL_LOAD_SHARE * ROBOT_MASS * GRAVITY  # ≈ 199 N
"""Largest planar force (N) of the base's servo, per axis: the wheels' traction limit."""
BASE_MAX_TORQUE = BASE_MAX_FORCE * WHEEL_TRACK / 2  # ≈ 59 N·m: the wheels pushing opposite ways
# The arm stands on a column behind the LiDAR, on a plate reaching forward, so that its home
# posture holds the tool at handle height and it reaches as far past the base front as it can.
ARM_MOUNT_XYZ = (0.12, 0.0, 0.57)
COLUMN_X = -0.05
COLUMN_RADIUS = 0.06

# 2D LiDAR on the base: 0.23 m above the base link (axle height), 0.1 m ahead of its centre.
LIDAR_XYZ = (0.10, 0.0, WHEEL_RADIUS + 0.23)
LIDAR_MIN_RANGE = 0.1
LIDAR_MAX_RANGE = 16.0
LIDAR_SECTORS = 20
LIDAR_SECTOR_WIDTH = PI / LIDAR_SECTORS  # 9 degrees over the front half
LIDAR_NOISE_STD = 0.04

# Door figures (ROBOT.md "Doors").
DOOR_WIDTH_RANGE = (0.75, 1.5)
"""The widths (m) of training and of the benchmarks' full range (the paper's doors)."""
SUPPORTED_DOOR_WIDTHS = (0.7, 2.0)
"""Door widths (m) every command accepts: the 0.66 m robot needs a 0.7 m doorway to pass
(ROBOT.md), and the scene builds leaves up to 2.0 m. The one home of this range."""


def check_door_width(width, what: str = "door width") -> float:
  """``width`` as a float, or ValueError naming it and the supported range."""
  lo, hi = SUPPORTED_DOOR_WIDTHS
  if isinstance(width, bool) or not isinstance(width, (int, float)) or not lo <= width <= hi:
    raise ValueError(f"{what} {width!r} m is outside the supported {lo}–{hi} m (the "
                     f"{ROBOT_WIDTH} m robot needs {lo} m to pass; the scene builds up to {hi} m)")
  return float(width)
DOOR_HEIGHT = 2.05
DOOR_THICKNESS = 0.04
DOOR_GAP = 0.005  # clearance between the leaf and each jamb
DOOR_AREAL_DENSITY = 12.0  # kg/m^2: 18 kg at 0.75 m, 37 kg at 1.5 m
HINGE_DAMPING = 2.0
HINGE_FRICTION = 1.0
HINGE_RANGE = (0.0, 1.75)  # opening angle; the stop lies a little past 90 degrees
HANDLE_HEIGHT = 1.0
# The ST4 grasp posture holds the hand this far to the latch side of the base's centre line,
# so that the base stands near the doorway's centre with the handle in hand.
GRASP_LATERAL_OFFSET = 0.25
HANDLE_BACKSET = 0.07  # free edge of the leaf to the handle's axis
HANDLE_STANDOFF = 0.06  # leaf face to the grasped part of the handle
LEVER_LENGTH = 0.13
LEVER_GRASP = 0.10  # lever axis to the grasped point: near the tip, which keeps the wrist clear of the latch jamb
LEVER_UNLATCH_ANGLE = math.radians(40.0)
LEVER_RANGE = math.radians(60.0)
KNOB_UNLATCH_ANGLE = math.radians(40.0)
KNOB_RANGE = math.radians(70.0)
HANDLE_SPRING = 1.0  # N·m/rad return spring of lever and knob
WALL_THICKNESS = 0.10
WALL_LENGTH = 3.0  # each side of the opening
WALL_HEIGHT = 2.4


def clear_width(width, angle, thickness: float = DOOR_THICKNESS, xp=math):
  """Clear width of the doorway (m) for a leaf of ``width`` opened by ``angle`` (rad).

  The robot passes perpendicular to the wall, so the clear width is the span of the opening,
  measured along the wall line, that the leaf's projection does not cover: the leaf's free
  edge has moved ``width·cos(angle)`` from the hinge line and its inner face adds
  ``thickness·sin(angle)``:  ``c = width·(1 − cos θ) − thickness·sin θ``, so ``width −
  thickness`` at 90°; it is zero until the free edge clears its own thickness. ``xp`` is
  ``numpy`` or ``jax.numpy`` (or ``math`` for floats).
  """
  raw = width * (1.0 - xp.cos(angle)) - thickness * xp.sin(angle)
  return max(raw, 0.0) if xp is math else xp.maximum(raw, 0.0)
